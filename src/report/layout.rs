//! The report's layout in the viewer (its blueprint): the Overview tab first, then a tab for
//! each part the report has; each plot's time axis set to the span of what it shows.

use rerun::blueprint::{
    Blueprint, ContainerLike, Grid, Spatial3DView, Tabs, TextDocumentView, TimeSeriesView, Vertical,
};

use crate::ident::models::Models;
use crate::ident::recursive::Trajectory;

use super::overview::Overview;
use super::recording::ReportData;
use super::time_axes::Axes;

/// The viewer's layout: the overview first, then a tab for each part the report has (signals,
/// models, recursive estimates, tables, steps, the studies of the laws, the track); each plot's
/// time axis spans the log, the maneuvers or the step it shows.
pub(super) fn blueprint(data: &ReportData, overview: &Overview, axes: &mut Axes) -> Blueprint {
    let mut tabs: Vec<ContainerLike> = Vec::new();
    if data.models.is_some() || data.tuned.is_some() {
        tabs.push(super::overview::overview_tab(overview, axes));
    }
    let log_span = data.dataset.map(|ds| (0.0, ds.t(ds.len.saturating_sub(1))));
    if data.dataset.is_some() {
        tabs.push(signals_tab(axes, log_span));
    }
    if let Some(m) = data.models {
        tabs.push(models_tab(m, axes, log_span.or(overview.span_s)));
    }
    if let Some(ts) = data.recursive {
        tabs.push(recursive_tab(ts));
    }
    tabs.push(tables_tab());
    if data.tuned.is_some() || !data.extra_steps.is_empty() {
        tabs.extend(steps_tabs(data, axes));
    }
    if data.dataset.is_some() {
        tabs.push(Spatial3DView::new("Track").with_origin("/world").into());
    }
    Blueprint::new(Tabs::new(tabs))
}

/// The log's signals: propellers, fins, velocity, attitude and rates, depth with the maneuvers.
fn signals_tab(axes: &mut Axes, span: Option<(f64, f64)>) -> ContainerLike {
    let mut view = |v: TimeSeriesView| axes.view(v, "time", span);
    Vertical::new([
        view(
            TimeSeriesView::new("Propellers: commands and feedback (RPM)")
                .with_origin("/signals/propellers"),
        ),
        view(TimeSeriesView::new("Fins: commands and feedback (deg)").with_origin("/signals/fins")),
        view(TimeSeriesView::new("Velocity (m/s)").with_origin("/signals/velocity")),
        view(
            TimeSeriesView::new("Attitude (deg) and rates (deg/s)")
                .with_contents(["/signals/attitude/**", "/signals/rates/**"]),
        ),
        view(
            TimeSeriesView::new("Depth (m) and maneuvers")
                .with_contents(["/signals/depth/**", "/signals/maneuver"]),
        ),
    ])
    .with_name("Signals")
    .into()
}

/// Each model with traces (measured, simulated, held out), and the held-out Fit as bars.
fn models_tab(m: &Models, axes: &mut Axes, span: Option<(f64, f64)>) -> ContainerLike {
    let mut views: Vec<ContainerLike> = m
        .models
        .iter()
        .filter(|me| !me.traces.is_empty())
        .map(|me| {
            let v = TimeSeriesView::new(format!(
                "{} ({}): measured, simulated, held out",
                me.model, me.output
            ))
            .with_origin(format!("/models/{}", me.model));
            axes.view(v, "time", span)
        })
        .collect();
    views.push(
        rerun::blueprint::BarChartView::new("Fit % held out")
            .with_origin("/fit/heldout")
            .into(),
    );
    Grid::new(views).with_name("Models").into()
}

/// One view per recursively estimated parameter.
fn recursive_tab(ts: &[Trajectory]) -> ContainerLike {
    let views: Vec<ContainerLike> = ts
        .iter()
        .flat_map(|tr| {
            tr.params.iter().map(move |p| {
                TimeSeriesView::new(format!(
                    "{} {} ({}): {} ± σ, batch {}",
                    tr.model,
                    p.name,
                    p.unit,
                    tr.method.as_str(),
                    tr.batch_estimator.as_str()
                ))
                .with_origin(format!("/recursive/{}/{}", tr.model, p.name))
                .into()
            })
        })
        .collect();
    Grid::new(views).with_name("Recursive").into()
}

/// The Markdown tables under `/tables/`.
fn tables_tab() -> ContainerLike {
    let views: Vec<ContainerLike> = [
        ("Models", "/tables/models"),
        ("Fit", "/tables/fit"),
        ("Structure", "/tables/structure"),
        ("Gains", "/tables/gains"),
        ("Warnings", "/tables/warnings"),
        ("Recursive", "/tables/recursive"),
    ]
    .into_iter()
    .map(|(name, path)| TextDocumentView::new(name).with_origin(path).into())
    .collect();
    Grid::new(views).with_name("Tables").into()
}

/// The closed-loop steps: one view per group (the tuned loops, then the extra steps' groups in
/// their order); the studies of the control laws (groups under `laws/`) in a tab of their own.
fn steps_tabs(data: &ReportData, axes: &mut Axes) -> Vec<ContainerLike> {
    let mut groups: Vec<String> = data
        .tuned
        .map(|t| {
            t.loops
                .iter()
                .filter(|l| l.reference.is_some())
                .map(|l| l.name.to_string())
                .collect()
        })
        .unwrap_or_default();
    for e in &data.extra_steps {
        if !groups.contains(&e.group) {
            groups.push(e.group.clone());
        }
    }
    let span = step_span(data);
    let mut views = |laws: bool| -> Vec<ContainerLike> {
        groups
            .iter()
            .filter(|g| g.starts_with("laws/") == laws)
            .map(|g| {
                let v = TimeSeriesView::new(format!("{} step", g.trim_start_matches("laws/")))
                    .with_origin(format!("/steps/{g}"));
                axes.view(v, "step_time", span)
            })
            .collect()
    };
    let mut tabs = vec![Grid::new(views(false)).with_name("Steps").into()];
    let laws = views(true);
    if !laws.is_empty() {
        tabs.push(Grid::new(laws).with_name("Laws").into());
    }
    tabs
}

/// The longest step shown, s on `step_time`.
fn step_span(data: &ReportData) -> Option<(f64, f64)> {
    let tuned = data
        .tuned
        .iter()
        .flat_map(|t| &t.loops)
        .filter_map(|l| l.reference.as_ref());
    let extra = data.extra_steps.iter().map(|e| e.response);
    let end = tuned
        .chain(extra)
        .filter_map(|r| r.t_s.last().copied())
        .fold(f64::NAN, f64::max);
    end.is_finite().then_some((0.0, end))
}
