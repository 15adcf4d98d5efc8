//! `lolo-id record` end to end: through the binary on real files, and through the library with
//! what was written compared with what the file decodes to.

use std::path::Path;
use std::process::Command;
use std::sync::atomic::AtomicBool;

use lolo_id::log::lolo::{LogWriter, TOPICS};
use lolo_id::log::reader::McapLog;
use lolo_id::record::{prepare, RecordOptions};
use lolo_id::sim::{self, Event, ManeuverEventKind, SimError, Sink};
use lolo_id::vehicle::dynamics::ix;

use crate::common::{bin, run, tmp};

/// Everything the simulation handed to the writer, kept for comparison.
#[derive(Default)]
struct Kept {
    commands: Vec<(u64, f64, f64, f64, f64)>,
    odom: Vec<(u64, [f64; 3], [f64; 3])>,
    depth: Vec<(u64, f64)>,
    truth_u: Vec<(u64, f64)>,
    maneuvers: Vec<(u64, u8, String, u32)>,
}

struct Tee {
    writer: LogWriter,
    kept: Kept,
}

impl Sink for Tee {
    fn record(&mut self, t: u64, e: Event<'_>) -> Result<(), SimError> {
        match e {
            Event::Command(c) => {
                self.kept
                    .commands
                    .push((t, c.n1_rpm, c.n2_rpm, c.rudder_rad, c.elevator_rad))
            }
            Event::Navigation(n) => self
                .kept
                .odom
                .push((t, n.position_ned_m, n.velocity_body_m_s)),
            Event::AttitudeDepth(n) => self.kept.depth.push((t, n.depth_m)),
            Event::Truth(x) => self.kept.truth_u.push((t, x[ix::U])),
            Event::Maneuver(m) => {
                self.kept
                    .maneuvers
                    .push((t, m.event as u8, m.kind.as_str().into(), m.index))
            }
            Event::Feedback(_) | Event::Adaptive(_) => {}
        }
        self.writer.record(t, e)
    }
}

fn series(log: &McapLog, topic: &str, field: &str) -> Vec<(u64, f64)> {
    log.messages(Some(&[topic]))
        .map(|m| {
            let m = m.unwrap();
            (
                m.log_time,
                m.value.get(field).and_then(|v| v.as_f64()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn every_message_decodes_to_what_was_written() {
    let dir = tmp("roundtrip");
    let path = dir.join("run.mcap");
    let opts = RecordOptions {
        output: path.clone(),
        plan: "quick".into(),
        ..RecordOptions::default()
    };
    let (cfg, _) = prepare(&opts).unwrap();
    let writer = LogWriter::create(&path, false, &cfg.vehicle.params, &cfg.noise).unwrap();
    let mut tee = Tee {
        writer,
        kept: Kept::default(),
    };
    sim::run(&cfg, &mut tee, &AtomicBool::new(false), |_| {}).unwrap();
    let kept = tee.kept;
    tee.writer.finish(&[]).unwrap();

    let log = McapLog::open(&path).unwrap();
    // Exactly the LoLo topics, with their types.
    let mut found: Vec<(String, String)> = log
        .topics()
        .iter()
        .map(|t| (t.name.clone(), t.type_name.clone()))
        .collect();
    found.sort();
    let mut want: Vec<(String, String)> = TOPICS
        .iter()
        .map(|(t, ty)| (t.to_string(), ty.to_string()))
        .collect();
    want.sort();
    assert_eq!(found, want);
    // Every message of every topic decodes through the schema-driven path.
    let mut n = 0;
    for m in log.messages(None) {
        m.unwrap();
        n += 1;
    }
    assert!(n > 50_000, "{n} messages");

    // Commands: int32 RPM and float32 angles, exactly as handed over.
    let n1 = series(&log, "/lolo/core/thruster1_cmd", "rpm");
    let de = series(&log, "/lolo/core/elevator_cmd", "data");
    assert_eq!(n1.len(), kept.commands.len());
    for ((t, v), (tk, n1k, _, _, _)) in n1.iter().zip(&kept.commands) {
        assert_eq!((*t, *v), (*tk, *n1k));
    }
    assert_eq!(de.len(), kept.commands.len());
    for ((_, v), (_, _, _, _, dek)) in de.iter().zip(&kept.commands) {
        assert_eq!(*v, *dek as f32 as f64);
    }
    // Odometry: position and body velocity, float64 on the wire.
    let ox = series(&log, "/lolo/dr/odom", "pose.pose.position.x");
    let ou = series(&log, "/lolo/dr/odom", "twist.twist.linear.x");
    assert_eq!(ox.len(), kept.odom.len());
    assert_eq!(ou.len(), kept.odom.len());
    assert!(!kept.odom.is_empty());
    for (((t, x), (_, u)), (tk, p, v)) in ox.iter().zip(&ou).zip(&kept.odom) {
        assert_eq!((*t, *x, *u), (*tk, p[0], v[0]));
    }
    let depth = series(&log, "/lolo/dr/depth", "data");
    assert_eq!(depth, kept.depth);
    let tu = series(&log, "/lolo/sim/truth/odom", "twist.twist.linear.x");
    assert!(!kept.truth_u.is_empty());
    assert_eq!(tu.len(), kept.truth_u.len());
    for ((t, u), (tk, uk)) in tu.iter().zip(&kept.truth_u) {
        assert_eq!((*t, *u), (*tk, *uk as f32 as f64));
    }
    // Header stamps equal the log time.
    for m in log.messages(Some(&["/lolo/core/thruster1_fb"])).take(100) {
        let m = m.unwrap();
        let sec = m
            .value
            .get("header.stamp.sec")
            .and_then(|v| v.as_i64())
            .unwrap();
        let ns = m
            .value
            .get("header.stamp.nanosec")
            .and_then(|v| v.as_u64())
            .unwrap();
        assert_eq!(sec as u64 * 1_000_000_000 + ns, m.log_time);
    }
    // Maneuver annotations: a start and an end per maneuver, in order.
    let ann: Vec<(u64, u8, String, u32)> = log
        .messages(Some(&["/lolo_id/maneuver"]))
        .map(|m| {
            let m = m.unwrap();
            let g = |f: &str| m.value.get(f).cloned().unwrap();
            (
                m.log_time,
                g("event").as_u64().unwrap() as u8,
                g("kind").as_str().unwrap().to_string(),
                g("index").as_u64().unwrap() as u32,
            )
        })
        .collect();
    assert_eq!(ann, kept.maneuvers);
    let starts = ann
        .iter()
        .filter(|a| a.1 == ManeuverEventKind::Start as u8)
        .count();
    assert_eq!(starts, cfg.plan.maneuvers.len());
}

#[test]
fn shipped_log_decodes_and_holds_every_topic() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("logs/run.mcap");
    let log = McapLog::open(&path).unwrap();
    for (topic, ty) in TOPICS {
        let t = log
            .topic(topic)
            .unwrap_or_else(|| panic!("{topic} missing from logs/run.mcap"));
        assert_eq!(&t.type_name, ty);
        assert!(t.count > 0, "{topic} is empty");
    }
    assert_eq!(log.messages(None).filter(|m| m.is_err()).count(), 0);
    let meta: std::collections::BTreeMap<_, _> = log.metadata().unwrap().into_iter().collect();
    let id = &meta["lolo_id"];
    assert_eq!(id["plan"], "autotune");
    assert_eq!(id["scenario"], "nominal");
    assert_eq!(id["interrupted"], "false");
    assert_eq!(id["frame_convention"], "NED/FRD");
    assert!(meta["scenario"]["parameters_toml"].contains("mass_kg"));
    let size = std::fs::metadata(&path).unwrap().len();
    assert!(size < 12_000_000, "logs/run.mcap grew to {size} bytes");
}

#[test]
fn same_seed_gives_the_same_file_and_another_seed_does_not() {
    let dir = tmp("determinism");
    let a = dir.join("a.mcap");
    let b = dir.join("b.mcap");
    let c = dir.join("c.mcap");
    for (p, seed) in [(&a, "3"), (&b, "3"), (&c, "4")] {
        let (ok, _, err) = run(&[
            "record",
            "--plan",
            "quick",
            "--seed",
            seed,
            "-o",
            p.to_str().unwrap(),
        ]);
        assert!(ok, "{err}");
    }
    let (a, b, c) = (
        std::fs::read(a).unwrap(),
        std::fs::read(b).unwrap(),
        std::fs::read(c).unwrap(),
    );
    assert!(a == b, "same seed, different files");
    assert!(a != c, "different seeds, same file");
}

#[test]
fn existing_output_is_kept_without_force_and_folders_are_created() {
    let dir = tmp("force");
    let out = dir.join("new/deeper/run.mcap");
    let o = out.to_str().unwrap();
    let (ok, stdout, err) = run(&["record", "--plan", "quick", "--noise", "none", "-o", o]);
    assert!(ok, "{err}");
    assert!(
        stdout.contains("/lolo/dr/odom") && stdout.contains("simulated"),
        "{stdout}"
    );
    let before = std::fs::read(&out).unwrap();
    let (ok, _, err) = run(&["record", "--plan", "quick", "--seed", "9", "-o", o]);
    assert!(!ok);
    assert!(
        err.contains("already exists") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read(&out).unwrap(),
        before,
        "overwritten without --force"
    );
    let (ok, _, err) = run(&[
        "record", "--plan", "quick", "--seed", "9", "-o", o, "--force",
    ]);
    assert!(ok, "{err}");
    assert_ne!(std::fs::read(&out).unwrap(), before);
}

#[test]
fn bad_names_and_files_get_clear_errors() {
    let dir = tmp("bad");
    let o = dir.join("x.mcap");
    let o = o.to_str().unwrap();
    let (ok, _, err) = run(&["record", "--scenario", "case9", "-o", o]);
    assert!(
        !ok && err.contains("case1-mass") && err.contains("case4-rudder"),
        "{err}"
    );
    let (ok, _, err) = run(&["record", "--plan", "autotun", "-o", o]);
    assert!(
        !ok && err.contains("autotune") && err.contains("quick"),
        "{err}"
    );
    let bad_plan = dir.join("plan.toml");
    std::fs::write(&bad_plan, "name = \"p\"\n[initial]\ndepth_m = \"deep\"\n").unwrap();
    let (ok, _, err) = run(&["record", "--plan", bad_plan.to_str().unwrap(), "-o", o]);
    assert!(
        !ok && err.contains("depth_m") && err.contains("line 3"),
        "{err}"
    );
    let bad_scn = dir.join("s.toml");
    std::fs::write(&bad_scn, "name = \"s\"\nelevator_lift_scale = -1.0\n").unwrap();
    let (ok, _, err) = run(&["record", "--scenario", bad_scn.to_str().unwrap(), "-o", o]);
    assert!(!ok && err.contains("elevator_lift_scale"), "{err}");
    let (ok, _, err) = run(&["record", "--noise", "loud", "-o", o]);
    assert!(!ok && err.contains("loud"), "{err}");
    assert!(!Path::new(o).exists(), "a failed recording left a file");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_plan_that_leaves_the_envelope_is_guarded_and_logged() {
    // Full nose-down elevator for two minutes: without the guard the vehicle would dive far
    // below the 40 m limit; the guard mirrors the excitation and logs it.
    let dir = tmp("guard");
    let plan = dir.join("dive.toml");
    std::fs::write(
        &plan,
        r#"name = "dive"
[initial]
depth_m = 15.0
rpm = 750.0
speed_m_s = 1.5
[guards]
depth_min_m = 3.0
depth_max_m = 25.0
pitch_limit_deg = 30.0
roll_limit_deg = 25.0
[[maneuvers]]
kind = "pitch"
duration_s = 120.0
rpm = 750.0
excitation = { signal = "constant", value = 15.0 }
"#,
    )
    .unwrap();
    let out = dir.join("dive.mcap");
    let (ok, stdout, err) = run(&[
        "record",
        "--plan",
        plan.to_str().unwrap(),
        "--noise",
        "none",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(!stdout.contains(" 0 guard trips"), "{stdout}");
    let log = McapLog::open(&out).unwrap();
    let guards: Vec<String> = log
        .messages(Some(&["/lolo_id/maneuver"]))
        .map(|m| m.unwrap())
        .filter(|m| m.value.get("event").and_then(|v| v.as_u64()) == Some(2))
        .map(|m| {
            m.value
                .get("detail")
                .and_then(|v| v.as_str())
                .unwrap()
                .to_string()
        })
        .collect();
    assert!(guards.iter().any(|g| g.contains("mirrored")), "{guards:?}");
    let depth = series(&log, "/lolo/dr/depth", "data");
    let max = depth.iter().map(|d| d.1).fold(0.0, f64::max);
    // Guarded: the vehicle turns back within a few metres of the limit.
    assert!(max < 25.0 + 5.0, "dived to {max} m");
}

#[test]
fn ctrl_c_finishes_a_valid_log_that_says_it_was_interrupted() {
    let dir = tmp("interrupt");
    let out = dir.join("long.mcap");
    let child = bin()
        .args(["record", "--plan", "long", "-o", out.to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(700));
    let status = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let result = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&result.stderr);
    assert_eq!(result.status.code(), Some(130), "{err}");
    assert!(err.contains("interrupted"), "{err}");
    let log = McapLog::open(&out).unwrap();
    let meta: std::collections::BTreeMap<_, _> = log.metadata().unwrap().into_iter().collect();
    assert_eq!(meta["lolo_id"]["interrupted"], "true");
    let simulated: f64 = meta["lolo_id"]["simulated_s"].parse().unwrap();
    assert!(simulated > 0.0 && simulated < 3980.0, "{simulated}");
    assert_eq!(log.messages(None).filter(|m| m.is_err()).count(), 0);
}
