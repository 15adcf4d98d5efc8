//! Loops designed by feedback linearisation (docs/method.md §5.9), through the binary: a linear
//! pitch model that fails its gate beside a pitch model that passes it gets the pitch law, the
//! depth loop cascades over the loop the law closes, and both fly on the truth as designed; a
//! loop whose models both fail says that nothing was designed; a vehicle with one propeller
//! gets the speed law with its propeller's own thrust coefficient.

use std::path::{Path, PathBuf};

use crate::common::{gains_json, json_loop, run, shipped_log, tmp};
use lolo_id::base::Loop;
use lolo_id::control::laws::Law;
use lolo_id::control::GainSet;

/// The shipped log's held-out Fits: pitch_linear 95.0 %, pitch 97.8 %, speed_linear 91.8 %,
/// surge 97.5 %, heading_linear 87.8 %, yaw 94.8 %. A gate at 96 % fails every linear model
/// and the yaw model, and passes the pitch and surge models.
#[test]
fn a_failed_linear_pitch_model_takes_the_pitch_law_and_depth_cascades_over_it() {
    let dir = tmp("pitch-law");
    let (out, stdout, err) = tuned_with_gate(&dir, &shipped_log(), 96.0);
    assert!(
        stdout.contains("pitch: PID by feedback linearisation"),
        "{stdout}\n{err}"
    );
    let json = gains_json(&out);
    let lp = |name: &str| json_loop(&json, name).clone();
    let pitch = lp("pitch");
    assert_eq!(pitch["method"], "feedback_linearisation", "{pitch}");
    assert!(
        pitch["why"]
            .as_str()
            .unwrap()
            .contains("the linear pitch model is unusable: the model (pitch_linear"),
        "{}",
        pitch["why"]
    );
    for name in ["pitch", "depth"] {
        let l = lp(name);
        assert!(l["refused"].is_null(), "{name}: {}", l["refused"]);
        let truth = &l["on_truth"];
        let os = truth["metrics"]["overshoot_pct"].as_f64().unwrap();
        let nise = truth["normalised_ise"].as_f64().unwrap();
        assert!(
            os <= 5.0 && nise <= 0.05,
            "{name} on the truth: overshoot {os:.2} %, nISE {nise:.4}"
        );
    }
    let (g, missing) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert_eq!(
        missing,
        vec![Loop::Heading],
        "only the refused loop is absent"
    );
    assert_eq!(g.pitch.law, Law::FeedbackLinearised);
    // The depth loop over the law is scheduled (× u0/u) at the law's design speed.
    let s = g.schedule.expect("a gain schedule");
    assert!(
        (s.design_speed_m_s - law_u0(&json)).abs() < 1e-9 && stdout.contains("schedule on"),
        "{s:?}\n{stdout}"
    );
    let law = g
        .feedback_linearisation
        .pitch
        .expect("the pitch law's table");
    // The law's v-PID is the pole placement on θ̈ = v at the loop's ω (ζ = α = 1 by default).
    let w = pitch["omega"].as_f64().unwrap();
    assert!((law.kp - 3.0 * w * w).abs() < 1e-9 && (law.kd - 3.0 * w).abs() < 1e-9);
    let heading = lp("heading");
    assert!(
        heading["refused"]
            .as_str()
            .unwrap()
            .contains("structures: none designed: neither the linear model nor the nonlinear one passes its gate"),
        "{}",
        heading["refused"]
    );
}

/// One propeller stands for both in the surge model (`base::propellers`), so the speed law takes
/// its θ3 as it is. The one-propeller vehicle with `min_heldout_fit = 93` (speed_linear 91.9 %,
/// surge 97.6 %) gets speed by the law, and its step on the truth follows the design (nISE
/// 0.5914 with θ3 halved, as the law took it before; 0.0000 now).
#[test]
fn a_one_propeller_vehicle_flies_the_speed_law_as_designed() {
    let dir = tmp("one-propeller-law");
    let log = dir.join("op.mcap");
    let (ok, _, err) = run(&[
        "record",
        "--scenario",
        "one-propeller",
        "--plan",
        "autotune",
        "-o",
        log.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (out, stdout, err) = tuned_with_gate(&dir, &log, 93.0);
    let j = gains_json(&out);
    let speed = json_loop(&j, "speed");
    assert_eq!(speed["method"], "feedback_linearisation", "{stdout}\n{err}");
    let nise = speed["on_truth"]["normalised_ise"].as_f64().unwrap();
    let os = speed["on_truth"]["metrics"]["overshoot_pct"]
        .as_f64()
        .unwrap();
    assert!(
        nise <= 0.05 && os <= 5.0,
        "speed on the truth: nISE {nise:.4}, overshoot {os:.2} %"
    );
    // With the default gate the linear design flies and the law is written beside it: its θ3
    // is the surge model's.
    let (out, _, _) = tuned_with_gate(&dir, &log, 70.0);
    let (g, _) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert_eq!(g.speed.law, Law::Pid);
    let written = g
        .feedback_linearisation
        .speed
        .expect("the speed law written")
        .th3;
    let th3 = surge_th3(&dir.join("models.json"));
    assert!(
        (written - th3).abs() <= 1e-12 * th3.abs(),
        "written {written:e}, surge θ3 {th3:e}"
    );
}

/// θ3 of the surge model's chosen estimate in a models file.
fn surge_th3(models: &Path) -> f64 {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(models).unwrap()).unwrap();
    let find = |v: &serde_json::Value, key: &str, want: &serde_json::Value| {
        v.as_array()
            .unwrap()
            .iter()
            .find(|x| &x[key] == want)
            .unwrap()
            .clone()
    };
    let surge = find(&m["models"], "model", &"surge".into());
    let chosen = find(&surge["results"], "estimator", &surge["chosen"]);
    find(&chosen["params"], "name", &"th3".into())["value"]
        .as_f64()
        .unwrap()
}

/// `estimate` of `log` and `tune` with the held-out Fit gate at `gate` %: the gains folder,
/// tune's stdout and stderr.
fn tuned_with_gate(dir: &Path, log: &Path, gate: f64) -> (PathBuf, String, String) {
    let models = dir.join("models.json");
    let (ok, _, err) = run(&[
        "estimate",
        log.to_str().unwrap(),
        "-o",
        models.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, format!("[gates]\nmin_heldout_fit = {gate}\n")).unwrap();
    let out = dir.join("g");
    let (_, stdout, err) = run(&[
        "tune",
        models.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    (out, stdout, err)
}

/// The pitch law's design speed as gains.json's pitch loop gives it (its step's u0), m/s.
fn law_u0(json: &serde_json::Value) -> f64 {
    json_loop(json, "pitch")["step"]["u0"].as_f64().unwrap()
}
