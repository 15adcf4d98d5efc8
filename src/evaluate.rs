//! The evaluation cases (docs/method.md §8): for each changed vehicle, record the autotune plan, fit,
//! and compare on the changed vehicle the reference steps of the nominal gains (tuned from the
//! nominal vehicle's log) and of the auto-tuned gains against the design's reference response.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use serde::Serialize;

pub mod case5;
pub mod cases;
pub mod laws;
pub mod results;

pub use cases::{
    csv, table, CaseLoop, CaseRow, CaseSpec, Verdict, CASES, ISE_TARGET, LARGE_SPEED_STEP,
};
pub use results::{EvaluateRun, OutputFile, ReportStep, StepGroup};

use crate::base::Loop;
use crate::pipeline::{fit, FitRun, Input};
use crate::record::{record, RecordOptions};
use crate::tune::spec::Spec;

#[derive(Debug, Clone)]
pub struct EvaluateOptions {
    pub cases: Vec<u32>,
    /// The cases as they were asked for (`all`, `1,3`): the provenance line of results.md and
    /// the report's title say it.
    pub cases_given: String,
    pub dir: PathBuf,
    pub spec: Spec,
    pub seed: u64,
}

/// Parses `all` or `1,2,4` (5: the mid-mission changes).
pub fn parse_cases(s: &str) -> anyhow::Result<Vec<u32>> {
    if s == "all" {
        return Ok(CASES.iter().map(|c| c.n).chain([5]).collect());
    }
    let mut out = Vec::new();
    for part in s.split(',') {
        let n: u32 = part
            .trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--cases: `{part}` is not a case number (1–4, or all)"))?;
        if !CASES.iter().any(|c| c.n == n) && n != 5 {
            anyhow::bail!("--cases: there is no case {n}; the cases are 1 (mass), 2 (mass, no saturation), 3 (elevator), 4 (rudder), 5 (a change during the mission, flown adaptively)");
        }
        out.push(n);
    }
    Ok(out)
}

fn record_and_fit(scenario: &str, dir: &Path, spec: &Spec, seed: u64) -> anyhow::Result<FitRun> {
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

/// Everything `evaluate` found: the cases' rows and the studies of the control laws.
#[derive(Debug, Clone, Default)]
pub struct Evaluation {
    pub cases: Vec<CaseRow>,
    pub laws: laws::LawStudies,
    /// The speed step of cases 1 and 2, and how it was chosen.
    pub saturating_step: Option<String>,
    /// Case 5: the steps after a mid-mission change, and its claims.
    pub case5: Vec<case5::Case5Row>,
    pub case5_findings: Vec<laws::Finding>,
}

/// Case 5's mid-mission changes: the scenario, the scenario of the vehicle before the change
/// (whose fit the mission starts from), and the loops the change acts on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MidMissionChange {
    pub scenario: &'static str,
    pub before: &'static str,
    pub acts_on: &'static [Loop],
}

/// Case 5: the vehicle changes during the mission (its scenarios and the vehicle before).
pub const CASE5: [MidMissionChange; 2] = [
    MidMissionChange {
        scenario: "case5-payload-release",
        before: "case1-mass",
        // The mass and the pitch and yaw inertia fall back to the nominal vehicle's: surge,
        // pitch and yaw alike.
        acts_on: &[Loop::Speed, Loop::Depth, Loop::Heading],
    },
    MidMissionChange {
        scenario: "case5-fin-loss",
        before: "nominal",
        // Elevator and rudder lift halved: the surge dynamics are those of before.
        acts_on: &[Loop::Depth, Loop::Heading],
    },
];

/// Runs the cases and the studies of the laws; `progress` hears of each stage. What it
/// returns holds the rows and verdicts, and the tables, files and report for the caller to
/// show and write.
pub fn evaluate(
    opts: &EvaluateOptions,
    mut progress: impl FnMut(&str),
) -> anyhow::Result<EvaluateRun> {
    progress("nominal vehicle: record and fit");
    let nominal = record_and_fit("nominal", &opts.dir, &opts.spec, opts.seed)?;
    let saturating = cases::saturating_speed_step(&nominal);
    let rows = cases::run_cases(
        opts,
        &nominal,
        saturating.as_ref().map(|(test, _)| test),
        &mut progress,
    )?;
    let (case5, case5_findings) = if opts.cases.contains(&5) {
        run_case5(opts, &nominal, &mut progress)?
    } else {
        (vec![], vec![])
    };
    progress("control laws: differential drive, feedback linearisation, gain schedule");
    let laws = laws::studies(&nominal.tuned)?;
    let evaluation = Evaluation {
        cases: rows,
        laws,
        saturating_step: saturating.map(|(_, how)| how),
        case5,
        case5_findings,
    };
    EvaluateRun::new(evaluation, opts)
}

/// Case 5 for each mid-mission change: the rows of the steps after it, and its findings.
fn run_case5(
    opts: &EvaluateOptions,
    nominal: &FitRun,
    progress: &mut impl FnMut(&str),
) -> anyhow::Result<(Vec<case5::Case5Row>, Vec<laws::Finding>)> {
    let (mut rows, mut findings) = (vec![], vec![]);
    for change in CASE5 {
        let (scenario, before) = (change.scenario, change.before);
        progress(&format!("case 5 ({scenario}): fly the transect adaptively"));
        let fitted;
        let before_run = if before == "nominal" {
            nominal
        } else {
            fitted = record_and_fit(before, &opts.dir, &opts.spec, opts.seed)?;
            &fitted
        };
        let c = case5::Case5 {
            scenario,
            acts_on: change.acts_on,
            before: before_run,
            before_dir: &opts.dir.join(format!("{before}.fit")),
        };
        case5::run_case5(&c, &opts.dir, opts.seed, &mut rows, &mut findings)?;
    }
    Ok((rows, findings))
}

/// Rows as CSV, a column per field.
pub fn csv_of<T: Serialize>(rows: &[T]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner().map_err(|e| e.into_error())?)
}
