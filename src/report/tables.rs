//! Terminal tables and CSV of segments and models.

use crate::base::format::{num, MarkdownTable};
use crate::base::Loop;
use std::fmt::Write as _;

use crate::ident::models::{Estimator, EstimatorResult, ModelEstimate, Models, Param};
use crate::ident::segment::Segments;

/// The segments as a table: kind, start, end, duration, operating speed, excitation level.
pub fn segments_table(s: &Segments) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:>3}  {:<13} {:>9} {:>9} {:>8} {:>9} {:>12}  name",
        "#", "kind", "start s", "end s", "dur. s", "u0 m/s", "excitation"
    );
    for g in &s.segments {
        let _ = writeln!(
            out,
            "{:>3}  {:<13} {:>9.2} {:>9.2} {:>8.1} {:>9.2} {:>8.1} {:<3}  {}{}",
            g.index,
            g.kind.as_str(),
            g.start_s,
            g.end_s,
            g.duration_s(),
            g.operating_speed_m_s,
            g.excitation_level,
            g.excitation_unit,
            g.name,
            if g.source == "detected" {
                " [detected]"
            } else {
                ""
            }
        );
    }
    out
}

fn fmt_num(v: f64) -> String {
    if !v.is_finite() {
        return "-".into();
    }
    let a = v.abs();
    if a != 0.0 && !(1e-3..1e4).contains(&a) {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

fn fmt_param(p: &Param) -> String {
    let mut s = format!("{}={}", p.name, fmt_num(p.value));
    if p.std_err.is_finite() {
        let _ = write!(s, "±{}", fmt_num(p.std_err));
    }
    if let Some(t) = p.truth {
        let _ = write!(s, " (truth {})", fmt_num(t));
    }
    s
}

fn fmt_fit(v: Option<f64>) -> String {
    v.map(|f| format!("{f:.1}")).unwrap_or_else(|| "-".into())
}

fn heldout(r: &EstimatorResult) -> String {
    match (r.fit.heldout_mean, r.fit.heldout_std) {
        (Some(m), Some(s)) => format!("{m:.1} ± {s:.1}"),
        (Some(m), None) => format!("{m:.1}"),
        _ => "-".into(),
    }
}

/// A table like MATLAB's `compare`: model, estimator, parameters ± σ, Fit on the estimation
/// data, Fit held out (mean ± spread over the folds), condition number.
pub fn models_table(m: &Models) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<15} {:<8} {:>7} {:>13} {:>9}  parameters ± σ (truth where the log carries it)",
        "model", "est.", "Fit %", "held-out %", "cond."
    );
    for me in &m.models {
        if let Some(e) = &me.error {
            let _ = writeln!(out, "{:<15} {:<8} not estimated: {e}", me.model, "-");
            continue;
        }
        for r in &me.results {
            let chosen = if Some(r.estimator) == me.chosen {
                "*"
            } else {
                " "
            };
            let params: Vec<String> = r.params.iter().chain(&r.derived).map(fmt_param).collect();
            let _ = writeln!(
                out,
                "{:<15} {:<7}{} {:>7} {:>13} {:>9}  {}",
                me.model,
                r.estimator.as_str(),
                chosen,
                fmt_fit(r.fit.estimation),
                heldout(r),
                if r.condition.is_finite() {
                    format!("{:.1e}", r.condition)
                } else {
                    "-".into()
                },
                params.join("  ")
            );
        }
        for n in &me.notes {
            let _ = writeln!(out, "{:<15} note: {n}", "");
        }
    }
    let _ = writeln!(
        out,
        "* = the estimator used downstream. Fit = 100(1 - |y - ŷ|/|y - mean y|) of the simulated output (Andersson (2019) eq. 2.42)."
    );
    out
}

/// The models as CSV: one row per parameter.
pub fn models_csv(m: &Models) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "model",
        "estimator",
        "chosen",
        "parameter",
        "kind",
        "unit",
        "value",
        "std_err",
        "truth",
        "fit_estimation_pct",
        "fit_heldout_mean_pct",
        "fit_heldout_std_pct",
        "cv_scheme",
        "condition",
        "output",
        "operating_speed_m_s",
        "meaning",
    ])?;
    let f = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    for me in &m.models {
        for r in &me.results {
            for (kind, p) in r
                .params
                .iter()
                .map(|p| ("parameter", p))
                .chain(r.derived.iter().map(|p| ("derived", p)))
            {
                w.write_record([
                    me.model.as_str(),
                    r.estimator.as_str(),
                    if Some(r.estimator) == me.chosen {
                        "yes"
                    } else {
                        "no"
                    },
                    p.name.as_str(),
                    kind,
                    p.unit.as_str(),
                    &format!("{}", p.value),
                    &f(p.std_err.is_finite().then_some(p.std_err)),
                    &f(p.truth),
                    &f(r.fit.estimation),
                    &f(r.fit.heldout_mean),
                    &f(r.fit.heldout_std),
                    r.fit.scheme.as_str(),
                    &f(r.condition.is_finite().then_some(r.condition)),
                    me.output.as_str(),
                    &f(me.operating_speed_m_s),
                    p.meaning.as_str(),
                ])?;
            }
        }
    }
    w.into_inner().map_err(|e| csv::Error::from(e.into_error()))
}

/// The chosen estimate of a model, for summaries.
pub fn chosen(me: &ModelEstimate) -> Option<(&EstimatorResult, Estimator)> {
    me.chosen_result().map(|r| (r, r.estimator))
}

/// The loops' designs as CSV: gains, margins, and the step checks on model and truth.
pub fn verification_csv(t: &crate::tune::TuneResult) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "loop",
        "status",
        "omega_rad_s",
        "zeta",
        "alpha",
        "kp",
        "ki",
        "kd",
        "gain_margin_db",
        "phase_margin_deg",
        "delay_margin_s",
        "plant",
        "on",
        "overshoot_pct",
        "rise_time_s",
        "settling_time_s",
        "actuator_peak_pct",
        "saturated_s",
        "normalised_ise",
        "refused_because",
    ])?;
    for l in &t.loops {
        let p = l.parallel;
        let m = l.margins;
        let mut rows: Vec<(&str, Option<&crate::tune::Verification>)> =
            vec![("model", l.on_model.as_ref())];
        if l.on_truth.is_some() {
            rows.push(("truth", l.on_truth.as_ref()));
        }
        for (on, v) in rows {
            let vm = v.map(|v| v.metrics);
            w.write_record([
                l.name.as_str(),
                if l.refused.is_some() { "refused" } else { "ok" },
                &num(l.omega, 4),
                &num(l.zeta, 3),
                &num(l.alpha, 3),
                &p.map(|p| num(p.kp, 6)).unwrap_or_default(),
                &p.map(|p| num(p.ki, 6)).unwrap_or_default(),
                &p.map(|p| num(p.kd, 6)).unwrap_or_default(),
                &m.map(|m| num(m.gain_margin_db, 2)).unwrap_or_default(),
                &m.map(|m| num(m.phase_margin_deg, 1)).unwrap_or_default(),
                &m.map(|m| num(m.delay_margin_s, 3)).unwrap_or_default(),
                l.plant.as_str(),
                on,
                &vm.map(|m| num(m.overshoot_pct, 2)).unwrap_or_default(),
                &vm.map(|m| num(m.rise_time_s, 2)).unwrap_or_default(),
                &vm.map(|m| num(m.settling_time_s, 2)).unwrap_or_default(),
                &vm.map(|m| num(m.actuator_peak_pct, 1)).unwrap_or_default(),
                &vm.map(|m| num(m.saturated_s, 2)).unwrap_or_default(),
                &v.map(|v| num(v.normalised_ise, 5)).unwrap_or_default(),
                l.refused.as_deref().unwrap_or(""),
            ])?;
        }
    }
    w.into_inner().map_err(|e| csv::Error::from(e.into_error()))
}

/// The summary of a tuning a person reads: one line per loop, then warnings.
pub fn tune_summary(t: &crate::tune::TuneResult) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<8} {:<36} {:<22} {:<30} truth nISE",
        "loop", "gains (kp ki kd)", "margins GM PM DM", "step on model: os rise settle"
    );
    for l in &t.loops {
        out.push_str(&summary_row(l));
    }
    for l in t.loops.iter().filter(|l| l.refused.is_none()) {
        if let Some(c) = &l.omega_choice {
            let _ = writeln!(
                out,
                "{}: {} by {}, ω = {:.3} rad/s ({}{}), setpoint weight b = {:.2}{}",
                l.name,
                l.structure.map(|s| s.as_str()).unwrap_or("?"),
                l.method.map(|m| m.as_str()).unwrap_or("?"),
                c.omega,
                if c.how == crate::tune::auto::OmegaHow::Auto {
                    format!("auto, bound by {}", c.bound_by)
                } else {
                    "the spec's".into()
                },
                c.feasible
                    .map(|f| format!(
                        "; the rules hold for {}–{}",
                        crate::tune::plants::short(f[0]),
                        crate::tune::plants::short(f[1])
                    ))
                    .unwrap_or_default(),
                l.setpoint_weight,
                if l.method == Some(crate::tune::design::Method::Imc) {
                    format!(": {}", l.why)
                } else {
                    String::new()
                }
            );
        }
    }
    let _ = writeln!(out, "laws: {}", laws_line(&t.gains));
    let lim = &t.plants.limits;
    let _ = writeln!(out, "limits: {}", lim.sources.join(", "));
    for g in &lim.guessed {
        let _ = writeln!(out, "warning: limit {g}");
    }
    for l in &t.loops {
        for w in &l.warnings {
            let _ = writeln!(out, "warning: {w}");
        }
    }
    out
}

/// One loop's line of the summary: gains, margins, the step on the model and on the truth.
fn summary_row(l: &crate::tune::LoopDesign) -> String {
    if let Some(why) = &l.refused {
        return format!("{:<8} NO GAINS: {why}\n", l.name.as_str());
    }
    let g = l
        .parallel
        .map(|p| format!("{} {} {}", fmt_num(p.kp), fmt_num(p.ki), fmt_num(p.kd)))
        .unwrap_or_default();
    let m = l
        .margins
        .map(|m| {
            format!(
                "{} {:.0}° {:.1}s",
                if m.gain_margin_db.is_finite() {
                    format!("{:.0}dB", m.gain_margin_db)
                } else {
                    "∞".into()
                },
                m.phase_margin_deg,
                m.delay_margin_s
            )
        })
        .unwrap_or_default();
    let s = l
        .on_model
        .as_ref()
        .map(|v| {
            let m = v.metrics;
            format!(
                "{:.0}% {}s {}s{}",
                m.overshoot_pct,
                num(m.rise_time_s, 1),
                num(m.settling_time_s, 0),
                if m.saturated_s > 0.0 {
                    format!(" sat {:.1}s", m.saturated_s)
                } else {
                    String::new()
                }
            )
        })
        .unwrap_or_else(|| {
            if l.name == Loop::Pitch {
                "(inner loop of depth)".into()
            } else {
                "-".into()
            }
        });
    let tr = l
        .on_truth
        .as_ref()
        .map(|v| num(v.normalised_ise, 4))
        .unwrap_or_else(|| "-".into());
    format!(
        "{:<8} {:<36} {:<22} {:<30} {}\n",
        l.name.as_str(),
        g,
        m,
        s,
        tr
    )
}

/// What the autopilot runs beyond the PIDs, on one line.
pub fn laws_line(g: &crate::control::GainSet) -> String {
    let schedule = match g.schedule {
        Some(s) if s.enabled => format!(
            "schedule on ({:.2}–{:.2} m/s around {:.2})",
            s.min_speed_m_s, s.max_speed_m_s, s.design_speed_m_s
        ),
        Some(_) => "schedule written, off".into(),
        None => "no schedule".into(),
    };
    let heading = g
        .heading_allocation
        .map(|a| {
            format!(
                "heading by {} (Δn ≤ {:.0} RPM)",
                a.mode.as_str(),
                a.max_dn_rpm
            )
        })
        .unwrap_or_else(|| match g.heading.law {
            crate::control::laws::Law::FeedbackLinearised => {
                "heading feedback_linearised by the rudders".into()
            }
            crate::control::laws::Law::Pid => "heading by the rudders".into(),
        });
    let fl = &g.feedback_linearisation;
    // A linearising law flown is the design; one written beside a PID is there to switch to.
    let note = |law: crate::control::laws::Law, written: bool| match (law, written) {
        (crate::control::laws::Law::Pid, true) => " (linearised law written)",
        _ => "",
    };
    format!(
        "{schedule}; {heading}; speed {}{}; pitch {}{}",
        g.speed.law.as_str(),
        note(g.speed.law, fl.speed.is_some()),
        g.pitch.law.as_str(),
        note(g.pitch.law, fl.pitch.is_some()),
    )
}

/// The actuator models the data chose, on one line.
pub fn actuator_line(m: &Models) -> String {
    let mut parts = Vec::new();
    for name in ["propeller1", "propeller2", "elevator", "rudder"] {
        let Some(me) = m.get(name) else { continue };
        let Some(r) = me.chosen_result().filter(|_| me.error.is_none()) else {
            parts.push(format!("{name} —"));
            continue;
        };
        let v = |p: &str| r.value(p).unwrap_or(f64::NAN);
        let mut s = format!(
            "{name} {} T63 {:.3} s",
            if r.value("k").is_some() {
                "2nd order"
            } else {
                "1st order"
            },
            v("time_constant_s")
        );
        if v("delay_s") > 0.0 {
            s.push_str(&format!(" + {:.0} ms", 1e3 * v("delay_s")));
        }
        if let Some(rl) = r.value("rate_limit") {
            s.push_str(&format!(" ≤ {:.0}°/s", rl.to_degrees()));
        }
        parts.push(s);
    }
    parts.join(", ")
}

/// The linear loop models' orders the data chose, with each candidate's held-out Fit, on one
/// line: `speed_linear 2nd order (91.8 %; 1st order 90.3 %), …`.
pub fn order_line(m: &Models) -> String {
    let short = |label: &str| {
        if label.starts_with("second order") {
            "2nd order"
        } else {
            "1st order"
        }
    };
    let fit = |f: Option<f64>| f.map_or_else(|| "—".into(), |f| format!("{f:.1} %"));
    let mut parts = Vec::new();
    for me in m.models.iter().filter(|me| me.family == "linear") {
        let Some(kept) = me.candidates.iter().find(|c| c.chosen) else {
            continue;
        };
        let others: Vec<String> = me
            .candidates
            .iter()
            .filter(|c| !c.chosen)
            .map(|c| format!("{} {}", short(&c.label), fit(c.heldout_fit)))
            .collect();
        parts.push(format!(
            "{} {} ({}; {})",
            me.model,
            short(&kept.label),
            fit(kept.heldout_fit),
            others.join(", ")
        ));
    }
    parts.join(", ")
}

/// The terms the data chose beyond the core ones, and those it dropped, on one line.
pub fn structure_line(m: &Models) -> String {
    let mut parts = Vec::new();
    for me in m.models.iter().filter(|me| me.family == "nonlinear") {
        let added: Vec<&str> = me
            .candidates
            .iter()
            .filter(|c| c.chosen)
            .map(|c| c.label.as_str())
            .collect();
        let dropped: Vec<String> = me
            .notes
            .iter()
            .filter(|n| n.contains(" dropped: "))
            .map(|n| format!("− {}", n.split(" dropped: ").next().unwrap_or("")))
            .collect();
        if !added.is_empty() || !dropped.is_empty() {
            let all: Vec<String> = added.iter().map(|s| s.to_string()).chain(dropped).collect();
            parts.push(format!("{} {}", me.model, all.join(" ")));
        }
    }
    if parts.is_empty() {
        "the core terms of every model".into()
    } else {
        parts.join("; ")
    }
}

/// Held-out Fit of the main models on one line.
pub fn fit_line(m: &Models) -> String {
    let mut parts = Vec::new();
    for name in [
        "surge",
        "pitch",
        "yaw",
        "heave",
        "speed_linear",
        "pitch_linear",
        "heading_linear",
    ] {
        if let Some(me) = m.get(name) {
            let f = me.chosen_result().and_then(|r| r.fit.heldout_mean);
            parts.push(format!(
                "{name} {}",
                f.map(|f| format!("{f:.1}%")).unwrap_or_else(|| "—".into())
            ));
        }
    }
    parts.join("  ")
}

/// Every structure tried per model (actuator orders, dead times and rate limits; coupling terms)
/// with its held-out Fit and verdict, as markdown.
pub fn structure_markdown(m: &Models) -> String {
    let mut out = String::from(
        "# Structures tried\n\nCandidates are compared by the held-out Fit on the halves of each maneuver; \
         the simplest within 1 point of the best is kept (actuators), a term is added when it gains more than 1 point.\n",
    );
    for me in m
        .models
        .iter()
        .filter(|me| !me.candidates.is_empty() || me.notes.iter().any(|n| n.contains(" dropped: ")))
    {
        let mut table = MarkdownTable::new(["candidate", "held-out Fit %", "kept", "verdict"]);
        for c in &me.candidates {
            table.row([
                c.label.clone(),
                c.heldout_fit
                    .map(|f| format!("{f:.1}"))
                    .unwrap_or_else(|| "—".into()),
                if c.chosen { "**yes**" } else { "" }.into(),
                c.verdict.clone(),
            ]);
        }
        out.push_str(&format!("\n## {}\n\n{table}", me.model));
        for n in me.notes.iter().filter(|n| {
            n.contains(" dropped: ")
                || n.starts_with("terms from")
                || n.starts_with("structure from")
        }) {
            out.push_str(&format!("\n{n}\n"));
        }
    }
    out
}

/// A model's recursive trajectory as CSV: `time_s`, `segment`, each parameter, each parameter's
/// `_sigma`, and `trace_p`, one row per regression row (the units are in `summary.json`).
pub fn recursive_csv(t: &crate::ident::recursive::Trajectory) -> Result<Vec<u8>, csv::Error> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut header = vec!["time_s".to_string(), "segment".to_string()];
    header.extend(t.params.iter().map(|p| p.name.clone()));
    header.extend(t.params.iter().map(|p| format!("{}_sigma", p.name)));
    header.push("trace_p".into());
    w.write_record(&header)?;
    for r in &t.rows {
        let mut rec = vec![format!("{:.3}", r.t_s), r.segment.to_string()];
        rec.extend(r.theta.iter().chain(&r.sigma).map(|v| format!("{v:e}")));
        rec.push(format!("{:e}", r.trace_p));
        w.write_record(&rec)?;
    }
    w.into_inner().map_err(|e| e.into_error().into())
}

/// The recursive estimates' ends (the causal pass's) against the batch estimates, one line a
/// parameter (`2nd pass`: |Δ|/σ of the second pass when there were two, an extra that ends at
/// the batch IV by construction).
pub fn recursive_table(ts: &[crate::ident::recursive::Trajectory]) -> String {
    let mut out = format!(
        "{:<16} {:<8} {:>8} {:>14} {:>12} {:>14} {:>12} {:>8} {:>8}\n",
        "model", "param", "rows", "recursive", "σ", "batch", "σ batch", "|Δ|/σ", "2nd pass"
    );
    for t in ts {
        for p in &t.params {
            out.push_str(&format!(
                "{:<16} {:<8} {:>8} {:>14} {:>12} {:>14} {:>12} {:>8} {:>8}\n",
                t.model,
                p.name,
                t.samples,
                fmt_num(p.last),
                fmt_num(p.final_std_err),
                p.batch.map(fmt_num).unwrap_or_else(|| "-".into()),
                p.batch_std_err.map(fmt_num).unwrap_or_else(|| "-".into()),
                p.off_by_batch_sigmas
                    .map(|v| format!("{v:.2}"))
                    .unwrap_or_else(|| "-".into()),
                p.second_pass_off_by_batch_sigmas
                    .map(|v| format!("{v:.2}"))
                    .unwrap_or_else(|| "-".into()),
            ));
        }
    }
    out
}
