//! The adaptive controller (docs/method.md §6, docs/guide/adaptive.md): `record --adaptive` over the
//! offline models of the nominal vehicle.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::sync::OnceLock;

use lolo_id::adaptive::Outcome;
use lolo_id::base::Loop;
use lolo_id::control::PidGains;
use lolo_id::log::cdr::decode;
use lolo_id::log::msgdef::Schema;
use lolo_id::record::{record, RecordOptions, RecordSummary};

use crate::common::{run, tmp};

/// The nominal vehicle's autotune log and its models file (recorded and estimated once).
pub(crate) fn nominal_models() -> PathBuf {
    static MODELS: OnceLock<PathBuf> = OnceLock::new();
    MODELS
        .get_or_init(|| autotune_models(&tmp("adaptive-nominal"), "nominal"))
        .clone()
}

/// A scenario's autotune log recorded into `dir` and its offline models estimated (through the
/// binary, as a user does); the models file.
pub(crate) fn autotune_models(dir: &std::path::Path, scenario: &str) -> PathBuf {
    let log = dir.join("autotune.mcap");
    let models = dir.join("models.json");
    let (ok, _, err) = run(&[
        "record",
        "--scenario",
        scenario,
        "-o",
        log.to_str().unwrap(),
        "--force",
    ]);
    assert!(ok, "{err}");
    let (ok, _, err) = run(&[
        "estimate",
        log.to_str().unwrap(),
        "-o",
        models.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    models
}

/// The one-hour transect without dither, flown adaptively (recorded once).
fn transect() -> &'static (PathBuf, RecordSummary) {
    static RUN: OnceLock<(PathBuf, RecordSummary)> = OnceLock::new();
    RUN.get_or_init(|| {
        let out = tmp("adaptive-transect").join("transect.mcap");
        let opts = RecordOptions {
            output: out.clone(),
            plan: "transect".into(),
            force: true,
            adaptive: Some(nominal_models()),
            ..RecordOptions::default()
        };
        let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
        (out, s)
    })
}

/// A loop's decisions in a run.
pub(crate) fn of_loop<'a>(
    s: &'a RecordSummary,
    name: &str,
) -> Vec<&'a lolo_id::adaptive::Decision> {
    s.run
        .decisions
        .iter()
        .filter(|d| d.loop_name.as_str() == name)
        .collect()
}

/// A noise file at `path`: the default noise and one more line (a failed sensor, an absent
/// topic).
fn noise_with(path: &std::path::Path, line: &str) -> PathBuf {
    let mut text =
        toml::to_string(&lolo_id::vehicle::sensors::NoiseConfig::default_noise()).unwrap();
    text.push_str(line);
    text.push('\n');
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

/// The largest change of K_p, K_i, K_d from `from` to `to`, relative to `from` (the flown
/// gains: what the rate limit bounds); a gain at 0 that stays there has not changed, one that
/// leaves 0 has changed infinitely.
pub(crate) fn relative_change(from: &PidGains, to: &PidGains) -> f64 {
    [(from.kp, to.kp), (from.ki, to.ki), (from.kd, to.kd)]
        .iter()
        .map(|(x, y)| if x == y { 0.0 } else { (x - y).abs() / x.abs() })
        .fold(0.0, f64::max)
}

#[test]
fn transect_without_dither_holds_the_gains_within_5_percent_over_an_hour() {
    let (_, s) = transect();
    assert!(s.run.simulated_s >= 3599.0, "{}", s.run.simulated_s);
    let start = lolo_id::control::GainSet::nominal();
    let end = s.run.final_gains.as_ref().expect("an adaptive run");
    for (name, a, b) in [
        ("speed", &start.speed, &end.speed),
        ("pitch", &start.pitch, &end.pitch),
        ("depth", &start.depth, &end.depth),
        ("heading", &start.heading, &end.heading),
    ] {
        let c = relative_change(a, b);
        assert!(
            c < 0.05,
            "{name} gains moved {:.1} % over the hour",
            100.0 * c
        );
    }
    // And at no time in between (no bursting).
    for d in &s.run.decisions {
        let g0 = match d.loop_name.as_str() {
            "speed" => &start.speed,
            "pitch" => &start.pitch,
            _ => &start.heading,
        };
        assert!(relative_change(g0, &d.gains) < 0.05, "{d:?}");
    }
}

#[test]
fn a_run_without_excitation_flies_the_fixed_gains_and_says_so() {
    let (_, s) = transect();
    assert!(s.run.decisions.len() >= 3 * 70, "{}", s.run.decisions.len());
    for d in &s.run.decisions {
        assert_eq!(d.outcome, Outcome::Refused, "{d:?}");
        assert!(d.reason.starts_with("no excitation"), "{}", d.reason);
    }
    assert_eq!(
        s.run.final_gains.as_ref().unwrap().pitch,
        lolo_id::control::GainSet::nominal().pitch
    );
}

#[test]
fn the_decisions_are_in_the_log_with_their_schema() {
    let (log, s) = transect();
    let data = std::fs::read(log).unwrap();
    let summary = mcap::Summary::read(&data).unwrap().unwrap();
    let ch = summary
        .channels
        .values()
        .find(|c| c.topic == "/lolo_id/adaptive")
        .expect("the /lolo_id/adaptive channel");
    let schema = ch.schema.as_ref().expect("its schema");
    assert_eq!(schema.name, "lolo_id_msgs/msg/AdaptiveDecision");
    assert_eq!(schema.encoding, "ros2msg");
    let parsed = Schema::parse(&schema.name, std::str::from_utf8(&schema.data).unwrap()).unwrap();
    let mut n = 0;
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        if m.channel.topic != "/lolo_id/adaptive" {
            continue;
        }
        let v = decode(&parsed, &m.data).unwrap();
        assert_eq!(
            v.get("outcome_name").and_then(|x| x.as_str()),
            Some("refused")
        );
        assert!(v.get("kp").and_then(|x| x.as_f64()).is_some());
        // The loop by its lowercase name, as the message always carried it.
        let name = v.get("loop_name").and_then(|x| x.as_str());
        assert!(
            matches!(name, Some("speed" | "pitch" | "heading")),
            "{name:?}"
        );
        n += 1;
    }
    assert_eq!(n, s.run.decisions.len());
}

#[test]
fn record_adaptive_reports_its_decisions_and_refuses_a_bad_models_file() {
    let dir = tmp("adaptive-cli");
    let log = dir.join("q.mcap");
    let models = nominal_models();
    let (ok, out, err) = run(&[
        "record",
        "--plan",
        "quick",
        "--adaptive",
        models.to_str().unwrap(),
        "--dither",
        "-o",
        log.to_str().unwrap(),
        "--force",
    ]);
    assert!(ok, "{err}");
    assert!(
        out.contains("adaptive controller (/lolo_id/adaptive)"),
        "{out}"
    );
    // The Rerun report of the decisions, gains and estimates, beside the log.
    let rrd = dir.join("q.adaptive.rrd");
    assert!(std::fs::metadata(&rrd)
        .map(|m| m.len() > 0)
        .unwrap_or(false));
    let bad = dir.join("bad.json");
    std::fs::write(&bad, "{}").unwrap();
    let (ok, _, err) = run(&[
        "record",
        "--adaptive",
        bad.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
        "--force",
    ]);
    assert!(!ok);
    assert!(err.contains("not a models file"), "{err}");
}

/// With excitation (the autotune plan's maneuvers and the dither) the adapter applies updates:
/// each keeps the spec's margins on its estimated plant and moves no gain by more than 20 %.
#[test]
fn an_excited_run_applies_checked_rate_limited_updates() {
    let dir = tmp("adaptive-excited");
    let log = dir.join("excited.mcap");
    let opts = RecordOptions {
        output: log.clone(),
        adaptive: Some(nominal_models()),
        dither: true,
        force: true,
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let applied: Vec<_> = s
        .run
        .decisions
        .iter()
        .filter(|d| d.outcome == Outcome::Applied)
        .collect();
    for name in ["speed", "heading"] {
        assert!(
            applied.iter().any(|d| d.loop_name.as_str() == name),
            "no {name} update applied: {:?}",
            lolo_id::adaptive::summary(&s.run.decisions)
        );
    }
    for d in &applied {
        assert!(
            d.gain_margin_db >= 6.0 && d.phase_margin_deg >= 45.0,
            "{d:?}"
        );
        assert!(d.relative_std_err <= 0.1, "{d:?}");
    }
    // An update moves each gain by at most the rate limit, 20 % of the flown gain, and the
    // setpoint weight by at most 0.2 × max(|b|, 1); a revert restores the set before it.
    let mut updates = 0;
    for name in ["speed", "pitch", "heading"] {
        let of = of_loop(&s, name);
        for w in of.windows(2) {
            let (flown, next) = (&w[0].gains, &w[1].gains);
            if w[1].outcome == Outcome::Reverted {
                continue;
            }
            updates += usize::from(w[1].outcome == Outcome::Applied);
            assert!(
                relative_change(flown, next) <= 0.2 + 1e-9,
                "{name}: {:?}",
                w
            );
            let b = flown.setpoint_weight;
            assert!(
                (next.setpoint_weight - b).abs() <= 0.2 * b.abs().max(1.0) + 1e-9,
                "{name}: {:?}",
                w
            );
        }
    }
    assert!(updates >= 10, "{updates} updates");
}

/// A failed sensor (the DVL's velocity NaN, as a driver publishes it without bottom lock): the
/// speed loop cannot estimate, so every one of its decisions says so and its fixed gains are
/// flown to the end, while the loops whose sensors work still adapt.
#[test]
fn a_failed_sensor_leaves_its_loop_on_the_fixed_gains_and_says_so() {
    let dir = tmp("adaptive-failed");
    let noise = noise_with(&dir.join("dvl-failed.toml"), "failed = [\"velocity\"]");
    let opts = RecordOptions {
        output: dir.join("failed.mcap"),
        adaptive: Some(nominal_models()),
        dither: true,
        noise: noise.to_str().unwrap().into(),
        force: true,
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let speed = of_loop(&s, "speed");
    assert!(!speed.is_empty());
    for d in &speed {
        assert_eq!(d.outcome, Outcome::Refused, "{d:?}");
        assert!(d.reason.starts_with("signals missing"), "{}", d.reason);
    }
    let fixed = lolo_id::control::GainSet::nominal();
    assert_eq!(s.run.final_gains.as_ref().unwrap().speed, fixed.speed);
    assert!(
        s.run
            .decisions
            .iter()
            .any(|d| d.loop_name == Loop::Heading && d.outcome == Outcome::Applied),
        "{:?}",
        lolo_id::adaptive::summary(&s.run.decisions)
    );
}

/// The hour of transect with the dither on, flown adaptively with the settings in `config`
/// (TOML, empty for the defaults) and the sensor noise `noise`.
fn dithered_transect(name: &str, noise: &str, config: &str) -> RecordSummary {
    let dir = tmp(&format!("adaptive-dither-{name}"));
    let cfg = dir.join("adaptive.toml");
    std::fs::write(&cfg, config).unwrap();
    let opts = RecordOptions {
        output: dir.join("transect.mcap"),
        plan: "transect".into(),
        noise: noise.into(),
        dither: true,
        force: true,
        adaptive: Some(nominal_models()),
        adaptive_config: Some(cfg),
        ..RecordOptions::default()
    };
    record(&opts, &AtomicBool::new(false), |_| {}).unwrap()
}

/// The closed-loop bias: on the unchanged vehicle the adapted gains should be where the same
/// adapter puts them without sensor noise. Recursive least squares on closed-loop data with
/// noisy outputs in the regressors is biased (the controller feeds the noise back into the
/// inputs): its speed and heading gains end 10 % or more away. The recursive IV (instruments
/// from the auxiliary model, `na` samples back) ends within 6 %. The estimators are compared
/// without the test for a change (`min_change_sigma = 0`): with it, estimates within two
/// standard errors of the offline plant give the offline gains, and IV and the noise-free run
/// would agree by that alone.
#[test]
fn closed_loop_iv_is_not_biased_by_the_sensor_noise_where_rls_is() {
    let every = "min_change_sigma = 0.0\n";
    let clean = dithered_transect("clean", "none", every);
    let iv = dithered_transect("iv", "default", &format!("{every}estimator = \"iv\"\n"));
    let rls = dithered_transect("rls", "default", &format!("{every}estimator = \"rls\"\n"));
    let end = |s: &RecordSummary| s.run.final_gains.clone().unwrap();
    let (c, i, r) = (end(&clean), end(&iv), end(&rls));
    for (name, gc, gi, gr) in [
        ("speed", &c.speed, &i.speed, &r.speed),
        ("heading", &c.heading, &i.heading, &r.heading),
    ] {
        let (di, dr) = (relative_change(gc, gi), relative_change(gc, gr));
        println!(
            "{name}: noise-free {gc:?}\n  IV {:.1} % away, RLS {:.1} % away",
            100.0 * di,
            100.0 * dr
        );
        assert!(
            di < 0.06,
            "{name}: IV {:.1} % from the noise-free gains",
            100.0 * di
        );
        assert!(dr > 0.1, "{name}: RLS only {:.1} % away", 100.0 * dr);
    }
}

/// What the speed loop adapts to is physics, not drift: the transect flies at 750 RPM, faster
/// than the autotune log's operating point, and the adapted time constant is the offline
/// surge model's linearised at the transect's mean speed, T = −1/(θ1 + 2θ2u) (within 10 %).
#[test]
fn the_speed_loop_adapts_to_the_surge_model_at_the_transect_speed() {
    let s = dithered_transect("speed", "default", "");
    let models: lolo_id::ident::models::Models =
        serde_json::from_slice(&std::fs::read(nominal_models()).unwrap()).unwrap();
    let surge = models.get("surge").unwrap().chosen_result().unwrap();
    let th = |n: &str| surge.params.iter().find(|p| p.name == n).unwrap().value;
    // The steady speed at 750 RPM: θ1u + θ2u² + θ3n² = 0.
    let (t1, t2, t3, n) = (th("th1"), th("th2"), th("th3"), 750.0f64);
    let u = (-t1 - (t1 * t1 - 4.0 * t2 * t3 * n * n).sqrt()) / (2.0 * t2);
    let expected = -1.0 / (t1 + 2.0 * t2 * u);
    let last = s
        .run
        .decisions
        .iter()
        .rev()
        .find(|d| d.loop_name == Loop::Speed && d.outcome == Outcome::Applied)
        .expect("a speed update");
    let t = last.parameters[1];
    println!("speed at 750 RPM {u:.3} m/s: T adapted {t:.3} s, surge model {expected:.3} s");
    assert!(
        (t / expected - 1.0).abs() < 0.1,
        "T {t:.3} s vs {expected:.3} s"
    );
}

/// The revert: the rudders lose all their lift at 300 s (torn off), right after an update; the
/// prediction error of the model the flown set was designed on grows past the default 4×, the
/// last good set is restored (and said so), and adaptation goes on (the heading then turns by
/// differential thrust, and the estimate finds the rudder gain at its lower bound).
#[test]
fn a_model_that_stops_predicting_reverts_to_the_last_good_gains() {
    let dir = tmp("adaptive-revert");
    let scenario = dir.join("rudder-lost.toml");
    std::fs::write(
        &scenario,
        "name = \"rudder-lost\"\ndescription = \"The rudders are torn off at 300 s.\"\n[[changes]]\nat_s = 300.0\nrudder_lift_scale = 0.0\n",
    )
    .unwrap();
    let opts = RecordOptions {
        output: dir.join("lost.mcap"),
        scenario: scenario.to_str().unwrap().into(),
        plan: "transect".into(),
        dither: true,
        force: true,
        adaptive: Some(nominal_models()),
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let heading = of_loop(&s, "heading");
    let i = heading
        .iter()
        .position(|d| d.outcome == Outcome::Reverted)
        .unwrap_or_else(|| {
            panic!(
                "no revert: {:?}",
                lolo_id::adaptive::summary(&s.run.decisions)
            )
        });
    let d = heading[i];
    assert!(d.t_s > 300.0, "{d:?}");
    assert!(d.prediction_error_ratio > 4.0, "{d:?}");
    assert!(
        d.reason.contains("last good gains restored"),
        "{}",
        d.reason
    );
    // Restored: the gains flown before the update on probation.
    assert_eq!(heading[i - 1].outcome, Outcome::Applied);
    assert_eq!(d.gains, heading[i - 2].gains);
    assert!(
        heading[i + 1..]
            .iter()
            .any(|d| d.outcome == Outcome::Applied),
        "adaptation goes on after the revert"
    );
}

#[test]
fn record_refuses_adaptive_settings_it_cannot_run_with() {
    let dir = tmp("adaptive-badcfg");
    let models = nominal_models();
    for (text, says) in [
        ("revert_ratio = 0.5\n", "`revert_ratio` must be > 1"),
        (
            "max_gain_change = 1.5\n",
            "`max_gain_change` must be in (0, 1)",
        ),
        (
            "max_gain_change = 1.0\n",
            "`max_gain_change` must be in (0, 1)",
        ),
        ("lambda = 1.5\n", "`lambda` must be in (0, 1]"),
        ("loops = [\"roll\"]\n", "no loop named roll"),
        ("estimator = \"lms\"\n", "not valid"),
        ("perod_s = 10\n", "not valid"),
    ] {
        let cfg = dir.join("adaptive.toml");
        std::fs::write(&cfg, text).unwrap();
        let (ok, _, err) = run(&[
            "record",
            "--plan",
            "quick",
            "--adaptive",
            models.to_str().unwrap(),
            "--adaptive-config",
            cfg.to_str().unwrap(),
            "-o",
            dir.join("x.mcap").to_str().unwrap(),
            "--force",
        ]);
        assert!(!ok, "{text}");
        assert!(err.contains(says), "{text}: {err}");
    }
}

/// A vehicle whose actuator drivers publish no feedback (the topics absent from the log
/// altogether): the loop models take the measured propeller speed and fin angles, so no loop
/// can estimate; every decision says which signal is missing and the fixed gains are flown.
#[test]
fn absent_feedback_topics_leave_every_loop_on_the_fixed_gains_and_say_which() {
    let dir = tmp("adaptive-absent");
    let noise = noise_with(
        &dir.join("no-feedback.toml"),
        "absent = [\"actuator_feedback\"]",
    );
    let log = dir.join("absent.mcap");
    let opts = RecordOptions {
        output: log.clone(),
        plan: "quick".into(),
        adaptive: Some(nominal_models()),
        dither: true,
        noise: noise.to_str().unwrap().into(),
        force: true,
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let data = std::fs::read(&log).unwrap();
    let summary = mcap::Summary::read(&data).unwrap().unwrap();
    let topics: Vec<&str> = summary
        .channels
        .values()
        .map(|c| c.topic.as_str())
        .collect();
    for t in ["/lolo/core/rudder_fb", "/lolo/core/elevator_fb"] {
        assert!(!topics.contains(&t), "{t} in {topics:?}");
    }
    assert!(topics.contains(&"/lolo/core/rudder_cmd"), "{topics:?}");
    assert!(s.run.decisions.len() >= 3);
    for d in &s.run.decisions {
        assert_eq!(d.outcome, Outcome::Refused, "{d:?}");
        assert!(
            d.reason.starts_with("signals missing") && d.reason.contains("feedback"),
            "{}",
            d.reason
        );
    }
    assert_eq!(
        s.run.final_gains.as_ref().unwrap(),
        &lolo_id::control::GainSet::nominal()
    );
}

/// Vehicles that differ from LoLo in structure (one propeller: no differential thrust, the
/// speed plant at half the thrust; first-order fin servos with a dead time) flown adaptively
/// over their own offline models: an hour without dither moves no gain (every decision a
/// refusal for lack of excitation), the dither makes the speed and heading loops adapt.
#[test]
fn vehicles_that_are_not_lolo_adapt_with_the_dither_and_hold_without_it() {
    for scenario in ["one-propeller", "first-order-fins"] {
        let dir = tmp(&format!("adaptive-{scenario}"));
        let models = autotune_models(&dir, scenario);
        let fly = |dither: bool| {
            let opts = RecordOptions {
                output: dir.join(format!("transect-{dither}.mcap")),
                scenario: scenario.into(),
                plan: "transect".into(),
                dither,
                force: true,
                adaptive: Some(models.clone()),
                ..RecordOptions::default()
            };
            record(&opts, &AtomicBool::new(false), |_| {}).unwrap()
        };
        let quiet = fly(false);
        assert!(quiet.run.decisions.len() >= 3 * 70);
        for d in &quiet.run.decisions {
            assert_eq!(d.outcome, Outcome::Refused, "{scenario}: {d:?}");
            assert!(
                d.reason.starts_with("no excitation"),
                "{scenario}: {}",
                d.reason
            );
        }
        let excited = fly(true);
        for name in ["speed", "heading"] {
            let applied = of_loop(&excited, name)
                .iter()
                .filter(|d| d.outcome == Outcome::Applied)
                .count();
            assert!(
                applied >= 40,
                "{scenario} {name}: {applied} updates applied: {:?}",
                lolo_id::adaptive::summary(&excited.run.decisions)
            );
        }
    }
}

/// The largest change of K_p, K_i, K_d and the setpoint weight b from `from` to `to`, relative
/// to `from` (the drift case 5 judges: `evaluate::case5`).
fn drift(from: &PidGains, to: &PidGains) -> f64 {
    let b = (to.setpoint_weight - from.setpoint_weight).abs() / from.setpoint_weight.abs();
    relative_change(from, to).max(b)
}

/// Adapting around the design point: the unchanged vehicle, flown adaptively from its offline
/// gains over the one-hour transect with the dither, at 750 RPM (1.51 m/s: faster than the
/// speed plant's u0, 1.34 m/s, where the surge model's T is 1.97 s against 1.76 s at 1.51 m/s),
/// keeps its speed gains (kp, ki, kd and the setpoint weight) within 5 % of the offline ones at
/// every decision (measured: 0.0 %, every parameter within two standard errors of the offline
/// plant once moved to u0). Redesigned on the plant at the transect's speed as if it were the
/// plant at u0 they ended 10 % (kp) and 68 % (b) away; with the map but the block-mean input
/// not centred, 2 % (kp) and 17 % (b). Every applied decision names the map, its speed u and
/// the plant at u0, within 2 % of the offline one.
#[test]
fn an_unchanged_vehicle_flown_off_its_design_speed_keeps_its_speed_gains() {
    let dir = tmp("adaptive-off-design-speed");
    let models: lolo_id::ident::models::Models =
        serde_json::from_slice(&std::fs::read(nominal_models()).unwrap()).unwrap();
    let spec = lolo_id::tune::spec::Spec::default();
    let tuned = lolo_id::tune::tune(&models, &spec, &lolo_id::control::GainSet::nominal());
    let offline = tuned.gains.speed;
    let plant = tuned.plants.speed.as_ref().expect("an offline speed plant");
    let gains = dir.join("offline.toml");
    std::fs::write(&gains, tuned.gains.to_toml(None)).unwrap();
    let opts = RecordOptions {
        output: dir.join("transect.mcap"),
        plan: "transect".into(),
        gains: Some(gains),
        dither: true,
        force: true,
        adaptive: Some(nominal_models()),
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
    let speed = of_loop(&s, "speed");
    let applied: Vec<_> = speed
        .iter()
        .filter(|d| d.outcome == Outcome::Applied)
        .collect();
    assert!(applied.len() >= 40, "{} speed updates", applied.len());
    let worst = speed
        .iter()
        .map(|d| drift(&offline, &d.gains))
        .fold(0.0, f64::max);
    println!(
        "offline at u0 {:.2} m/s: K {:.3e}, T {:.3} s; speed gains at most {:.1} % from the offline ones",
        plant.u0,
        plant.k,
        plant.t_s,
        100.0 * worst
    );
    assert!(
        worst < 0.05,
        "the speed gains drifted {:.1} % from the offline ones",
        100.0 * worst
    );
    for d in &applied {
        let at = |name: &str| {
            let i = d.parameter_names.iter().position(|n| n == name).unwrap();
            d.parameters[i]
        };
        let (u, k, t) = (at("u"), at("K_u0"), at("T_u0"));
        println!(
            "t {:.0} s: u {u:.3} m/s, at u0 K {k:.3e}, T {t:.3} s",
            d.t_s
        );
        assert!((u - 1.5).abs() < 0.05, "{d:?}");
        assert!((k / plant.k - 1.0).abs() < 0.02, "{d:?}");
        assert!((t / plant.t_s - 1.0).abs() < 0.02, "{d:?}");
        assert!(d.reason.contains("moved to u0"), "{}", d.reason);
    }
}
