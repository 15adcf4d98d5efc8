//! The stages as the command line runs them one at a time: segment a dataset, estimate a log's
//! models (with, on request, the recursive estimates), design gains from a models file. Each
//! writes its files and returns what it found, for the caller to show.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::Context;

use super::{estimate_models, segments, write_recursive, FitRun, Input};
use crate::base::write_atomic;
use crate::control::GainSet;
use crate::ident::recursive::{self, RecursiveOptions, Trajectory};
use crate::ident::segment::Segments;
use crate::ident::{Dataset, Models};
use crate::report::tables;
use crate::tune::spec::Spec;
use crate::tune::TuneResult;

/// Segments `ds` (from its annotations, or detected from the data) and writes the segments to
/// `output` as JSON.
pub fn segment_into(ds: &Dataset, output: &Path) -> anyhow::Result<Segments> {
    let segs = segments(ds, None)?;
    write_atomic(output, serde_json::to_string_pretty(&segs)?.as_bytes())
        .with_context(|| format!("writing {}", output.display()))?;
    Ok(segs)
}

/// What `estimate` found and wrote.
pub struct EstimateRun {
    pub dataset: Dataset,
    pub segments: Segments,
    pub models: Models,
    /// The models file, and its table beside it as CSV.
    pub models_file: PathBuf,
    pub csv_file: PathBuf,
    /// The recursive estimates, when they were asked for.
    pub recursive: Option<RecursiveRun>,
}

impl EstimateRun {
    /// How many models could not be estimated.
    pub fn failed(&self) -> usize {
        self.models
            .models
            .iter()
            .filter(|m| m.error.is_some())
            .count()
    }
}

/// The recursive estimates of every model, and where they were written.
pub struct RecursiveRun {
    pub options: RecursiveOptions,
    pub trajectories: Vec<Trajectory>,
    /// The folder of the trajectories and their summary (`recursive/` beside the models file).
    pub dir: PathBuf,
    /// Time the estimates and their files took, s.
    pub elapsed_s: f64,
}

impl RecursiveRun {
    /// The line that says how the estimates ran (method, forgetting, passes) and where they went.
    pub fn summary_line(&self) -> String {
        let o = &self.options;
        format!(
            "recursive {} (λ = {}, {} forgetting{}) over {} models in {:.2} s: {}",
            o.method.as_str(),
            o.lambda,
            o.forgetting.as_str(),
            if o.method == recursive::Method::Iv && o.passes == 2 {
                ", 2 passes: the figures are the first, causal pass's; `2nd pass` replays the data with its final model as the instruments'"
            } else {
                ", 1 causal pass"
            },
            self.trajectories.len(),
            self.elapsed_s,
            self.dir.display()
        )
    }
}

/// Segments the log (or reads `segments_file`) and estimates its models; writes them to
/// `output` and their table beside it (`output` with the extension csv), and with `recursive`
/// the recursive estimates into `recursive/` beside it.
pub fn estimate_log(
    input: &Input,
    segments_file: Option<&Path>,
    output: &Path,
    recursive: Option<&RecursiveOptions>,
) -> anyhow::Result<EstimateRun> {
    let (dataset, segments, models) = estimate_models(input, segments_file)?;
    let csv_file = output.with_extension("csv");
    write_atomic(output, serde_json::to_string_pretty(&models)?.as_bytes())
        .with_context(|| format!("writing {}", output.display()))?;
    write_atomic(&csv_file, &tables::models_csv(&models)?)
        .with_context(|| format!("writing {}", csv_file.display()))?;
    let recursive = recursive
        .map(|o| recursive_run(&dataset, &models, o, output))
        .transpose()?;
    Ok(EstimateRun {
        dataset,
        segments,
        models,
        models_file: output.to_path_buf(),
        csv_file,
        recursive,
    })
}

/// The recursive estimates over each model's data, written into `recursive/` beside `output`.
fn recursive_run(
    ds: &Dataset,
    models: &Models,
    options: &RecursiveOptions,
    output: &Path,
) -> anyhow::Result<RecursiveRun> {
    let t = Instant::now();
    let trajectories = recursive::recursive_estimates(ds, models, options)?;
    let dir = output.with_file_name("recursive");
    write_recursive(&dir, &trajectories, options)?;
    Ok(RecursiveRun {
        options: *options,
        trajectories,
        dir,
        elapsed_s: t.elapsed().as_secs_f64(),
    })
}

/// The files a design reads besides the models, both optional: the design spec and the gains
/// the vehicle runs now.
#[derive(Debug, Clone, Default)]
pub struct DesignFiles {
    pub spec: Option<PathBuf>,
    pub previous: Option<PathBuf>,
}

/// What a design starts from besides the models.
#[derive(Debug, Clone)]
pub struct Design {
    /// The spec (the defaults where the file gives no key).
    pub spec: Spec,
    /// The gains the vehicle runs now: refused loops keep them, and staged steps lead from them.
    pub previous: Option<GainSet>,
}

impl DesignFiles {
    /// Reads the spec (or takes the default) and the previous gains, which must be complete.
    pub fn load(&self) -> anyhow::Result<Design> {
        let spec = match &self.spec {
            Some(p) => Spec::load(p)?,
            None => Spec::default(),
        };
        let previous = match &self.previous {
            Some(p) => {
                let (g, missing) = GainSet::load(p)?;
                if !missing.is_empty() {
                    anyhow::bail!(
                        "{}: the previous gains lack {}",
                        p.display(),
                        missing
                            .iter()
                            .map(|l| l.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    );
                }
                Some(g)
            }
            None => None,
        };
        Ok(Design { spec, previous })
    }
}

/// Reads a models file written by `estimate` and checks that a design can use it.
pub fn read_models(path: &Path) -> anyhow::Result<Models> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let models: Models = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a models file as `lolo-id estimate` writes it",
            path.display()
        )
    })?;
    crate::tune::check_models(&models).with_context(|| path.display().to_string())?;
    Ok(models)
}

/// What `tune` designed and wrote.
pub struct TuneRun {
    pub models: Models,
    pub tuned: TuneResult,
    /// The gain files written.
    pub written: Vec<PathBuf>,
}

impl TuneRun {
    /// Whether every loop's design was accepted.
    pub fn all_accepted(&self) -> bool {
        self.tuned.accepted().len() == self.tuned.loops.len()
    }
}

/// Designs the gains from the models file at `models_path` with the spec and previous gains of
/// `design`, and writes the gain files into `dir`.
pub fn tune_file(models_path: &Path, design: &DesignFiles, dir: &Path) -> anyhow::Result<TuneRun> {
    let models = read_models(models_path)?;
    let Design { spec, previous } = design.load()?;
    let base = previous.clone().unwrap_or_else(GainSet::nominal);
    let tuned = crate::tune::tune(&models, &spec, &base);
    let written = crate::tune::output::write_gains(dir, &tuned, &models, previous.as_ref())?;
    Ok(TuneRun {
        models,
        tuned,
        written,
    })
}

impl FitRun {
    /// Whether every loop's design was accepted.
    pub fn all_accepted(&self) -> bool {
        self.tuned.accepted().len() == self.tuned.loops.len()
    }

    /// What the terminal shows of a fit: the data and its maneuvers, the held-out Fits, the
    /// actuators and terms found, the designs, and the first warnings.
    pub fn summary(&self) -> String {
        let ds = &self.dataset;
        let kinds: Vec<&str> = self
            .segments
            .segments
            .iter()
            .map(|s| s.kind.as_str())
            .collect();
        let mut out = format!(
            "{}: {:.0} s of data, {} maneuvers ({})\n",
            ds.source,
            ds.t(ds.len.saturating_sub(1)),
            kinds.len(),
            kinds.join(", ")
        );
        out.push_str(&format!(
            "held-out Fit: {}\n",
            tables::fit_line(&self.models)
        ));
        out.push_str(&format!(
            "actuators: {}\n",
            tables::actuator_line(&self.models)
        ));
        let orders = tables::order_line(&self.models);
        if !orders.is_empty() {
            out.push_str(&format!("orders: {orders}\n"));
        }
        out.push_str(&format!(
            "terms: {}\n",
            tables::structure_line(&self.models)
        ));
        out.push_str(&tables::tune_summary(&self.tuned));
        if let Some(p) = self
            .written
            .iter()
            .find(|p| p.ends_with(super::SUMMARY_PICTURE))
        {
            out.push_str(&format!("overview picture: {}\n", p.display()));
        }
        for w in self.models.warnings.iter().take(5) {
            out.push_str(&format!("warning: {w}\n"));
        }
        out
    }
}
