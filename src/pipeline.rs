//! The stages chained: log → dataset → segments → models, each also on its own, each writing
//! plain files that the next can read back.

use std::path::{Path, PathBuf};

use anyhow::Context;

use crate::ident::estimate::{estimate, EstimateOptions};
use crate::ident::load::{expand_paths, load, log_hash, LoadOptions};
use crate::ident::segment::{self, Segments};
use crate::ident::{Dataset, Models};
use crate::log::topicmap::TopicMap;

mod stages;

pub use stages::{
    estimate_log, read_models, segment_into, tune_file, Design, DesignFiles, EstimateRun,
    RecursiveRun, TuneRun,
};

/// Options shared by the stages that read a log.
#[derive(Debug, Clone, Default)]
pub struct Input {
    pub logs: Vec<PathBuf>,
    pub map: Option<PathBuf>,
    pub rate_hz: Option<f64>,
}

impl Input {
    pub fn paths(&self) -> anyhow::Result<Vec<PathBuf>> {
        Input::log_files(&self.logs)
    }

    /// The log files of `logs` (a folder stands for the logs in it, a rosbag2 folder for
    /// itself); each must exist.
    pub fn log_files(logs: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
        let paths = expand_paths(logs).context("listing the log folder")?;
        if paths.is_empty() {
            anyhow::bail!("no log given, or the folder holds none (MCAP, ROS 1 .bag, ROS 2 bag folder or .db3, PX4 .ulg)");
        }
        for p in &paths {
            if !p.exists() {
                anyhow::bail!("{}: no such file", p.display());
            }
        }
        Ok(paths)
    }

    pub fn dataset(&self) -> anyhow::Result<Dataset> {
        let map = match &self.map {
            Some(p) => TopicMap::resolve(&p.to_string_lossy())?,
            None => TopicMap::default_for(&self.paths()?),
        };
        let opts = LoadOptions {
            rate_hz: self.rate_hz.unwrap_or(20.0),
            map,
        };
        let ds = load(&self.paths()?, &opts)?;
        if ds.signals.is_empty() {
            anyhow::bail!(
                "{}: none of the topics of the map `{}` is in the log; give a topic map with --map (see docs/guide/estimate.md)",
                ds.source,
                opts.map.name
            );
        }
        Ok(ds)
    }
}

/// Reads a segments file written by `segment` (possibly edited by hand) and checks it against
/// the dataset.
pub fn read_segments(path: &Path, ds: &Dataset) -> anyhow::Result<Segments> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let segs: Segments = serde_json::from_str(&text).with_context(|| {
        format!(
            "{}: not a segments file (as `lolo-id segment` writes)",
            path.display()
        )
    })?;
    let end = ds.t(ds.len.saturating_sub(1));
    for s in &segs.segments {
        if !(s.start_s.is_finite() && s.end_s.is_finite() && s.start_s < s.end_s) {
            anyhow::bail!(
                "{}: segment {}: start_s must be before end_s",
                path.display(),
                s.index
            );
        }
        if s.start_s < 0.0 || s.end_s > end + 1.0 {
            anyhow::bail!(
                "{}: segment {} ({:.1}–{:.1} s) lies outside the log (0–{end:.1} s)",
                path.display(),
                s.index,
                s.start_s,
                s.end_s
            );
        }
    }
    Ok(segs)
}

pub fn segments(ds: &Dataset, file: Option<&Path>) -> anyhow::Result<Segments> {
    match file {
        Some(f) => read_segments(f, ds),
        None => Ok(segment::segment(ds)?),
    }
}

/// The peak resident set of this process (Linux's `VmHWM`: heap, and file pages mapped once
/// touched), bytes; `None` where the system does not say. What `LOLO_ID_TIMING=1` prints at
/// the end of a command, to check the memory a large bag takes (docs/results.md).
pub fn peak_resident_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Segment and estimate.
pub fn estimate_models(
    input: &Input,
    segments_file: Option<&Path>,
) -> anyhow::Result<(Dataset, Segments, Models)> {
    let t = std::time::Instant::now();
    let timing = std::env::var_os("LOLO_ID_TIMING").is_some();
    let ds = input.dataset()?;
    if timing {
        eprintln!("timing: dataset {:.3} s", t.elapsed().as_secs_f64());
    }
    let segs = segments(&ds, segments_file)?;
    if segs.segments.is_empty() {
        anyhow::bail!(
            "{}: no maneuver found (no /lolo_id/maneuver annotations, and no input is excited like an excitation signal); \
             record the maneuvers of the autotune plan or give the segments with --segments",
            ds.source
        );
    }
    let hash = log_hash(&input.paths()?).context("hashing the log")?;
    if timing {
        eprintln!("timing: segments + hash {:.3} s", t.elapsed().as_secs_f64());
    }
    let models = estimate(&ds, &segs, &hash, &EstimateOptions::default());
    if timing {
        eprintln!("timing: estimate {:.3} s", t.elapsed().as_secs_f64());
    }
    Ok((ds, segs, models))
}

/// What `fit` produced.
pub struct FitRun {
    pub dataset: Dataset,
    pub segments: Segments,
    pub models: Models,
    pub tuned: crate::tune::TuneResult,
    pub written: Vec<PathBuf>,
}

/// Where `fit` writes by default: beside the log, `NAME.fit/`.
pub fn default_fit_dir(log: &Path) -> PathBuf {
    let stem = log
        .file_stem()
        .unwrap_or_default()
        .to_string_lossy()
        .to_string();
    log.with_file_name(format!("{stem}.fit"))
}

/// The overview as a picture, in the fit's folder (docs/guide/report.md).
pub const SUMMARY_PICTURE: &str = "summary.svg";

/// segment → estimate → tune → gains, every stage's output written into `dir`, with the
/// overview as a picture (`summary.svg`).
pub fn fit(
    input: &Input,
    dir: &Path,
    spec: &crate::tune::spec::Spec,
    previous: Option<&crate::control::GainSet>,
) -> anyhow::Result<FitRun> {
    let (dataset, segments, models) = estimate_models(input, None)?;
    let base = previous
        .cloned()
        .unwrap_or_else(crate::control::GainSet::nominal);
    let tuned = crate::tune::tune(&models, spec, &base);
    let mut written = Vec::new();
    let mut put = |name: &str, bytes: Vec<u8>| -> anyhow::Result<()> {
        let p = dir.join(name);
        crate::base::write_atomic(&p, &bytes)
            .with_context(|| format!("writing {}", p.display()))?;
        written.push(p);
        Ok(())
    };
    put("segments.json", serde_json::to_vec_pretty(&segments)?)?;
    put("models.json", serde_json::to_vec_pretty(&models)?)?;
    put("models.csv", crate::report::tables::models_csv(&models)?)?;
    put(
        "verification.csv",
        crate::report::tables::verification_csv(&tuned)?,
    )?;
    let overview = crate::report::overview::Overview::of(Some(&models), Some(&tuned));
    let title = format!("lolo-id fit {}", dataset.source);
    put(
        SUMMARY_PICTURE,
        crate::report::summary_svg::svg(&overview, &title)?.into_bytes(),
    )?;
    written.extend(crate::tune::output::write_gains(
        dir, &tuned, &models, previous,
    )?);
    Ok(FitRun {
        dataset,
        segments,
        models,
        tuned,
        written,
    })
}

/// The recursive estimates written into `dir`: `<model>.csv` for each (time_s, segment, the
/// parameters, their σ, tr P) and `summary.json` (the options; each parameter's unit, its batch
/// estimate and σ, where the recursive one ended and how many batch σ away).
pub fn write_recursive(
    dir: &Path,
    ts: &[crate::ident::recursive::Trajectory],
    opts: &crate::ident::recursive::RecursiveOptions,
) -> anyhow::Result<Vec<std::path::PathBuf>> {
    let mut written = Vec::new();
    for t in ts {
        let path = dir.join(format!("{}.csv", t.model));
        crate::base::write_atomic(&path, &crate::report::tables::recursive_csv(t)?)
            .with_context(|| format!("writing {}", path.display()))?;
        written.push(path);
    }
    let summary = serde_json::json!({ "options": opts, "models": ts });
    let path = dir.join("summary.json");
    crate::base::write_atomic(&path, serde_json::to_string_pretty(&summary)?.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    written.push(path);
    Ok(written)
}
