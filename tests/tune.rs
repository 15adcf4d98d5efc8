//! Tuning end to end: `fit` on the shipped log, `tune` on models files good and bad, specs that
//! ask for the impossible, staged changes, and `evaluate`.

use std::path::Path;

use lolo_id::control::GainSet;

mod common;
use common::{run, shipped_log, tmp};

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn fit_on_the_shipped_log_writes_everything_and_the_gains_fly() {
    let dir = tmp("fit");
    let out = dir.join("run.fit");
    let (ok, stdout, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}\n{stdout}");
    let lines = stdout.lines().count();
    assert!(lines <= 20, "the summary is {lines} lines:\n{stdout}");
    for l in ["speed", "pitch", "depth", "heading", "held-out Fit"] {
        assert!(stdout.contains(l), "{stdout}");
    }
    for f in [
        "gains.toml",
        "gains.json",
        "gains.ros2.yaml",
        "models.json",
        "models.csv",
        "segments.json",
        "verification.csv",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    // gains.toml is a complete gain set the vehicle (and `record --gains`) can run.
    let (g, missing) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert!(missing.is_empty(), "{missing:?}");
    assert!(g.pitch.kp < 0.0 && g.heading.kp > 0.0 && g.speed.kp > 0.0 && g.depth.kp > 0.0);
    // gains.json carries the provenance: the log's hash, the models and their Fit, margins, spec.
    let j: serde_json::Value = serde_json::from_str(&read(&out.join("gains.json"))).unwrap();
    let sha = lolo_id::ident::load::log_hash(&[shipped_log()]).unwrap();
    assert_eq!(j["provenance"]["log_sha256"], sha);
    assert!(j["provenance"]["models"]
        .as_array()
        .unwrap()
        .iter()
        .any(|m| m["model"] == "pitch" && m["fit_heldout_mean"].as_f64().unwrap() > 85.0));
    let loops = j["loops"].as_array().unwrap();
    for l in loops {
        assert!(l["refused"].is_null(), "{l}");
        assert!(
            l["margins"]["phase_margin_deg"].as_f64().unwrap() > 30.0,
            "{l}"
        );
    }
    assert!(j["spec"]["pitch"]["omega"].as_f64().is_some());
    assert_eq!(j["schedule"].as_array().unwrap().len(), 6);
    // Verified against the truth the log carries, close to the design's reference.
    for l in loops.iter().filter(|l| l["name"] != "pitch") {
        let nise = l["on_truth"]["normalised_ise"].as_f64().unwrap();
        assert!(nise < 0.05, "{}: truth nISE {nise}", l["name"]);
        assert_eq!(
            l["on_model"]["metrics"]["saturated_s"].as_f64().unwrap(),
            0.0,
            "{l}"
        );
    }
    // The ROS 2 parameter file has one section per controller node.
    let yaml = read(&out.join("gains.ros2.yaml"));
    for node in [
        "/lolo/ctrl/speed_pid:",
        "/lolo/ctrl/pitch_pid:",
        "/lolo/ctrl/depth_pid:",
        "/lolo/ctrl/heading_pid:",
    ] {
        assert!(yaml.contains(node), "{yaml}");
    }
    assert!(yaml.contains("ros__parameters:"));
    // And the simulated vehicle flies with them.
    let log2 = dir.join("with-tuned.mcap");
    let (ok, _, err) = run(&[
        "record",
        "--plan",
        "quick",
        "--gains",
        out.join("gains.toml").to_str().unwrap(),
        "-o",
        log2.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
}

fn models_file(dir: &Path) -> std::path::PathBuf {
    let m = dir.join("models.json");
    let (ok, _, err) = run(&[
        "estimate",
        shipped_log().to_str().unwrap(),
        "-o",
        m.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    m
}

#[test]
fn an_unusable_model_refuses_its_loops_and_the_others_get_gains() {
    let dir = tmp("refuse");
    let m = models_file(&dir);
    let mut v: serde_json::Value = serde_json::from_str(&read(&m)).unwrap();
    for me in v["models"].as_array_mut().unwrap() {
        if me["model"] == "pitch_linear" || me["model"] == "pitch" {
            me["error"] = "the pitch maneuver was cut short".into();
        }
    }
    let bad = dir.join("bad.json");
    std::fs::write(&bad, serde_json::to_string(&v).unwrap()).unwrap();
    let out = dir.join("g");
    let (ok, stdout, err) = run(&["tune", bad.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(!ok, "the exit code says not every loop got gains");
    assert!(
        stdout.contains("pitch    NO GAINS") && stdout.contains("re-run the pitch maneuver"),
        "{stdout}\n{err}"
    );
    assert!(stdout.contains("depth    NO GAINS"), "{stdout}");
    let toml = read(&out.join("gains.toml"));
    assert!(
        toml.contains("[speed]") && toml.contains("[heading]"),
        "{toml}"
    );
    assert!(
        !toml.contains("[pitch]") && !toml.contains("[depth]"),
        "no gains for a failed loop:\n{toml}"
    );
    let yaml = read(&out.join("gains.ros2.yaml"));
    assert!(
        !yaml.contains("pitch_pid") && yaml.contains("speed_pid"),
        "{yaml}"
    );
}

#[test]
fn a_spec_asking_for_impossible_poles_is_refused_clearly() {
    let dir = tmp("spec");
    let m = models_file(&dir);
    let spec = dir.join("spec.toml");
    // Pitch slower than 1/√(a2(1+2ζα)) needs K_c ≤ 0; heading slower than 1/((α+2ζ)T) needs K_d < 0.
    std::fs::write(&spec, "[pitch]\nomega = 0.05\n[heading]\nomega = 0.01\n").unwrap();
    let (ok, stdout, _) = run(&[
        "tune",
        m.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        dir.join("g").to_str().unwrap(),
    ]);
    assert!(!ok);
    assert!(
        stdout.contains("pitch    NO GAINS") && stdout.contains("ω must exceed"),
        "{stdout}"
    );
    assert!(stdout.contains("heading  NO GAINS"), "{stdout}");
    std::fs::write(&spec, "[pitch]\nomega = \"fast\"\n").unwrap();
    let (ok, _, err) = run(&[
        "tune",
        m.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("omega") && err.contains("spec.toml"),
        "{err}"
    );
}

#[test]
fn models_files_from_elsewhere_are_refused() {
    let dir = tmp("models");
    let m = models_file(&dir);
    let mut v: serde_json::Value = serde_json::from_str(&read(&m)).unwrap();
    v["version"] = 99.into();
    let other = dir.join("other.json");
    std::fs::write(&other, serde_json::to_string(&v).unwrap()).unwrap();
    let (ok, _, err) = run(&["tune", other.to_str().unwrap()]);
    assert!(
        !ok && err.contains("version 99") && err.contains("re-run `lolo-id estimate`"),
        "{err}"
    );
    let junk = dir.join("junk.json");
    std::fs::write(&junk, "{\"hello\": 1}").unwrap();
    let (ok, _, err) = run(&["tune", junk.to_str().unwrap()]);
    assert!(!ok && err.contains("not a models file"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn previous_gains_give_staged_steps_and_a_revert() {
    let dir = tmp("staged");
    let m = models_file(&dir);
    let prev = dir.join("prev.toml");
    std::fs::write(&prev, lolo_id::control::autopilot::NOMINAL_GAINS_TOML).unwrap();
    let out = dir.join("g");
    let (ok, _, err) = run(&[
        "tune",
        m.to_str().unwrap(),
        "--previous",
        prev.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let (full, _) = GainSet::load(&out.join("gains.stage2-full.toml")).unwrap();
    let (half, _) = GainSet::load(&out.join("gains.stage1-half.toml")).unwrap();
    let (revert, _) = GainSet::load(&out.join("gains.revert.toml")).unwrap();
    let nominal = GainSet::nominal();
    assert_eq!(revert.heading, nominal.heading);
    assert!((half.heading.kp - 0.5 * (nominal.heading.kp + full.heading.kp)).abs() < 1e-12);
    assert!(out.join("gains.stage1-half.ros2.yaml").exists());
}

#[test]
fn evaluate_a_case_prints_the_table_and_writes_csv() {
    let dir = tmp("evaluate");
    let (ok, stdout, err) = run(&["evaluate", "--cases", "4", "-o", dir.to_str().unwrap()]);
    assert!(ok, "{err}\n{stdout}");
    assert!(
        stdout.contains("rudder lift") && stdout.contains("heading"),
        "{stdout}"
    );
    let heading = stdout.lines().find(|l| l.contains("| heading |")).unwrap();
    assert!(heading.contains("met: auto-tuned closer"), "{heading}");
    assert!(dir.join("evaluate.csv").exists() && dir.join("results.md").exists());
    let (ok, _, err) = run(&["evaluate", "--cases", "7", "-o", dir.to_str().unwrap()]);
    assert!(!ok && err.contains("no case 7"), "{err}");
}
