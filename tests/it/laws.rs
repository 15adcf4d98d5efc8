//! The laws beyond one PID per loop, through the binary: the gain schedule, the heading
//! allocation (differential drive) and feedback linearisation as `fit` writes them and `record`
//! flies them; `evaluate`'s case 2 against case 1 at the propeller limit, and its studies.

use crate::common::{run, shipped_log, tmp};
use lolo_id::control::laws::{Allocation, Law};
use lolo_id::control::GainSet;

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
