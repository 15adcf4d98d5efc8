//! The adaptive controller's safeguards on the vehicle (docs/guide/adaptive.md): the signals
//! of a one-propeller vehicle, the spec the redesigns follow (`record --spec`), and rows that
//! follow the plan's control rate.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use lolo_id::adaptive::{Decision, Outcome};
use lolo_id::base::Loop;
use lolo_id::control::GainSet;
use lolo_id::ident::models::Models;
use lolo_id::log::cdr::decode;
use lolo_id::log::msgdef::Schema;
use lolo_id::log::reader::McapLog;
use lolo_id::record::{record, RecordOptions, RecordSummary};
use lolo_id::sim::Plan;
use lolo_id::tune::spec::Spec;

use crate::adaptive::{autotune_models, nominal_models, of_loop};
use crate::common::{run, tmp};

/// The offline speed plant of a models file as the adapter starts from it (the default spec's
/// design): K per RPM, T s, and its operating point u0 m/s, n0 RPM.
fn offline_speed(models: &Path) -> [f64; 4] {
    let m: Models = serde_json::from_slice(&std::fs::read(models).unwrap()).unwrap();
    let tuned = lolo_id::tune::tune(&m, &Spec::default(), &GainSet::nominal());
    let p = tuned.plants.speed.as_ref().expect("an offline speed plant");
    [p.k, p.t_s, p.u0, p.n0_rpm]
}

/// The transect plan held at the propeller speed `rpm` from `speed_m_s`, for `duration_s`.
fn transect_held_at(path: &Path, rpm: f64, speed_m_s: f64, duration_s: f64) -> PathBuf {
    let mut plan = Plan::resolve("transect").unwrap();
    plan.initial.rpm = rpm;
    plan.initial.speed_m_s = speed_m_s;
    for m in &mut plan.maneuvers {
        m.rpm = Some(rpm);
        m.duration_s = duration_s;
    }
    std::fs::write(path, plan.to_toml()).unwrap();
    path.to_path_buf()
}

/// A one-propeller vehicle, unchanged, flown adaptively over its own offline models at their
/// operating point (20 minutes of transect at the offline speed plant's n0, with the dither):
/// the adapter's speed input is the one propeller's speed, as the offline models take it, so
/// every applied update's speed-plant estimate is within 10 % of the offline K and T. (Given
/// the mean of n1 and a thruster 2 that does not exist, it saw half the propeller speed: K
/// twice the offline one, held at the +50 % bound.)
#[test]
fn a_one_propeller_vehicle_adapts_its_speed_loop_on_the_offline_models_signals() {
    let dir = tmp("safeguards-one-propeller");
    let models = autotune_models(&dir, "one-propeller");
    let [k0, t0, u0, n0] = offline_speed(&models);
    let plan = transect_held_at(&dir.join("at-n0.toml"), n0.round(), u0, 1200.0);
    let opts = RecordOptions {
        output: dir.join("adaptive.mcap"),
        scenario: "one-propeller".into(),
        plan: plan.to_str().unwrap().into(),
        dither: true,
        force: true,
        adaptive: Some(models),
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let applied: Vec<&Decision> = of_loop(&s, "speed")
        .into_iter()
        .filter(|d| d.outcome == Outcome::Applied)
        .collect();
    assert!(
        applied.len() >= 10,
        "{} speed updates: {:?}",
        applied.len(),
        lolo_id::adaptive::summary(&s.run.decisions)
    );
    println!("offline at u0 {u0:.3} m/s, n0 {n0:.0} RPM: K {k0:.3e}, T {t0:.2} s");
    for d in &applied {
        let (k, t) = (d.parameters[0], d.parameters[1]);
        println!("t {:.0} s: K {k:.3e}, T {t:.2} s", d.t_s);
    }
    // The adapter fits the first-order K/(1 + sT); where the data chose the second-order speed
    // model offline, T0 is its first-order equivalent T1 + T2 − T3, which a first-order fit over
    // the first minutes of data (the transect's settling from the initial state) need not meet:
    // measured 1.84 s and 1.90 s against 1.98 s at 45 s and 90 s, 1.96–2.06 s from 135 s on.
    // K, the gain the half propeller speed doubled, is held on every update.
    for d in &applied {
        let (k, t) = (d.parameters[0], d.parameters[1]);
        assert!((k / k0 - 1.0).abs() < 0.1, "K {k:e} vs {k0:e}: {d:?}");
        if d.t_s >= 120.0 {
            assert!((t / t0 - 1.0).abs() < 0.1, "T {t} vs {t0}: {d:?}");
        }
    }
}

/// The decisions of an adaptive log, decoded from /lolo_id/adaptive with the schema it holds.
fn decisions_in(log: &Path) -> Vec<serde_json::Value> {
    let data = std::fs::read(log).unwrap();
    let summary = mcap::Summary::read(&data).unwrap().unwrap();
    let ch = summary
        .channels
        .values()
        .find(|c| c.topic == "/lolo_id/adaptive")
        .expect("the /lolo_id/adaptive channel");
    let schema = ch.schema.as_ref().unwrap();
    let parsed = Schema::parse(&schema.name, std::str::from_utf8(&schema.data).unwrap()).unwrap();
    mcap::MessageStream::new(&data)
        .unwrap()
        .map(|m| m.unwrap())
        .filter(|m| m.channel.topic == "/lolo_id/adaptive")
        .map(|m| decode(&parsed, &m.data).unwrap().to_json())
        .collect()
}

/// `record --adaptive MODELS --spec FILE` through the binary: the redesigns follow the spec
/// that file gives (here a speed loop at ω = 0.3 rad/s instead of the default's "auto", 0.5 on
/// these models): every speed redesign says so and its gains end lower (kp = (2ζωT − 1)/K
/// falls with ω); the summary and the log's `adaptive` metadata name the file. Without the
/// option the adapter redesigns to the default spec and says that.
#[test]
fn record_adaptive_redesigns_to_the_spec_it_is_given() {
    let dir = tmp("safeguards-spec");
    let spec = dir.join("slow-speed.toml");
    std::fs::write(&spec, "[speed]\nomega = 0.3\n").unwrap();
    let models = nominal_models();
    let fly = |name: &str, extra: &[&str]| {
        let log = dir.join(format!("{name}.mcap"));
        let mut args = vec![
            "record",
            "--adaptive",
            models.to_str().unwrap(),
            "--dither",
            "-o",
            log.to_str().unwrap(),
            "--force",
        ];
        args.extend_from_slice(extra);
        let (ok, out, err) = run(&args);
        assert!(ok, "{err}");
        (log, out)
    };
    let (log, out) = fly("spec", &["--spec", spec.to_str().unwrap()]);
    assert!(
        out.contains(&format!("redesigning to {}", spec.display())),
        "{out}"
    );
    let meta: std::collections::BTreeMap<_, _> = McapLog::open(&log)
        .unwrap()
        .metadata()
        .unwrap()
        .into_iter()
        .collect();
    let adaptive = meta.get("adaptive").expect("the adaptive metadata record");
    assert_eq!(adaptive["spec"], spec.display().to_string());
    assert_eq!(adaptive["models"], models.display().to_string());
    let written = Spec::from_toml(&adaptive["spec_toml"], "the log's spec").unwrap();
    assert_eq!(written.speed.omega.value(), Some(0.3));
    let (default_log, default_out) = fly("default", &[]);
    assert!(
        default_out.contains("redesigning to the default spec"),
        "{default_out}"
    );
    let speed = |log: &Path| -> Vec<serde_json::Value> {
        decisions_in(log)
            .into_iter()
            .filter(|d| d["loop_name"] == "speed" && d["outcome_name"] == "applied")
            .collect()
    };
    let (slow, fast) = (speed(&log), speed(&default_log));
    assert!(!slow.is_empty() && !fast.is_empty(), "{out}\n{default_out}");
    for d in &slow {
        let why = d["reason"].as_str().unwrap();
        assert!(why.contains("ω = 0.300 rad/s"), "{why}");
    }
    for d in &fast {
        let why = d["reason"].as_str().unwrap();
        assert!(!why.contains("ω = 0.300 rad/s"), "{why}");
    }
    let kp = |v: &[serde_json::Value]| v.last().unwrap()["kp"].as_f64().unwrap();
    println!(
        "speed kp at the end: {} at ω 0.3, {} at the default",
        kp(&slow),
        kp(&fast)
    );
    assert!(
        kp(&slow) < 0.8 * kp(&fast),
        "kp {} at ω 0.3 vs {} at the default",
        kp(&slow),
        kp(&fast)
    );
}

/// The transect plan flown at `rate_hz` (its control rate; the rest as shipped).
fn transect_at(dir: &Path, rate_hz: f64) -> PathBuf {
    let mut plan = Plan::resolve("transect").unwrap();
    plan.control_rate_hz = rate_hz;
    let path = dir.join(format!("transect-{rate_hz}hz.toml"));
    std::fs::write(&path, plan.to_toml()).unwrap();
    path
}

/// The hour of transect with the dither on at `rate_hz`, flown adaptively on the nominal
/// vehicle over its offline models.
fn dithered_transect_at(rate_hz: f64) -> RecordSummary {
    let dir = tmp(&format!("safeguards-rate-{rate_hz}"));
    let opts = RecordOptions {
        output: dir.join("transect.mcap"),
        plan: transect_at(&dir, rate_hz).to_str().unwrap().into(),
        dither: true,
        force: true,
        adaptive: Some(nominal_models()),
        ..RecordOptions::default()
    };
    record(&opts, &AtomicBool::new(false), |_| {}).unwrap()
}

/// A loop's last estimate (the continuous parameters of its last decision that has them).
fn last_estimate(s: &RecordSummary, lp: Loop) -> Vec<f64> {
    s.run
        .decisions
        .iter()
        .rev()
        .find(|d| d.loop_name == lp && !d.parameters.is_empty())
        .map(|d| d.parameters.clone())
        .unwrap_or_else(|| panic!("no {lp} estimate: {:?}", s.run.decisions.last()))
}

/// The rows follow the plan's control rate: at 10 Hz and 50 Hz the adapter makes 5 Hz rows of
/// 2 and 10 samples, so its estimates at the end of the hour (speed K, T; heading K, T) agree
/// with those at 20 Hz within 5 % (measured: 3 % at most, heading T; the closed loop itself
/// differs a little with the controllers' rate). With 4 samples a row at any rate, 10 Hz rows would be 0.4 s long read
/// as 0.2 s: time constants half the truth.
#[test]
fn the_estimates_follow_the_plan_control_rate() {
    let at20 = dithered_transect_at(20.0);
    for rate_hz in [10.0, 50.0] {
        let other = dithered_transect_at(rate_hz);
        for lp in [Loop::Speed, Loop::Heading] {
            let (a, b) = (last_estimate(&at20, lp), last_estimate(&other, lp));
            println!("{lp}: 20 Hz {a:?}, {rate_hz} Hz {b:?}");
            for (x, y) in a.iter().zip(&b) {
                assert!(
                    (y / x - 1.0).abs() < 0.05,
                    "{lp} at {rate_hz} Hz: {b:?} vs {a:?} at 20 Hz"
                );
            }
        }
    }
}
