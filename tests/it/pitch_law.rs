//! Pitch by feedback linearisation, through the binary: a linear pitch model that fails its gate
//! beside a pitch model that passes it gets the pitch law (docs/method.md §5.9), the depth loop
//! cascades over the loop the law closes, and both fly on the truth as designed; a loop whose
//! models both fail says that nothing was designed.

use crate::common::{run, shipped_log, tmp};
use lolo_id::base::Loop;
use lolo_id::control::laws::Law;
use lolo_id::control::GainSet;

/// The shipped log's held-out Fits: pitch_linear 95.0 %, pitch 97.8 %, speed_linear 91.8 %,
/// surge 97.5 %, heading_linear 87.8 %, yaw 94.8 %. A gate at 96 % fails every linear model
/// and the yaw model, and passes the pitch and surge models.
#[test]
fn a_failed_linear_pitch_model_takes_the_pitch_law_and_depth_cascades_over_it() {
    let dir = tmp("pitch-law");
    let models = dir.join("models.json");
    let (ok, _, err) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "-o",
        models.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, "[gates]\nmin_heldout_fit = 96\n").unwrap();
    let out = dir.join("g");
    let (_, stdout, err) = run(&[
        "tune",
        models.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(
        stdout.contains("pitch: PID by feedback linearisation"),
        "{stdout}\n{err}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("gains.json")).unwrap()).unwrap();
    let lp = |name: &str| {
        json["loops"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["name"] == name)
            .unwrap()
            .clone()
    };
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
