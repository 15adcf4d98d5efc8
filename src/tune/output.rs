//! The gain files: gains.toml (for people, and for `record --gains`), gains.json (for machines:
//! provenance, models, Fit, margins, spec) and a ROS 2 parameter file (`ros2 param load`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde::Serialize;

use super::TuneResult;
use crate::base::{write_atomic, Loop};
use crate::control::{GainSet, PidGains};
use crate::ident::models::Models;

/// ROS 2 node names of the vehicle's controllers, one per loop.
pub const ROS_NODES: [(Loop, &str); 4] = [
    (Loop::Speed, "/lolo/ctrl/speed_pid"),
    (Loop::Pitch, "/lolo/ctrl/pitch_pid"),
    (Loop::Depth, "/lolo/ctrl/depth_pid"),
    (Loop::Heading, "/lolo/ctrl/heading_pid"),
];

/// The ROS 2 parameter file of the given loops.
pub fn ros2_params(g: &GainSet, loops: &[Loop], title: &str) -> String {
    let mut out = format!("# {title}\n# Load with: ros2 param load <node> <this file> (one section per controller node)\n");
    for (name, node) in ROS_NODES {
        if !loops.contains(&name) {
            continue;
        }
        let p = g.loop_gains(name);
        let _ = writeln!(out, "{node}:\n  ros__parameters:");
        for (k, v) in [
            ("kp", p.kp),
            ("ki", p.ki),
            ("kd", p.kd),
            ("derivative_filter_s", p.tf_s),
            ("output_min", p.output_min),
            ("output_max", p.output_max),
            ("setpoint_weight", p.setpoint_weight),
        ] {
            let _ = writeln!(out, "    {k}: {}", yaml_float(v));
        }
        if name == Loop::Speed {
            let _ = writeln!(
                out,
                "    feedforward_rpm_per_m_s: {:?}",
                g.speed_feedforward_rpm_per_m_s
            );
        }
        let _ = writeln!(out, "    law: \"{}\"", p.law.as_str());
        let fl = &g.feedback_linearisation;
        match name {
            Loop::Speed => params_of(&mut out, "feedback_linearisation", &fl.speed),
            Loop::Pitch => params_of(&mut out, "feedback_linearisation", &fl.pitch),
            Loop::Heading => {
                params_of(&mut out, "feedback_linearisation", &fl.heading);
                params_of(&mut out, "allocation", &g.heading_allocation);
            }
            Loop::Depth => {}
        }
        if name != Loop::Speed {
            params_of(&mut out, "schedule", &g.schedule);
        }
    }
    out
}

/// A number as YAML writes it (∞ is `.inf`, which `ros2 param load` reads as a double).
fn yaml_float(v: f64) -> String {
    match v {
        f64::INFINITY => ".inf".into(),
        f64::NEG_INFINITY => "-.inf".into(),
        _ => format!("{v:?}"),
    }
}

/// A law's table as dotted ROS 2 parameters (`prefix.key: value`), nothing when it is absent.
fn params_of<T: Serialize>(out: &mut String, prefix: &str, v: &Option<T>) {
    let Some(table) = v
        .as_ref()
        .and_then(|v| toml::Value::try_from(v).ok())
        .and_then(|v| v.as_table().cloned())
    else {
        return;
    };
    for (k, v) in table {
        let text = match v {
            toml::Value::String(s) => format!("\"{s}\""),
            toml::Value::Float(f) => yaml_float(f),
            other => other.to_string(),
        };
        let _ = writeln!(out, "    {prefix}.{k}: {text}");
    }
}

/// gains.toml: a header a person reads, then the gain set as `record --gains` reads it.
pub fn gains_toml(t: &TuneResult, g: &GainSet, title: &str) -> String {
    let mut out = format!(
        "# {title}\n# Forms: u = kp·(b·r − y) + ki·∫e − kd·ẏ (derivative on the measurement; b = setpoint_weight,\n\
         # 1 when absent), outputs limited.\n\
         # Units: speed m/s → RPM; pitch rad → δe rad (+δe pitches the nose down: pitch gains < 0);\n\
         # depth m → θ_ref rad as θ_ref = −(kp·e_z + ki·∫e_z); heading rad → δr rad.\n"
    );
    for l in &t.loops {
        match &l.refused {
            Some(why) => {
                let _ = writeln!(out, "# {}: NO GAINS: {why}", l.name);
            }
            None => {
                let m = l.margins.as_ref();
                let _ = writeln!(
                    out,
                    "# {}: ω = {:.3} rad/s, ζ = {:.2}{}; margins: gain {}, phase {:.0}°, delay {:.2} s; model {}",
                    l.name,
                    l.omega,
                    l.zeta,
                    if l.alpha.is_finite() { format!(", α = {:.2}", l.alpha) } else { String::new() },
                    m.map(|m| if m.gain_margin_db.is_finite() { format!("{:.1} dB", m.gain_margin_db) } else { "∞".into() })
                        .unwrap_or_default(),
                    m.map(|m| m.phase_margin_deg).unwrap_or(f64::NAN),
                    m.map(|m| m.delay_margin_s).unwrap_or(f64::NAN),
                    l.model.as_ref().map(|p| format!("{} ({})", p.model, p.estimator)).unwrap_or_default()
                );
            }
        }
    }
    for n in &t.laws.notes {
        let _ = writeln!(out, "# {n}");
    }
    out.push('\n');
    out.push_str(&g.to_toml(Some(&t.accepted())));
    out
}

#[derive(Serialize)]
struct GainsJson<'a> {
    format: &'static str,
    version: u32,
    tool_version: &'static str,
    provenance: Provenance<'a>,
    accepted: Vec<Loop>,
    /// Only the accepted loops' gains.
    gains: serde_json::Value,
    loops: &'a [super::LoopDesign],
    schedule: &'a [super::ScheduleRow],
    schedule_law: &'a str,
    laws: &'a super::laws::LawsDesign,
    spec: &'a super::spec::Spec,
    plants: &'a super::plants::Plants,
}

#[derive(Serialize)]
struct Provenance<'a> {
    log: &'a str,
    log_sha256: &'a str,
    models_tool_version: &'a str,
    models: Vec<ModelSummary<'a>>,
}

#[derive(Serialize)]
struct ModelSummary<'a> {
    model: &'a str,
    estimator: Option<&'static str>,
    fit_estimation: Option<f64>,
    fit_heldout_mean: Option<f64>,
    fit_heldout_std: Option<f64>,
    error: Option<&'a str>,
}

pub fn gains_json(t: &TuneResult, models: &Models) -> anyhow::Result<String> {
    let accepted = t.accepted();
    let all: serde_json::Value = toml::from_str::<toml::Value>(&t.gains.to_toml(Some(&accepted)))
        .map(|v| serde_json::to_value(v).unwrap_or_default())
        .unwrap_or_default();
    let j = GainsJson {
        format: "lolo-id gains",
        version: 1,
        tool_version: env!("CARGO_PKG_VERSION"),
        provenance: Provenance {
            log: &models.source,
            log_sha256: &models.log_sha256,
            models_tool_version: &models.tool_version,
            models: models
                .models
                .iter()
                .map(|m| {
                    let r = m.chosen_result();
                    ModelSummary {
                        model: &m.model,
                        estimator: m.chosen.map(|e| e.as_str()),
                        fit_estimation: r.and_then(|r| r.fit.estimation),
                        fit_heldout_mean: r.and_then(|r| r.fit.heldout_mean),
                        fit_heldout_std: r.and_then(|r| r.fit.heldout_std),
                        error: m.error.as_deref(),
                    }
                })
                .collect(),
        },
        accepted,
        gains: all,
        loops: &t.loops,
        schedule: &t.schedule,
        schedule_law: &t.schedule_law,
        laws: &t.laws,
        spec: &t.spec,
        plants: &t.plants,
    };
    Ok(serde_json::to_string_pretty(&j)?)
}

/// `previous + f·(new − previous)` loop by loop: the staged steps of a gain change.
pub fn stage(previous: &GainSet, new: &GainSet, f: f64, name: &str) -> GainSet {
    let mix = |a: &PidGains, b: &PidGains| PidGains {
        kp: a.kp + f * (b.kp - a.kp),
        ki: a.ki + f * (b.ki - a.ki),
        kd: a.kd + f * (b.kd - a.kd),
        tf_s: a.tf_s + f * (b.tf_s - a.tf_s),
        output_min: b.output_min,
        output_max: b.output_max,
        setpoint_weight: a.setpoint_weight + f * (b.setpoint_weight - a.setpoint_weight),
        law: b.law,
    };
    GainSet {
        name: name.into(),
        speed: mix(&previous.speed, &new.speed),
        speed_feedforward_rpm_per_m_s: previous.speed_feedforward_rpm_per_m_s
            + f * (new.speed_feedforward_rpm_per_m_s - previous.speed_feedforward_rpm_per_m_s),
        pitch: mix(&previous.pitch, &new.pitch),
        depth: mix(&previous.depth, &new.depth),
        heading: mix(&previous.heading, &new.heading),
        // The laws and their parameters change at once (a mixture of two inversions is neither).
        schedule: new.schedule,
        heading_allocation: new.heading_allocation,
        feedback_linearisation: new.feedback_linearisation,
    }
}

/// Writes gains.toml, gains.json, gains.ros2.yaml (and, given the previous gains, the staged
/// steps and the revert) into `dir`; returns the paths written.
pub fn write_gains(
    dir: &Path,
    t: &TuneResult,
    models: &Models,
    previous: Option<&GainSet>,
) -> anyhow::Result<Vec<PathBuf>> {
    let accepted = t.accepted();
    let mut written = Vec::new();
    let mut put = |name: &str, text: String| -> anyhow::Result<()> {
        let p = dir.join(name);
        write_atomic(&p, text.as_bytes())
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?;
        written.push(p);
        Ok(())
    };
    let title = format!(
        "lolo-id {} gains from {} (log sha256 {})",
        env!("CARGO_PKG_VERSION"),
        models.source,
        &models.log_sha256.get(..12).unwrap_or("")
    );
    put("gains.toml", gains_toml(t, &t.gains, &title))?;
    put("gains.json", gains_json(t, models)?)?;
    put("gains.ros2.yaml", ros2_params(&t.gains, &accepted, &title))?;
    if let Some(prev) = previous {
        let half = stage(prev, &t.gains, 0.5, "stage 1: half of the change");
        for (file, g, what) in [
            (
                "gains.stage1-half",
                &half,
                "stage 1 of 2: halfway from the previous gains",
            ),
            (
                "gains.stage2-full",
                &t.gains,
                "stage 2 of 2: the tuned gains",
            ),
            ("gains.revert", prev, "revert: the previous gains"),
        ] {
            put(
                &format!("{file}.toml"),
                gains_toml(t, g, &format!("{title}: {what}")),
            )?;
            put(
                &format!("{file}.ros2.yaml"),
                ros2_params(g, &accepted, &format!("{title}: {what}")),
            )?;
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::laws::{HeadingLinearising, Law, PitchLinearising, SpeedLinearising};

    /// The keys of the node `node`'s section of a ROS 2 parameter file.
    fn section_keys(yaml: &str, node: &str) -> Vec<String> {
        let start = yaml
            .find(&format!("{node}:\n"))
            .expect("the node's section");
        yaml[start..]
            .lines()
            .skip(2)
            .take_while(|l| l.starts_with("    "))
            .filter_map(|l| l.trim().split(':').next().map(str::to_string))
            .collect()
    }

    /// Every linearising law's table reaches the node that runs it: each of its fields, as
    /// toml serialises the law, is a `feedback_linearisation.<field>` parameter of the speed,
    /// pitch and heading nodes (a controller told `law: "feedback_linearised"` needs them all).
    #[test]
    fn every_linearising_law_is_written_to_its_nodes_parameters() {
        let mut g = GainSet::nominal();
        let fl = &mut g.feedback_linearisation;
        fl.speed = Some(SpeedLinearising {
            th1: -0.03,
            th2: -0.18,
            th3: 8e-7,
            kp: 1.0,
            ki: 0.25,
            setpoint_weight: 0.0,
        });
        fl.pitch = Some(PitchLinearising {
            th1: -0.6,
            th2: -1.4,
            th3: -0.18,
            th4: -0.12,
            th5: 0.0,
            min_speed_m_s: 0.7,
            kp: 1.1,
            ki: 0.23,
            kd: 1.8,
            setpoint_weight: 0.33,
        });
        fl.heading = Some(HeadingLinearising {
            th1: -0.04,
            th2: -6.0,
            th3: -0.12,
            th4: 0.0,
            th_uv: 0.03,
            th_pq: 0.0,
            min_speed_m_s: 0.7,
            kp: 0.27,
            ki: 0.027,
            kd: 0.9,
            setpoint_weight: 0.33,
        });
        for l in [&mut g.speed, &mut g.pitch, &mut g.heading] {
            l.law = Law::FeedbackLinearised;
        }
        let yaml = ros2_params(&g, &GainSet::LOOPS, "test");
        let tables = [
            ("speed", toml::Value::try_from(fl_of(&g).0).unwrap()),
            ("pitch", toml::Value::try_from(fl_of(&g).1).unwrap()),
            ("heading", toml::Value::try_from(fl_of(&g).2).unwrap()),
        ];
        for (lp, table) in tables {
            let node = ROS_NODES
                .iter()
                .find(|(l, _)| l.as_str() == lp)
                .map(|(_, n)| *n)
                .unwrap();
            let keys = section_keys(&yaml, node);
            for field in table.as_table().unwrap().keys() {
                let want = format!("feedback_linearisation.{field}");
                assert!(keys.contains(&want), "{node} lacks {want}:\n{yaml}");
            }
        }
    }

    fn fl_of(g: &GainSet) -> (SpeedLinearising, PitchLinearising, HeadingLinearising) {
        let fl = &g.feedback_linearisation;
        (fl.speed.unwrap(), fl.pitch.unwrap(), fl.heading.unwrap())
    }
}
