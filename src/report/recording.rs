//! The Rerun recording (`report.rrd`): what a person looks at to judge a fit. Only this module
//! knows Rerun exists; it logs plain data the stages produced. Entity paths read like a table
//! of contents:
//!
//! | path | what |
//! |---|---|
//! | `/overview/models/<model>/heldout_<j>`, `/overview/steps/<loop>/{reference,model,truth}`, `/overview/{gains,refusals}` | the Overview tab, first: each model's held-out output measured and simulated, each loop's step on the model and the truth, the gains with margins, the refusals (`super::overview`) |
//! | `/signals/{propellers,fins,velocity,rates,attitude,depth,position}` | the raw signals on the log's time (timeline `time`), one series per signal (commands and feedback together), deg and deg/s for angles |
//! | `/signals/maneuver` | the active maneuver kind (0 none, 1 speed, 2 pitch, 3 yaw, 4 differential), and its start/end as text |
//! | `/models/<model>/maneuver_<i>/estimation` (measured, simulated, residual) and `…/heldout` | measured against simulated output, on estimation and held-out data |
//! | `/fit/{estimation,heldout}` | the Fit scores as bar charts (the order is in `/tables/fit`) |
//! | `/tables/{models,fit,gains,warnings}` | markdown tables: parameters ± σ, Fit, gains with margins, warnings |
//! | `/recursive/<model>/<param>` (recursive, +σ, −σ, batch) | `estimate --recursive`: the recursive estimate over the model's data with its ±σ band, against the batch estimate as a constant line; `/tables/recursive` its end against the batch |
//! | `/steps/<loop>/{reference,model,truth,nominal}` and `/steps/<loop>/command/…` | closed-loop reference steps on their own timeline (`step_time`) |
//! | `/world/track`, `/world/vehicle/hull` | the 3D track (NED) and a LoLo-sized box placed and oriented by the pose, every 0.5 s |

use std::collections::BTreeMap;
use std::path::PathBuf;

use rerun::{RecordingStream, RecordingStreamBuilder, TimeColumn};

use crate::base::format::MarkdownTable;
use crate::base::{Loop, ManeuverKind};
use crate::ident::models::Models;
use crate::ident::recursive::Trajectory;
use crate::ident::segment::Segments;
use crate::ident::{Dataset, Signal};
use crate::sim::steps::Response;
use crate::tune::TuneResult;

use super::overview::Overview;
use super::time_axes::Axes;

/// Where the recording goes.
#[derive(Debug, Clone)]
pub enum Destination {
    File(PathBuf),
    /// Spawn a viewer (`rerun` on PATH).
    Spawn,
    /// Stream to a running viewer (its gRPC URL, or the default).
    Connect(Option<String>),
}

/// Extra step responses to show (the nominal gains in `evaluate`), by group (the entity path
/// under `/steps/`), loop and label.
pub struct ExtraStep<'a> {
    pub group: String,
    /// The loop stepped: what the response's output and command are shown in.
    pub lp: Loop,
    pub label: String,
    pub response: &'a Response,
}

/// Everything a report can show; each part is optional.
#[derive(Default)]
pub struct ReportData<'a> {
    pub title: String,
    pub dataset: Option<&'a Dataset>,
    pub segments: Option<&'a Segments>,
    pub models: Option<&'a Models>,
    /// Recursive parameter trajectories (`estimate --recursive`).
    pub recursive: Option<&'a [Trajectory]>,
    pub tuned: Option<&'a TuneResult>,
    pub extra_steps: Vec<ExtraStep<'a>>,
    pub notes_markdown: Option<String>,
}

/// LoLo's hull: 3.74 m × 1.05 m × 0.60 m (docs/vehicle.md §1).
const HULL_HALF_SIZES: [f32; 3] = [1.87, 0.525, 0.30];

type Res<T> = Result<T, rerun::RecordingStreamError>;

fn series(rec: &RecordingStream, path: &str, t: &[f64], v: &[f64]) -> anyhow::Result<()> {
    // NaN (gaps) are left out: the plot shows the gap.
    let every = if t.len() > 1 {
        keep_every(t[1] - t[0])
    } else {
        1
    };
    let (tt, vv): (Vec<f64>, Vec<f64>) = t
        .iter()
        .zip(v)
        .step_by(every)
        .filter(|(_, v)| v.is_finite())
        .map(|(a, b)| (*a, *b))
        .unzip();
    if tt.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        path,
        [TimeColumn::new_duration_secs("time", tt)],
        rerun::Scalars::new(vv).columns_of_unit_batches()?,
    )?;
    Ok(())
}

/// The report shows signals at most at this rate (every k-th sample): a person looking at a
/// 15-minute log sees nothing more at 20 Hz, and the recording stays a few MB.
const DISPLAY_RATE_HZ: f64 = 10.0;

fn keep_every(dt_s: f64) -> usize {
    ((1.0 / DISPLAY_RATE_HZ) / dt_s).round().max(1.0) as usize
}

/// Several series on one entity (one row per time, one scalar per series): far fewer rows than
/// one entity per series, which keeps the recording small. NaN marks a gap.
pub(super) fn multi_series(
    rec: &RecordingStream,
    path: &str,
    t: &[f64],
    columns: &[Vec<f64>],
    names: &[String],
) -> anyhow::Result<()> {
    if t.is_empty() || columns.is_empty() {
        return Ok(());
    }
    let m = columns.len();
    let n = t
        .len()
        .min(columns.iter().map(|c| c.len()).min().unwrap_or(0));
    let every = if n > 1 { keep_every(t[1] - t[0]) } else { 1 };
    let rows: Vec<usize> = (0..n).step_by(every).collect();
    let mut flat = Vec::with_capacity(rows.len() * m);
    for &k in &rows {
        for c in columns {
            flat.push(c[k]);
        }
    }
    rec.send_columns(
        path,
        [TimeColumn::new_duration_secs(
            "time",
            rows.iter().map(|&k| t[k]).collect::<Vec<_>>(),
        )],
        rerun::Scalars::new(flat).columns(std::iter::repeat_n(m, rows.len()))?,
    )?;
    rec.log_static(path, &rerun::SeriesLines::new().with_names(names.to_vec()))?;
    Ok(())
}

fn step_series(rec: &RecordingStream, path: &str, t: &[f64], v: &[f64]) -> anyhow::Result<()> {
    if t.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        path,
        [TimeColumn::new_duration_secs("step_time", t.to_vec())],
        rerun::Scalars::new(v.to_vec()).columns_of_unit_batches()?,
    )?;
    Ok(())
}

fn kind_code(k: ManeuverKind) -> f64 {
    match k {
        ManeuverKind::Hold => 0.0,
        ManeuverKind::Speed => 1.0,
        ManeuverKind::Pitch => 2.0,
        ManeuverKind::Yaw => 3.0,
        ManeuverKind::Differential => 4.0,
    }
}

/// Where a signal goes, and its scale to the unit shown.
fn signal_path(s: Signal) -> (&'static str, f64) {
    let deg = 180.0 / std::f64::consts::PI;
    match s {
        Signal::N1Cmd | Signal::N2Cmd | Signal::N1 | Signal::N2 => ("propellers", 1.0),
        Signal::RudderCmd | Signal::ElevatorCmd | Signal::Rudder | Signal::Elevator => {
            ("fins", deg)
        }
        Signal::U | Signal::V | Signal::W => ("velocity", 1.0),
        Signal::P | Signal::Q | Signal::R => ("rates", deg),
        Signal::Phi | Signal::Theta | Signal::Psi => ("attitude", deg),
        Signal::Z => ("depth", 1.0),
        Signal::X | Signal::Y => ("position", 1.0),
    }
}

fn log_signals(rec: &RecordingStream, ds: &Dataset, segs: Option<&Segments>) -> anyhow::Result<()> {
    let t: Vec<f64> = (0..ds.len).map(|k| ds.t(k)).collect();
    let mut groups: BTreeMap<&str, (Vec<Vec<f64>>, Vec<String>)> = BTreeMap::new();
    for (s, v) in &ds.signals {
        let (group, scale) = signal_path(*s);
        let unit = match s.unit() {
            "rad" => "deg",
            "rad/s" => "deg/s",
            u => u,
        };
        let g = groups.entry(group).or_default();
        g.0.push(v.iter().map(|x| x * scale).collect());
        g.1.push(format!("{} [{unit}]", s.name()));
    }
    for (group, (cols, names)) in &groups {
        multi_series(rec, &format!("/signals/{group}"), &t, cols, names)?;
    }
    if let Some(segs) = segs {
        let mut kind = vec![0.0; ds.len];
        for g in &segs.segments {
            for k in ds.index(g.start_s)..=ds.index(g.end_s) {
                kind[k] = kind_code(g.kind);
            }
            for (at, what) in [(g.start_s, "starts"), (g.end_s, "ends")] {
                rec.set_duration_secs("time", at);
                rec.log(
                    "/signals/maneuver/events",
                    &rerun::TextLog::new(format!(
                        "{} maneuver {} {what}: {}",
                        g.kind.as_str(),
                        g.index,
                        g.name
                    )),
                )?;
            }
        }
        rec.reset_time();
        series(rec, "/signals/maneuver", &t, &kind)?;
        rec.log_static(
            "/signals/maneuver",
            &rerun::SeriesLines::new()
                .with_names(["maneuver (1 speed, 2 pitch, 3 yaw, 4 differential)"]),
        )?;
    }
    // The 3D track, and the hull oriented by the attitude (every 0.5 s).
    if let (Some(x), Some(y), Some(z)) = (ds.get(Signal::X), ds.get(Signal::Y), ds.get(Signal::Z)) {
        rec.log_static("/world", &rerun::ViewCoordinates::FRD())?;
        let pts: Vec<[f32; 3]> = (0..ds.len)
            .filter(|&k| x[k].is_finite() && y[k].is_finite() && z[k].is_finite())
            .map(|k| [x[k] as f32, y[k] as f32, z[k] as f32])
            .collect();
        rec.log_static(
            "/world/track",
            &rerun::LineStrips3D::new([pts]).with_radii([0.05]),
        )?;
        // The hull, placed and oriented every 0.5 s (a box per time step: Transform3D time
        // series and this Rerun version's RRD footer do not get along).
        let (phi, theta, psi) = (
            ds.get(Signal::Phi),
            ds.get(Signal::Theta),
            ds.get(Signal::Psi),
        );
        let every = (ds.rate_hz / 2.0).round().max(1.0) as usize;
        for k in (0..ds.len).step_by(every) {
            if !(x[k].is_finite() && y[k].is_finite() && z[k].is_finite()) {
                continue;
            }
            let a = |s: Option<&[f64]>| s.map(|v| v[k]).filter(|v| v.is_finite()).unwrap_or(0.0);
            let q = crate::log::lolo::quaternion_from_euler(a(phi), a(theta), a(psi));
            rec.set_duration_secs("time", ds.t(k));
            rec.log(
                "/world/vehicle/hull",
                &rerun::Boxes3D::from_centers_and_half_sizes(
                    [[x[k] as f32, y[k] as f32, z[k] as f32]],
                    [HULL_HALF_SIZES],
                )
                .with_quaternions([rerun::Quaternion::from_xyzw([
                    q[0] as f32,
                    q[1] as f32,
                    q[2] as f32,
                    q[3] as f32,
                ])])
                .with_colors([rerun::Color::from_rgb(240, 170, 30)]),
            )?;
        }
        rec.reset_time();
    }
    Ok(())
}

fn log_models(rec: &RecordingStream, m: &Models) -> anyhow::Result<()> {
    let mut names = Vec::new();
    let mut est = Vec::new();
    let mut held = Vec::new();
    for me in &m.models {
        for tr in &me.traces {
            let base = format!("/models/{}/maneuver_{}", me.model, tr.segment);
            let t: Vec<f64> = (0..tr.measured.len())
                .map(|k| tr.t0_s + k as f64 * tr.dt_s)
                .collect();
            let n = tr.simulated.len().min(t.len());
            if tr.heldout {
                series(rec, &format!("{base}/heldout"), &t[..n], &tr.simulated[..n])?;
            } else {
                let res: Vec<f64> = (0..n).map(|k| tr.measured[k] - tr.simulated[k]).collect();
                multi_series(
                    rec,
                    &format!("{base}/estimation"),
                    &t[..n],
                    &[tr.measured[..n].to_vec(), tr.simulated[..n].to_vec(), res],
                    &[
                        format!("{} measured", me.output),
                        format!("{} simulated", me.output),
                        "residual".into(),
                    ],
                )?;
            }
        }
        if let Some(r) = me.chosen_result() {
            names.push(me.model.clone());
            est.push(r.fit.estimation.unwrap_or(0.0).max(0.0));
            held.push(r.fit.heldout_mean.unwrap_or(0.0).max(0.0));
        }
    }
    rec.log_static("/fit/estimation", &rerun::BarChart::new(est.clone()))?;
    rec.log_static("/fit/heldout", &rerun::BarChart::new(held.clone()))?;
    let mut table = MarkdownTable::new(["#", "model", "estimation", "held-out"]);
    for (i, n) in names.iter().enumerate() {
        table.row([
            i.to_string(),
            n.clone(),
            format!("{:.1}", est[i]),
            format!("{:.1}", held[i]),
        ]);
    }
    let fit = format!("# Fit %\n\n{table}");
    rec.log_static(
        "/tables/fit",
        &rerun::TextDocument::new(fit).with_media_type(rerun::MediaType::markdown()),
    )?;
    let table = format!("# Models\n\n```\n{}```\n", super::tables::models_table(m));
    rec.log_static(
        "/tables/models",
        &rerun::TextDocument::new(table).with_media_type(rerun::MediaType::markdown()),
    )?;
    rec.log_static(
        "/tables/structure",
        &rerun::TextDocument::new(super::tables::structure_markdown(m))
            .with_media_type(rerun::MediaType::markdown()),
    )?;
    Ok(())
}

/// Each parameter's recursive trajectory with its ±σ band and the batch estimate as a constant
/// line. Values far outside the batch estimate (the first samples from a vague prior, more than
/// 10·(|batch| + σ_batch) away) are left out, so that the plot's scale shows the convergence.
fn log_recursive(rec: &RecordingStream, ts: &[Trajectory]) -> anyhow::Result<()> {
    for tr in ts {
        let t: Vec<f64> = tr.rows.iter().map(|r| r.t_s).collect();
        let (est, batch) = (tr.method.as_str(), tr.batch_estimator.as_str());
        for (j, p) in tr.params.iter().enumerate() {
            let b = p.batch.unwrap_or(f64::NAN);
            let window = 10.0 * (b.abs() + p.batch_std_err.unwrap_or(0.0));
            let shown = |v: f64| {
                if b.is_finite() && (v - b).abs() > window {
                    f64::NAN
                } else {
                    v
                }
            };
            let col = |f: &dyn Fn(&crate::ident::recursive::TrajectoryRow) -> f64| -> Vec<f64> {
                tr.rows.iter().map(|r| shown(f(r))).collect()
            };
            let columns = [
                col(&|r| r.theta[j]),
                col(&|r| r.theta[j] + r.sigma[j]),
                col(&|r| r.theta[j] - r.sigma[j]),
                vec![b; t.len()],
            ];
            multi_series(
                rec,
                &format!("/recursive/{}/{}", tr.model, p.name),
                &t,
                &columns,
                &[
                    format!("{est} {} ({})", p.name, p.unit),
                    format!("{est} + σ"),
                    format!("{est} − σ"),
                    format!("batch {batch}"),
                ],
            )?;
        }
    }
    let table = format!(
        "# Recursive estimates at the end of the data, against the batch ones\n\n```\n{}```\n",
        super::tables::recursive_table(ts)
    );
    rec.log_static(
        "/tables/recursive",
        &rerun::TextDocument::new(table).with_media_type(rerun::MediaType::markdown()),
    )?;
    Ok(())
}

/// A step of loop `lp` under `/steps/{group}`: the output from its start (deg for the angles),
/// the command (RPM for speed, deg for the fins), and the allocation and schedule where they
/// acted.
fn log_response(
    rec: &RecordingStream,
    group: &str,
    lp: Loop,
    label: &str,
    r: &Response,
) -> anyhow::Result<()> {
    let base = format!("/steps/{group}");
    let scale = match lp {
        Loop::Heading | Loop::Pitch => 180.0 / std::f64::consts::PI,
        Loop::Speed | Loop::Depth => 1.0,
    };
    let y: Vec<f64> = r.y.iter().map(|v| (v - r.y0) * scale).collect();
    step_series(rec, &format!("{base}/{label}"), &r.t_s, &y)?;
    let c: Vec<f64> = r
        .command
        .iter()
        .map(|v| match lp {
            Loop::Speed => *v,
            Loop::Depth | Loop::Heading | Loop::Pitch => v.to_degrees(),
        })
        .collect();
    step_series(rec, &format!("{base}/command/{label}"), &r.t_s, &c)?;
    // How the autopilot got there: the heading allocation and the schedule, where they acted.
    if r.dn_rpm.iter().any(|v| *v != 0.0) {
        let deg: Vec<f64> = r.rudder_rad.iter().map(|v| v.to_degrees()).collect();
        step_series(
            rec,
            &format!("{base}/allocation/rudder_deg/{label}"),
            &r.t_s,
            &deg,
        )?;
        step_series(
            rec,
            &format!("{base}/allocation/dn_rpm/{label}"),
            &r.t_s,
            &r.dn_rpm,
        )?;
    }
    if r.fin_gain_factor.iter().any(|v| *v != 1.0) {
        step_series(
            rec,
            &format!("{base}/schedule/fin_gain_factor/{label}"),
            &r.t_s,
            &r.fin_gain_factor,
        )?;
    }
    Ok(())
}

/// The fin loops' gains at each scheduled speed (what the autopilot runs there, when the
/// schedule is on).
fn schedule_markdown(t: &TuneResult) -> String {
    if t.schedule.is_empty() {
        return String::new();
    }
    let mut table =
        MarkdownTable::new(["u m/s", "pitch kp ki kd", "depth kp ki", "heading kp ki kd"]);
    let three = |p: Option<crate::tune::design::ParallelPid>| {
        p.map(|p| format!("{:.3} {:.4} {:.3}", p.kp, p.ki, p.kd))
            .unwrap_or_else(|| "-".into())
    };
    for r in &t.schedule {
        table.row([
            format!("{:.2}", r.speed_m_s),
            three(r.pitch),
            r.depth
                .map(|p| format!("{:.4} {:.5}", p.kp, p.ki))
                .unwrap_or_else(|| "-".into()),
            three(r.heading),
        ]);
    }
    let mut md = format!("\n{table}");
    let on = t.gains.schedule.is_some_and(|s| s.enabled);
    md.push_str(&format!(
        "\nThe autopilot {} the schedule from the measured speed.\n",
        if on { "applies" } else { "does not apply" }
    ));
    md
}

/// The tuning: each loop's steps (reference, on the model, on the truth), the gains with how
/// each ω was chosen, the limits, schedule and laws, and the warnings and refusals.
fn log_tuning(rec: &RecordingStream, t: &TuneResult) -> anyhow::Result<()> {
    for l in &t.loops {
        let on_model = l.on_model.as_ref().and_then(|v| v.response.as_ref());
        let on_truth = l.on_truth.as_ref().and_then(|v| v.response.as_ref());
        for (label, r) in [
            ("reference", l.reference.as_ref()),
            ("model", on_model),
            ("truth", on_truth),
        ] {
            if let Some(r) = r {
                log_response(rec, l.name.as_str(), l.name, label, r)?;
            }
        }
    }
    let mut md = gains_markdown(t);
    md.push_str(&omega_markdown(t));
    md.push_str("\n## The vehicle's limits\n\n");
    for src in &t.plants.limits.sources {
        md.push_str(&format!("- {src}\n"));
    }
    md.push_str(&format!("\nSchedule: {}\n", t.schedule_law));
    md.push_str(&schedule_markdown(t));
    md.push_str("\n## Laws\n\n");
    for n in &t.laws.notes {
        md.push_str(&format!("- {n}\n"));
    }
    rec.log_static(
        "/tables/gains",
        &rerun::TextDocument::new(md).with_media_type(rerun::MediaType::markdown()),
    )?;
    rec.log_static(
        "/tables/warnings",
        &rerun::TextDocument::new(warnings_markdown(t))
            .with_media_type(rerun::MediaType::markdown()),
    )?;
    Ok(())
}

/// The gains of each loop with ω, ζ, α, margins and model; a refused loop's row says so (by
/// hand: its empty cells are written `| |`, which [`MarkdownTable`] would write `|  |`).
fn gains_markdown(t: &TuneResult) -> String {
    let mut md = String::from("# Gains\n\n| loop | kp | ki | kd | ω rad/s | ζ | α | GM dB | PM ° | DM s | model |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for l in &t.loops {
        match (&l.refused, l.parallel, l.margins) {
            (Some(_), _, _) => {
                md.push_str(&format!(
                    "| {} | **no gains** | | | | | | | | | |\n",
                    l.name
                ));
            }
            (None, Some(p), m) => {
                let m = m.unwrap_or(crate::tune::margins::Margins {
                    gain_margin_db: f64::NAN,
                    phase_margin_deg: f64::NAN,
                    delay_margin_s: f64::NAN,
                    crossover_rad_s: f64::NAN,
                });
                md.push_str(&format!(
                    "| {} | {:.4} | {:.4} | {:.4} | {:.3} | {:.2} | {:.2} | {:.1} | {:.0} | {:.2} | {} |\n",
                    l.name,
                    p.kp,
                    p.ki,
                    p.kd,
                    l.omega,
                    l.zeta,
                    l.alpha,
                    m.gain_margin_db,
                    m.phase_margin_deg,
                    m.delay_margin_s,
                    l.model.as_ref().map(|p| format!("{} ({})", p.model, p.estimator)).unwrap_or_default()
                ));
            }
            _ => {}
        }
    }
    md
}

/// How each accepted loop's ω was chosen, what bound it and where the rules hold.
fn omega_markdown(t: &TuneResult) -> String {
    let mut omegas = MarkdownTable::new([
        "loop",
        "structure",
        "method",
        "ω rad/s",
        "how",
        "bound by",
        "rules hold for",
        "setpoint weight b",
        "why",
    ]);
    for l in t.loops.iter().filter(|l| l.refused.is_none()) {
        if let Some(c) = &l.omega_choice {
            omegas.row([
                l.name.to_string(),
                l.structure.map(|s| s.as_str()).unwrap_or("?").into(),
                l.method.map(|m| m.as_str()).unwrap_or("?").into(),
                format!("{:.4}", c.omega),
                c.how.as_str().into(),
                c.bound_by.clone(),
                c.feasible
                    .map(|f| format!("{:.4}–{:.4}", f[0], f[1]))
                    .unwrap_or_default(),
                format!("{:.3}", l.setpoint_weight),
                l.why.clone(),
            ]);
        }
    }
    format!("\n## How ω was chosen\n\n{omegas}")
}

/// Each refusal and each warning, loop by loop.
fn warnings_markdown(t: &TuneResult) -> String {
    let mut warn = String::from("# Warnings and refusals\n\n");
    for l in &t.loops {
        if let Some(why) = &l.refused {
            warn.push_str(&format!("- **{}**: {why}\n", l.name));
        }
        for w in &l.warnings {
            warn.push_str(&format!("- {w}\n"));
        }
    }
    warn
}

/// Logs the report to an open recording.
pub fn log_report(rec: &RecordingStream, data: &ReportData) -> anyhow::Result<()> {
    let overview = Overview::of(data.models, data.tuned);
    let mut axes = Axes::default();
    let bp = super::layout::blueprint(data, &overview, &mut axes);
    super::time_axes::send(rec, bp, &axes)?;
    if data.models.is_some() || data.tuned.is_some() {
        super::overview::log_overview(rec, &overview)?;
    }
    if let Some(ds) = data.dataset {
        log_signals(rec, ds, data.segments)?;
    }
    if let Some(m) = data.models {
        log_models(rec, m)?;
    }
    if let Some(ts) = data.recursive {
        log_recursive(rec, ts)?;
    }
    if let Some(t) = data.tuned {
        log_tuning(rec, t)?;
    }
    for e in &data.extra_steps {
        log_response(rec, &e.group, e.lp, &e.label, e.response)?;
    }
    if let Some(n) = &data.notes_markdown {
        rec.log_static(
            "/tables/notes",
            &rerun::TextDocument::new(n.clone()).with_media_type(rerun::MediaType::markdown()),
        )?;
    }
    Ok(())
}

/// Opens the destination and writes the report. A file is encoded in memory, finished (with
/// its footer) and written atomically, so a report on disk is never half written.
pub fn write_report(data: &ReportData, dest: &Destination) -> anyhow::Result<()> {
    let builder = RecordingStreamBuilder::new("lolo-id").recording_name(data.title.clone());
    if let Destination::File(p) = dest {
        let (rec, storage) = builder
            .memory()
            .map_err(|e| anyhow::anyhow!("opening the Rerun recording: {e}"))?;
        log_report(&rec, data)?;
        rec.flush_blocking()?;
        let bytes = rerun::sink::MemorySinkStorage::concat_memory_sinks_as_bytes(&[&storage])
            .map_err(|e| anyhow::anyhow!("encoding the Rerun recording: {e}"))?;
        crate::base::write_atomic(p, &bytes)?;
        return Ok(());
    }
    let rec: Res<RecordingStream> = match dest {
        Destination::Connect(Some(u)) => builder.connect_grpc_opts(u.clone()),
        Destination::Connect(None) => builder.connect_grpc(),
        _ => builder.spawn(),
    };
    let rec = rec.map_err(|e| match dest {
        Destination::Spawn => anyhow::anyhow!(
            "could not start the Rerun viewer ({e}); install it with `pip install rerun-sdk=={}` or \
             `cargo install rerun-cli@{} --locked`, or write the report to a file (the default) and open it later",
            RERUN_VERSION,
            RERUN_VERSION
        ),
        _ => anyhow::anyhow!("connecting to the Rerun viewer: {e}"),
    })?;
    log_report(&rec, data)?;
    rec.flush_blocking()?;
    Ok(())
}

/// The Rerun version the reports are written with (the viewer should match).
pub const RERUN_VERSION: &str = "0.36.3";

/// The adaptive controller's report (`record --adaptive`): per loop, the gains flown and the
/// estimates (continuous plant parameters) at each decision, the excitation measure and the
/// outcome (1 applied, 0 refused, −1 reverted) on a `mission_time` timeline, and every
/// decision with its reason as a text log.
pub fn write_adaptive(
    decisions: &[crate::sim::Decision],
    summary: &[String],
    file: &std::path::Path,
) -> anyhow::Result<()> {
    use crate::sim::Outcome;
    let (rec, storage) = RecordingStreamBuilder::new("lolo-id adaptive")
        .memory()
        .map_err(|e| anyhow::anyhow!("opening the Rerun recording: {e}"))?;
    for d in decisions {
        rec.set_duration_secs("mission_time", d.t_s);
        let base = format!("/adaptive/{}", d.loop_name);
        for (k, v) in [("kp", d.gains.kp), ("ki", d.gains.ki), ("kd", d.gains.kd)] {
            rec.log(format!("{base}/gains/{k}"), &rerun::Scalars::new([v]))?;
        }
        for (n, v) in d.parameter_names.iter().zip(&d.parameters) {
            rec.log(format!("{base}/estimate/{n}"), &rerun::Scalars::new([*v]))?;
        }
        if d.relative_std_err.is_finite() {
            rec.log(
                format!("{base}/excitation/relative_std_err_pct"),
                &rerun::Scalars::new([100.0 * d.relative_std_err]),
            )?;
        }
        let code = match d.outcome {
            Outcome::Applied => 1.0,
            Outcome::Refused => 0.0,
            Outcome::Reverted => -1.0,
        };
        rec.log(format!("{base}/outcome"), &rerun::Scalars::new([code]))?;
        rec.log(
            "/adaptive/decisions",
            &rerun::TextLog::new(format!(
                "{}: {} — {}",
                d.loop_name,
                d.outcome.as_str(),
                d.reason
            )),
        )?;
    }
    let md = format!(
        "# Adaptive controller\n\n{}\n\nOutcome codes: 1 applied, 0 refused, −1 reverted.\n",
        summary
            .iter()
            .map(|l| format!("- {l}"))
            .collect::<Vec<_>>()
            .join("\n")
    );
    rec.log_static(
        "/adaptive/summary",
        &rerun::TextDocument::new(md).with_media_type(rerun::MediaType::markdown()),
    )?;
    finish_in_file(&rec, &storage, file)
}

/// Flushes a recording kept in memory and writes it to `file` atomically.
pub fn finish_in_file(
    rec: &RecordingStream,
    storage: &rerun::sink::MemorySinkStorage,
    file: &std::path::Path,
) -> anyhow::Result<()> {
    rec.flush_blocking()?;
    let bytes = rerun::sink::MemorySinkStorage::concat_memory_sinks_as_bytes(&[storage])
        .map_err(|e| anyhow::anyhow!("encoding the Rerun recording: {e}"))?;
    crate::base::write_atomic(file, &bytes)?;
    Ok(())
}
