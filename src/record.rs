//! The record stage: a scenario and a maneuver plan run on the truth simulator, written as a
//! ROS 2 MCAP log with its provenance.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::Context;

use crate::adaptive::{Adapter, AdaptiveConfig};
use crate::base::Loop;
use crate::base::ManeuverKind;
use crate::control::GainSet;
use crate::ident::Models;
use crate::log::lolo::{LogWriter, WriteSummary, FRAME_CONVENTION};
use crate::scenario::Scenario;
use crate::sim::run::VehicleChange;
use crate::sim::{self, Plan, RunSummary, SimConfig};
use crate::tune::spec::Spec;
use crate::vehicle::sensors::NoiseConfig;
use crate::vehicle::{Params, Vehicle};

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
    /// Fly adaptively over the offline models in this file (from `estimate`).
    pub adaptive: Option<PathBuf>,
    /// Turn on the plan's dither (its `[dither]`, or the default amplitudes).
    pub dither: bool,
    /// The adapter's settings (TOML of [`AdaptiveConfig`]); default: its defaults.
    pub adaptive_config: Option<PathBuf>,
    /// The design spec the adapter redesigns to (TOML, the file `fit` and `tune` take: the one
    /// that designed the flown gains); default: the default spec.
    pub spec: Option<PathBuf>,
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
            adaptive: None,
            dither: false,
            adaptive_config: None,
            spec: None,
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
    /// The name of the gain set the vehicle's controllers ran.
    pub gains: String,
    /// The spec the adapter redesigned to, for a person (None: not adaptive).
    pub adaptive_spec: Option<String>,
}

/// The simulation set up from the options, before anything is written.
pub fn prepare(opts: &RecordOptions) -> anyhow::Result<(SimConfig, Scenario)> {
    let (scenario, params) = Scenario::resolve(&opts.scenario)?;
    let mut plan = plan_for(&opts.plan, &scenario, &params)?;
    if opts.dither {
        plan.dither.get_or_insert_with(Default::default).enabled = true;
    }
    let (_, noise) = NoiseConfig::resolve(&opts.noise)?;
    let gains = gains_for(opts.gains.as_deref(), &scenario)?;
    let adaptive: Option<Box<dyn sim::OnlineTuner>> = match &opts.adaptive {
        Some(models) => {
            let (cfg, spec) = adaptive_settings(opts)?;
            Some(Box::new(adapter_for(models, &gains, cfg, &spec)?))
        }
        None if opts.adaptive_config.is_some() => {
            anyhow::bail!("--adaptive-config needs --adaptive MODELS")
        }
        None if opts.spec.is_some() => {
            anyhow::bail!("--spec needs --adaptive MODELS (the spec the adapter redesigns to)")
        }
        None => None,
    };
    let changes = scenario
        .changes_over(&params)?
        .into_iter()
        .map(|(at_s, p, what)| VehicleChange {
            at_s,
            vehicle: Vehicle::new(p),
            what,
        })
        .collect();
    let cfg = SimConfig {
        vehicle: Vehicle::new(params),
        plan,
        gains,
        noise,
        seed: opts.seed,
        start_time_ns: sim::run::DEFAULT_START_NS,
        truth_rate_hz: 10.0,
        adaptive,
        changes,
    };
    Ok((cfg, scenario))
}

/// The adapter's settings and the spec it redesigns to: the files the options name, else the
/// defaults.
fn adaptive_settings(opts: &RecordOptions) -> anyhow::Result<(AdaptiveConfig, Spec)> {
    let cfg = match &opts.adaptive_config {
        Some(p) => AdaptiveConfig::load(p)?,
        None => AdaptiveConfig::default(),
    };
    let spec = match &opts.spec {
        Some(p) => Spec::load(p)?,
        None => Spec::default(),
    };
    Ok((cfg, spec))
}

/// The spec the adapter redesigns to, for a person: its file, or the default spec.
fn spec_name(opts: &RecordOptions) -> String {
    match &opts.spec {
        Some(p) => p.display().to_string(),
        None => "the default spec".into(),
    }
}

/// The `adaptive` metadata record of an adaptive log: the models flown over, the spec the
/// redesigns followed (its file and its TOML) and the adapter's settings.
fn adaptive_metadata(opts: &RecordOptions) -> anyhow::Result<Option<BTreeMap<String, String>>> {
    let Some(models) = &opts.adaptive else {
        return Ok(None);
    };
    let (cfg, spec) = adaptive_settings(opts)?;
    let settings = opts
        .adaptive_config
        .as_ref()
        .map_or("the default settings".into(), |p| p.display().to_string());
    Ok(Some(map(&[
        ("models", models.display().to_string()),
        ("spec", spec_name(opts)),
        ("spec_toml", toml::to_string(&spec).unwrap_or_default()),
        ("settings", settings),
        ("settings_toml", toml::to_string(&cfg).unwrap_or_default()),
    ])))
}

/// The adaptive controller over the offline models in `path`, flying `gains` first: the
/// offline design to `spec` gives each loop's plant, bounds and ω, and the redesigns follow the
/// same spec (its margins, ζ, α).
fn adapter_for(
    path: &Path,
    gains: &GainSet,
    cfg: AdaptiveConfig,
    spec: &Spec,
) -> anyhow::Result<Adapter> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the models file {}", path.display()))?;
    let models: Models = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a models file", path.display()))?;
    crate::tune::check_models(&models)?;
    let tuned = crate::tune::tune(&models, spec, gains);
    // Each loop's equation noise at 5 Hz: the offline linear model's residual variance.
    let noise: BTreeMap<Loop, f64> = [Loop::Speed, Loop::Pitch, Loop::Heading]
        .into_iter()
        .filter_map(|l| {
            let m = models.get(&format!("{l}_linear"))?;
            Some((l, m.chosen_result()?.sigma2))
        })
        .collect();
    let a = Adapter::new(cfg, &tuned, gains, &noise);
    if let Some(why) = a.disabled() {
        eprintln!("note: {why}");
    }
    Ok(a)
}

/// The plan as this vehicle flies it: a built-in plan adapted as the scenario says (RPM
/// levels, maneuvers it cannot fly), a plan file as written.
fn plan_for(name: &str, scenario: &Scenario, params: &Params) -> anyhow::Result<Plan> {
    let plan = Plan::resolve(name)?;
    let plan = match &scenario.plan {
        Some(change) if Plan::is_builtin(name) => plan.adapted(
            change.rpm_scale,
            change.fin_scale,
            &change.skip,
            &format!("scenario {}", scenario.name),
        )?,
        _ => plan,
    };
    let differential = plan
        .maneuvers
        .iter()
        .any(|m| m.kind == ManeuverKind::Differential);
    if params.propeller.count == 1 && differential {
        eprintln!(
            "note: scenario {} has one propeller: the plan's differential-drive maneuvers excite no yaw",
            scenario.name
        );
    }
    Ok(plan)
}

/// The gains the vehicle's controllers run: `--gains`, else the scenario's own set, else the
/// nominal one; loops a file lacks are taken from the nominal set.
fn gains_for(file: Option<&Path>, scenario: &Scenario) -> anyhow::Result<GainSet> {
    let (g, missing, origin) = match file {
        Some(p) => {
            let (g, missing) = GainSet::load(p)?;
            (g, missing, p.display().to_string())
        }
        None => match scenario.gains_toml()? {
            Some((origin, text)) => {
                let (g, missing) = GainSet::from_toml_over(&text, &origin, &GainSet::nominal())?;
                (g, missing, origin)
            }
            None => return Ok(GainSet::nominal()),
        },
    };
    if !missing.is_empty() {
        eprintln!(
            "note: {origin} has no {} gains: the nominal ones are used for them",
            crate::control::loop_list(&missing)
        );
    }
    Ok(g)
}

/// The vehicle's declared limits (the `limits` metadata record): what a vehicle team knows of
/// its own vehicle, so that a log carries them.
pub fn limits(params: &Params) -> BTreeMap<String, String> {
    let p = &params.propeller;
    // Without saturation every command is followed: no limit (written `inf`).
    let (min_rpm, max_rpm) = match p.saturation {
        true => (p.min_rpm(), p.max_rpm),
        false => (f64::NEG_INFINITY, f64::INFINITY),
    };
    map(&[
        ("max_rpm", max_rpm.to_string()),
        ("min_rpm", min_rpm.to_string()),
        ("fin_limit_deg", params.servo.limit_deg.to_string()),
        ("fin_rate_deg_s", params.servo.rate_limit_deg_s.to_string()),
        ("propellers", p.count.to_string()),
    ])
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
    let prepared = prepare(opts)?;
    record_prepared(opts, prepared, stop, progress)
}

/// [`record`] of what [`prepare`] made of `opts` (a caller that needs the plan's duration
/// first prepares once).
pub fn record_prepared(
    opts: &RecordOptions,
    (cfg, scenario): (SimConfig, Scenario),
    stop: &AtomicBool,
    progress: impl FnMut(f64),
) -> anyhow::Result<RecordSummary> {
    let started = Instant::now();
    let mut writer = LogWriter::create_adaptive(
        &opts.output,
        opts.force,
        &cfg.vehicle.params,
        &cfg.noise,
        cfg.adaptive.is_some(),
    )?;
    let run = match sim::run(&cfg, &mut writer, stop, progress) {
        Ok(r) => r,
        Err(e) => {
            writer.abandon();
            return Err(e.into());
        }
    };
    let mut metadata = vec![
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
                ("adaptive", cfg.adaptive.is_some().to_string()),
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
        ("limits".to_string(), limits(&cfg.vehicle.params)),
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
    if let Some(a) = adaptive_metadata(opts)? {
        metadata.push(("adaptive".to_string(), a));
    }
    let written = writer.finish(&metadata)?;
    Ok(RecordSummary {
        run,
        written,
        wall_s: started.elapsed().as_secs_f64(),
        scenario: scenario.name,
        gains: cfg.gains.name.clone(),
        plan: cfg.plan.name,
        adaptive_spec: opts.adaptive.is_some().then(|| spec_name(opts)),
    })
}
