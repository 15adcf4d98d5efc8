//! Every structural scenario recorded with the autotune plan and seeds 1–3, fitted with the
//! default spec (only the vehicle's limits, from the log), and each loop's design and its
//! reference step on the truth: the rows of issue 18's table (docs/results.md, "Vehicles that
//! differ in structure"). Shared by `tests/it/scenarios.rs` (the targets) and
//! `benches/scenarios.rs` (the table).
#![allow(dead_code)]

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::Mutex;

use lolo_id::pipeline::{fit, Input};
use lolo_id::record::{record, RecordOptions};
use lolo_id::tune::spec::Spec;
use lolo_id::tune::LoopDesign;

/// The scenarios of the table, in its order.
pub const SCENARIOS: &[&str] = &[
    "agile",
    "nonlinear-yaw",
    "nominal",
    "one-propeller",
    "first-order-fins",
    "half-scale",
    "slow-heavy",
];

pub const SEEDS: &[u64] = &[1, 2, 3];

/// One loop of one fitted log.
#[derive(Debug, Clone)]
pub struct Row {
    pub scenario: String,
    pub seed: u64,
    pub lp: String,
    /// Why the loop got no gains, if it got none.
    pub refused: Option<String>,
    pub structure: String,
    pub method: String,
    /// The design's bandwidth, rad/s.
    pub omega: f64,
    /// The reference step flown on the truth: overshoot, %.
    pub overshoot_pct: f64,
    /// … its settling time (2 %), s; NaN if it never settles within the horizon.
    pub settling_s: f64,
    /// … and its normalised ISE against the design's reference response.
    pub nise: f64,
}

/// A whole log that could not be recorded or fitted.
#[derive(Debug, Clone)]
pub struct Failed {
    pub scenario: String,
    pub seed: u64,
    pub why: String,
}

/// What one fitted log says of the vehicle itself.
#[derive(Debug, Clone)]
pub struct LogInfo {
    pub scenario: String,
    pub seed: u64,
    /// The chosen estimate's held-out Fit of `heading_linear` and `yaw`, % (NaN if none).
    pub heading_linear_fit: f64,
    pub yaw_fit: f64,
    /// The surge time constant T (the surge model linearised at the loop's speed, from the
    /// propeller speed) and the propeller's identified lag τ_n, s.
    pub surge_t_s: f64,
    pub propeller_tau_s: f64,
    /// The heading plant's time constant T, s (NaN if it was refused).
    pub yaw_t_s: f64,
}

pub struct Sweep {
    pub rows: Vec<Row>,
    pub logs: Vec<LogInfo>,
    pub failed: Vec<Failed>,
    /// Wall-clock time of the whole sweep, s.
    pub seconds: f64,
}

/// Records and fits every (scenario, seed) in `threads` parallel workers, in `dir`.
pub fn sweep(dir: &Path, threads: usize) -> Sweep {
    let t0 = std::time::Instant::now();
    let jobs: Vec<(&str, u64)> = SCENARIOS
        .iter()
        .flat_map(|s| SEEDS.iter().map(move |k| (*s, *k)))
        .collect();
    let next = Mutex::new(0usize);
    let out = Mutex::new((Vec::new(), Vec::new(), Vec::new()));
    std::thread::scope(|scope| {
        for _ in 0..threads.max(1) {
            scope.spawn(|| loop {
                let job = {
                    let mut n = next.lock().unwrap();
                    let j = jobs.get(*n).copied();
                    *n += 1;
                    j
                };
                let Some((scenario, seed)) = job else { break };
                let result = one_log(dir, scenario, seed);
                let mut o = out.lock().unwrap();
                match result {
                    Ok((rows, info)) => {
                        o.0.extend(rows);
                        o.2.push(info);
                    }
                    Err(why) => o.1.push(Failed {
                        scenario: scenario.into(),
                        seed,
                        why,
                    }),
                }
            });
        }
    });
    let (mut rows, failed, mut logs) = out.into_inner().unwrap();
    logs.sort_by_key(|l: &LogInfo| (SCENARIOS.iter().position(|s| *s == l.scenario), l.seed));
    let order = |r: &Row| {
        (
            SCENARIOS.iter().position(|s| *s == r.scenario),
            r.seed,
            ["speed", "pitch", "depth", "heading"]
                .iter()
                .position(|l| *l == r.lp),
        )
    };
    rows.sort_by_key(order);
    Sweep {
        rows,
        logs,
        failed,
        seconds: t0.elapsed().as_secs_f64(),
    }
}

/// `record --scenario S --seed K` then `fit` with the default spec: one row per loop.
fn one_log(dir: &Path, scenario: &str, seed: u64) -> Result<(Vec<Row>, LogInfo), String> {
    let log = dir.join(format!("{scenario}-{seed}.mcap"));
    let opts = RecordOptions {
        output: log.clone(),
        scenario: scenario.into(),
        seed,
        force: true,
        ..RecordOptions::default()
    };
    record(&opts, &AtomicBool::new(false), |_| {}).map_err(|e| format!("record: {e:#}"))?;
    let input = Input {
        logs: vec![log],
        ..Input::default()
    };
    let run = fit(
        &input,
        &dir.join(format!("{scenario}-{seed}.fit")),
        &Spec::default(),
        None,
    )
    .map_err(|e| format!("fit: {e:#}"))?;
    let fit_of = |model: &str| {
        run.models
            .get(model)
            .and_then(|m| m.chosen_result())
            .and_then(|r| r.fit.heldout_mean)
            .unwrap_or(f64::NAN)
    };
    let plants = &run.tuned.plants;
    let info = LogInfo {
        scenario: scenario.into(),
        seed,
        heading_linear_fit: fit_of("heading_linear"),
        yaw_fit: fit_of("yaw"),
        surge_t_s: run
            .models
            .get("speed_linear")
            .and_then(|m| m.result(lolo_id::ident::models::Estimator::Linearised))
            .and_then(|r| r.value("tau"))
            .unwrap_or(f64::NAN),
        propeller_tau_s: plants
            .propeller
            .as_ref()
            .map(|p| p.tau_s)
            .unwrap_or(f64::NAN),
        yaw_t_s: plants.heading.as_ref().map(|p| p.t_s).unwrap_or(f64::NAN),
    };
    let rows = run
        .tuned
        .loops
        .iter()
        .map(|l| row(scenario, seed, l))
        .collect();
    Ok((rows, info))
}

fn row(scenario: &str, seed: u64, l: &LoopDesign) -> Row {
    let truth = l.on_truth.as_ref();
    let metric = |f: fn(&lolo_id::tune::Verification) -> f64| truth.map(f).unwrap_or(f64::NAN);
    Row {
        scenario: scenario.into(),
        seed,
        lp: l.name.as_str().into(),
        refused: l.refused.clone(),
        structure: l
            .structure
            .as_ref()
            .map(|s| s.as_str().to_string())
            .unwrap_or_default(),
        method: l
            .method
            .as_ref()
            .map(|m| m.as_str().to_string())
            .unwrap_or_default(),
        omega: l.omega,
        overshoot_pct: metric(|v| v.metrics.overshoot_pct),
        settling_s: metric(|v| v.metrics.settling_time_s),
        nise: metric(|v| v.normalised_ise),
    }
}

/// The table of docs/results.md: one line per (scenario, seed), the four loops across.
pub fn markdown(s: &Sweep) -> String {
    let mut out = String::from(
        "| scenario | seed | speed | pitch | depth | heading |\n|---|---|---|---|---|---|\n",
    );
    for scenario in SCENARIOS {
        for seed in SEEDS {
            let cells: Vec<String> = ["speed", "pitch", "depth", "heading"]
                .iter()
                .map(|lp| {
                    s.rows
                        .iter()
                        .find(|r| r.scenario == *scenario && r.seed == *seed && r.lp == *lp)
                        .map(cell)
                        .unwrap_or_else(|| "—".into())
                })
                .collect();
            out.push_str(&format!(
                "| {scenario} | {seed} | {} |\n",
                cells.join(" | ")
            ));
        }
    }
    for f in &s.failed {
        out.push_str(&format!(
            "\n{} seed {}: no table row: {}\n",
            f.scenario, f.seed, f.why
        ));
    }
    out
}

/// A loop's cell: "PID pole_placement ω 0.617, 0 %, nISE 0.0005", or "no gains".
fn cell(r: &Row) -> String {
    match &r.refused {
        Some(_) => "**no gains**".into(),
        None => format!(
            "{} {} ω {:.3}, {:.1} %, {:.4}",
            r.structure,
            r.method.replace('_', " "),
            r.omega,
            r.overshoot_pct,
            r.nise
        ),
    }
}
