//! The laws beyond one PID per loop, through the binary: the gain schedule, the heading
//! allocation (differential drive) and feedback linearisation as `fit` writes them and `record`
//! flies them; `evaluate`'s case 2 against case 1 at the propeller limit, and its studies.

use crate::common::{run, shipped_log, tmp};
use lolo_id::control::laws::{Allocation, HeadingLinearising, Law};
use lolo_id::control::{Feedback, GainSet, HeadingLoop};

fn read(p: &std::path::Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// `fit` writes every law the models allow into gains.toml (and the ROS 2 file); `record
/// --gains` flies them, also after a user switches a loop to the linearised law.
#[test]
fn the_gain_file_carries_the_laws_and_record_flies_them() {
    let dir = tmp("laws-gains");
    let out = dir.join("fit");
    let (_, stdout, err) = run(&[
        "fit",
        shipped_log().to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-rrd",
    ]);
    let text = read(&out.join("gains.toml"));
    let (g, missing) = GainSet::load(&out.join("gains.toml")).unwrap();
    assert!(missing.is_empty(), "{stdout}\n{err}");
    let s = g.schedule.expect("a schedule");
    assert!(
        s.enabled && s.min_speed_m_s < s.design_speed_m_s && s.design_speed_m_s < s.max_speed_m_s
    );
    let a = g.heading_allocation.expect("a heading allocation");
    assert_eq!(a.mode, Allocation::Combined);
    // θ3 and θ4 are the yaw model's: the same numbers as models.json.
    let models: serde_json::Value = serde_json::from_str(&read(&out.join("models.json"))).unwrap();
    let yaw = models["models"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["model"] == "yaw")
        .unwrap();
    let chosen = yaw["chosen"].as_str().unwrap();
    let th = &yaw["results"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["estimator"] == chosen)
        .unwrap()["params"];
    let find = |name: &str| {
        th.as_array()
            .unwrap()
            .iter()
            .find(|p| p["name"] == name)
            .and_then(|p| p["value"].as_f64())
            .unwrap()
    };
    assert_eq!(a.rudder_authority, find("th3"));
    assert_eq!(a.differential_authority, find("th4"));
    assert!(g.feedback_linearisation.pitch.is_some() && g.feedback_linearisation.speed.is_some());
    assert_eq!((g.speed.law, g.pitch.law), (Law::Pid, Law::Pid));
    let ros = read(&out.join("gains.ros2.yaml"));
    for key in [
        "allocation.mode",
        "feedback_linearisation.th4",
        "schedule.design_speed_m_s",
        "law: \"pid\"",
    ] {
        assert!(
            ros.contains(key),
            "{key} missing from gains.ros2.yaml:\n{ros}"
        );
    }
    // The user switches pitch to the linearised law, and the vehicle flies it.
    let switched = dir.join("switched.toml");
    std::fs::write(
        &switched,
        text.replacen("[pitch]\n", "[pitch]\nlaw = \"feedback_linearised\"\n", 1),
    )
    .unwrap();
    let (g2, _) = GainSet::load(&switched).unwrap();
    assert_eq!(g2.pitch.law, Law::FeedbackLinearised);
    let log = dir.join("flown.mcap");
    let (ok, _, err) = run(&[
        "record",
        "--plan",
        "autotune",
        "--gains",
        switched.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    // A linearised law without its parameters is refused with the reason.
    let broken = dir.join("broken.toml");
    let cut = text.find("[feedback_linearisation.pitch]").unwrap();
    std::fs::write(
        &broken,
        text[..cut].replacen("[pitch]\n", "[pitch]\nlaw = \"feedback_linearised\"\n", 1),
    )
    .unwrap();
    let (ok, _, err) = run(&[
        "record",
        "--gains",
        broken.to_str().unwrap(),
        "-o",
        dir.join("x.mcap").to_str().unwrap(),
    ]);
    assert!(
        !ok && err.contains("[feedback_linearisation.pitch] is missing"),
        "{err}"
    );
}

fn csv_rows(p: &std::path::Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(p).unwrap();
    let headers = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            headers
                .iter()
                .map(String::from)
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &std::collections::HashMap<String, String>, key: &str) -> f64 {
    row[key].parse().unwrap_or(f64::NAN)
}

/// Case 2 (no propeller saturation) differs from case 1 where the limit acts: on the speed
/// step to 97 % of the top speed the case-1 vehicle sits at 1000 RPM for more than a second,
/// the case-2 one never, and follows the design more closely; its log declares no limit and
/// its speed loop has no clamp. The laws' studies all hold.
#[test]
fn case_2_differs_from_case_1_at_the_propeller_limit_and_the_laws_hold() {
    let dir = tmp("laws-evaluate");
    let (ok, stdout, err) = run(&["evaluate", "--cases", "1,2", "-o", dir.to_str().unwrap()]);
    assert!(ok, "{stdout}\n{err}");
    let rows = csv_rows(&dir.join("evaluate.csv"));
    let limit = |case: &str| {
        rows.iter()
            .find(|r| r["case"] == case && r["lp"] == "speed to the limit")
            .unwrap_or_else(|| panic!("no large speed step for case {case}"))
    };
    let (one, two) = (limit("1"), limit("2"));
    assert!(num(one, "tuned_saturated_s") > 1.0, "{one:?}");
    assert_eq!(num(two, "tuned_saturated_s"), 0.0, "{two:?}");
    assert!(
        num(one, "tuned_ise") > num(two, "tuned_ise"),
        "{one:?}\n{two:?}"
    );
    assert!(
        one["verdict"].contains("at the propeller limit for"),
        "{}",
        one["verdict"]
    );
    let g2 = read(&dir.join("case2-mass-nosat.fit/gains.toml"));
    assert!(g2.contains("output_max = inf"), "{g2}");
    let (g, _) = GainSet::load(&dir.join("case2-mass-nosat.fit/gains.toml")).unwrap();
    assert_eq!(g.speed.output_max, f64::INFINITY);
    // The studies: every claim holds, with its rows in laws.csv.
    assert!(
        !stdout.contains("DOES NOT HOLD") && stdout.matches("**holds**").count() == 6,
        "{stdout}"
    );
    let laws = csv_rows(&dir.join("laws.csv"));
    let at = |study: &str, u: &str, variant: &str| {
        laws.iter()
            .find(|r| {
                r["study"].starts_with(study)
                    && r["speed_m_s"].starts_with(u)
                    && r["variant"] == variant
            })
            .unwrap_or_else(|| panic!("no row {study} {u} {variant}"))
    };
    // At 0.3 m/s the propeller difference does most of the turning.
    let combined = at("differential drive", "0.3", "rudders + Δn");
    assert!(num(combined, "peak_dn_rpm") > 100.0 && num(combined, "settling_s").is_finite());
    let stuck = at("rudders stuck", "1.", "Δn alone");
    assert!(num(stuck, "settling_s").is_finite(), "{stuck:?}");
}

/// The feedback-linearised heading law on a vehicle that is exactly its yaw model
/// (ṙ = θ1r + θ2|r|r + θ3u²δr + θ4D + θ_uv·u·v + θ_pq·p·q, ψ̇ = r, ideal rudder), with a sway
/// velocity, roll and pitch rates and a differential thrust that the law must cancel: the
/// closed loop is ψ̈ = v exactly, so the step is the design's ω²/(s² + 2ζωs + ω²) at every
/// speed: for ζ = 1, 1 − (1 + ωt)e^(−ωt). Tolerance 1 % of the step: Euler at 1 ms.
#[test]
fn the_linearised_heading_law_gives_the_design_response_at_every_speed() {
    let (w, z, a) = (0.3_f64, 1.0_f64, 1.0_f64);
    let l = HeadingLinearising {
        th1: -0.05,
        th2: -8.0,
        th3: -0.11,
        th4: 2e-7,
        th_uv: 0.04,
        th_pq: -0.3,
        min_speed_m_s: 0.3,
        kp: (1.0 + 2.0 * z * a) * w * w,
        ki: a * w.powi(3),
        kd: (a + 2.0 * z) * w,
        setpoint_weight: 1.0 / (1.0 + 2.0 * z * a),
    };
    let mut g = GainSet::nominal();
    g.heading.law = Law::FeedbackLinearised;
    g.heading.output_min = -10.0;
    g.heading.output_max = 10.0;
    g.feedback_linearisation.heading = Some(l);
    let (dt, step, d) = (0.001, 0.5, 4.0e4);
    for u in [0.8, 1.5, 2.0] {
        let mut h = HeadingLoop::new(&g);
        let (mut psi, mut r) = (0.0_f64, 0.0_f64);
        let hold = Feedback {
            u,
            ..Feedback::default()
        };
        h.allocated(0.0, &hold, (0.0, d), (-1e9, 1e9), dt);
        let mut worst: f64 = 0.0;
        for k in 0..(60.0 / dt) as usize {
            let t = k as f64 * dt;
            let (v, p, q) = (0.1 * (0.3 * t).sin(), 0.05 * t.cos(), 0.02);
            let fb = Feedback {
                u,
                v,
                p,
                q,
                psi,
                r,
                ..Feedback::default()
            };
            let dr = h.allocated(step, &fb, (0.0, d), (-1e9, 1e9), dt).rudder_rad;
            let rd = l.th1 * r
                + l.th2 * r.abs() * r
                + l.th3 * u * u * dr
                + l.th4 * d
                + l.th_uv * u * v
                + l.th_pq * p * q;
            r += rd * dt;
            psi += r * dt;
            let want = step * (1.0 - (1.0 + w * (t + dt)) * (-w * (t + dt)).exp());
            worst = worst.max((psi - want).abs());
        }
        assert!(worst < 0.01 * step, "u {u}: largest deviation {worst} rad");
    }
}

/// The rudder limit is the acceleration limit: a step too large for the rudder holds it at
/// its limit and the integrator does not wind up (the step ends without overshoot beyond
/// the design's).
#[test]
fn the_linearised_heading_law_keeps_the_rudder_within_its_limit() {
    let l = HeadingLinearising {
        th1: -0.2,
        th2: -2.0,
        th3: -0.1,
        th4: 0.0,
        th_uv: 0.0,
        th_pq: 0.0,
        min_speed_m_s: 0.3,
        kp: 3.0 * 0.25,
        ki: 0.125,
        kd: 1.5,
        setpoint_weight: 1.0 / 3.0,
    };
    let mut g = GainSet::nominal();
    g.heading.law = Law::FeedbackLinearised;
    g.heading.output_min = -0.35;
    g.heading.output_max = 0.35;
    g.feedback_linearisation.heading = Some(l);
    let mut h = HeadingLoop::new(&g);
    let (dt, u) = (0.01, 1.5);
    let (mut psi, mut r, mut peak) = (0.0_f64, 0.0_f64, 0.0_f64);
    let mut largest: f64 = 0.0;
    for _ in 0..(120.0 / dt) as usize {
        let fb = Feedback {
            u,
            psi,
            r,
            ..Feedback::default()
        };
        let dr = h
            .allocated(1.5, &fb, (0.0, 0.0), (-1e9, 1e9), dt)
            .rudder_rad;
        largest = largest.max(dr.abs());
        r += dt * (l.th1 * r + l.th2 * r.abs() * r + l.th3 * u * u * dr);
        psi += r * dt;
        peak = peak.max(psi);
    }
    assert!(largest <= 0.35 + 1e-12, "rudder {largest}");
    assert!((psi - 1.5).abs() < 0.01, "ends at {psi}");
    assert!(peak < 1.5 * 1.05, "peak {peak}: wound up");
}
