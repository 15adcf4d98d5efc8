//! The record stage: a scenario and a maneuver plan run on the truth simulator, written as a
//! ROS 2 MCAP log with its provenance.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use crate::control::GainSet;
use crate::log::lolo::{LogWriter, WriteSummary, FRAME_CONVENTION};
use crate::sim::{self, Plan, RunSummary, SimConfig};
use crate::vehicle::sensors::NoiseConfig;
use crate::vehicle::{Scenario, Vehicle};

/// What `lolo-id record` is asked to do.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    pub output: PathBuf,
    pub scenario: String,
    pub plan: String,
    pub seed: u64,
    pub noise: String,
    pub gains: Option<PathBuf>,
    pub force: bool,
}

impl Default for RecordOptions {
    fn default() -> Self {
        RecordOptions {
            output: PathBuf::from("logs/run.mcap"),
            scenario: "nominal".into(),
            plan: "autotune".into(),
            seed: 1,
            noise: "default".into(),
            gains: None,
            force: false,
        }
    }
}

#[derive(Debug, Clone)]
pub struct RecordSummary {
    pub run: RunSummary,
    pub written: WriteSummary,
    pub wall_s: f64,
    pub scenario: String,
    pub plan: String,
}

/// The simulation set up from the options, before anything is written.
pub fn prepare(opts: &RecordOptions) -> anyhow::Result<(SimConfig, Scenario)> {
    let (scenario, params) = Scenario::resolve(&opts.scenario)?;
    let plan = Plan::resolve(&opts.plan)?;
    let (_, noise) = NoiseConfig::resolve(&opts.noise)?;
    let gains = match &opts.gains {
        Some(p) => {
            let (g, missing) = GainSet::load(p)?;
            if !missing.is_empty() {
                eprintln!(
                    "note: {} has no {} gains: the nominal ones are used for them",
                    p.display(),
                    missing.join(", ")
                );
            }
            g
        }
        None => GainSet::nominal(),
    };
    let cfg = SimConfig {
        vehicle: Vehicle::new(params),
        plan,
        gains,
        noise,
        seed: opts.seed,
        start_time_ns: sim::run::DEFAULT_START_NS,
        truth_rate_hz: 10.0,
    };
    Ok((cfg, scenario))
}

fn map(pairs: &[(&str, String)]) -> BTreeMap<String, String> {
    pairs
        .iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
}

/// Runs the recording; `stop` ends it early (Ctrl-C), leaving a finished log that says so.
pub fn record(
    opts: &RecordOptions,
    stop: &AtomicBool,
    progress: impl FnMut(f64),
) -> anyhow::Result<RecordSummary> {
    let started = Instant::now();
    let (cfg, scenario) = prepare(opts)?;
    let mut writer = LogWriter::create(&opts.output, opts.force, &cfg.vehicle.params, &cfg.noise)?;
    let run = match sim::run(&cfg, &mut writer, stop, progress) {
        Ok(r) => r,
        Err(e) => {
            writer.abandon();
            return Err(e.into());
        }
    };
    let metadata = vec![
        (
            "lolo_id".to_string(),
            map(&[
                ("tool", "lolo-id".into()),
                ("version", env!("CARGO_PKG_VERSION").into()),
                ("source", "simulator".into()),
                ("scenario", scenario.name.clone()),
                ("plan", cfg.plan.name.clone()),
                ("seed", opts.seed.to_string()),
                ("noise", opts.noise.clone()),
                ("frame_convention", FRAME_CONVENTION.into()),
                ("start_time_ns", cfg.start_time_ns.to_string()),
                ("simulated_s", format!("{:.3}", run.simulated_s)),
                ("interrupted", run.interrupted.to_string()),
                ("guard_trips", run.guard_trips.to_string()),
            ]),
        ),
        (
            "scenario".to_string(),
            map(&[
                ("name", scenario.name.clone()),
                ("description", scenario.description.clone()),
                ("parameters_toml", cfg.vehicle.params.to_toml()),
            ]),
        ),
        (
            "plan".to_string(),
            map(&[
                ("name", cfg.plan.name.clone()),
                ("plan_toml", cfg.plan.to_toml()),
            ]),
        ),
        (
            "noise".to_string(),
            map(&[(
                "noise_toml",
                toml::to_string(&cfg.noise).unwrap_or_default(),
            )]),
        ),
        (
            "gains".to_string(),
            map(&[(
                "gains_toml",
                toml::to_string(&cfg.gains).unwrap_or_default(),
            )]),
        ),
    ];
    let written = writer.finish(&metadata)?;
    Ok(RecordSummary {
        run,
        written,
        wall_s: started.elapsed().as_secs_f64(),
        scenario: scenario.name,
        plan: cfg.plan.name,
    })
}
