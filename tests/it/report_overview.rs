//! The report opens on the answer: the Overview tab's entities are in the recording (read back
//! as the other report tests do), its plots' time axes are set in the blueprint, and `fit`
//! writes the same overview as a picture (summary.svg) that parses and names every model and
//! loop.

use std::collections::BTreeSet;

use lolo_id::pipeline::{fit, Input};
use lolo_id::report::overview::Overview;
use lolo_id::report::recording::{log_report, ReportData};
use lolo_id::tune::spec::Spec;
use rerun::log::{Chunk, LogMsg};

use crate::common::{run, shipped_log, tmp};
use crate::report::contents;

/// The entity paths of the blueprint (the viewer's layout) in a recording's messages.
fn blueprint_paths(msgs: &[LogMsg]) -> BTreeSet<String> {
    msgs.iter()
        .filter_map(|m| match m {
            LogMsg::ArrowMsg(store, arrow) if store.is_blueprint() => Some(
                Chunk::from_arrow_msg(arrow)
                    .unwrap()
                    .entity_path()
                    .to_string(),
            ),
            _ => None,
        })
        .collect()
}

#[test]
fn the_report_opens_on_an_overview_of_models_steps_gains_and_refusals() {
    let dir = tmp("overview");
    let input = Input {
        logs: vec![shipped_log()],
        ..Input::default()
    };
    let run = fit(&input, &dir, &Spec::default(), None).unwrap();
    let data = ReportData {
        title: "test".into(),
        dataset: Some(&run.dataset),
        segments: Some(&run.segments),
        models: Some(&run.models),
        tuned: Some(&run.tuned),
        ..Default::default()
    };
    let (rec, storage) = rerun::RecordingStreamBuilder::new("lolo-id-test")
        .memory()
        .unwrap();
    log_report(&rec, &data).unwrap();
    rec.flush_blocking().unwrap();
    let msgs = storage.take();
    let bp = blueprint_paths(&msgs);
    let c = contents(msgs);
    let rows = |path: &str, archetype: &str| {
        let e = c.get(path).unwrap_or_else(|| {
            panic!(
                "{path} missing; the overview has {:?}",
                c.keys()
                    .filter(|k| k.starts_with("/overview"))
                    .collect::<Vec<_>>()
            )
        });
        assert!(e.0.iter().any(|a| a == archetype), "{path}: {:?}", e.0);
        e.1
    };
    // Every model scored on held-out data: its measured and simulated output on each held-out
    // maneuver, at the report's 10 Hz.
    let o = Overview::of(Some(&run.models), Some(&run.tuned));
    let names: Vec<&str> = o.models.iter().map(|p| p.model.as_str()).collect();
    for m in [
        "surge",
        "pitch",
        "yaw",
        "heave",
        "propeller1",
        "rudder",
        "heading_linear",
    ] {
        assert!(names.contains(&m), "{m} not in the overview: {names:?}");
    }
    for p in &o.models {
        for (j, piece) in p.pieces.iter().enumerate() {
            let path = format!("/overview/models/{}/heldout_{j}", p.model);
            // Shown at 10 Hz at most: every k-th sample.
            let dt = piece.t_s[1] - piece.t_s[0];
            let every = (0.1 / dt).round().max(1.0) as usize;
            let shown = piece.t_s.len().div_ceil(every);
            assert_eq!(rows(&path, "Scalars"), shown + 2, "{path}");
            rows(&path, "SeriesLines");
        }
    }
    // Every loop's step on the design's reference, the model and the truth (a simulated log).
    for lp in ["speed", "pitch", "depth", "heading"] {
        for who in ["reference", "model", "truth"] {
            let p = format!("/overview/steps/{lp}/{who}");
            assert!(rows(&p, "Scalars") >= 1200, "{p}");
        }
    }
    rows("/overview/gains", "TextDocument");
    rows("/overview/refusals", "TextDocument");
    // Each plot's time axis is set: the overview's models and steps, the signals (5 plots), the
    // models tab (one per model with traces) and the steps tab.
    let axes = bp.iter().filter(|p| p.ends_with("/TimeAxis")).count();
    let ranges = bp
        .iter()
        .filter(|p| p.ends_with("/VisibleTimeRanges"))
        .count();
    let with_traces = run
        .models
        .models
        .iter()
        .filter(|m| !m.traces.is_empty())
        .count();
    let wanted = o.models.len() + o.loops.len() + 5 + with_traces + 4;
    assert_eq!((axes, ranges), (wanted, wanted), "{bp:#?}");
}

/// Whether `text` is well-formed XML as far as elements go: every start tag closed, in order
/// (comments, the declaration and self-closing tags aside). Returns the root element's name.
fn well_formed(text: &str) -> Result<String, String> {
    let mut stack: Vec<String> = Vec::new();
    let mut root = None;
    let mut rest = text;
    while let Some(i) = rest.find('<') {
        rest = &rest[i + 1..];
        let end = rest.find('>').ok_or("a tag is not closed")?;
        let tag = &rest[..end];
        rest = &rest[end + 1..];
        if tag.starts_with('?') || tag.starts_with('!') {
            continue;
        }
        let name = |t: &str| t.split_whitespace().next().unwrap_or("").to_string();
        if let Some(closing) = tag.strip_prefix('/') {
            let open = stack.pop().ok_or(format!("</{closing}> closes nothing"))?;
            if open != name(closing) {
                return Err(format!("<{open}> closed by </{closing}>"));
            }
        } else if !tag.ends_with('/') {
            root.get_or_insert_with(|| name(tag));
            stack.push(name(tag));
        } else {
            root.get_or_insert_with(|| name(tag));
        }
    }
    if !stack.is_empty() {
        return Err(format!("unclosed: {stack:?}"));
    }
    root.ok_or("no element".into())
}

#[test]
fn fit_writes_the_overview_as_a_picture_naming_every_model_and_loop() {
    let dir = tmp("summary-svg");
    let out = dir.join("run.fit");
    let (ok, stdout, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{err}");
    let svg = out.join("summary.svg");
    assert!(
        stdout.contains(&format!("overview picture: {}", svg.display())),
        "{stdout}"
    );
    let text = std::fs::read_to_string(&svg).unwrap();
    assert_eq!(well_formed(&text), Ok("svg".to_string()));
    let size = text.len();
    println!("summary.svg: {:.0} kB", size as f64 / 1e3);
    assert!(size < 1_000_000, "{size} bytes");
    let models: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("models.json")).unwrap()).unwrap();
    // Every model with a held-out Fit has its panel, titled with the Fit.
    for m in models["models"].as_array().unwrap() {
        let name = m["model"].as_str().unwrap();
        let scored = m["results"]
            .as_array()
            .unwrap()
            .iter()
            .any(|r| r["fit"]["heldout_mean"].is_number());
        if scored {
            assert!(
                text.contains(&format!("{name}: held-out Fit ")),
                "no panel for {name}"
            );
        }
    }
    for lp in ["speed", "pitch", "depth", "heading"] {
        assert!(text.contains(&format!("{lp} loop: reference step")), "{lp}");
        assert!(
            text.contains(&format!("{lp} change [")),
            "{lp}: no unit on its axis"
        );
    }
    for needle in [
        "time [s from the log&apos;s start]",
        "time [s from the step]",
        "on the truth",
        "Gains (parallel PID) and margins",
        "Refused, with why",
        "GM dB",
    ] {
        assert!(
            text.contains(needle) || text.contains(&needle.replace("&apos;", "'")),
            "{needle}"
        );
    }
}
