//! Terminal tables and CSV of segments and models.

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
        "* = the estimator used downstream. Fit = 100(1 - |y - ŷ|/|y - mean y|) of the simulated output (seed 2.42)."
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
