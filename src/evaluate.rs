//! The evaluation cases (METHOD.md §8): for each changed vehicle, record the autotune plan, fit,
//! and compare on the changed vehicle the reference steps of the nominal gains (tuned from the
//! nominal vehicle's log) and of the auto-tuned gains against the design's reference response.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use serde::Serialize;

use crate::control::GainSet;
use crate::pipeline::{fit, Input};
use crate::record::{record, RecordOptions};
use crate::sim::steps::{run_step, Loop, TruthPlant};
use crate::tune::spec::Spec;
use crate::vehicle::{Scenario, Vehicle};

/// The cases: number, scenario, what changes.
pub const CASES: [(u32, &str, &str); 4] = [
    (1, "case1-mass", "mass +250 kg (nose payload)"),
    (
        2,
        "case2-mass-nosat",
        "mass +250 kg, no propeller saturation",
    ),
    (3, "case3-elevator", "elevator lift x0.5"),
    (4, "case4-rudder", "rudder lift x0.5"),
];

/// Above this normalised ISE a response is not close to the reference.
pub const ISE_TARGET: f64 = 0.05;

#[derive(Debug, Clone, Serialize)]
pub struct CaseRow {
    pub case: u32,
    pub scenario: String,
    pub change: String,
    pub lp: String,
    /// nISE of the nominal gains on the changed vehicle against the reference.
    pub nominal_ise: f64,
    pub tuned_ise: f64,
    pub nominal_overshoot_pct: f64,
    pub tuned_overshoot_pct: f64,
    pub reference_overshoot_pct: f64,
    pub nominal_rise_s: f64,
    pub tuned_rise_s: f64,
    pub reference_rise_s: f64,
    pub verdict: String,
    /// The step responses (reference, nominal, auto-tuned), for the report.
    #[serde(skip)]
    pub responses: Vec<(String, crate::sim::steps::Response)>,
}

#[derive(Debug, Clone)]
pub struct EvaluateOptions {
    pub cases: Vec<u32>,
    pub dir: PathBuf,
    pub spec: Spec,
    pub seed: u64,
}

/// Parses `all` or `1,2,4`.
pub fn parse_cases(s: &str) -> anyhow::Result<Vec<u32>> {
    if s == "all" {
        return Ok(CASES.iter().map(|c| c.0).collect());
    }
    let mut out = Vec::new();
    for part in s.split(',') {
        let n: u32 = part
            .trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--cases: `{part}` is not a case number (1–4, or all)"))?;
        if !CASES.iter().any(|c| c.0 == n) {
            anyhow::bail!("--cases: there is no case {n}; the cases are 1 (mass), 2 (mass, no saturation), 3 (elevator), 4 (rudder)");
        }
        out.push(n);
    }
    Ok(out)
}

fn record_and_fit(
    scenario: &str,
    dir: &Path,
    spec: &Spec,
    seed: u64,
) -> anyhow::Result<crate::pipeline::FitRun> {
    let log = dir.join(format!("{scenario}.mcap"));
    let opts = RecordOptions {
        output: log.clone(),
        scenario: scenario.into(),
        seed,
        force: true,
        ..RecordOptions::default()
    };
    record(&opts, &AtomicBool::new(false), |_| {})
        .with_context(|| format!("recording {scenario}"))?;
    let input = Input {
        logs: vec![log],
        ..Input::default()
    };
    fit(&input, &dir.join(format!("{scenario}.fit")), spec, None)
        .with_context(|| format!("fitting {scenario}"))
}

/// Runs the cases; `progress` hears of each stage.
pub fn evaluate(
    opts: &EvaluateOptions,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<Vec<CaseRow>> {
    progress("nominal vehicle: record and fit");
    let nominal = record_and_fit("nominal", &opts.dir, &opts.spec, opts.seed)?;
    let nominal_gains: GainSet = nominal.tuned.gains.clone();
    let mut rows = Vec::new();
    for (n, scenario, change) in CASES.iter().filter(|c| opts.cases.contains(&c.0)) {
        progress(&format!("case {n} ({change}): record and fit"));
        let run = record_and_fit(scenario, &opts.dir, &opts.spec, opts.seed)?;
        let (_, params) = Scenario::resolve(scenario)?;
        let vehicle = Vehicle::new(params);
        for lp in Loop::ALL {
            let Some(l) = run.tuned.get(lp.as_str()) else {
                continue;
            };
            let (Some(test), Some(reference), Some(tuned)) =
                (l.step, l.reference.as_ref(), l.on_truth.as_ref())
            else {
                rows.push(CaseRow {
                    case: *n,
                    scenario: scenario.to_string(),
                    change: change.to_string(),
                    lp: lp.as_str().into(),
                    nominal_ise: f64::NAN,
                    tuned_ise: f64::NAN,
                    nominal_overshoot_pct: f64::NAN,
                    tuned_overshoot_pct: f64::NAN,
                    reference_overshoot_pct: f64::NAN,
                    nominal_rise_s: f64::NAN,
                    tuned_rise_s: f64::NAN,
                    reference_rise_s: f64::NAN,
                    verdict: format!("no tuned gains: {}", l.refused.clone().unwrap_or_default()),
                    responses: vec![],
                });
                continue;
            };
            let mut plant = TruthPlant::trimmed(vehicle.clone(), test.start_speed(), 20.0);
            let nom = run_step(&mut plant, &nominal_gains, &test, &run.tuned.step_limits());
            let (nm, tm, rm) = (nom.metrics(), tuned.metrics, reference.metrics());
            let nominal_ise = nom.normalised_ise(reference);
            let tuned_ise = tuned.normalised_ise;
            // "At least as close": equal within 5 % (an unchanged loop gets the same gains).
            let as_close = tuned_ise <= nominal_ise * 1.05 + 1e-6;
            let verdict = if as_close && tuned_ise <= ISE_TARGET {
                if nominal_ise <= ISE_TARGET {
                    "met; the nominal gains are already adequate here".to_string()
                } else {
                    "met: auto-tuned closer, within 0.05".to_string()
                }
            } else if tuned_ise > ISE_TARGET {
                format!("MISSED: auto-tuned nISE {tuned_ise:.3} > 0.05")
            } else {
                format!("MISSED: nominal closer ({nominal_ise:.4} < {tuned_ise:.4})")
            };
            rows.push(CaseRow {
                case: *n,
                scenario: scenario.to_string(),
                change: change.to_string(),
                lp: lp.as_str().into(),
                nominal_ise,
                tuned_ise,
                nominal_overshoot_pct: nm.overshoot_pct,
                tuned_overshoot_pct: tm.overshoot_pct,
                reference_overshoot_pct: rm.overshoot_pct,
                nominal_rise_s: nm.rise_time_s,
                tuned_rise_s: tm.rise_time_s,
                reference_rise_s: rm.rise_time_s,
                verdict,
                responses: [
                    Some(("reference".to_string(), reference.clone())),
                    Some(("nominal".to_string(), nom)),
                    tuned
                        .response
                        .clone()
                        .map(|r| ("auto-tuned".to_string(), r)),
                ]
                .into_iter()
                .flatten()
                .collect(),
            });
        }
    }
    Ok(rows)
}

fn f(v: f64, p: usize) -> String {
    if v.is_finite() {
        format!("{v:.p$}")
    } else {
        "-".into()
    }
}

/// The table a person reads (also valid Markdown).
pub fn table(rows: &[CaseRow]) -> String {
    let mut out = String::from(
        "| case | change | loop | nISE nominal | nISE auto-tuned | overshoot % ref / nom / auto | rise s ref / nom / auto | verdict |\n\
         |---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        out.push_str(&format!(
            "| {} | {} | {} | {} | {} | {} / {} / {} | {} / {} / {} | {} |\n",
            r.case,
            r.change,
            r.lp,
            f(r.nominal_ise, 4),
            f(r.tuned_ise, 4),
            f(r.reference_overshoot_pct, 0),
            f(r.nominal_overshoot_pct, 0),
            f(r.tuned_overshoot_pct, 0),
            f(r.reference_rise_s, 1),
            f(r.nominal_rise_s, 1),
            f(r.tuned_rise_s, 1),
            r.verdict
        ));
    }
    out
}

pub fn csv(rows: &[CaseRow]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner().map_err(|e| e.into_error())?)
}
