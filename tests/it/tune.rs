//! Tuning end to end: `fit` on the shipped log, `tune` on models files good and bad, specs that
//! ask for the impossible, staged changes, and `evaluate`.

use std::path::{Path, PathBuf};

use lolo_id::control::GainSet;

use crate::common::{gains_json, json_loop, run, shipped_log, tmp};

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
    // ω chosen from the plant, with the rule that bound it; the reference steps follow the
    // design (at most 5 % overshoot on the identified model, for ζ = 1).
    assert_eq!(j["spec"]["pitch"]["omega"], "auto");
    for l in loops {
        let c = &l["omega_choice"];
        assert_eq!(c["how"], "auto", "{l}");
        assert!(!c["bound_by"].as_str().unwrap().is_empty(), "{l}");
        assert_eq!(l["omega"], c["omega"]);
        let os = l["on_model"]["metrics"]["overshoot_pct"].as_f64().unwrap();
        assert!(
            os <= 5.0,
            "{}: overshoot {os:.1} % on the identified model",
            l["name"]
        );
        // The shipped log's plants are slower than its loops: the seed's pole placement, said
        // with the structure and why.
        assert_eq!(l["method"], "pole_placement", "{l}");
        let structure = l["structure"].as_str().unwrap();
        assert!(l["why"].as_str().unwrap().contains("pole placement"), "{l}");
        assert!(
            stdout.contains(&format!(
                "{}: {structure} by pole placement, ω = ",
                l["name"].as_str().unwrap()
            )),
            "{stdout}"
        );
    }
    assert!(stdout.contains("limits: "), "{stdout}");
    assert_eq!(j["schedule"].as_array().unwrap().len(), 6);
    // Verified against the truth the log carries, close to the design's reference.
    for l in loops {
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
    std::fs::write(
        &spec,
        "[pitch]\nomega = 0.05\nmethod = \"pole_placement\"\n[heading]\nomega = 0.01\nmethod = \"pole_placement\"\n",
    )
    .unwrap();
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

/// Runs `tune` on a changed copy of the shipped log's models (and a spec): (exit ok, stdout,
/// gains.toml, gains.json).
fn tune_changed(
    dir: &Path,
    name: &str,
    change: impl Fn(&mut serde_json::Value),
    spec: Option<&str>,
) -> (bool, String, String, serde_json::Value) {
    let m = dir.join("models.json");
    if !m.exists() {
        models_file(dir);
    }
    let mut v: serde_json::Value = serde_json::from_str(&read(&m)).unwrap();
    change(&mut v);
    let file = dir.join(format!("{name}.json"));
    std::fs::write(&file, serde_json::to_string(&v).unwrap()).unwrap();
    let out = dir.join(name);
    let mut args = vec![
        "tune".to_string(),
        file.display().to_string(),
        "-o".into(),
        out.display().to_string(),
        "--no-rrd".into(),
    ];
    if let Some(s) = spec {
        let p = dir.join(format!("{name}.spec.toml"));
        std::fs::write(&p, s).unwrap();
        args.extend(["--spec".into(), p.display().to_string()]);
    }
    let a: Vec<&str> = args.iter().map(|s| s.as_str()).collect();
    let (ok, stdout, err) = run(&a);
    assert!(!err.contains("panicked"), "{err}");
    let toml = std::fs::read_to_string(out.join("gains.toml")).unwrap_or_default();
    let json = std::fs::read_to_string(out.join("gains.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    (ok, stdout, toml, json)
}

/// Every result of the named models gets `f`.
fn each_result(v: &mut serde_json::Value, models: &[&str], f: impl Fn(&mut serde_json::Value)) {
    for me in v["models"].as_array_mut().unwrap() {
        if models.iter().any(|m| me["model"] == *m) {
            for r in me["results"].as_array_mut().unwrap() {
                f(r);
            }
        }
    }
}

fn set_param(r: &mut serde_json::Value, name: &str, key: &str, to: serde_json::Value) {
    for list in ["params", "derived"] {
        for p in r[list].as_array_mut().unwrap() {
            if p["name"] == name {
                p[key] = to.clone();
            }
        }
    }
}

/// Asserts that `loop_name` was refused for `why`, the exit code says so, and no gains of that
/// loop were written (the others were).
fn assert_refused(ok: bool, stdout: &str, toml: &str, loop_name: &str, why: &str) {
    assert!(!ok, "the exit code must say a loop got no gains:\n{stdout}");
    let line = stdout
        .lines()
        .find(|l| l.starts_with(loop_name) && l.contains("NO GAINS"))
        .unwrap_or_else(|| panic!("{loop_name} not refused:\n{stdout}"));
    assert!(
        line.contains(why),
        "{loop_name} refused for another reason: {line}"
    );
    assert!(
        !toml.contains(&format!("[{loop_name}]")),
        "gains for the refused {loop_name}:\n{toml}"
    );
    assert!(
        toml.contains("[heading]") || loop_name == "heading",
        "{toml}"
    );
}

/// A surge model below the gate: a good one would design speed by feedback linearisation
/// instead of refusing it.
fn fail_surge(v: &mut serde_json::Value) {
    each_result(v, &["surge"], |r| r["fit"]["heldout_mean"] = 55.0.into())
}

#[test]
fn every_gate_trips_through_the_binary() {
    let dir = tmp("gates");
    // Held-out Fit below the gate: on the pitch loop's models.
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "low-fit",
        |v| {
            each_result(v, &["pitch", "pitch_linear"], |r| {
                r["fit"]["heldout_mean"] = 55.0.into()
            })
        },
        None,
    );
    assert_refused(ok, &out, &toml, "pitch", "held-out Fit of 55.0 % < 70 %");
    assert!(out.contains("depth    NO GAINS"), "{out}");
    // No held-out Fit at all (a simulation that diverged, or too little data): refused, not skipped.
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "no-fit",
        |v| {
            each_result(v, &["yaw", "heading_linear"], |r| {
                r["fit"]["heldout_mean"] = serde_json::Value::Null
            })
        },
        None,
    );
    assert_refused(ok, &out, &toml, "heading", "has no held-out Fit");
    // σ above the gate, and an unknown σ, on the model the loop is designed on.
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "sigma",
        |v| {
            each_result(v, &["speed_linear"], |r| {
                set_param(r, "K", "std_err", 1.0.into())
            });
            fail_surge(v)
        },
        None,
    );
    assert_refused(ok, &out, &toml, "speed", "too uncertain");
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "nan-sigma",
        |v| {
            each_result(v, &["speed_linear"], |r| {
                set_param(r, "tau", "std_err", serde_json::Value::Null)
            });
            fail_surge(v)
        },
        None,
    );
    assert_refused(ok, &out, &toml, "speed", "no usable standard error");
    // An unstable plant, and a wrong-signed one.
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "unstable",
        |v| {
            each_result(v, &["heading_linear"], |r| {
                set_param(r, "tau", "value", (-3.0).into())
            });
            // A good yaw model would design heading by feedback linearisation instead.
            each_result(v, &["yaw"], |r| r["fit"]["heldout_mean"] = 55.0.into())
        },
        None,
    );
    assert_refused(ok, &out, &toml, "heading", "unstable");
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "wrong-sign",
        |v| {
            each_result(v, &["speed_linear"], |r| {
                set_param(r, "K", "value", (-0.002).into())
            });
            fail_surge(v)
        },
        None,
    );
    assert_refused(ok, &out, &toml, "speed", "wrong sign");
    // A failed closed-loop check on the identified model refuses (the spec's ω is far too fast
    // for the propellers), or only warns when the spec says so.
    let (ok, out, toml, _) = tune_changed(&dir, "check", |_| {}, Some("[speed]\nomega = 3.0\n"));
    assert_refused(ok, &out, &toml, "speed", "at the spec's ω = 3.0000 rad/s");
    assert!(
        out.contains("the rules hold for ω in"),
        "the feasible range is given:\n{out}"
    );
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "check-warn",
        |_| {},
        Some("[speed]\nomega = 3.0\n[gates]\nrefuse_failed_checks = false\n"),
    );
    assert!(ok && toml.contains("[speed]"), "{out}");
    assert!(out.contains("warning: speed: at the spec's ω"), "{out}");
}

#[test]
fn an_actuator_that_was_not_identified_refuses_its_loops_unless_the_spec_gives_it() {
    let dir = tmp("actuator");
    let gone = |v: &mut serde_json::Value| {
        for me in v["models"].as_array_mut().unwrap() {
            if me["model"] == "propeller1" || me["model"] == "propeller2" {
                me["error"] = "the log has no `n1` signal".into();
            }
        }
    };
    let (ok, out, toml, _) = tune_changed(&dir, "no-prop", gone, None);
    assert_refused(
        ok,
        &out,
        &toml,
        "speed",
        "the propeller could not be identified",
    );
    assert!(out.contains("[actuators]"), "{out}");
    let (ok, out, toml, j) = tune_changed(
        &dir,
        "given-prop",
        gone,
        Some("[actuators]\npropeller_time_constant_s = 0.5\n"),
    );
    assert!(ok && toml.contains("[speed]"), "{out}");
    assert!(
        j["plants"]["propeller"]["Ok"]["source"]
            .as_str()
            .unwrap()
            .contains("given in the spec"),
        "{}",
        j["plants"]["propeller"]
    );
}

/// Phase margin of L(jω) by an independent sweep: the crossover by bisection on |L| = 1.
fn phase_margin(l: impl Fn(f64) -> (f64, f64)) -> f64 {
    let mag = |w: f64| {
        let (re, im) = l(w);
        (re * re + im * im).sqrt()
    };
    let (mut lo, mut hi) = (1e-4f64, 1e3f64);
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if mag(mid) > 1.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (re, im) = l(lo);
    180.0 + im.atan2(re).to_degrees()
}

fn cmul(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0)
}

fn cdiv(a: (f64, f64), b: (f64, f64)) -> (f64, f64) {
    let d = b.0 * b.0 + b.1 * b.1;
    ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
}

#[test]
fn the_speed_margins_count_the_propeller_lag_once() {
    let dir = tmp("lag-once");
    // As estimated: whichever speed model was chosen; and with only the ARX model (fitted from
    // the propeller command, its lag inside).
    for (name, arx_only) in [("as-is", false), ("arx", true)] {
        let (ok, out, _, j) = tune_changed(
            &dir,
            name,
            |v| {
                if arx_only {
                    for me in v["models"].as_array_mut().unwrap() {
                        if me["model"] == "speed_linear" {
                            let rs = me["results"].as_array_mut().unwrap();
                            rs.retain(|r| r["estimator"] != "Linearised");
                        }
                    }
                }
            },
            None,
        );
        assert!(ok, "{out}");
        let l = j["loops"]
            .as_array()
            .unwrap()
            .iter()
            .find(|l| l["name"] == "speed")
            .unwrap();
        let p = &j["plants"]["speed"]["Ok"];
        let includes = p["includes_propeller"].as_bool().unwrap();
        assert_eq!(
            includes,
            arx_only
                || !l["model"]["estimator"]
                    .as_str()
                    .unwrap()
                    .contains("linearised")
        );
        let (k, t) = (p["k"].as_f64().unwrap(), p["t_s"].as_f64().unwrap());
        let tau_p = j["plants"]["propeller"]["Ok"]["tau_s"].as_f64().unwrap();
        let (kp, ki) = (
            l["parallel"]["kp"].as_f64().unwrap(),
            l["parallel"]["ki"].as_f64().unwrap(),
        );
        // The plant as the data chose it: K/(1 + sT), or K(1 + T3 s)/((1 + T1 s)(1 + T2 s)).
        let so = &p["second_order"];
        let pm = phase_margin(|w| {
            let c = (kp, -ki / w);
            let g = if so.is_null() {
                cdiv((k, 0.0), (1.0, w * t))
            } else {
                let tn = |n: &str| w * so[n].as_f64().unwrap();
                cdiv(
                    (k, k * tn("t3_s")),
                    cmul((1.0, tn("t1_s")), (1.0, tn("t2_s"))),
                )
            };
            let lag = if includes {
                (1.0, 0.0)
            } else {
                cdiv((1.0, 0.0), (1.0, w * tau_p))
            };
            cmul(cmul(c, g), lag)
        });
        let got = l["margins"]["phase_margin_deg"].as_f64().unwrap();
        assert!(
            (got - pm).abs() < 0.5,
            "{name}: phase margin {got:.2}° vs {pm:.2}° (lag {})",
            !includes
        );
    }
}

/// Vehicles that differ from LoLo in structure (one propeller; first-order fin servos with a
/// dead time; half scale; twice the mass with half the fin area): `record` then `fit` with the
/// default spec gives gains for all four loops, and the steps on the truth overshoot at most
/// 25 %, do not sit in saturation, and settle.
#[test]
fn vehicles_that_are_not_lolo_get_gains_for_every_loop() {
    let dir = tmp("vehicles");
    for scenario in [
        "one-propeller",
        "first-order-fins",
        "half-scale",
        "slow-heavy",
    ] {
        let log = dir.join(format!("{scenario}.mcap"));
        let (ok, _, err) = run(&[
            "record",
            "--scenario",
            scenario,
            "-o",
            log.to_str().unwrap(),
        ]);
        assert!(ok, "{scenario}: {err}");
        let out = dir.join(format!("{scenario}.fit"));
        let (ok, stdout, err) = run(&[
            "fit",
            log.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--no-rrd",
        ]);
        assert!(ok, "{scenario}: not every loop got gains:\n{stdout}\n{err}");
        let j: serde_json::Value = serde_json::from_str(&read(&out.join("gains.json"))).unwrap();
        let loops = j["loops"].as_array().unwrap();
        assert_eq!(loops.len(), 4);
        for l in loops {
            let name = l["name"].as_str().unwrap();
            assert!(
                l["refused"].is_null(),
                "{scenario} {name}: {}",
                l["refused"]
            );
            let m = &l["on_truth"]["metrics"];
            let (os, sat, settle) = (
                m["overshoot_pct"].as_f64().unwrap(),
                m["saturated_s"].as_f64().unwrap(),
                m["settling_time_s"].as_f64(),
            );
            eprintln!(
                "{scenario:16} {name:8} ω {:.3} rad/s ({}), truth: overshoot {os:.1} %, saturated {sat:.1} s, settled {}",
                l["omega"].as_f64().unwrap(),
                l["omega_choice"]["bound_by"].as_str().unwrap_or(""),
                settle.map(|s| format!("{s:.0} s")).unwrap_or_else(|| "never".into())
            );
            assert!(
                os <= 25.0,
                "{scenario} {name}: overshoot {os:.1} % on the truth"
            );
            assert!(
                sat < 0.5,
                "{scenario} {name}: {sat:.1} s in saturation on the truth"
            );
            assert!(
                settle.is_some(),
                "{scenario} {name}: does not settle on the truth"
            );
        }
    }
    // The one-propeller vehicle: no propeller2 model, the differential term dropped, yaw kept.
    let m: serde_json::Value =
        serde_json::from_str(&read(&dir.join("one-propeller.fit/models.json"))).unwrap();
    let models = m["models"].as_array().unwrap();
    assert!(!models.iter().any(|me| me["model"] == "propeller2"));
    let yaw = models.iter().find(|me| me["model"] == "yaw").unwrap();
    assert!(yaw["error"].is_null(), "{}", yaw["error"]);
    assert!(
        !yaw["results"][0]["params"]
            .as_array()
            .unwrap()
            .iter()
            .any(|p| p["name"] == "th4"),
        "the differential-thrust term is left out"
    );
    // The first-order fins: a first-order actuator with a dead time is chosen, and its margins
    // carry it.
    let m: serde_json::Value =
        serde_json::from_str(&read(&dir.join("first-order-fins.fit/models.json"))).unwrap();
    for fin in ["rudder", "elevator"] {
        let me = m["models"]
            .as_array()
            .unwrap()
            .iter()
            .find(|me| me["model"] == fin)
            .unwrap();
        let kept = me["candidates"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["chosen"] == true)
            .unwrap();
        let label = kept["label"].as_str().unwrap();
        eprintln!("first-order-fins {fin}: {label}");
        assert!(
            label.starts_with("first order") && label.contains("dead time"),
            "{fin}: {label}"
        );
    }
}

/// The vehicle's limits from a topic map's [limits] table override the log's metadata, and the
/// controllers' output limits follow them.
#[test]
fn limits_come_from_the_topic_map_and_are_said_so() {
    let dir = tmp("limits");
    let map = dir.join("map.toml");
    std::fs::write(
        &map,
        format!(
            "{}\n[limits]\nmax_rpm = 900.0\nmin_rpm = 0.0\nfin_limit_deg = 18.0\n",
            lolo_id::log::topicmap::LOLO_MAP_TOML
        ),
    )
    .unwrap();
    let out = dir.join("fit");
    let (_, stdout, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(
        stdout.contains("max_rpm = 900 RPM (topic map"),
        "{stdout}\n{err}"
    );
    assert!(
        stdout.contains("fin_limit_deg = 18.00 deg (topic map"),
        "{stdout}"
    );
    let (g, _) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert_eq!((g.speed.output_min, g.speed.output_max), (0.0, 900.0));
    assert!((g.heading.output_max - 18f64.to_radians()).abs() < 1e-12);
    // And the spec's [limits] override the map's.
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, "[limits]\nmax_rpm = 950.0\n").unwrap();
    let (_, stdout, _) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "--map",
        map.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        dir.join("fit2").to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(stdout.contains("max_rpm = 950 RPM (the spec)"), "{stdout}");
}

/// The loop `name` of a gains.json.
#[test]
fn a_plant_faster_than_the_loop_gets_imc_and_says_why() {
    let dir = tmp("imc");
    // Surge time constant 0.3 s: pole placement needs ω > 1/(2ζT) = 1.67 rad/s, the propeller
    // (T63 0.5 s) allows ω ≤ 0.5 rad/s: the seed's PI has no realisable gains.
    let fast = |v: &mut serde_json::Value| {
        each_result(v, &["speed_linear"], |r| {
            set_param(r, "tau", "value", 0.3.into());
            set_param(r, "tau", "std_err", 0.003.into());
        })
    };
    let (ok, out, toml, j) = tune_changed(&dir, "fast-surge", fast, None);
    assert!(ok && toml.contains("[speed]"), "{out}");
    let l = json_loop(&j, "speed");
    assert!(l["refused"].is_null(), "{l}");
    assert_eq!(l["structure"], "PI", "{l}");
    assert_eq!(l["method"], "imc", "{l}");
    let why = l["why"].as_str().unwrap();
    assert!(
        why.contains("pole placement fails") && why.contains("ω must exceed"),
        "{why}"
    );
    assert!(out.contains("speed: PI by IMC"), "{out}");
    // λ-tuning: K_i = 1/(Kλ) with λ = 1/ω, the PI zero K_i/K_p on the slower of the surge lag
    // (0.3 s) and the propeller's (0.5 s).
    let k = j["plants"]["speed"]["Ok"]["k"].as_f64().unwrap();
    let (kp, ki) = (
        l["parallel"]["kp"].as_f64().unwrap(),
        l["parallel"]["ki"].as_f64().unwrap(),
    );
    let w = l["omega"].as_f64().unwrap();
    assert!(
        (ki * k / w - 1.0).abs() < 1e-9,
        "K_i = {ki}, K = {k}, ω = {w}"
    );
    assert!(
        kp / ki >= 0.3 - 1e-9 && kp / ki <= 0.6,
        "zero at {} s",
        kp / ki
    );
    // No feedforward in this structure, and the step on the identified model passed.
    let (g, _) = GainSet::load(&dir.join("fast-surge/gains.toml")).unwrap();
    assert_eq!(g.speed_feedforward_rpm_per_m_s, 0.0);
    // Checked on the identified nonlinear model (whose surge is slower than the changed linear
    // model, hence some overshoot) and not refused.
    assert!(
        l["on_model"]["metrics"]["settling_time_s"]
            .as_f64()
            .is_some(),
        "{l}"
    );
    // The shipped log's own loops stay pole placement.
    for name in ["pitch", "depth", "heading"] {
        assert_eq!(json_loop(&j, name)["method"], "pole_placement", "{name}");
    }
}

#[test]
fn heading_by_imc_is_a_pd_with_a_positive_derivative_or_a_simc_pid() {
    let dir = tmp("imc-heading");
    let (ok, out, _, j) = tune_changed(&dir, "pd", |_| {}, Some("[heading]\nmethod = \"imc\"\n"));
    assert!(ok, "{out}");
    let l = json_loop(&j, "heading");
    assert_eq!(
        (&l["structure"], &l["method"]),
        (&"PD".into(), &"imc".into()),
        "{l}"
    );
    let p = &l["parallel"];
    assert!(
        p["kd"].as_f64().unwrap() > 0.0 && p["ki"].as_f64().unwrap() == 0.0,
        "{p}"
    );
    assert!(
        l["why"].as_str().unwrap().contains("the spec asks for IMC"),
        "{l}"
    );
    // K_d/K_p is the plant's time constant: the zero sits on the plant pole.
    let t = j["plants"]["heading"]["Ok"]["t_s"].as_f64().unwrap();
    let ratio = p["kd"].as_f64().unwrap() / p["kp"].as_f64().unwrap();
    assert!((ratio - t).abs() < 1e-9 * t, "K_d/K_p = {ratio}, T = {t}");
    let (ok, out, _, j) = tune_changed(
        &dir,
        "pid",
        |_| {},
        Some("[heading]\nmethod = \"imc\"\nintegral = true\n"),
    );
    assert!(ok, "{out}");
    let l = json_loop(&j, "heading");
    assert_eq!(l["structure"], "PID", "{l}");
    assert!(l["parallel"]["ki"].as_f64().unwrap() > 0.0, "{l}");
}

#[test]
fn a_loop_no_method_can_design_is_refused_with_what_was_tried() {
    let dir = tmp("tried");
    // Only the nonlinear yaw model is good: the linear heading model fails its gate, and the
    // heading loop is designed by feedback linearisation of the yaw model instead, saying why.
    let (ok, out, _, j) = tune_changed(
        &dir,
        "nonlinear-only",
        |v| {
            each_result(v, &["heading_linear"], |r| {
                r["fit"]["heldout_mean"] = 55.0.into()
            })
        },
        None,
    );
    assert!(ok, "{out}");
    let l = json_loop(&j, "heading");
    assert_eq!(l["method"], "feedback_linearisation", "{l}");
    assert!(
        l["why"]
            .as_str()
            .unwrap()
            .contains("held-out Fit of 55.0 % < 70 %"),
        "{l}"
    );
    // Neither model is good: refused with both reasons and both models' Fit.
    let (ok, out, toml, _) = tune_changed(
        &dir,
        "neither",
        |v| {
            each_result(v, &["heading_linear", "yaw"], |r| {
                r["fit"]["heldout_mean"] = 55.0.into()
            })
        },
        None,
    );
    assert_refused(ok, &out, &toml, "heading", "held-out Fit of 55.0 % < 70 %");
    let line = out
        .lines()
        .find(|l| l.starts_with("heading  NO GAINS"))
        .unwrap();
    assert!(
        line.contains("feedback linearisation cannot replace it: the model (yaw IV)")
            && line.contains("structures: none designed: neither the linear model nor the nonlinear one passes its gate")
            && !line.contains("designed on ψ̈ = v")
            && line.contains("heading_linear (held-out Fit 55.0 %)")
            && line.contains("yaw (held-out Fit 55.0 %)"),
        "{line}"
    );
    // A spec's ω far too fast for the rudder: every method fails the checks on the identified
    // model, each says why, and no heading gains are written.
    let (ok, out, toml, j) =
        tune_changed(&dir, "too-fast", |_| {}, Some("[heading]\nomega = 4.0\n"));
    assert_refused(ok, &out, &toml, "heading", "tried pole placement: ");
    let line = out
        .lines()
        .find(|l| l.starts_with("heading  NO GAINS"))
        .unwrap();
    assert!(line.contains("; IMC: at the spec's ω = 4.0000"), "{line}");
    assert!(json_loop(&j, "heading")["refused"].is_string());
    assert!(j["gains"].get("heading").is_none(), "{}", j["gains"]);
}

/// A LoLo whose yaw damping is |r|r alone (N_r = 0, N_rr × 27), written as a scenario file of
/// its own; recorded with the autotune plan. Returns the log.
fn record_quadratic_yaw(dir: &Path) -> std::path::PathBuf {
    let nominal = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("src/vehicle/nominal.toml"));
    let params = nominal
        .replace("n_r = -600.0", "n_r = 0.0")
        .replace("n_rr = -1500.0", "n_rr = -40000.0");
    assert_ne!(params, nominal);
    std::fs::write(dir.join("quadratic-yaw.params.toml"), params).unwrap();
    let scenario = dir.join("quadratic-yaw.toml");
    std::fs::write(
        &scenario,
        "name = \"quadratic-yaw\"\ndescription = \"yaw damping by |r|r alone\"\nparameters = \"quadratic-yaw.params.toml\"\n",
    )
    .unwrap();
    let log = dir.join("quadratic-yaw.mcap");
    let (ok, _, err) = run(&[
        "record",
        "--scenario",
        scenario.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    log
}

/// A vehicle whose yaw is |r|r-dominated: its first-order linear heading model scores about
/// 72 %, below a gate of 80 % (the spec's), while the nonlinear yaw model scores about 92 %. The
/// heading loop is then designed by feedback linearisation of the yaw model: gains.toml runs
/// `law = "feedback_linearised"` with its [feedback_linearisation.heading] table, the summary
/// and gains.json say the structure, the method and why, and the 30° step flown on the truth
/// is stable with at most 5 % overshoot.
#[test]
fn a_vehicle_with_quadratic_yaw_gets_heading_by_feedback_linearisation() {
    let dir = tmp("fl-heading");
    let log = record_quadratic_yaw(&dir);
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, "[gates]\nmin_heldout_fit = 80.0\n").unwrap();
    let out = dir.join("fit");
    let (ok, stdout, err) = run(&[
        "fit",
        log.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{stdout}\n{err}");
    assert!(
        stdout.contains("heading: PID by feedback linearisation"),
        "{stdout}"
    );
    let j = gains_json(&out);
    let h = json_loop(&j, "heading");
    assert!(h["refused"].is_null(), "{h}");
    assert_eq!(h["method"], "feedback_linearisation", "{h}");
    assert_eq!(h["structure"], "PID", "{h}");
    let why = h["why"].as_str().unwrap();
    assert!(
        why.contains("yaw model") && why.contains("heading_linear") && why.contains("< 80 %"),
        "{why}"
    );
    assert_eq!(h["model"]["model"], "yaw");
    let (g, _) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert_eq!(g.heading.law.as_str(), "feedback_linearised");
    let law = g
        .feedback_linearisation
        .heading
        .expect("the heading law's table");
    assert!(law.th2 < 0.0 && law.th3 > 0.0, "{law:?}");
    let m = &h["on_truth"]["metrics"];
    let (os, settle) = (
        m["overshoot_pct"].as_f64().unwrap(),
        m["settling_time_s"].as_f64(),
    );
    eprintln!(
        "quadratic yaw: ω {:.3} rad/s ({}), truth: overshoot {os:.1} %, rise {:.1} s, settled {settle:?} s, nISE {}",
        h["omega"].as_f64().unwrap(),
        h["omega_choice"]["bound_by"],
        m["rise_time_s"].as_f64().unwrap_or(f64::NAN),
        h["on_truth"]["normalised_ise"]
    );
    assert!(os <= 5.0, "overshoot {os:.1} % on the truth");
    assert!(settle.is_some(), "the step does not settle on the truth");
    // The same log with the default gate: the linear model passes and stays the design.
    let out = dir.join("default");
    let (ok, stdout, err) = run(&[
        "fit",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{stdout}\n{err}");
    assert!(!stdout.contains("feedback linearisation,"), "{stdout}");
}

/// The same vehicle with a spec the linearised design cannot meet (ω = 3 rad/s, above the
/// rudder's bandwidth): the heading loop is refused, saying why, which models it had (with
/// their Fit) and which structure was tried; gains.toml holds no heading gains.
#[test]
fn a_nonlinear_only_heading_that_fails_its_checks_is_refused() {
    let dir = tmp("fl-refused");
    let log = record_quadratic_yaw(&dir);
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "[gates]\nmin_heldout_fit = 80.0\n[heading]\nomega = 3.0\nzeta = 1.0\n",
    )
    .unwrap();
    let out = dir.join("fit");
    let (ok, stdout, err) = run(&[
        "fit",
        log.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(!ok, "the heading loop must be refused:\n{stdout}\n{err}");
    let j = gains_json(&out);
    let h = json_loop(&j, "heading");
    let why = h["refused"].as_str().unwrap_or_else(|| panic!("{h}"));
    for want in [
        "at the spec's ω = 3.0000",
        "heading_linear (held-out Fit",
        "yaw (held-out Fit",
        "PID by feedback linearisation of the yaw model",
    ] {
        assert!(why.contains(want), "`{want}` missing from: {why}");
    }
    let toml = read(&out.join("gains.toml"));
    assert!(
        !toml.contains("[heading]") && !toml.contains("[feedback_linearisation.heading]"),
        "{toml}"
    );
    assert!(stdout.contains("heading  NO GAINS"), "{stdout}");
}

/// The half-scale vehicle's autotune log, recorded once for the speed-gate tests.
fn half_scale_log() -> (&'static Path, &'static Path) {
    static LOG: std::sync::OnceLock<(PathBuf, PathBuf)> = std::sync::OnceLock::new();
    let (dir, log) = LOG.get_or_init(|| {
        let dir = tmp("fl-speed-log");
        let log = dir.join("half-scale.mcap");
        let (ok, _, err) = run(&[
            "record",
            "--scenario",
            "half-scale",
            "-o",
            log.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
        (dir, log)
    });
    (dir, log)
}

/// `fit LOG` with a spec whose only line is the Fit gate `min_heldout_fit`, %, into
/// DIR/NAME: the output folder, whether fit succeeded, its stdout and stderr.
fn fit_with_gate(dir: &Path, log: &Path, name: &str, gate: f64) -> (PathBuf, bool, String, String) {
    let spec = dir.join(format!("{name}.toml"));
    std::fs::write(&spec, format!("[gates]\nmin_heldout_fit = {gate:.1}\n")).unwrap();
    let out = dir.join(name);
    let (ok, stdout, err) = run(&[
        "fit",
        log.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    (out, ok, stdout, err)
}

/// The half-scale vehicle's linear speed model (the surge model linearised at u0) scores a
/// held-out Fit of 93.4 %, the surge model itself 97.7 %: with `min_heldout_fit = 94` the speed
/// loop is designed by feedback linearisation of the surge model. gains.toml runs
/// `law = "feedback_linearised"` with its [feedback_linearisation.speed] table, the summary and
/// gains.json say the structure, the method and why, and the speed step flown on the truth is
/// stable with at most 5 % overshoot. With the default gate the linear model stays the design.
#[test]
fn a_speed_model_that_fails_its_gate_gets_speed_by_feedback_linearisation_of_the_surge_model() {
    let (dir, log) = half_scale_log();
    let (out, ok, stdout, err) = fit_with_gate(dir, log, "fl-speed", 94.0);
    assert!(ok, "{stdout}\n{err}");
    assert!(
        stdout.contains("speed: PI by feedback linearisation"),
        "{stdout}"
    );
    let j = gains_json(&out);
    let s = json_loop(&j, "speed");
    assert!(s["refused"].is_null(), "{s}");
    assert_eq!(s["method"], "feedback_linearisation", "{s}");
    assert_eq!(s["structure"], "PI", "{s}");
    let why = s["why"].as_str().unwrap();
    assert!(
        why.contains("surge model") && why.contains("linear speed model") && why.contains("< 94 %"),
        "{why}"
    );
    assert_eq!(s["model"]["model"], "surge");
    let (g, _) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert_eq!(g.speed.law.as_str(), "feedback_linearised");
    let law = g
        .feedback_linearisation
        .speed
        .expect("the speed law's table");
    assert!(law.th3 > 0.0 && law.kp > 0.0 && law.ki > 0.0, "{law:?}");
    let m = &s["on_truth"]["metrics"];
    let (os, settle) = (
        m["overshoot_pct"].as_f64().unwrap(),
        m["settling_time_s"].as_f64(),
    );
    eprintln!(
        "half-scale speed by the law: ω {:.3} rad/s ({}), truth: overshoot {os:.2} %, rise {:.1} s, settled {settle:?} s, nISE {}",
        s["omega"].as_f64().unwrap(),
        s["omega_choice"]["bound_by"],
        m["rise_time_s"].as_f64().unwrap_or(f64::NAN),
        s["on_truth"]["normalised_ise"]
    );
    assert!(os <= 5.0, "overshoot {os:.1} % on the truth");
    assert!(settle.is_some(), "the step does not settle on the truth");
    // The design's reference is the surge model behind the law: the identified model and the
    // truth follow it.
    for on in ["on_model", "on_truth"] {
        let nise = s[on]["normalised_ise"].as_f64().unwrap();
        assert!(
            nise < 0.05,
            "{on}: nISE {nise} against the design's response"
        );
    }
    // The same log with the default gate: the linear model passes and stays the design.
    let out = dir.join("default");
    let (ok, stdout, err) = run(&[
        "fit",
        log.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    assert!(ok, "{stdout}\n{err}");
    assert!(
        stdout.contains("speed: PI+feedforward by pole placement"),
        "{stdout}"
    );
}

/// The same log with a gate neither speed model passes (held-out Fit 99 %): the speed loop is
/// refused with both reasons and the models tried, and gains.toml holds no speed gains.
#[test]
fn a_speed_loop_whose_linear_and_surge_models_both_fail_is_refused_with_both_reasons() {
    let (dir, log) = half_scale_log();
    let (out, _, stdout, err) = fit_with_gate(dir, log, "fl-speed-refused", 99.0);
    let j: serde_json::Value = serde_json::from_str(&read(&out.join("gains.json")))
        .unwrap_or_else(|e| panic!("{e}\n{stdout}\n{err}"));
    let s = j["loops"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| l["name"] == "speed")
        .unwrap();
    let why = s["refused"].as_str().expect("the speed loop refused");
    assert!(
        why.contains("speed_linear")
            && why.contains("feedback linearisation cannot replace it")
            && why.contains("surge IV")
            && why.contains("surge (held-out Fit 97.7 %)"),
        "{why}"
    );
}
