//! The overview: the answer first. For each model, its measured and simulated held-out output
//! (and its held-out Fit); for each loop, the reference step on the identified model and, when
//! the log says what the truth was, on the truth; the gains with their margins; the refusals
//! with their reasons. [`Overview`] gathers it from the models and the tuning as plain data;
//! the Rerun report shows it as its first tab (`/overview/…`, [`log_overview`]) and `fit`
//! draws it as a picture (`summary.svg`, `super::summary_svg`).

use rerun::blueprint::{
    ContainerLike, Grid, Horizontal, TextDocumentView, TimeSeriesView, Vertical,
};
use rerun::RecordingStream;

use crate::base::format::MarkdownTable;
use crate::base::Loop;
use crate::ident::models::Models;
use crate::ident::Signal;
use crate::sim::steps::Response;
use crate::tune::TuneResult;

use super::time_axes::Axes;

/// One model's held-out output, over the maneuvers it was scored on.
#[derive(Debug, Clone)]
pub struct ModelPanel {
    pub model: String,
    /// The output scored, as the dataset names it (`u`, `theta`, `r`, `n1`, …).
    pub output: String,
    /// The unit shown (angles in deg and deg/s).
    pub unit: &'static str,
    pub heldout_fit_pct: Option<f64>,
    pub pieces: Vec<Piece>,
}

/// One held-out maneuver: its time (s from the log's start) and the output measured and
/// simulated by the model that did not see it, in the unit shown.
#[derive(Debug, Clone)]
pub struct Piece {
    pub segment: usize,
    pub t_s: Vec<f64>,
    pub measured: Vec<f64>,
    pub simulated: Vec<f64>,
}

/// One loop's reference step: the design's reference, on the identified model and on the
/// truth, each as (label, time s from the step, output change in the unit shown).
#[derive(Debug, Clone)]
pub struct LoopPanel {
    pub lp: Loop,
    pub unit: &'static str,
    pub curves: Vec<(&'static str, Vec<f64>, Vec<f64>)>,
}

/// One loop's gains and margins, or its refusal.
#[derive(Debug, Clone)]
pub struct GainRow {
    pub lp: Loop,
    /// kp, ki, kd (parallel form); `None` when the loop was refused.
    pub gains: Option<[f64; 3]>,
    /// Gain margin dB, phase margin deg, delay margin s (NaN where not computed).
    pub margins: [f64; 3],
}

/// What the overview shows.
#[derive(Debug, Clone, Default)]
pub struct Overview {
    pub models: Vec<ModelPanel>,
    pub loops: Vec<LoopPanel>,
    pub gains: Vec<GainRow>,
    /// What was refused or could not be done, with why: (`loop heading`, reason) or
    /// (`model heave`, reason).
    pub refusals: Vec<(String, String)>,
    /// The span of the models' held-out data, s from the log's start.
    pub span_s: Option<(f64, f64)>,
}

/// The scale from the dataset's unit to the one shown, and the unit shown.
fn shown_unit(unit: &'static str) -> (f64, &'static str) {
    match unit {
        "rad" => (180.0 / std::f64::consts::PI, "deg"),
        "rad/s" => (180.0 / std::f64::consts::PI, "deg/s"),
        u => (1.0, u),
    }
}

/// The scale of a loop's output to the unit shown, and that unit.
pub(super) fn loop_unit(lp: Loop) -> (f64, &'static str) {
    shown_unit(lp.unit())
}

impl Overview {
    /// The overview of what a stage produced (either part may be absent).
    pub fn of(models: Option<&Models>, tuned: Option<&TuneResult>) -> Overview {
        let mut o = Overview::default();
        if let Some(m) = models {
            o.models = model_panels(m);
            o.refusals.extend(
                m.models
                    .iter()
                    .filter_map(|me| Some((format!("model {}", me.model), me.error.clone()?))),
            );
        }
        if let Some(t) = tuned {
            o.loops = t.loops.iter().filter_map(loop_panel).collect();
            o.gains = t.loops.iter().map(gain_row).collect();
            o.refusals.extend(
                t.loops
                    .iter()
                    .filter_map(|l| Some((format!("loop {}", l.name), l.refused.clone()?))),
            );
        }
        o.span_s = o
            .models
            .iter()
            .flat_map(|p| &p.pieces)
            .filter_map(|p| Some((*p.t_s.first()?, *p.t_s.last()?)))
            .reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)));
        o
    }
}

/// Each model with held-out traces: those traces, in the unit shown.
fn model_panels(m: &Models) -> Vec<ModelPanel> {
    m.models
        .iter()
        .filter(|me| me.traces.iter().any(|t| t.heldout))
        .map(|me| {
            let unit = Signal::from_name(&me.output).map_or("", |s| s.unit());
            let (k, unit) = shown_unit(unit);
            let pieces = me
                .traces
                .iter()
                .filter(|t| t.heldout)
                .map(|tr| {
                    let n = tr.measured.len().min(tr.simulated.len());
                    Piece {
                        segment: tr.segment,
                        t_s: (0..n).map(|i| tr.t0_s + i as f64 * tr.dt_s).collect(),
                        measured: tr.measured[..n].iter().map(|v| v * k).collect(),
                        simulated: tr.simulated[..n].iter().map(|v| v * k).collect(),
                    }
                })
                .collect();
            ModelPanel {
                model: me.model.clone(),
                output: me.output.clone(),
                unit,
                heldout_fit_pct: me.chosen_result().and_then(|r| r.fit.heldout_mean),
                pieces,
            }
        })
        .collect()
}

/// A step as shown: the output's change from its start, in the unit shown.
fn step_curve(lp: Loop, r: &Response) -> (Vec<f64>, Vec<f64>) {
    let (k, _) = loop_unit(lp);
    (r.t_s.clone(), r.y.iter().map(|v| (v - r.y0) * k).collect())
}

/// A loop's steps: the reference, on the model, on the truth (those it has).
fn loop_panel(l: &crate::tune::LoopDesign) -> Option<LoopPanel> {
    let on = |v: &Option<crate::tune::Verification>| v.as_ref().and_then(|v| v.response.clone());
    let curves: Vec<(&'static str, Vec<f64>, Vec<f64>)> = [
        ("reference", l.reference.clone()),
        ("model", on(&l.on_model)),
        ("truth", on(&l.on_truth)),
    ]
    .into_iter()
    .filter_map(|(label, r)| {
        let (t, y) = step_curve(l.name, &r?);
        Some((label, t, y))
    })
    .collect();
    if curves.is_empty() {
        return None;
    }
    Some(LoopPanel {
        lp: l.name,
        unit: loop_unit(l.name).1,
        curves,
    })
}

fn gain_row(l: &crate::tune::LoopDesign) -> GainRow {
    let gains = match (&l.refused, l.parallel) {
        (None, Some(p)) => Some([p.kp, p.ki, p.kd]),
        _ => None,
    };
    let margins = l.margins.map_or([f64::NAN; 3], |m| {
        [m.gain_margin_db, m.phase_margin_deg, m.delay_margin_s]
    });
    GainRow {
        lp: l.name,
        gains,
        margins,
    }
}

/// The gains with their margins as a markdown table (a refused loop: **no gains**).
pub fn gains_table(rows: &[GainRow]) -> MarkdownTable {
    let mut t = MarkdownTable::new(["loop", "kp", "ki", "kd", "GM dB", "PM °", "DM s"]);
    for r in rows {
        let m = |v: f64, d: usize| {
            if v.is_finite() {
                format!("{v:.d$}")
            } else if v.is_infinite() {
                "∞".into()
            } else {
                "-".into()
            }
        };
        match r.gains {
            Some([kp, ki, kd]) => t.row([
                r.lp.to_string(),
                format!("{kp:.4}"),
                format!("{ki:.4}"),
                format!("{kd:.4}"),
                m(r.margins[0], 1),
                m(r.margins[1], 0),
                m(r.margins[2], 2),
            ]),
            None => t.row([
                r.lp.to_string(),
                "no gains".into(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
                String::new(),
            ]),
        };
    }
    t
}

/// The refusals as a markdown list ("none" when nothing was refused).
fn refusals_markdown(o: &Overview) -> String {
    let mut md = String::from("# Refused, with why\n\n");
    if o.refusals.is_empty() {
        md.push_str("Nothing was refused: every model was estimated and every loop has gains.\n");
    }
    for (what, why) in &o.refusals {
        md.push_str(&format!("- **{what}**: {why}\n"));
    }
    md
}

/// The colours of the overview's lines: measured grey, simulated / on the model orange, the
/// reference blue, the truth green.
pub(super) fn colour(label: &str) -> [u8; 3] {
    match label {
        "measured" => [110, 110, 110],
        "reference" => [40, 100, 220],
        "truth" => [30, 160, 70],
        _ => [235, 120, 20],
    }
}

fn rgb(label: &str) -> rerun::Color {
    let [r, g, b] = colour(label);
    rerun::Color::from_rgb(r, g, b)
}

/// A step's response on the log's timeline (`time`, from 0 at the step): the viewer opens on
/// that timeline, and a plot shows only the data of the timeline it is on; the Steps tab has
/// the same responses on their own timeline (`step_time`).
fn on_log_time(rec: &RecordingStream, path: &str, t: &[f64], y: &[f64]) -> anyhow::Result<()> {
    if t.is_empty() {
        return Ok(());
    }
    rec.send_columns(
        path,
        [rerun::TimeColumn::new_duration_secs("time", t.to_vec())],
        rerun::Scalars::new(y.to_vec()).columns_of_unit_batches()?,
    )?;
    Ok(())
}

/// The overview under `/overview/`: `models/<model>/heldout_<j>` (measured, simulated held
/// out, on its j-th held-out piece of data; timeline `time`), `steps/<loop>/{reference,model,truth}` (timeline `time`, from 0 at the step),
/// `gains` and `refusals` (markdown).
pub fn log_overview(rec: &RecordingStream, o: &Overview) -> anyhow::Result<()> {
    for p in &o.models {
        for (j, piece) in p.pieces.iter().enumerate() {
            let path = format!("/overview/models/{}/heldout_{j}", p.model);
            super::recording::multi_series(
                rec,
                &path,
                &piece.t_s,
                &[piece.measured.clone(), piece.simulated.clone()],
                &[
                    format!("{} measured [{}]", p.output, p.unit),
                    format!("{} simulated, held out [{}]", p.output, p.unit),
                ],
            )?;
            rec.log_static(
                path.as_str(),
                &rerun::SeriesLines::new().with_colors(["measured", "simulated"].map(rgb)),
            )?;
        }
    }
    for l in &o.loops {
        for (label, t, y) in &l.curves {
            let path = format!("/overview/steps/{}/{label}", l.lp);
            on_log_time(rec, &path, t, y)?;
            rec.log_static(
                path.as_str(),
                &rerun::SeriesLines::new()
                    .with_names([format!("{label} [{}]", l.unit)])
                    .with_colors([rgb(label)]),
            )?;
        }
    }
    let md =
        |text: String| rerun::TextDocument::new(text).with_media_type(rerun::MediaType::markdown());
    rec.log_static(
        "/overview/gains",
        &md(format!("# Gains and margins\n\n{}", gains_table(&o.gains))),
    )?;
    rec.log_static("/overview/refusals", &md(refusals_markdown(o)))?;
    Ok(())
}

impl ModelPanel {
    /// From the first held-out sample to the last, s from the log's start.
    pub fn span_s(&self) -> Option<(f64, f64)> {
        let t0 = self.pieces.iter().filter_map(|p| p.t_s.first()).copied();
        let t1 = self.pieces.iter().filter_map(|p| p.t_s.last()).copied();
        Some((t0.reduce(f64::min)?, t1.reduce(f64::max)?))
    }

    /// "held-out Fit 93.1 %", or that it has none.
    pub fn fit_label(&self) -> String {
        match self.heldout_fit_pct {
            Some(f) => format!("held-out Fit {f:.1} %"),
            None => "no held-out Fit".into(),
        }
    }
}

impl LoopPanel {
    /// From the step to the end of its longest response, s.
    pub fn span_s(&self) -> Option<(f64, f64)> {
        let end = self
            .curves
            .iter()
            .filter_map(|(_, t, _)| t.last().copied())
            .reduce(f64::max)?;
        Some((0.0, end))
    }

    /// "reference, model, truth": the curves it has.
    pub fn labels(&self) -> String {
        let l: Vec<&str> = self.curves.iter().map(|c| c.0).collect();
        l.join(", ")
    }
}

/// The Overview tab: the models' held-out outputs, the loops' steps, then the gains with their
/// margins beside the refusals.
pub(super) fn overview_tab(o: &Overview, axes: &mut Axes) -> ContainerLike {
    let models: Vec<ContainerLike> = o
        .models
        .iter()
        .map(|p| {
            let v = TimeSeriesView::new(format!(
                "{} ({} [{}]): measured and simulated held out, {}",
                p.model,
                p.output,
                p.unit,
                p.fit_label()
            ))
            .with_origin(format!("/overview/models/{}", p.model));
            axes.view(v, "time", p.span_s())
        })
        .collect();
    let loops: Vec<ContainerLike> = o
        .loops
        .iter()
        .map(|l| {
            let v = TimeSeriesView::new(format!(
                "{} step ({}, s from the step): {}",
                l.lp,
                l.unit,
                l.labels()
            ))
            .with_origin(format!("/overview/steps/{}", l.lp));
            axes.view(v, "time", l.span_s())
        })
        .collect();
    let mut rows: Vec<ContainerLike> = Vec::new();
    if !models.is_empty() {
        rows.push(Grid::new(models).into());
    }
    if !loops.is_empty() {
        rows.push(Horizontal::new(loops).into());
    }
    rows.push(
        Horizontal::new([
            TextDocumentView::new("Gains and margins")
                .with_origin("/overview/gains")
                .into(),
            TextDocumentView::new("Refused, with why")
                .with_origin("/overview/refusals")
                .into(),
        ])
        .into(),
    );
    let shares: &[f32] = match rows.len() {
        3 => &[0.45, 0.3, 0.25],
        _ => &[0.6, 0.4],
    };
    Vertical::new(rows)
        .with_row_shares(shares.to_vec())
        .with_name("Overview")
        .into()
}
