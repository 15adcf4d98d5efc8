//! The time axes of the report's plots. Rerun's time series views open on a window around the
//! time cursor (the last seconds of a log, the cursor being at its end); a person judging a fit
//! wants the whole log, or the whole maneuver or step. Each plot's time axis is therefore set in
//! the blueprint to the span of what it shows: its `TimeAxis` view range and its
//! `VisibleTimeRanges` on the plot's timeline.
//!
//! The blueprint builder of this Rerun version has no setter for them, so the blueprint is
//! built as usual, its messages collected, and the two properties of each plot logged into
//! the same blueprint store before it is sent and activated.

use rerun::blueprint::{Blueprint, BlueprintActivation, ContainerLike, TimeSeriesView};
use rerun::external::re_sdk_types::blueprint::archetypes::{TimeAxis, VisibleTimeRanges};
use rerun::external::re_sdk_types::blueprint::components::{TimeRange, VisibleTimeRange};
use rerun::external::re_sdk_types::datatypes::{self, TimeInt, TimeRangeBoundary};
use rerun::log::LogMsg;
use rerun::{EntityPath, RecordingStream, RecordingStreamBuilder};

/// The plots whose time axis is set: the view's blueprint path, its timeline and the span,
/// s on that timeline.
#[derive(Default)]
pub(super) struct Axes(Vec<(EntityPath, &'static str, f64, f64)>);

impl Axes {
    /// `view` as a blueprint item, its time axis spanning `span` (s on `timeline`) when given.
    pub(super) fn view(
        &mut self,
        view: TimeSeriesView,
        timeline: &'static str,
        span: Option<(f64, f64)>,
    ) -> ContainerLike {
        let item: ContainerLike = view.into();
        if let (ContainerLike::View(v), Some((t0, t1))) = (&item, span) {
            if t0.is_finite() && t1.is_finite() && t1 > t0 {
                self.0.push((v.blueprint_path(), timeline, t0, t1));
            }
        }
        item
    }
}

/// Nanoseconds on a duration timeline.
fn ns(t_s: f64) -> TimeRangeBoundary {
    TimeRangeBoundary::Absolute(TimeInt((t_s * 1e9).round() as i64))
}

/// Sends `bp` to `rec` with each plot's time axis set to its span (see the module's comment).
pub(super) fn send(rec: &RecordingStream, bp: Blueprint, axes: &Axes) -> anyhow::Result<()> {
    let app = rec
        .store_info()
        .map(|i| i.application_id().clone())
        .unwrap_or_else(|| "lolo-id".into());
    let (collect, storage) = RecordingStreamBuilder::new(app.clone()).memory()?;
    bp.send(&collect, BlueprintActivation::default())?;
    collect.flush_blocking()?;
    let mut msgs = Vec::new();
    let mut activation = None;
    for m in storage.take() {
        match m {
            LogMsg::BlueprintActivationCommand(c) => activation = Some(c),
            m if m.store_id().is_blueprint() => msgs.push(m),
            _ => {}
        }
    }
    let activation =
        activation.ok_or_else(|| anyhow::anyhow!("the report's blueprint was not built"))?;
    let (props, storage) = RecordingStreamBuilder::new(app)
        .recording_id(activation.blueprint_id.recording_id().clone())
        .blueprint()
        .memory()?;
    props.set_time_sequence("blueprint", 0);
    for (view, timeline, t0, t1) in &axes.0 {
        let range = datatypes::TimeRange {
            start: ns(*t0),
            end: ns(*t1),
        };
        props.log(
            format!("{view}/TimeAxis"),
            &TimeAxis::new().with_view_range(TimeRange(range)),
        )?;
        props.log(
            format!("{view}/VisibleTimeRanges"),
            &VisibleTimeRanges::new([VisibleTimeRange(datatypes::VisibleTimeRange {
                timeline: (*timeline).into(),
                range: datatypes::TimeRange {
                    start: TimeRangeBoundary::Infinite,
                    end: TimeRangeBoundary::Infinite,
                },
            })]),
        )?;
    }
    props.flush_blocking()?;
    msgs.extend(
        storage
            .take()
            .into_iter()
            .filter(|m| matches!(m, LogMsg::ArrowMsg(..))),
    );
    rec.send_blueprint(msgs, activation);
    Ok(())
}
