//! The overview as a picture (`fit` writes it as `summary.svg`), for people without the Rerun
//! viewer and for pasting into a review: one panel per model (its held-out output, measured
//! and simulated, with the held-out Fit in the title), one per loop (the reference step on the
//! identified model and, when the log says what it was, on the truth), the gains with their
//! margins, and the refusals with their reasons. Units on every axis.
//!
//! Drawn with plotters' SVG backend; the text is laid out with the bundled DejaVu Sans Mono
//! (assets/fonts/, read by the pure-Rust ab_glyph), so nothing depends on the system's fonts.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::overview::{colour, gains_table, LoopPanel, ModelPanel, Overview};

/// The picture's width, px; panels are laid out `COLUMNS` to a row, `PANEL_H` px high.
const WIDTH: u32 = 1500;
const COLUMNS: usize = 3;
const PANEL_H: u32 = 300;
/// Height of the title, and of one line of the tables, px.
const TITLE_H: u32 = 50;
const LINE_H: u32 = 20;
/// At most this many points per line: a 15-minute log at 20 Hz would make a picture of tens of
/// MB and show nothing more.
const MAX_POINTS: usize = 800;

const FONT: &str = "sans-serif";
/// The tables' text, so that their columns line up in any SVG viewer.
const MONO: &str = "monospace";
/// Lines of the tables longer than this are wrapped, characters.
const WRAP: usize = 180;
static DEJAVU_SANS_MONO: &[u8] = include_bytes!("../../assets/fonts/DejaVuSansMono.ttf");

/// Drawing errors as text (plotters' error type is generic over the backend's).
fn drawing<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("drawing the summary picture: {e:?}")
}

type Area<'a> = DrawingArea<SVGBackend<'a>, Shift>;

/// The overview as an SVG document, titled `title`.
pub fn svg(o: &Overview, title: &str) -> anyhow::Result<String> {
    for family in [FONT, MONO] {
        plotters::style::register_font(family, FontStyle::Normal, DEJAVU_SANS_MONO).map_err(
            |_| anyhow::anyhow!("the bundled font assets/fonts/DejaVuSansMono.ttf is not a font"),
        )?;
    }
    let gains = gains_lines(o);
    let refused = refusal_lines_of(o);
    let rows = |n: usize| n.div_ceil(COLUMNS) as u32;
    let table_lines = gains.len() as u32 + 1;
    let refusal_lines = refused.len() as u32 + 1;
    let height = TITLE_H
        + (rows(o.models.len()) + rows(o.loops.len())) * PANEL_H
        + (table_lines + refusal_lines) * LINE_H
        + 40;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (WIDTH, height)).into_drawing_area();
        root.fill(&WHITE).map_err(drawing)?;
        let (head, rest) = root.split_vertically(TITLE_H);
        head.draw_text(title, &text_style(22), (12, 14))
            .map_err(drawing)?;
        let (models, rest) = rest.split_vertically(rows(o.models.len()) * PANEL_H);
        panels(&models, &o.models, model_panel)?;
        let (loops, rest) = rest.split_vertically(rows(o.loops.len()) * PANEL_H);
        panels(&loops, &o.loops, loop_panel)?;
        let (gains_area, refusals_area) = rest.split_vertically(table_lines * LINE_H + 20);
        lines(&gains_area, &gains)?;
        lines(&refusals_area, &refused)?;
        root.present().map_err(drawing)?;
    }
    Ok(out)
}

fn text_style(size: u32) -> TextStyle<'static> {
    (FONT, size).into_font().color(&BLACK)
}

fn rgb(label: &str) -> RGBColor {
    let [r, g, b] = colour(label);
    RGBColor(r, g, b)
}

/// `items` drawn by `draw` in a grid of `COLUMNS` columns filling `area`.
fn panels<T>(
    area: &Area,
    items: &[T],
    draw: fn(&Area, &T) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    if items.is_empty() {
        return Ok(());
    }
    let cells = area.split_evenly((items.len().div_ceil(COLUMNS), COLUMNS));
    for (cell, item) in cells.iter().zip(items) {
        draw(cell, item)?;
    }
    Ok(())
}

/// Every `k`-th point, so that a line has at most `MAX_POINTS`, NaN left out.
fn thinned<'a>(t: &'a [f64], y: &'a [f64]) -> impl Iterator<Item = (f64, f64)> + 'a {
    let every = t.len().div_ceil(MAX_POINTS).max(1);
    t.iter()
        .zip(y)
        .step_by(every)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
}

/// The range of the finite values, widened by 5 % (and to ±1 around a constant).
fn range<'a>(values: impl Iterator<Item = &'a f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| {
            (l.min(*v), h.max(*v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = if hi > lo { 0.05 * (hi - lo) } else { 1.0 };
    (lo - pad, hi + pad)
}

/// A model: its held-out output measured (grey) and simulated (orange), maneuver by maneuver,
/// on the log's time.
fn model_panel(area: &Area, p: &ModelPanel) -> anyhow::Result<()> {
    let (t0, t1) = p.span_s().unwrap_or((0.0, 1.0));
    let (y0, y1) = range(
        p.pieces
            .iter()
            .flat_map(|q| q.measured.iter().chain(&q.simulated)),
    );
    let mut chart = ChartBuilder::on(&area.margin(6, 6, 6, 6))
        .caption(
            format!("{}: {}", p.model, p.fit_label()),
            (FONT, 16).into_font(),
        )
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-3), y0..y1)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .x_desc("time [s from the log's start]")
        .y_desc(format!("{} [{}]", p.output, p.unit))
        .label_style((FONT, 11))
        .axis_desc_style((FONT, 12))
        .light_line_style(WHITE)
        .draw()
        .map_err(drawing)?;
    for (label, pick) in [("measured", 0usize), ("simulated, held out", 1)] {
        let colour = rgb(if pick == 0 { "measured" } else { "simulated" });
        for (i, q) in p.pieces.iter().enumerate() {
            let y = if pick == 0 { &q.measured } else { &q.simulated };
            let s = chart
                .draw_series(LineSeries::new(thinned(&q.t_s, y), colour.stroke_width(1)))
                .map_err(drawing)?;
            if i == 0 {
                s.label(label).legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
                });
            }
        }
    }
    legend(&mut chart)
}

/// A loop: the reference step (blue), on the identified model (orange) and on the truth
/// (green), as the output's change from its start.
fn loop_panel(area: &Area, l: &LoopPanel) -> anyhow::Result<()> {
    let (_, t1) = l.span_s().unwrap_or((0.0, 1.0));
    let (y0, y1) = range(l.curves.iter().flat_map(|c| c.2.iter()));
    let mut chart = ChartBuilder::on(&area.margin(6, 6, 6, 6))
        .caption(
            format!("{} loop: reference step", l.lp),
            (FONT, 16).into_font(),
        )
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d(0.0..t1.max(1e-3), y0..y1)
        .map_err(drawing)?;
    chart
        .configure_mesh()
        .x_desc("time [s from the step]")
        .y_desc(format!("{} change [{}]", l.lp, l.unit))
        .label_style((FONT, 11))
        .axis_desc_style((FONT, 12))
        .light_line_style(WHITE)
        .draw()
        .map_err(drawing)?;
    for (label, t, y) in &l.curves {
        let colour = rgb(label);
        let name = match *label {
            "model" => "on the identified model",
            "truth" => "on the truth",
            _ => "reference (design)",
        };
        chart
            .draw_series(LineSeries::new(thinned(t, y), colour.stroke_width(2)))
            .map_err(drawing)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], colour.stroke_width(2))
            });
    }
    legend(&mut chart)
}

fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut ChartContext<
        'a,
        DB,
        Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
    >,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .label_font((FONT, 11))
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.4))
        .draw()
        .map_err(drawing)
}

/// The gains table (the one the report shows), as lines of aligned text.
fn gains_lines(o: &Overview) -> Vec<String> {
    let mut v = vec!["Gains (parallel PID) and margins".to_string()];
    if o.gains.is_empty() {
        v.push("no loop was tuned".into());
        return v;
    }
    let cells: Vec<Vec<String>> = gains_table(&o.gains)
        .to_string()
        .lines()
        .filter(|l| !l.starts_with("|-"))
        .map(|l| {
            l.trim_matches('|')
                .split('|')
                .map(|c| c.trim().to_string())
                .collect()
        })
        .collect();
    let columns = cells.iter().map(Vec::len).max().unwrap_or(0);
    let width: Vec<usize> = (0..columns)
        .map(|j| {
            cells
                .iter()
                .filter_map(|r| r.get(j))
                .map(|c| c.chars().count())
                .max()
                .unwrap_or(0)
        })
        .collect();
    v.extend(cells.iter().map(|r| {
        r.iter()
            .enumerate()
            .map(|(j, c)| format!("{c:<w$}", w = width[j]))
            .collect::<Vec<_>>()
            .join("   ")
    }));
    v
}

/// The refusals, each wrapped at `WRAP` characters.
fn refusal_lines_of(o: &Overview) -> Vec<String> {
    let mut v = vec!["Refused, with why".to_string()];
    if o.refusals.is_empty() {
        v.push("nothing: every model was estimated and every loop has gains".into());
    }
    for (what, why) in &o.refusals {
        v.extend(wrapped(&format!("{what}: {why}"), WRAP));
    }
    v
}

/// `text` in lines of at most `width` characters, broken at spaces (continuations indented).
fn wrapped(text: &str, width: usize) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            out.push(std::mem::take(&mut line));
            line.push_str("    ");
        }
        if !line.is_empty() && !line.ends_with("    ") {
            line.push(' ');
        }
        line.push_str(word);
    }
    out.push(line);
    out
}

/// Lines of text from the top left of `area`, the first as a heading.
fn lines(area: &Area, text: &[String]) -> anyhow::Result<()> {
    for (i, line) in text.iter().enumerate() {
        let style = if i == 0 {
            text_style(16)
        } else {
            (MONO, 13).into_font().color(&BLACK)
        };
        area.draw_text(line, &style, (16, 6 + i as i32 * LINE_H as i32))
            .map_err(drawing)?;
    }
    Ok(())
}
