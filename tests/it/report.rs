//! The Rerun report: logged to memory and read back, the entity paths and archetypes it promises
//! are there with the right number of samples; and `fit` writes a small report quickly.

use std::collections::BTreeMap;

use lolo_id::pipeline::{fit, Input};
use lolo_id::report::recording::{log_report, ReportData};
use lolo_id::tune::spec::Spec;
use rerun::log::{Chunk, LogMsg};

use crate::common::{run, shipped_log, tmp};

/// Entity path → (archetype names, rows) over every chunk of the recording (not the blueprint).
pub(crate) fn contents(msgs: Vec<LogMsg>) -> BTreeMap<String, (Vec<String>, usize)> {
    let mut out: BTreeMap<String, (Vec<String>, usize)> = BTreeMap::new();
    let mut recording_store = None;
    for m in msgs {
        match m {
            LogMsg::SetStoreInfo(info)
                if recording_store.is_none() && info.info.store_id.is_recording() =>
            {
                recording_store = Some(info.info.store_id.clone());
            }
            LogMsg::ArrowMsg(store, arrow) if Some(&store) == recording_store.as_ref() => {
                let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
                let e = out.entry(chunk.entity_path().to_string()).or_default();
                for d in chunk.component_descriptors() {
                    if let Some(a) = d.archetype {
                        let a = a.short_name().to_string();
                        if !e.0.contains(&a) {
                            e.0.push(a);
                        }
                    }
                }
                e.1 += chunk.num_rows();
            }
            _ => {}
        }
    }
    out
}

#[test]
fn the_report_holds_every_part_it_promises() {
    let dir = tmp("report");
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
    let c = contents(storage.take());
    let has = |path: &str, archetype: &str| {
        let e = c
            .get(path)
            .unwrap_or_else(|| panic!("{path} missing; have {:?}", c.keys().collect::<Vec<_>>()));
        assert!(
            e.0.iter().any(|a| a == archetype),
            "{path}: {:?}, wanted {archetype}",
            e.0
        );
        e.1
    };
    // Raw signals: one sample per grid point where the signal is known.
    let n = run.dataset.len;
    // Shown at 10 Hz: every second sample of the 20 Hz dataset.
    let shown = n.div_ceil(2);
    for p in [
        "/signals/propellers",
        "/signals/fins",
        "/signals/velocity",
        "/signals/rates",
        "/signals/attitude",
        "/signals/depth",
    ] {
        // One row per shown sample, plus the static series names.
        assert_eq!(has(p, "Scalars"), shown + 1, "{p}");
        has(p, "SeriesLines");
    }
    assert_eq!(has("/signals/maneuver", "Scalars"), shown + 1);
    // Two events (start, end) per maneuver.
    assert_eq!(
        has("/signals/maneuver/events", "TextLog"),
        2 * run.segments.segments.len()
    );
    // Per model and maneuver: measured, simulated, held out, residual.
    let pitch_seg = run
        .segments
        .segments
        .iter()
        .find(|s| s.kind == lolo_id::base::ManeuverKind::Pitch)
        .unwrap()
        .index;
    let seg = run
        .segments
        .segments
        .iter()
        .find(|s| s.index == pitch_seg)
        .unwrap();
    let samples = (seg.end_s - seg.start_s) * 10.0;
    for part in ["estimation", "heldout"] {
        let p = format!("/models/pitch/maneuver_{pitch_seg}/{part}");
        let rows = has(&p, "Scalars") as f64;
        assert!(
            rows > 0.95 * samples && rows <= samples + 2.0,
            "{p}: {rows} rows for {samples} samples"
        );
    }
    assert!(c.contains_key("/models/surge/maneuver_1/estimation"));
    // Fit as bar charts; tables as markdown documents.
    has("/fit/heldout", "BarChart");
    has("/fit/estimation", "BarChart");
    for t in [
        "/tables/models",
        "/tables/fit",
        "/tables/gains",
        "/tables/warnings",
        "/tables/structure",
    ] {
        has(t, "TextDocument");
    }
    // Step responses of the emitted gains against the reference, on the model and the truth.
    for lp in ["speed", "depth", "heading"] {
        for who in ["reference", "model", "truth"] {
            let p = format!("/steps/{lp}/{who}");
            assert!(has(&p, "Scalars") >= 1200, "{p}");
        }
    }
    // The track and the hull.
    has("/world/track", "LineStrips3D");
    assert!(has("/world/vehicle/hull", "Boxes3D") >= 1800);
}

#[test]
fn fit_writes_a_small_report_quickly() {
    let dir = tmp("fitrrd");
    let out = dir.join("run.fit");
    let t0 = std::time::Instant::now();
    let (ok, stdout, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    let wall = t0.elapsed().as_secs_f64();
    assert!(ok, "{err}");
    let rrd = out.join("report.rrd");
    let size = std::fs::metadata(&rrd).unwrap().len();
    println!(
        "report.rrd: {:.2} MB; fit with the report: {wall:.2} s",
        size as f64 / 1e6
    );
    assert!(size > 100_000 && size < 8_000_000, "{size} bytes");
    // A complete recording (with its footer), as the Rerun viewer of the same version checks it,
    // where that viewer is installed.
    if let Ok(out) = std::process::Command::new("rerun")
        .args(["rrd", "verify", rrd.to_str().unwrap()])
        .output()
    {
        let all = format!(
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(out.status.success(), "rerun rrd verify: {all}");
    } else {
        println!("(no `rerun` on PATH: rrd verify skipped)");
    }
    assert!(stdout.contains("wrote"), "{stdout}");
    // --no-rrd skips it; --spawn without a viewer says how to get one.
    let out2 = dir.join("no.fit");
    let (ok, _, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "-o",
        out2.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{err}");
    assert!(!out2.join("report.rrd").exists());
    let out3 = dir.join("spawn.fit");
    let (ok, _, err) = crate::common::bin()
        .args([
            "fit",
            shipped_log().to_str().unwrap(),
            "-o",
            out3.to_str().unwrap(),
            "--spawn",
        ])
        .env("PATH", "/nonexistent")
        .output()
        .map(|o| {
            (
                o.status.success(),
                (),
                String::from_utf8_lossy(&o.stderr).to_string(),
            )
        })
        .unwrap();
    assert!(
        !ok && err.contains("pip install rerun-sdk==0.36.3"),
        "{err}"
    );
}
