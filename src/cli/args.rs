//! The command line's arguments (clap), and the library's options built from them.

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Parser, Subcommand};

use lolo_id::ident::recursive;
use lolo_id::pipeline::{DesignFiles, Input};
use lolo_id::record::RecordOptions;
use lolo_id::report::recording as report_rec;
use lolo_id::sim::plan_export::ExportRequest;

#[derive(Parser)]
#[command(
    name = "lolo-id",
    version,
    about = "Identify an AUV's dynamics from its logs and re-tune its speed, depth and heading control",
    long_about = None
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
    /// A folder of ROS message definitions (pkg/msg/Type.msg) for the types a ROS 2 sqlite3 bag
    /// neither defines nor lolo-id has built in; may be given more than once (also read:
    /// LOLO_ID_MSG_PATH)
    #[arg(long, global = true, value_name = "DIR")]
    pub msg_path: Vec<PathBuf>,
}

#[derive(Subcommand)]
pub enum Command {
    /// Run the excitation maneuvers on the vehicle simulator and write a ROS 2 MCAP log
    Record(RecordArgs),
    /// Cut a log into maneuvers (from its annotations, or detected from the data)
    Segment(SegmentArgs),
    /// Estimate actuator, nonlinear and linear models with cross-validated Fit
    Estimate(EstimateArgs),
    /// Design the speed, pitch, depth and heading gains from a models file, check and write them
    Tune(TuneArgs),
    /// The evaluation cases: record and fit each changed vehicle, compare nominal and auto-tuned gains on it
    Evaluate(EvaluateArgs),
    /// Convert another tool's log into a ROS 2 MCAP with LoLo's topics
    Import {
        #[command(subcommand)]
        what: ImportKind,
    },
    /// Maneuver plans for a real vehicle
    Plan {
        #[command(subcommand)]
        what: PlanCommand,
    },
    /// The first look at a vehicle's log: topics, rates, gaps, signals found, maneuvers, what is missing
    Doctor {
        #[command(flatten)]
        input: InputArgs,
    },
    /// Many missions: fit each log (or split-bag folder) on its own, in parallel, tabulate the vehicle across them, and flag what changed
    Survey(SurveyArgs),
    /// The whole job: segment, estimate, tune, verify, and write everything into one folder
    Fit(FitArgs),
}

// The arguments of `record`.
#[derive(clap::Args)]
pub struct RecordArgs {
    /// Output log
    #[arg(short, long, default_value = "logs/run.mcap")]
    output: PathBuf,
    /// Scenario: nominal, case1-mass, case2-mass-nosat, case3-elevator, case4-rudder, one-propeller, first-order-fins, half-scale, slow-heavy, agile, nonlinear-yaw, or a TOML file
    #[arg(long, default_value = "nominal")]
    scenario: String,
    /// Maneuver plan: autotune, quick, long, or a TOML file
    #[arg(long, default_value = "autotune")]
    plan: String,
    /// Random seed of the excitation signals and the sensor noise
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Sensor noise: none, default, or a TOML file
    #[arg(long, default_value = "default")]
    noise: String,
    /// Gain set the simulated vehicle's controllers run (TOML); default: the nominal set
    #[arg(long)]
    gains: Option<PathBuf>,
    /// Overwrite an existing output
    #[arg(long)]
    force: bool,
    /// Fly adaptively (indirect adaptive control, docs/guide/adaptive.md) over the offline
    /// models in this file (from `estimate`); decisions are published on /lolo_id/adaptive
    #[arg(long, value_name = "MODELS")]
    adaptive: Option<PathBuf>,
    /// Turn on the plan's small setpoint dither (its [dither] amplitudes, or the defaults)
    #[arg(long)]
    dither: bool,
    /// The adaptive controller's settings (TOML: period_s, lambda, max_relative_std_err,
    /// bound_fraction, min_change_sigma, max_gain_change, revert_ratio, loops, estimator = "iv" | "rls")
    #[arg(long, value_name = "FILE", requires = "adaptive")]
    adaptive_config: Option<PathBuf>,
    /// The design spec (TOML) the adaptive controller redesigns to: the file `fit` took for the
    /// flown gains (its margins, ω rules, ζ, α); default: the default spec
    #[arg(long, value_name = "FILE", requires = "adaptive")]
    spec: Option<PathBuf>,
}

impl RecordArgs {
    pub fn options(self) -> RecordOptions {
        RecordOptions {
            output: self.output,
            scenario: self.scenario,
            plan: self.plan,
            seed: self.seed,
            noise: self.noise,
            gains: self.gains,
            force: self.force,
            adaptive: self.adaptive,
            dither: self.dither,
            adaptive_config: self.adaptive_config,
            spec: self.spec,
        }
    }
}

// The arguments of `segment`.
#[derive(clap::Args)]
pub struct SegmentArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Segments file to write [default: beside the log, NAME.segments.json]
    #[arg(short, long)]
    output: Option<PathBuf>,
}

impl SegmentArgs {
    pub fn output(&self) -> PathBuf {
        self.output
            .clone()
            .unwrap_or_else(|| self.input.beside(".segments.json"))
    }
}

// The arguments of `estimate`.
#[derive(clap::Args)]
pub struct EstimateArgs {
    #[command(flatten)]
    pub input: InputArgs,
    /// Segments file (from `segment`, possibly edited) instead of segmenting anew
    #[arg(long)]
    pub segments: Option<PathBuf>,
    /// Models file to write; the table goes beside it as CSV [default: NAME.models.json beside the log]
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    pub recursive: RecursiveArgs,
    #[command(flatten)]
    pub report: ReportArgs,
}

impl EstimateArgs {
    pub fn output(&self) -> PathBuf {
        self.output
            .clone()
            .unwrap_or_else(|| self.input.beside(".models.json"))
    }
}

/// The recursive estimators of `estimate --recursive` (Andersson (2019) §2.4.4, Algorithm 1).
#[derive(clap::Args)]
pub struct RecursiveArgs {
    /// Also run the recursive estimators over each model's data: parameter trajectories with σ
    /// into recursive/MODEL.csv beside the models file, and into the report
    #[arg(long)]
    recursive: bool,
    /// Recursive estimator: iv (recursive IV, compared with the batch IV) or rls (recursive LS, compared with the batch LS)
    #[arg(long, value_enum, default_value = "iv", requires = "recursive")]
    method: MethodArg,
    /// Forgetting factor λ in (0, 1]; the memory is about 1/(1 − λ) samples; 1 weighs all data alike
    #[arg(long, default_value_t = 1.0, requires = "recursive")]
    forgetting: f64,
    /// How old data is forgotten: regularised (towards the prior, so P stays bounded when the excitation stops) or exponential (the classic; P winds up without excitation)
    #[arg(
        long,
        value_enum,
        default_value = "regularised",
        requires = "recursive"
    )]
    forgetting_kind: ForgettingArg,
    /// Passes over the data (RIV): 1 is causal, as an online estimator runs; 2 (the default)
    /// replays the data with the first pass's final model driving the instruments, the batch
    /// IV's own, and prints where the causal pass ended beside it
    #[arg(long, default_value_t = 2, requires = "recursive")]
    passes: usize,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum MethodArg {
    Iv,
    Rls,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum ForgettingArg {
    Regularised,
    Exponential,
}

impl RecursiveArgs {
    /// The options, when `--recursive` was given, checked.
    pub fn options(&self) -> anyhow::Result<Option<recursive::RecursiveOptions>> {
        let options = self.recursive.then(|| recursive::RecursiveOptions {
            method: match self.method {
                MethodArg::Iv => recursive::Method::Iv,
                MethodArg::Rls => recursive::Method::Rls,
            },
            lambda: self.forgetting,
            forgetting: match self.forgetting_kind {
                ForgettingArg::Regularised => recursive::Forgetting::Regularised,
                ForgettingArg::Exponential => recursive::Forgetting::Exponential,
            },
            passes: self.passes,
            ..Default::default()
        });
        if let Some(o) = &options {
            o.check()
                .map_err(|e| anyhow::anyhow!("--forgetting: {e}"))?;
        }
        Ok(options)
    }
}

// The arguments of `tune`.
#[derive(clap::Args)]
pub struct TuneArgs {
    /// Models file (from `estimate`)
    pub models: PathBuf,
    #[command(flatten)]
    pub design: DesignArgs,
    /// Folder for gains.toml, gains.json and gains.ros2.yaml [default: beside the models file]
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    pub report: ReportArgs,
}

impl TuneArgs {
    pub fn output(&self) -> PathBuf {
        self.output
            .clone()
            .unwrap_or_else(|| self.models.parent().unwrap_or(Path::new(".")).to_path_buf())
    }
}

// The arguments of `evaluate`.
#[derive(clap::Args)]
pub struct EvaluateArgs {
    /// Which cases: all, or a list such as 1,3 (1 mass, 2 mass without propeller saturation, 3 elevator lift, 4 rudder lift, 5 a change during the mission flown adaptively)
    #[arg(long, default_value = "all")]
    cases: String,
    /// Folder for the logs, fits, evaluate.csv and results.md
    #[arg(short, long, default_value = "logs/evaluate")]
    pub output: PathBuf,
    /// Design spec (TOML) used for every fit
    #[arg(long)]
    spec: Option<PathBuf>,
    /// Random seed of the recordings
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[command(flatten)]
    pub report: ReportArgs,
}

impl EvaluateArgs {
    pub fn options(&self) -> anyhow::Result<lolo_id::evaluate::EvaluateOptions> {
        let spec = match &self.spec {
            Some(p) => lolo_id::tune::spec::Spec::load(p)?,
            None => lolo_id::tune::spec::Spec::default(),
        };
        Ok(lolo_id::evaluate::EvaluateOptions {
            cases: lolo_id::evaluate::parse_cases(&self.cases)?,
            cases_given: self.cases.clone(),
            dir: self.output.clone(),
            spec,
            seed: self.seed,
        })
    }
}

#[derive(Subcommand)]
pub enum ImportKind {
    /// A CSV log (one row per sample), its columns described by a map (TOML; see docs/guide/vehicle-logs.md)
    Csv {
        /// The CSV file
        file: PathBuf,
        /// Column map (TOML): time column, and each signal's column, unit and frame
        #[arg(long)]
        map: PathBuf,
        /// The MCAP log to write
        #[arg(short, long)]
        output: PathBuf,
        /// Overwrite an existing output
        #[arg(long)]
        force: bool,
    },
}

#[derive(Subcommand)]
pub enum PlanCommand {
    /// A maneuver plan as time-stamped actuator commands and setpoints (CSV or JSON, by the output's extension)
    Export(ExportArgs),
}

// The arguments of `plan export`.
#[derive(clap::Args)]
pub struct ExportArgs {
    /// Maneuver plan: autotune, quick, long, or a TOML file
    #[arg(long, default_value = "autotune")]
    plan: String,
    /// Random seed of the excitation signals (the same seed flies the same signal as `record`)
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Rows per second [default: the plan's control rate]
    #[arg(long)]
    rate: Option<f64>,
    /// plan.csv or plan.json
    #[arg(short, long)]
    output: PathBuf,
    /// Overwrite an existing output
    #[arg(long)]
    force: bool,
}

impl ExportArgs {
    pub fn request(self) -> ExportRequest {
        ExportRequest {
            plan: self.plan,
            seed: self.seed,
            rate_hz: self.rate,
            output: self.output,
            force: self.force,
        }
    }
}

// The arguments of `survey`.
#[derive(clap::Args)]
pub struct SurveyArgs {
    /// One mission per argument: an MCAP file, or a folder of split-bag parts
    #[arg(required = true)]
    pub missions: Vec<PathBuf>,
    /// Topic map (TOML) [default: LoLo's]
    #[arg(long)]
    pub map: Option<PathBuf>,
    #[command(flatten)]
    pub design: DesignArgs,
    /// Output folder: survey.csv, survey.md, report.rrd and each mission's fit [default: survey/ beside the first]
    #[arg(short, long)]
    output: Option<PathBuf>,
}

impl SurveyArgs {
    pub fn output(&self) -> PathBuf {
        self.output
            .clone()
            .unwrap_or_else(|| self.missions[0].with_file_name("survey"))
    }
}

// The arguments of `fit`.
#[derive(clap::Args)]
pub struct FitArgs {
    #[command(flatten)]
    pub input: InputArgs,
    #[command(flatten)]
    pub design: DesignArgs,
    /// Output folder [default: beside the log, NAME.fit/]
    #[arg(short, long)]
    output: Option<PathBuf>,
    #[command(flatten)]
    pub report: ReportArgs,
}

impl FitArgs {
    pub fn output(&self) -> PathBuf {
        self.output
            .clone()
            .unwrap_or_else(|| lolo_id::pipeline::default_fit_dir(&self.input.log[0]))
    }
}

#[derive(clap::Args, Clone)]
pub struct ReportArgs {
    /// Do not write the Rerun report (report.rrd)
    #[arg(long)]
    no_rrd: bool,
    /// Also open the report in the Rerun viewer (`rerun` on PATH)
    #[arg(long)]
    spawn: bool,
    /// Also stream the report to a running Rerun viewer, at URL or the viewer's default
    #[arg(long, value_name = "URL", num_args = 0..=1, default_missing_value = "")]
    connect: Option<String>,
}

impl ReportArgs {
    /// Writes the report to `file` (unless --no-rrd) and to the viewers asked for.
    pub fn emit(
        &self,
        data: &report_rec::ReportData,
        file: PathBuf,
    ) -> anyhow::Result<Option<PathBuf>> {
        let mut written = None;
        if !self.no_rrd {
            let t = std::time::Instant::now();
            report_rec::write_report(data, &report_rec::Destination::File(file.clone()))
                .with_context(|| format!("writing {}", file.display()))?;
            if std::env::var_os("LOLO_ID_TIMING").is_some() {
                eprintln!("timing: report {:.3} s", t.elapsed().as_secs_f64());
            }
            written = Some(file);
        }
        if self.spawn {
            if !on_path("rerun") {
                anyhow::bail!(
                    "--spawn: no `rerun` viewer on PATH; install the one matching this lolo-id with \
                     `pip install rerun-sdk=={v}` or `cargo install rerun-cli@{v} --locked`{}",
                    written.as_ref().map(|p| format!(", then `rerun {}`", p.display())).unwrap_or_default(),
                    v = report_rec::RERUN_VERSION
                );
            }
            report_rec::write_report(data, &report_rec::Destination::Spawn)?;
        }
        if let Some(url) = &self.connect {
            let url = (!url.is_empty()).then(|| url.clone());
            report_rec::write_report(data, &report_rec::Destination::Connect(url))?;
        }
        Ok(written)
    }
}

fn on_path(exe: &str) -> bool {
    std::env::var_os("PATH")
        .map(|p| std::env::split_paths(&p).any(|d| d.join(exe).is_file()))
        .unwrap_or(false)
}

// The design's inputs besides the models.
#[derive(clap::Args)]
pub struct DesignArgs {
    /// Design spec (TOML): ω, ζ, α per loop, gates, steps; only the keys given override the defaults
    #[arg(long)]
    spec: Option<PathBuf>,
    /// The gains the vehicle runs now (TOML): refused loops keep them, and staged steps towards the new gains are written
    #[arg(long)]
    previous: Option<PathBuf>,
}

impl DesignArgs {
    pub fn files(&self) -> DesignFiles {
        DesignFiles {
            spec: self.spec.clone(),
            previous: self.previous.clone(),
        }
    }
}

#[derive(clap::Args)]
pub struct InputArgs {
    /// The log: an MCAP file, several parts of one, or a folder of them
    #[arg(required = true)]
    pub log: Vec<PathBuf>,
    /// Topic map (TOML) saying which topic and field carries each signal [default: LoLo's]
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Rate of the dataset's uniform time grid, Hz
    #[arg(long, default_value_t = 20.0)]
    rate: f64,
}

impl InputArgs {
    pub fn input(&self) -> Input {
        Input {
            logs: self.log.clone(),
            map: self.map.clone(),
            rate_hz: Some(self.rate),
        }
    }
    /// NAME.suffix beside the (first) log.
    fn beside(&self, suffix: &str) -> PathBuf {
        let first = &self.log[0];
        let stem = first
            .file_stem()
            .unwrap_or_default()
            .to_string_lossy()
            .to_string();
        first.with_file_name(format!("{stem}{suffix}"))
    }
}
