//! Decodes the reference ROS 2 bags in `../shared/data/ros2` and compares the result with what
//! the Python reference reader (mcap-ros2-support) produced for them: `expected/NAME.summary.json`
//! (per topic: type, count, first and last log time; or the error the reader raised) and
//! `expected/NAME.first.jsonl` (the first 20 decoded messages of each topic, in file order).
//! The expected files hold no NaN or infinity (Python would write them as bare `NaN` tokens).
//!
//! Without `../shared` the tests say so and pass.

use std::path::{Path, PathBuf};
use std::time::Instant;

use lolo_id::log::cdr::{decode, encode, CdrWriter, FieldPicker, Value};
use lolo_id::log::msgdef::Schema;
use lolo_id::log::reader::McapLog;
use lolo_id::log::schemas::schema_text;
use serde_json::{json, Value as Json};

const FIRST_N: usize = 20;

fn data_dir() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ros2");
    if dir.join("expected").is_dir() {
        Some(dir)
    } else {
        println!("skipping: {} is absent", dir.display());
        None
    }
}

/// `(name, path)` of every bag, sorted.
fn bags(dir: &Path) -> Vec<(String, PathBuf)> {
    let mut bags: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .map(|p| (p.file_stem().unwrap().to_string_lossy().into_owned(), p))
        .collect();
    bags.sort();
    assert!(!bags.is_empty(), "no bags in {}", dir.display());
    bags
}

fn read_json(path: &Path) -> Json {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn read_jsonl(path: &Path) -> Vec<Json> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

/// The first difference between `got` and `want`, with its path. Floats must be the same f64
/// bit for bit (so -0.0 differs from 0.0), and a float never equals an integer.
fn diff(path: &str, got: &Json, want: &Json) -> Option<String> {
    match (got, want) {
        (Json::Number(a), Json::Number(b)) => {
            let same = match (a.is_f64(), b.is_f64()) {
                (true, true) => a.as_f64().map(f64::to_bits) == b.as_f64().map(f64::to_bits),
                (false, false) => a == b,
                _ => false,
            };
            (!same).then(|| format!("{path}: got {a}, want {b}"))
        }
        (Json::Array(a), Json::Array(b)) if a.len() == b.len() => a
            .iter()
            .zip(b)
            .enumerate()
            .find_map(|(i, (x, y))| diff(&format!("{path}[{i}]"), x, y)),
        (Json::Object(a), Json::Object(b)) => {
            if a.keys().ne(b.keys()) {
                let keys =
                    |m: &serde_json::Map<String, Json>| m.keys().cloned().collect::<Vec<_>>();
                return Some(format!("{path}: keys {:?}, want {:?}", keys(a), keys(b)));
            }
            b.iter()
                .find_map(|(k, y)| diff(&format!("{path}.{k}"), &a[k], y))
        }
        _ => (got != want).then(|| format!("{path}: got {got}, want {want}")),
    }
}

#[test]
fn bags_decode_like_the_reference_reader() {
    let Some(dir) = data_dir() else { return };
    for (name, path) in bags(&dir) {
        let summary = read_json(&dir.join(format!("expected/{name}.summary.json")));
        let first = read_jsonl(&dir.join(format!("expected/{name}.first.jsonl")));
        if let Some(err) = summary.get("error").and_then(Json::as_str) {
            // The reference refused the bag: so must we, naming the file and the encoding.
            let found = err
                .split("message encoding ")
                .nth(1)
                .and_then(|s| s.split(',').next())
                .unwrap_or_else(|| panic!("{name}: unexpected reference error {err}"));
            let log = McapLog::open(&path).unwrap();
            let e = log
                .messages(None)
                .find_map(Result::err)
                .expect("an error")
                .to_string();
            assert!(
                e.contains(&format!("`{found}`")) && e.contains(&*path.to_string_lossy()),
                "{name}: {e}"
            );
            assert!(first.is_empty());
            println!("{name}: refused like the reference: {e}");
            continue;
        }
        let log = McapLog::open(&path).unwrap_or_else(|e| panic!("{e}"));
        let mut got_summary = serde_json::Map::new();
        let mut got_first = Vec::new();
        for m in log.messages(None) {
            let m = m.unwrap_or_else(|e| panic!("{e}"));
            let topic = m.topic.to_string();
            let entry = got_summary.entry(topic.clone()).or_insert_with(|| {
                json!({"count": 0, "first_log_time": m.log_time, "last_log_time": m.log_time,
                       "type": log.topic(&topic).unwrap().type_name})
            });
            let count = entry["count"].as_u64().unwrap();
            entry["count"] = json!(count + 1);
            entry["last_log_time"] = json!(m.log_time);
            if count < FIRST_N as u64 {
                got_first.push(
                    json!({"topic": topic, "log_time": m.log_time, "message": m.value.to_json()}),
                );
            }
        }
        let got_summary = Json::Object(got_summary);
        if let Some(d) = diff(&format!("{name}.summary"), &got_summary, &summary) {
            panic!("{d}");
        }
        // The topic list (from the summary section) agrees with the messages.
        for t in log.topics().iter().filter(|t| t.count > 0) {
            assert_eq!(
                Some(t.count),
                summary[&t.name]["count"].as_u64(),
                "{name} {}",
                t.name
            );
        }
        assert_eq!(
            got_first.len(),
            first.len(),
            "{name}: number of first messages"
        );
        for (i, (g, w)) in got_first.iter().zip(&first).enumerate() {
            if let Some(d) = diff(&format!("{name}.first[{i}]"), g, w) {
                panic!("{d}");
            }
        }
        println!(
            "{name}: {} topics and {} first messages match",
            summary.as_object().unwrap().len(),
            first.len()
        );
    }
}

#[test]
fn wrong_rmw_bag_gives_a_clear_error() {
    let Some(dir) = data_dir() else { return };
    let path = dir.join("wrong_rmw_test_0.mcap");
    let log = McapLog::open(&path).unwrap();
    let encodings: Vec<_> = log
        .topics()
        .iter()
        .map(|t| (t.name.as_str(), t.message_encoding.as_str()))
        .collect();
    assert_eq!(
        encodings,
        [
            ("/test_topic", "wrong_format"),
            ("/array_topic", "wrong_format")
        ]
    );
    let e = log.messages(None).next().unwrap().unwrap_err().to_string();
    assert_eq!(
        e,
        format!(
            "{}: topic /test_topic: message encoding is `wrong_format`, expected `cdr`",
            path.display()
        )
    );
    let e = log.schema("/array_topic").unwrap_err().to_string();
    assert!(
        e.ends_with("topic /array_topic: message encoding is `wrong_format`, expected `cdr`"),
        "{e}"
    );
}

/// Every message of every bag encodes back to its original bytes: checks the encoder and
/// that the decoder consumed exactly what the recorder wrote. Two allowed differences, both
/// seen in the bags: some recorders pad the payload to a multiple of 4 bytes (we do not, like
/// the Python writer), and alignment padding may hold garbage where we write zeros (Fast-CDR
/// leaves it uninitialised: the talker bag has an `s` there).
#[test]
fn bag_messages_re_encode_to_the_same_bytes() {
    let Some(dir) = data_dir() else { return };
    for (name, path) in bags(&dir) {
        if name.starts_with("wrong_rmw") {
            continue;
        }
        let log = McapLog::open(&path).unwrap();
        let (mut n, mut padded, mut garbage) = (0, 0, 0);
        for m in log.raw_messages(None) {
            let m = m.unwrap();
            let v = decode(&m.schema, &m.data).unwrap();
            let again = encode(&m.schema, &v).unwrap();
            let at = format!("{name} {} at {}", m.topic, m.log_time);
            let (body, pad) = m.data.split_at(again.len().min(m.data.len()));
            assert_eq!(body.len(), again.len(), "{at}: shorter than re-encoded");
            assert!(
                pad.is_empty() || (pad.len() < 4 && m.data.len() % 4 == 0),
                "{at}: {} bytes left over",
                pad.len()
            );
            let differ: Vec<_> = (0..body.len()).filter(|&i| body[i] != again[i]).collect();
            assert!(
                differ.iter().all(|&i| again[i] == 0),
                "{at}: differs at {differ:?}"
            );
            assert_eq!(decode(&m.schema, &again).unwrap(), v, "{at}");
            n += 1;
            padded += usize::from(!pad.is_empty());
            garbage += usize::from(!differ.is_empty());
        }
        println!("{name}: {n} messages re-encoded ({padded} padded to 4 bytes, {garbage} with non-zero alignment padding)");
    }
}

/// The fast path gives exactly what the full decoder gives.
#[test]
fn field_picker_agrees_with_full_decode() {
    let Some(dir) = data_dir() else { return };
    let log = McapLog::open(dir.join("jackal_imu_odom.mcap")).unwrap();
    let cases: [(&str, &[&str]); 2] = [
        (
            "/jackal_velocity_controller/odom",
            &[
                "twist.twist.linear.x",
                "header.stamp.sec",
                "header.stamp.nanosec",
                "pose.pose.position.x",
                "pose.pose.orientation.w",
                "pose.covariance[35]",
                "twist.twist.angular.z",
                "twist.covariance[0]",
            ],
        ),
        (
            "/imu/data",
            &[
                "orientation.z",
                "angular_velocity.z",
                "linear_acceleration_covariance[8]",
            ],
        ),
    ];
    for (topic, paths) in cases {
        let picker = FieldPicker::new(&log.schema(topic).unwrap(), paths).unwrap();
        let mut out = vec![0.0; paths.len()];
        let mut n = 0;
        for m in log.raw_messages(Some(&[topic])) {
            let m = m.unwrap();
            picker.pick(&m.data, &mut out).unwrap();
            let v = decode(&m.schema, &m.data).unwrap();
            for (path, got) in paths.iter().zip(&out) {
                let want = v.get(path).and_then(Value::as_f64).unwrap();
                assert_eq!(
                    got.to_bits(),
                    want.to_bits(),
                    "{topic} {path} at {}",
                    m.log_time
                );
            }
            n += 1;
        }
        assert_eq!(n, log.topic(topic).unwrap().count);
    }
}

/// Decoding speed; run with `cargo test --release --test ros2_bags -- --ignored --nocapture`.
#[test]
#[ignore]
fn throughput() {
    let rate = |n: usize, t: Instant| n as f64 / t.elapsed().as_secs_f64();
    for ty in [
        "smarc_msgs/msg/ThrusterRPM",
        "smarc_msgs/msg/FloatStamped",
        "nav_msgs/msg/Odometry",
    ] {
        let schema = Schema::parse(ty, &schema_text(ty).unwrap()).unwrap();
        let mut w = CdrWriter::new();
        match ty {
            "smarc_msgs/msg/ThrusterRPM" => {
                w.i32(1200);
            }
            "smarc_msgs/msg/FloatStamped" => {
                w.i32(1).u32(2).string("base_link").f32(0.5);
            }
            _ => {
                w.i32(1).u32(2).string("odom").string("base_link");
                for k in 0..(7 + 36 + 6 + 36) {
                    w.f64(f64::from(k));
                }
            }
        }
        let payload = w.into_bytes();
        let n = 1_000_000;
        let t = Instant::now();
        for _ in 0..n {
            std::hint::black_box(decode(&schema, std::hint::black_box(&payload)).unwrap());
        }
        let full = rate(n, t);
        let last = schema.root().fields.last().unwrap();
        let path = match ty {
            "nav_msgs/msg/Odometry" => "twist.twist.linear.x".to_string(),
            _ => last.name.clone(),
        };
        let picker = FieldPicker::new(&schema, &[path.as_str()]).unwrap();
        let mut out = [0.0];
        let t = Instant::now();
        for _ in 0..n {
            picker
                .pick(std::hint::black_box(&payload), &mut out)
                .unwrap();
        }
        println!(
            "{ty}: decode {full:.3e} msg/s, pick `{path}` {:.3e} msg/s",
            rate(n, t)
        );
    }
    if let Some(dir) = data_dir() {
        let log = McapLog::open(dir.join("jackal_imu_odom.mcap")).unwrap();
        let t = Instant::now();
        let n = log.messages(None).map(Result::unwrap).count();
        println!("jackal_imu_odom: read and decode {:.3e} msg/s", rate(n, t));
    }
}
