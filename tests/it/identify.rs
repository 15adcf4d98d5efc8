//! Identification end to end: segment and estimate through the binary on real files, the
//! accuracy targets on the shipped log, IV against LS, and bad input.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use lolo_id::base::ManeuverKind;
use lolo_id::ident::estimate::{estimate, EstimateOptions};
use lolo_id::ident::load::{load, LoadOptions};
use lolo_id::ident::models::{Estimator, Models};
use lolo_id::ident::segment::{detect, from_annotations};
use lolo_id::log::cdr::CdrWriter;
use lolo_id::pipeline::{estimate_models, Input};
use lolo_id::record::{record, RecordOptions};

use crate::common::{rewrite, run, shared_data, shipped_log, tmp, Edit};

fn models_of(path: &Path) -> Models {
    let input = Input {
        logs: vec![path.to_path_buf()],
        ..Input::default()
    };
    estimate_models(&input, None).unwrap().2
}

fn chosen_value(m: &Models, model: &str, name: &str) -> f64 {
    m.get(model)
        .and_then(|me| me.chosen_result())
        .and_then(|r| r.value(name))
        .unwrap_or(f64::NAN)
}

fn heldout(m: &Models, model: &str) -> f64 {
    m.get(model)
        .and_then(|me| me.chosen_result())
        .and_then(|r| r.fit.heldout_mean)
        .unwrap_or(f64::NAN)
}

fn record_to(dir: &Path, name: &str, noise: &str) -> PathBuf {
    let out = dir.join(name);
    let opts = RecordOptions {
        output: out.clone(),
        noise: noise.into(),
        force: true,
        ..RecordOptions::default()
    };
    record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    out
}

#[test]
fn accuracy_targets_on_the_shipped_log() {
    let m = models_of(&shipped_log());
    let (u, theta, r) = (
        heldout(&m, "surge"),
        heldout(&m, "pitch"),
        heldout(&m, "yaw"),
    );
    println!("held-out Fit: surge (u) {u:.1} %, pitch (θ) {theta:.1} %, yaw (r) {r:.1} %");
    assert!(u >= 90.0, "surge held-out Fit {u}");
    assert!(theta >= 85.0, "pitch held-out Fit {theta}");
    assert!(r >= 85.0, "yaw-rate held-out Fit {r}");
    // Actuator time constants within 10 % of the truth the log carries.
    for (model, name) in [
        ("propeller1", "tau"),
        ("propeller2", "tau"),
        ("rudder", "tau"),
        ("elevator", "tau"),
    ] {
        let r = m.get(model).and_then(|me| me.chosen_result()).unwrap();
        let p = r.param(name).unwrap();
        let truth = p.truth.expect("the simulator's log carries its parameters");
        let err = (p.value - truth).abs() / truth;
        println!(
            "{model} {name} = {:.4} s (truth {truth:.4} s, {:.1} %)",
            p.value,
            100.0 * err
        );
        assert!(err <= 0.10, "{model} {name}: {} vs truth {truth}", p.value);
    }
    // The servo rate limit is found.
    let lim = m
        .get("elevator")
        .and_then(|me| me.chosen_result())
        .and_then(|r| r.param("rate_limit"))
        .unwrap();
    assert!(
        (lim.value - 30f64.to_radians()).abs() < 0.05 * 30f64.to_radians(),
        "{}",
        lim.value
    );
    // Linearised pitch model against the truth's linearisation, within 10 %.
    let k = chosen_value(&m, "pitch_linear", "K");
    let truth = m
        .get("pitch_linear")
        .unwrap()
        .chosen_result()
        .unwrap()
        .param("K")
        .unwrap()
        .truth
        .unwrap();
    assert!(((k - truth) / truth).abs() < 0.10, "pitch K {k} vs {truth}");
}

#[test]
fn iv_beats_ls_when_the_regressors_are_noisy_and_agrees_without_noise() {
    let dir = tmp("ivls");
    let noise = dir.join("noisy.toml");
    // Strong noise on the propeller feedback, which is the regressor of the propeller model:
    // LS suffers from errors in variables, IV with simulated-output instruments does not.
    std::fs::write(
        &noise,
        "odom_rate_hz = 50.0\nactuator_feedback_rate_hz = 20.0\nposition_sigma_m = 0.05\ndepth_sigma_m = 0.01\n\
         attitude_sigma_deg = 0.1\nvelocity_sigma_m_s = 0.01\nrate_sigma_deg_s = 0.1\nrpm_sigma = 40.0\nfin_sigma_deg = 0.05\n",
    )
    .unwrap();
    let noisy = models_of(&record_to(&dir, "noisy.mcap", noise.to_str().unwrap()));
    for model in ["propeller1", "propeller2"] {
        let me = noisy.get(model).unwrap();
        let tau = |e| me.result(e).unwrap().value("tau").unwrap();
        let (ls, iv) = (tau(Estimator::LS), tau(Estimator::IV));
        println!(
            "{model} τ with σ = 40 RPM feedback noise: LS {ls:.3} s, IV {iv:.3} s, truth 0.5 s"
        );
        assert!(
            (iv - 0.5).abs() < (ls - 0.5).abs(),
            "IV {iv} not closer than LS {ls}"
        );
        assert!((iv - 0.5).abs() < 0.1 * 0.5, "IV {iv}");
    }

    // Without noise, LS and IV agree where the structure is the truth's (first-order propeller)
    // or close to it (surge, pitch, heave): within one standard error. Yaw and the rate-limited
    // fin servos are left out: their structures miss truth terms (sway coupling, rate limits),
    // and LS and IV settle at different compromises.
    let clean = models_of(&record_to(&dir, "clean.mcap", "none"));
    let mut worst: f64 = 0.0;
    for model in ["propeller1", "propeller2", "surge", "pitch", "heave"] {
        let me = clean.get(model).unwrap();
        let (ls, iv) = (
            me.result(Estimator::LS).unwrap(),
            me.result(Estimator::IV).unwrap(),
        );
        for (a, b) in ls.params.iter().zip(&iv.params) {
            let sigma = a.std_err.max(b.std_err);
            let ratio = (a.value - b.value).abs() / sigma;
            worst = worst.max(ratio);
            assert!(
                ratio <= 1.0,
                "{model} {}: LS {} IV {} σ {sigma}",
                a.name,
                a.value,
                b.value
            );
        }
    }
    println!("noise-free log: |LS − IV| at most {worst:.2} σ");
}

#[test]
fn detection_without_annotations_finds_the_same_maneuvers() {
    let mut ds = load(&[shipped_log()], &LoadOptions::default()).unwrap();
    let annotated: Vec<_> = from_annotations(&ds)
        .into_iter()
        .filter(|s| s.kind != ManeuverKind::Hold)
        .collect();
    ds.annotations.clear();
    let detected = detect(&ds).unwrap();
    assert_eq!(detected.len(), annotated.len(), "{detected:#?}");
    // Each detected maneuver lies inside its annotated one (± 5 s) and covers most of it: the
    // detector trims to the first and last excitation step, and an RTS may by chance hold a
    // level near the held value for a while at either end.
    let mut worst_cover: f64 = 1.0;
    let (mut worst_start, mut worst_end) = (0.0f64, 0.0f64);
    for (a, d) in annotated.iter().zip(&detected) {
        assert_eq!(a.kind, d.kind);
        assert!(
            d.start_s >= a.start_s - 5.0 && d.end_s <= a.end_s + 5.0,
            "{a:?}\n{d:?}"
        );
        let overlap = (a.end_s.min(d.end_s) - a.start_s.max(d.start_s)).max(0.0);
        worst_cover = worst_cover.min(overlap / a.duration_s());
        worst_start = worst_start.max((a.start_s - d.start_s).abs());
        worst_end = worst_end.max((a.end_s - d.end_s).abs());
    }
    println!(
        "detected maneuvers: starts within {worst_start:.2} s, ends within {worst_end:.2} s of the annotations; \
         each covers at least {:.0} % of its annotated maneuver",
        100.0 * worst_cover
    );
    assert!(worst_cover >= 0.7, "{worst_cover}");
    // And the models from detected segments are as good.
    let segs = lolo_id::ident::Segments {
        source: ds.source.clone(),
        segments: detected,
    };
    let m = estimate(&ds, &segs, "", &EstimateOptions::default());
    assert!(
        heldout(&m, "surge") >= 90.0 && heldout(&m, "pitch") >= 85.0 && heldout(&m, "yaw") >= 85.0
    );
}

#[test]
fn segment_and_estimate_through_the_binary() {
    let dir = tmp("cli");
    let segs = dir.join("segs.json");
    let (ok, out, err) = run(&[
        "segment",
        shipped_log().to_str().unwrap(),
        "-o",
        segs.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    for k in ["speed", "pitch", "yaw", "differential"] {
        assert!(out.contains(k), "{out}");
    }
    // Edit the segments by hand: drop the differential maneuvers; estimate uses what is left.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&segs).unwrap()).unwrap();
    v["segments"]
        .as_array_mut()
        .unwrap()
        .retain(|s| s["kind"] != "differential");
    std::fs::write(&segs, serde_json::to_string(&v).unwrap()).unwrap();
    let models = dir.join("m.json");
    let (ok, out, err) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "--segments",
        segs.to_str().unwrap(),
        "-o",
        models.to_str().unwrap(),
    ]);
    assert!(ok, "{err}\n{out}");
    assert!(out.contains("surge") && out.contains("held-out"), "{out}");
    let m: Models = serde_json::from_str(&std::fs::read_to_string(&models).unwrap()).unwrap();
    assert!(!m.get("yaw").unwrap().segments.is_empty());
    let csv = std::fs::read_to_string(dir.join("m.csv")).unwrap();
    assert!(
        csv.lines().count() > 50 && csv.starts_with("model,estimator"),
        "{csv}"
    );
    // A log without annotations: segments are detected and marked so.
    let bare = dir.join("bare.mcap");
    rewrite(&shipped_log(), &bare, |t, _, _| {
        if t == "/lolo_id/maneuver" {
            Edit::Drop
        } else {
            Edit::Keep
        }
    });
    let (ok, out, err) = run(&[
        "segment",
        bare.to_str().unwrap(),
        "-o",
        dir.join("s2.json").to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("[detected]"), "{out}");
}

fn expect_error(args: &[&str], needles: &[&str]) {
    let (ok, out, err) = run(args);
    assert!(!ok, "should fail: {args:?}\n{out}");
    assert!(!err.contains("panicked"), "{err}");
    for n in needles {
        assert!(err.contains(n), "`{n}` not in: {err}");
    }
}

#[test]
fn bad_logs_get_clear_errors() {
    let dir = tmp("badlogs");
    let o = dir.join("m.json");
    let o = o.to_str().unwrap();
    expect_error(
        &["estimate", "/nonexistent/x.mcap", "-o", o],
        &["/nonexistent/x.mcap"],
    );
    let empty = dir.join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    expect_error(
        &["estimate", empty.to_str().unwrap(), "-o", o],
        &["empty.mcap"],
    );
    let text = dir.join("notes.mcap");
    std::fs::write(&text, "these are my notes, not a log\n").unwrap();
    expect_error(
        &["estimate", text.to_str().unwrap(), "-o", o],
        &["notes.mcap"],
    );
    if let Some(shared) = shared_data() {
        // No vehicle signal at all.
        expect_error(
            &[
                "estimate",
                shared.join("talker.mcap").to_str().unwrap(),
                "-o",
                o,
            ],
            &["talker.mcap", "--map"],
        );
    }
    assert!(!Path::new(o).exists(), "a failed run left an output");
}

#[test]
fn a_model_whose_signal_is_missing_is_refused_and_the_others_still_come() {
    let dir = tmp("missing");
    let map = dir.join("map.toml");
    // The LoLo map without the pitch rate.
    let text = lolo_id::log::topicmap::LOLO_MAP_TOML
        .lines()
        .filter(|l| !l.starts_with("q = "))
        .collect::<Vec<_>>()
        .join("\n");
    std::fs::write(&map, text).unwrap();
    let (ok, out, err) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "-o",
        dir.join("m.json").to_str().unwrap(),
    ]);
    assert!(!ok, "exit code says not every model was estimated");
    assert!(
        out.contains("pitch") && out.contains("the log has no `q` signal"),
        "{out}"
    );
    assert!(err.contains("warning"), "{err}");
    let m: Models =
        serde_json::from_str(&std::fs::read_to_string(dir.join("m.json")).unwrap()).unwrap();
    assert!(m.get("surge").unwrap().chosen.is_some());
}

#[test]
fn duplicates_disorder_gaps_and_nan_are_reported_not_bridged() {
    let dir = tmp("dirty");
    let dirty = dir.join("dirty.mcap");
    let t0 = 1_767_225_600_000_000_000u64;
    let nan = {
        let mut w = CdrWriter::new();
        w.f64(f64::NAN);
        w.into_bytes()
    };
    let mut k = 0u64;
    rewrite(&shipped_log(), &dirty, |topic, t, _| {
        k += 1;
        let s = (t - t0) as f64 * 1e-9;
        match topic {
            // A 5 s dropout of the odometry in the middle of the pitch maneuver.
            "/lolo/dr/odom" if (400.0..405.0).contains(&s) => Edit::Drop,
            "/lolo/dr/depth" if k % 500 == 0 => Edit::Payload(nan.clone()),
            "/lolo/core/thruster1_cmd" if k % 300 == 0 => Edit::Duplicate,
            "/lolo/dr/pitch" if k % 700 == 0 => Edit::Time(t - 120_000_000),
            _ => Edit::Keep,
        }
    });
    let ds = load(&[dirty], &LoadOptions::default()).unwrap();
    let said = |topic: &str, what: &str| {
        ds.issues
            .iter()
            .any(|i| i.topic == topic && i.what.contains(what))
    };
    assert!(said("/lolo/dr/odom", "gap of 5."), "{:#?}", ds.issues);
    assert!(said("/lolo/dr/depth", "NaN"), "{:#?}", ds.issues);
    assert!(
        said("/lolo/core/thruster1_cmd", "duplicated"),
        "{:#?}",
        ds.issues
    );
    assert!(
        said("/lolo/dr/pitch", "out of log-time order"),
        "{:#?}",
        ds.issues
    );
    // The gap is not bridged: the odometry signals are NaN there and the pitch maneuver splits.
    let u = ds.get(lolo_id::ident::Signal::U).unwrap();
    assert!(u[ds.index(402.5)].is_nan());
    let segs = lolo_id::ident::segment::segment(&ds).unwrap();
    let pitch: Vec<_> = segs
        .segments
        .iter()
        .filter(|s| s.kind == ManeuverKind::Pitch)
        .collect();
    assert_eq!(pitch.len(), 2, "{pitch:#?}");
}

#[test]
fn too_little_excitation_names_the_maneuver_and_the_fix() {
    let dir = tmp("weak");
    let plan = dir.join("weak.toml");
    let text = include_str!("../../src/sim/plans/quick.toml")
        .replace("lo = -12.0, hi = 12.0", "lo = -0.3, hi = 0.3");
    std::fs::write(&plan, text).unwrap();
    let log = dir.join("weak.mcap");
    let (ok, _, err) = run(&[
        "record",
        "--plan",
        plan.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (ok, out, _) = run(&[
        "estimate",
        log.to_str().unwrap(),
        "-o",
        dir.join("m.json").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        out.contains("pitch maneuver 2")
            && out.contains("elevator barely varies")
            && out.contains("larger RTS amplitude"),
        "{out}"
    );
}

/// The linear loop models' order is chosen from the data (first or second order, by held-out
/// Fit and the parsimony rule), reported in models.json (candidates, the note) and on the fit
/// summary's `orders:` line. On the shipped log: speed from the propeller command takes its
/// second order (the propeller's lag inside, 1.5 points better); heading stays first order
/// (Nomoto's second order is no better).
#[test]
fn the_linear_models_order_is_chosen_from_the_data_and_reported() {
    let dir = tmp("orders");
    let (ok, stdout, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{err}");
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("models.json")).unwrap()).unwrap();
    let line = stdout
        .lines()
        .find(|l| l.starts_with("orders: "))
        .unwrap_or_else(|| panic!("{stdout}"));
    for (model, kept) in [("speed_linear", "second"), ("heading_linear", "first")] {
        let me = m["models"]
            .as_array()
            .unwrap()
            .iter()
            .find(|me| me["model"] == model)
            .unwrap();
        let c = me["candidates"].as_array().unwrap();
        assert_eq!(c.len(), 2, "{model}: {c:?}");
        let chosen: Vec<_> = c.iter().filter(|c| c["chosen"] == true).collect();
        assert_eq!(chosen.len(), 1, "{model}: {c:?}");
        let label = chosen[0]["label"].as_str().unwrap();
        assert!(label.starts_with(kept), "{model}: {label}");
        assert!(
            c.iter().all(|c| c["heldout_fit"].as_f64().is_some()),
            "{model}: {c:?}"
        );
        let short = if kept == "first" { "1st" } else { "2nd" };
        assert!(
            line.contains(&format!("{model} {short} order")),
            "{model}: {line}"
        );
        let notes = me["notes"].as_array().unwrap();
        assert!(
            notes
                .iter()
                .any(|n| n.as_str().unwrap().starts_with("order from the data: ")),
            "{model}: {notes:?}"
        );
    }
    // The second-order speed model carries its poles and zero, and its first-order
    // equivalent `tau` = T1 + T2 − T3 that the design takes.
    let speed = m["models"]
        .as_array()
        .unwrap()
        .iter()
        .find(|me| me["model"] == "speed_linear")
        .unwrap();
    let r = speed["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["estimator"] == speed["chosen"])
        .unwrap();
    let v = |n: &str| {
        r["derived"]
            .as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == n)
            .and_then(|p| p["value"].as_f64())
            .unwrap_or_else(|| panic!("{n} in {r}"))
    };
    assert!((v("tau") - (v("T1") + v("T2") - v("T3"))).abs() < 1e-9);
    assert!(v("T1") >= v("T2") && v("T2") > 0.0);
}
