//! CSV logs whose maneuvers are named as the vehicle names them, or not annotated at all, or
//! whose actuators log no feedback of their own: through the binary (`import csv`, then
//! `segment` and `estimate`), on a log simulated here: a speed step and a 20°/20° zig-zag.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::common::{run, tmp};

const RATE_HZ: f64 = 20.0;
const END_S: f64 = 400.0;
/// The speed step maneuver: its annotation from `STEP_START_S`, the step 10 s later (600 →
/// 1000 RPM), 130 s in all (as a plan would fly it: 10 s held before, 120 s after).
const STEP_START_S: f64 = 60.0;
const STEP_AT_S: f64 = 70.0;
const STEP_END_S: f64 = 190.0;
/// The zig-zag: rudder ±20° switched each time the heading has moved 20° from where it was
/// at the start, five switches, then back to 0 at the next.
const ZIGZAG_START_S: f64 = 200.0;
const ZIGZAG_DEG: f64 = 20.0;

/// A vehicle simulated here, simply: first-order propellers (0.5 s) and rudder (0.2 s), surge
/// u' = (0.0015 n − u)/5 s, yaw rate r' = (0.3 δr − r)/2 s, heading ψ' = r. One row per 50 ms:
/// `t, n_cmd, n, rudder_cmd_deg, rudder_deg, u, r_deg_s, psi_deg, depth, maneuver`. Returns
/// the CSV and the zig-zag's end (the rudder's return), s.
fn simulated_csv() -> (String, f64) {
    let h = 1.0 / RATE_HZ;
    let (mut n, mut delta, mut u, mut r, mut psi) = (600.0f64, 0.0f64, 0.9f64, 0.0f64, 0.0f64);
    let mut rudder_cmd = 0.0f64;
    let mut switches = 0;
    let mut psi0 = None;
    let mut zigzag_end = f64::NAN;
    let mut csv =
        String::from("t,n_cmd,n,rudder_cmd_deg,rudder_deg,u,r_deg_s,psi_deg,depth,maneuver\n");
    for k in 0..(END_S * RATE_HZ) as usize {
        let t = k as f64 * h;
        let n_cmd = if t >= STEP_AT_S { 1000.0 } else { 600.0 };
        if t >= ZIGZAG_START_S && zigzag_end.is_nan() {
            let p0 = *psi0.get_or_insert(psi);
            let dev = (psi - p0).to_degrees();
            if rudder_cmd == 0.0 && switches == 0 {
                rudder_cmd = ZIGZAG_DEG;
            } else if dev * rudder_cmd.signum() >= ZIGZAG_DEG {
                if switches == 5 {
                    rudder_cmd = 0.0;
                    zigzag_end = t;
                } else {
                    rudder_cmd = -rudder_cmd;
                    switches += 1;
                }
            }
        }
        let maneuver = if (STEP_START_S..STEP_END_S).contains(&t) {
            "step_rpm_1000"
        } else if t >= ZIGZAG_START_S && (zigzag_end.is_nan() || t < zigzag_end) {
            "zigzag 20/20"
        } else {
            ""
        };
        let _ = writeln!(
            csv,
            "{t:.2},{n_cmd},{n:.2},{rudder_cmd},{:.3},{u:.4},{:.4},{:.4},10.0,{maneuver}",
            delta.to_degrees(),
            r.to_degrees(),
            psi.to_degrees()
        );
        n += h * (n_cmd - n) / 0.5;
        delta += h * (rudder_cmd.to_radians() - delta) / 0.2;
        u += h * (0.0015 * n - u) / 5.0;
        r += h * (0.3 * delta - r) / 2.0;
        psi += h * r;
    }
    (csv, zigzag_end)
}

/// A CSV map of [`simulated_csv`]'s columns; `maneuvers` is its `[maneuvers]` table (or
/// nothing), `rudder` the column of the rudder's feedback.
fn map(maneuvers: &str, rudder: &str) -> String {
    format!(
        r#"name = "simulated"
frame_convention = "NED/FRD"
[time]
column = "t"
unit = "s"
reference = "relative"
{maneuvers}
[signals]
n1_cmd = {{ column = "n_cmd", unit = "rpm" }}
n2_cmd = {{ column = "n_cmd", unit = "rpm" }}
n1 = {{ column = "n", unit = "rpm" }}
n2 = {{ column = "n", unit = "rpm" }}
rudder_cmd = {{ column = "rudder_cmd_deg", unit = "deg" }}
rudder = {{ column = "{rudder}", unit = "deg" }}
u = {{ column = "u", unit = "m/s" }}
r = {{ column = "r_deg_s", unit = "deg/s" }}
psi = {{ column = "psi_deg", unit = "deg" }}
z = {{ column = "depth", unit = "m", frame = "depth" }}
"#
    )
}

const KINDS: &str =
    "[maneuvers]\ncolumn = \"maneuver\"\nkinds = { zigzag = \"yaw\", step = \"speed\" }";

/// `import csv` with `map_text`, then `segment`: the import's output and the segments.
fn import_and_segment(dir: &Path, name: &str, csv: &str, map_text: &str) -> (String, Vec<Value>) {
    let (c, m, log) = (
        dir.join(format!("{name}.csv")),
        dir.join(format!("{name}.toml")),
        dir.join(format!("{name}.mcap")),
    );
    std::fs::write(&c, csv).unwrap();
    std::fs::write(&m, map_text).unwrap();
    let path = |p: &PathBuf| p.to_str().unwrap().to_string();
    let (ok, out, err) = run(&[
        "import",
        "csv",
        &path(&c),
        "--map",
        &path(&m),
        "-o",
        &path(&log),
    ]);
    assert!(ok, "{err}");
    let segs = dir.join(format!("{name}.segments.json"));
    let (ok, _, err) = run(&["segment", &path(&log), "-o", &path(&segs)]);
    assert!(ok, "{err}");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&segs).unwrap()).unwrap();
    (out, v["segments"].as_array().unwrap().clone())
}

fn span(s: &Value) -> (String, f64, f64) {
    (
        s["kind"].as_str().unwrap().to_string(),
        s["start_s"].as_f64().unwrap(),
        s["end_s"].as_f64().unwrap(),
    )
}

#[test]
fn maneuver_names_take_their_kind_from_the_map() {
    let dir = tmp("csv-kinds");
    let (csv, _) = simulated_csv();
    let (out, segs) = import_and_segment(&dir, "named", &csv, &map(KINDS, "rudder_deg"));
    assert!(out.contains("2 maneuvers annotated"), "{out}");
    assert!(!out.contains("unknown maneuver annotations"), "{out}");
    let named: Vec<(String, String, String)> = segs
        .iter()
        .map(|s| {
            let f = |k: &str| s[k].as_str().unwrap().to_string();
            (f("kind"), f("name"), f("source"))
        })
        .collect();
    assert_eq!(
        named,
        [
            ("speed".into(), "step_rpm_1000".into(), "annotation".into()),
            ("yaw".into(), "zigzag 20/20".into(), "annotation".into())
        ]
    );
    // Without the kinds, the names are not kinds: the import says so by line, and what to do.
    let bare = "[maneuvers]\ncolumn = \"maneuver\"";
    let c = dir.join("bare.csv");
    let m = dir.join("bare.toml");
    std::fs::write(&c, &csv).unwrap();
    std::fs::write(&m, map(bare, "rudder_deg")).unwrap();
    let (ok, out, err) = run(&[
        "import",
        "csv",
        c.to_str().unwrap(),
        "--map",
        m.to_str().unwrap(),
        "-o",
        dir.join("bare.mcap").to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let all = format!("{out}{err}");
    assert!(all.contains("0 maneuvers annotated"), "{all}");
    assert!(all.contains("`step_rpm_1000`: neither a kind"), "{all}");
    assert!(all.contains("[maneuvers] kinds"), "{all}");
}

#[test]
fn zigzags_and_steps_are_detected_where_the_log_has_no_annotations() {
    let dir = tmp("csv-detect");
    let (csv, zigzag_end) = simulated_csv();
    let (_, annotated) = import_and_segment(&dir, "annotated", &csv, &map(KINDS, "rudder_deg"));
    let (_, detected) = import_and_segment(&dir, "detected", &csv, &map("", "rudder_deg"));
    let names: Vec<&str> = detected
        .iter()
        .map(|s| s["name"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        ["speed step (detected)", "zig-zag (detected)"],
        "{detected:#?}"
    );
    assert!(
        zigzag_end > ZIGZAG_START_S + 30.0,
        "the zig-zag ends at {zigzag_end}"
    );
    // Each found maneuver has the kind of its annotated one and starts and ends within one
    // sample period (50 ms, and the annotation's own rounding to the next row) of it.
    let tolerance_s = 0.1;
    let mut worst: f64 = 0.0;
    for (a, d) in annotated.iter().zip(&detected) {
        let ((ka, a0, a1), (kd, d0, d1)) = (span(a), span(d));
        assert_eq!(ka, kd);
        worst = worst.max((a0 - d0).abs()).max((a1 - d1).abs());
    }
    println!("detected maneuvers: starts and ends within {worst:.2} s of the annotated ones");
    assert!(worst <= tolerance_s, "{annotated:#?}\n{detected:#?}");
}

#[test]
fn a_rudder_stepping_between_levels_of_random_size_is_not_a_zigzag() {
    // The rudder switches sides as a zig-zag's does, and the heading has moved ±20° at each
    // switch, but its levels are of random size (as an RTS excitation's are): the window rule
    // finds a yaw maneuver, the zig-zag rule does not.
    let dir = tmp("csv-rts");
    let mut csv =
        String::from("t,n_cmd,n,rudder_cmd_deg,rudder_deg,u,r_deg_s,psi_deg,depth,maneuver\n");
    let levels = [12.0, -5.0, 15.0, -14.0, 3.0, -11.0];
    // Inside the detector's 10 s windows; the first side 10 s, the others 20 s, at ±2°/s.
    let switches = [55.0, 65.0, 85.0, 105.0, 125.0, 145.0, 155.0];
    let mut psi = 0.0f64;
    for k in 0..(200.0 * RATE_HZ) as usize {
        let t = k as f64 / RATE_HZ;
        let side = switches.iter().rposition(|s| t >= *s);
        let rud: f64 = match side {
            Some(i) if i < levels.len() => levels[i],
            _ => 0.0,
        };
        let _ = writeln!(csv, "{t:.2},800,800,{rud},{rud},1.2,0,{psi:.4},10,");
        psi += 2.0 * rud.signum() / RATE_HZ;
    }
    let (_, segs) = import_and_segment(&dir, "rts", &csv, &map("", "rudder_deg"));
    let names: Vec<&str> = segs.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["yaw (detected)"], "{segs:#?}");
}

#[test]
fn a_command_and_feedback_in_one_column_skip_the_actuator_model_and_say_why() {
    let dir = tmp("csv-one-column");
    let (csv, _) = simulated_csv();
    let (c, m, log) = (dir.join("a.csv"), dir.join("a.toml"), dir.join("a.mcap"));
    std::fs::write(&c, &csv).unwrap();
    std::fs::write(&m, map(KINDS, "rudder_cmd_deg")).unwrap();
    let (ok, out, err) = run(&[
        "import",
        "csv",
        c.to_str().unwrap(),
        "--map",
        m.to_str().unwrap(),
        "-o",
        log.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    let all = format!("{out}{err}");
    assert!(
        all.contains("rudder_cmd and rudder are one column (`rudder_cmd_deg`)"),
        "{all}"
    );
    let models = dir.join("models.json");
    let (_, _, err) = run(&[
        "estimate",
        log.to_str().unwrap(),
        "-o",
        models.to_str().unwrap(),
        "--no-rrd",
    ]);
    let v: Value = serde_json::from_str(
        &std::fs::read_to_string(&models).unwrap_or_else(|_| panic!("no models.json: {err}")),
    )
    .unwrap();
    let model = |name: &str| {
        v["models"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["model"] == name)
            .unwrap_or_else(|| panic!("no {name} model"))
            .clone()
    };
    let why = model("rudder")["error"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(
        why.starts_with("skipped: the feedback `rudder` is the command `rudder_cmd` itself"),
        "{why}"
    );
    // The propellers have a feedback of their own: their models are not skipped.
    let other = model("propeller1")["error"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(!other.starts_with("skipped"), "{other}");
}
