//! ROS 2 sqlite3 bags converted to MCAP (`log::rosbag2::convert`) and read back with
//! `McapLog`, compared with the reference decodings of `../shared/data/ros2_sqlite3/expected`
//! (sqlite3 rows deserialised by rosbags 0.11: per topic count, first and last log time,
//! type; the first 20 messages of each topic). Also the helpers the ROS 1 tests share.
//!
//! The shipped log in sqlite3 storage is made with the independent writer of `rosbags`
//! (`pip install rosbags`), when `rosbags-convert` is on the PATH (else those tests say so
//! and pass):
//!
//! ```text
//! rosbags-convert --src logs/run.mcap --dst /tmp/run_sqlite --dst-storage sqlite3
//! rosbags-convert --src /tmp/run_sqlite --dst /tmp/run.bag
//! ```
//!
//! (62 MB each: too big to ship; the tests make them once in the temporary folder.)
//! Without `../shared` the reference tests say so and pass.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;
use std::time::Instant;

use lolo_id::log::convert::{temp_path, Converted, McapOut, TempMcap};
use lolo_id::log::reader::McapLog;
use lolo_id::log::rosbag2;
use lolo_id::log::LogError;
use serde_json::{json, Value as Json};

use super::common::{shipped_log, tmp};

const FIRST_N: usize = 20;

pub fn data_dir(format: &str) -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(format);
    if dir.join("expected").is_dir() {
        Some(dir)
    } else {
        println!("skipping: {} is absent", dir.display());
        None
    }
}

/// Converts with `f` into a temporary MCAP, finished.
pub fn to_mcap(
    source: &Path,
    f: impl FnOnce(&mut McapOut) -> Result<Converted, LogError>,
) -> Result<(TempMcap, Converted), LogError> {
    let tmp = TempMcap {
        path: temp_path(source),
    };
    let mut out = McapOut::create(&tmp.path)?;
    let converted = f(&mut out)?;
    assert_eq!(out.finish()?, converted.messages);
    Ok((tmp, converted))
}

/// Every decoded message of every topic: `(log_time, message as JSON)` in log order.
pub fn per_topic(log: &McapLog) -> BTreeMap<String, Vec<(u64, Json)>> {
    let mut out: BTreeMap<String, Vec<(u64, Json)>> = BTreeMap::new();
    for m in log.messages(None) {
        let m = m.unwrap_or_else(|e| panic!("{e}"));
        out.entry(m.topic.to_string())
            .or_default()
            .push((m.log_time, m.value.to_json()));
    }
    out
}

pub fn read_json(path: &Path) -> Json {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// The reference's first messages, per topic, in order.
pub fn read_first(path: &Path) -> BTreeMap<String, Vec<Json>> {
    let mut out: BTreeMap<String, Vec<Json>> = BTreeMap::new();
    for line in std::fs::read_to_string(path).unwrap().lines() {
        if line.trim().is_empty() {
            continue;
        }
        let j: Json = serde_json::from_str(line).unwrap();
        out.entry(j["topic"].as_str().unwrap().to_string())
            .or_default()
            .push(j);
    }
    out
}

/// The first difference between `got` and `want`, with its path. Floats must be the same f64
/// bit for bit, and a float never equals an integer (as in ros2_bags.rs).
pub fn diff(path: &str, got: &Json, want: &Json) -> Option<String> {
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

/// `log` against the reference `expected/NAME.summary.json` and `NAME.first.jsonl`. The
/// reference lists message constants as fields: those of each topic's root type are taken
/// out of it first. Reference messages that are `null` (a type its store lacked) are not
/// compared. Returns the number of compared messages.
pub fn check_against_reference(name: &str, log: &McapLog, expected: &Path) -> usize {
    let summary = read_json(&expected.join(format!("{name}.summary.json")));
    let first = read_first(&expected.join(format!("{name}.first.jsonl")));
    let got = per_topic(log);
    let mut got_summary = serde_json::Map::new();
    for (topic, msgs) in &got {
        got_summary.insert(
            topic.clone(),
            json!({"count": msgs.len(), "first_log_time": msgs[0].0,
                   "last_log_time": msgs[msgs.len() - 1].0,
                   "type": log.topic(topic).unwrap().type_name}),
        );
    }
    if let Some(d) = diff(
        &format!("{name}.summary"),
        &Json::Object(got_summary),
        &summary,
    ) {
        panic!("{d}");
    }
    let mut compared = 0;
    for (topic, want) in &first {
        let constants: Vec<String> = log
            .schema(topic)
            .unwrap()
            .root()
            .constants
            .iter()
            .map(|c| c.name.clone())
            .collect();
        assert_eq!(want.len(), FIRST_N.min(got[topic].len()), "{name} {topic}");
        for (i, (w, (time, g))) in want.iter().zip(&got[topic]).enumerate() {
            let at = format!("{name} {topic}[{i}]");
            assert_eq!(w["log_time"].as_u64(), Some(*time), "{at}");
            let mut w = w["message"].clone();
            if w.is_null() {
                continue;
            }
            if let Some(obj) = w.as_object_mut() {
                obj.retain(|k, _| !constants.contains(k));
            }
            if let Some(d) = diff(&at, g, &w) {
                panic!("{d}");
            }
            compared += 1;
        }
    }
    compared
}

#[test]
fn sqlite_bags_decode_like_the_reference() {
    let Some(dir) = data_dir("ros2_sqlite3") else {
        return;
    };
    for name in ["talker", "multiple_files"] {
        let bag = dir.join(name);
        let (mcap, converted) =
            to_mcap(&bag, |out| rosbag2::convert(&bag, &[], out)).unwrap_or_else(|e| panic!("{e}"));
        let log = McapLog::open(&mcap.path).unwrap();
        let n = check_against_reference(name, &log, &dir.join("expected"));
        assert!(n > 0, "{name}: nothing compared");
        println!(
            "{name}: {} messages, {n} compared; warnings {:?}",
            converted.messages, converted.warnings
        );
    }
}

/// talker.db3's message_definitions table holds placeholders (`uint8 level` for
/// rcl_interfaces/msg/Log): it is used where it fits, the built-in text where it does not.
#[test]
fn a_placeholder_definition_in_the_bag_is_replaced_with_a_warning() {
    let Some(dir) = data_dir("ros2_sqlite3") else {
        return;
    };
    let bag = dir.join("talker/talker.db3");
    let (mcap, converted) = to_mcap(&bag, |out| rosbag2::convert(&bag, &[], out)).unwrap();
    assert_eq!((converted.messages, converted.channels), (20, 2));
    let [w] = &converted.warnings[..] else {
        panic!("{:?}", converted.warnings)
    };
    assert!(
        w.starts_with(
            "topic /rosout (rcl_interfaces/msg/Log): the definition from the bag's \
                       message_definitions table does not fit"
        ) && w.ends_with("used the definition from the built-in definitions"),
        "{w}"
    );
    let log = McapLog::open(&mcap.path).unwrap();
    assert_eq!(log.schema("/topic").unwrap().root().fields[0].name, "data");
    // No messages, and its definition in the table is incomplete (`Parameter[]` undefined):
    // nothing to convert, nothing said.
    assert!(log.topic("/parameter_events").is_none());
}

/// convert_a's types (test_msgs) are neither in the bag nor built in: refused with what to
/// do, then converted with their .msg files (taken from ros2/cdr_test_0.mcap's schemas).
#[test]
fn types_without_definition_need_msg_path() {
    let Some(dir) = data_dir("ros2_sqlite3") else {
        return;
    };
    let bag = dir.join("convert_a");
    let e = to_mcap(&bag, |out| rosbag2::convert(&bag, &[], out))
        .unwrap_err()
        .to_string();
    for part in [
        "no message could be converted",
        "topic a_empty (test_msgs/msg/Empty): 100 messages left out",
        "give --msg-path DIR with DIR/test_msgs/msg/BasicTypes.msg",
    ] {
        assert!(e.contains(part), "{part}: {e}");
    }
    let msgs = tmp("convert_a_msgs");
    std::fs::create_dir_all(msgs.join("test_msgs/msg")).unwrap();
    let reference = McapLog::open(dir.join("../ros2/cdr_test_0.mcap")).unwrap();
    let basic = schema_record(&reference, "test_msgs/msg/BasicTypes");
    std::fs::write(msgs.join("test_msgs/msg/BasicTypes.msg"), basic).unwrap();
    std::fs::write(msgs.join("test_msgs/msg/Empty.msg"), "").unwrap();
    let (mcap, converted) = to_mcap(&bag, |out| {
        rosbag2::convert(&bag, std::slice::from_ref(&msgs), out)
    })
    .unwrap();
    assert_eq!(converted.warnings, Vec::<String>::new());
    let log = McapLog::open(&mcap.path).unwrap();
    check_against_reference("convert_a", &log, &dir.join("expected"));
    let got = per_topic(&log);
    // rosbags, given the same definition, decodes each BasicTypes message so.
    let want = json!({"bool_value": false, "byte_value": 0, "char_value": 0, "float32_value": 0.0,
        "float64_value": 0.0, "int16_value": 0, "int32_value": 0, "int64_value": 0,
        "int8_value": 0, "uint16_value": 0, "uint32_value": 0, "uint64_value": 0,
        "uint8_value": 100});
    for (time, v) in &got["b_basictypes"] {
        assert_eq!(diff(&format!("b_basictypes at {time}"), v, &want), None);
    }
    assert!(got["a_empty"].iter().all(|(_, v)| *v == json!({})));
    std::fs::remove_dir_all(&msgs).unwrap();
}

/// The ros2msg text of the schema named `type_name` in an MCAP.
fn schema_record(log: &McapLog, type_name: &str) -> String {
    let bytes = std::fs::read(log.path()).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let schema = summary
        .schemas
        .values()
        .find(|s| s.name == type_name)
        .unwrap();
    let text = String::from_utf8(schema.data.to_vec()).unwrap();
    text.split("\n=====").next().unwrap().to_string()
}

/// A bag in the layout of rosbag2's sqlite3 storage (before Iron: no definitions table), with
/// `(topic, type)` topics and `(topic index, timestamp, CDR)` messages.
pub fn write_db3(path: &Path, topics: &[(&str, &str)], messages: &[(usize, i64, Vec<u8>)]) {
    let _ = std::fs::remove_file(path);
    let db = rusqlite::Connection::open(path).unwrap();
    db.execute_batch(
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,
           serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);
         CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,
           timestamp INTEGER NOT NULL, data BLOB NOT NULL);
         CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
    )
    .unwrap();
    for (i, (name, ty)) in topics.iter().enumerate() {
        db.execute(
            "INSERT INTO topics VALUES (?1, ?2, ?3, 'cdr', '')",
            rusqlite::params![i as i64 + 1, name, ty],
        )
        .unwrap();
    }
    for (t, time, data) in messages {
        db.execute(
            "INSERT INTO messages (topic_id, timestamp, data) VALUES (?1, ?2, ?3)",
            rusqlite::params![*t as i64 + 1, time, data],
        )
        .unwrap();
    }
}

fn cdr_string(s: &str) -> Vec<u8> {
    let mut w = lolo_id::log::cdr::CdrWriter::new();
    w.string(s);
    w.into_bytes()
}

#[test]
fn a_type_without_definition_is_left_out_with_a_warning_when_others_convert() {
    let dir = tmp("sqlite_missing_type");
    let db3 = dir.join("bag_0.db3");
    let topics = [
        ("/chatter", "std_msgs/msg/String"),
        ("/sonar", "acme_msgs/msg/Ping"),
    ];
    let messages: Vec<_> = (0..10)
        .map(|k| (k % 2, 1000 + k as i64, cdr_string(&format!("m{k}"))))
        .collect();
    write_db3(&db3, &topics, &messages);
    let (mcap, converted) = to_mcap(&db3, |out| rosbag2::convert(&dir, &[], out)).unwrap();
    assert_eq!((converted.messages, converted.channels), (5, 1));
    assert_eq!(
        converted.warnings,
        [
            "topic /sonar (acme_msgs/msg/Ping): 5 messages left out: no definition of \
          acme_msgs/msg/Ping; give --msg-path DIR with DIR/acme_msgs/msg/Ping.msg (e.g. the \
          `share` folder of the ROS 2 workspace that built it)"
        ]
    );
    let got = per_topic(&McapLog::open(&mcap.path).unwrap());
    let times: Vec<u64> = got["/chatter"].iter().map(|(t, _)| *t).collect();
    assert_eq!(times, [1000, 1002, 1004, 1006, 1008]);
    assert_eq!(got["/chatter"][4].1, json!({"data": "m8"}));
    // Only the unknown type: an error, naming it.
    write_db3(&db3, &topics[1..], &[(0, 5, cdr_string("x"))]);
    let e = to_mcap(&db3, |out| rosbag2::convert(&db3, &[], out)).unwrap_err();
    assert!(
        e.to_string()
            .contains("no message could be converted: topic /sonar (acme_msgs/msg/Ping)"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A split bag's files are merged by timestamp, whatever order the rows have in each file.
#[test]
fn split_bag_files_merge_in_time_order() {
    let dir = tmp("sqlite_split");
    let t = [
        ("/chatter", "std_msgs/msg/String"),
        ("/idle", "std_msgs/msg/Float64"),
    ];
    let msg = |k: i64| (0, k, cdr_string(&k.to_string()));
    write_db3(&dir.join("b_0.db3"), &t, &[msg(30), msg(10), msg(50)]);
    write_db3(&dir.join("b_1.db3"), &t, &[msg(20), msg(40)]);
    let (mcap, converted) = to_mcap(&dir, |out| rosbag2::convert(&dir, &[], out)).unwrap();
    assert_eq!((converted.messages, converted.channels), (5, 2));
    let log = McapLog::open(&mcap.path).unwrap();
    // A topic without messages still has its channel.
    assert_eq!(log.topic("/idle").map(|t| t.count), Some(0));
    let got = per_topic(&log);
    let data: Vec<_> = got["/chatter"]
        .iter()
        .map(|(t, v)| (*t, v["data"].clone()))
        .collect();
    let want: Vec<_> = [10, 20, 30, 40, 50]
        .map(|k| (k as u64, json!(k.to_string())))
        .into();
    assert_eq!(data, want);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A .db3 cut at many points: a clear error naming the file, or the messages that can be
/// read (each one equal to the same message of the whole file) with a warning; never a panic.
#[test]
fn a_truncated_db3_gives_a_clear_error_or_a_prefix() {
    let Some(dir) = data_dir("ros2_sqlite3") else {
        return;
    };
    let whole = dir.join("multiple_files/multiple_files_0.db3");
    let (full, _) = to_mcap(&whole, |out| rosbag2::convert(&whole, &[], out)).unwrap();
    let all = per_topic(&McapLog::open(&full.path).unwrap())["/chatter"].clone();
    let bytes = std::fs::read(&whole).unwrap();
    let work = tmp("sqlite_truncated");
    let (mut errors, mut prefixes) = (0, 0);
    for cut in [
        0,
        10,
        100,
        4096,
        5000,
        8192,
        20_000,
        30_000,
        40_000,
        50_000,
        60_000,
        70_000,
        80_000,
        bytes.len() - 1,
    ] {
        let path = work.join(format!("cut_{cut}.db3"));
        std::fs::write(&path, &bytes[..cut]).unwrap();
        match to_mcap(&path, |out| rosbag2::convert(&path, &[], out)) {
            Err(e) => {
                let e = e.to_string();
                assert!(e.contains(&*path.to_string_lossy()), "cut at {cut}: {e}");
                println!("cut at {cut}: error: {e}");
                errors += 1;
            }
            Ok((mcap, converted)) => {
                let got = per_topic(&McapLog::open(&mcap.path).unwrap());
                let got = got.get("/chatter").cloned().unwrap_or_default();
                assert_eq!(got[..], all[..got.len()], "cut at {cut}: not a prefix");
                if got.len() < all.len() {
                    assert!(
                        converted
                            .warnings
                            .iter()
                            .any(|w| w.contains("was cut short")),
                        "cut at {cut}: {:?}",
                        converted.warnings
                    );
                    prefixes += 1;
                }
                println!(
                    "cut at {cut}: {} of {} messages; {:?}",
                    got.len(),
                    all.len(),
                    converted.warnings
                );
            }
        }
    }
    // Cuts in the first pages (schema, topics) are errors; later ones give the messages
    // before the cut.
    assert!(
        errors >= 3 && prefixes >= 4,
        "{errors} errors, {prefixes} prefixes"
    );
    std::fs::remove_dir_all(&work).unwrap();
}

/// Serialises the runs of `rosbags-convert`: the shipped log is converted once per machine.
static ROSBAGS: Mutex<()> = Mutex::new(());

/// The shipped log converted by rosbags into `name` (`run_sqlite`, `run.bag`, or the sqlite3 bags
/// compressed with zstd `run_sqlite_zstd_file` and `run_sqlite_zstd_message`) in the temporary
/// folder, made if absent; None (with a message) when rosbags-convert is missing.
pub fn shipped_converted(name: &str) -> Option<PathBuf> {
    let _guard = ROSBAGS.lock().unwrap_or_else(|e| e.into_inner());
    let len = std::fs::metadata(shipped_log()).unwrap().len();
    let dir = std::env::temp_dir().join(format!("lolo-id-rosbags-{len}"));
    std::fs::create_dir_all(&dir).unwrap();
    let sqlite = dir.join("run_sqlite");
    let zstd = |mode| {
        [
            "--dst-storage",
            "sqlite3",
            "--compress",
            "zstd",
            "--compress-mode",
            mode,
        ]
    };
    let (file, message) = (zstd("file"), zstd("message"));
    let steps: [(PathBuf, PathBuf, &[&str]); 4] = [
        (shipped_log(), sqlite.clone(), &["--dst-storage", "sqlite3"]),
        (sqlite.clone(), dir.join("run.bag"), &[]),
        (shipped_log(), dir.join("run_sqlite_zstd_file"), &file),
        (shipped_log(), dir.join("run_sqlite_zstd_message"), &message),
    ];
    for (src, dst, more) in steps {
        if dst.exists() {
            continue;
        }
        // Written under another name, then renamed: a run cut short leaves no half bag.
        let part = dir.join(format!(
            "part-{}",
            dst.file_name().unwrap().to_string_lossy()
        ));
        let _ = std::fs::remove_dir_all(&part);
        let _ = std::fs::remove_file(&part);
        let out = Command::new("rosbags-convert")
            .arg("--src")
            .arg(&src)
            .arg("--dst")
            .arg(&part)
            .args(more)
            .output();
        match out {
            Ok(o) if o.status.success() => std::fs::rename(&part, &dst).unwrap(),
            Ok(o) => panic!(
                "rosbags-convert {}: {}",
                src.display(),
                String::from_utf8_lossy(&o.stderr)
            ),
            Err(_) => {
                println!("skipping: rosbags-convert is not installed (pip install rosbags)");
                return None;
            }
        }
    }
    Some(dir.join(name))
}

/// Every message of the MCAP the converted log came from, per topic, against the converted
/// log's: the same counts per topic and the same decoded values, after `adjust` (for what the
/// format changes).
pub fn same_as_shipped(converted: &McapLog, adjust: impl Fn(&mut Json)) {
    let original = per_topic(&McapLog::open(shipped_log()).unwrap());
    let mut got = per_topic(converted);
    let counts = |m: &BTreeMap<String, Vec<(u64, Json)>>| -> Vec<(String, usize)> {
        m.iter().map(|(t, v)| (t.clone(), v.len())).collect()
    };
    assert_eq!(counts(&got), counts(&original));
    for (topic, msgs) in &mut got {
        for (k, ((time, g), (want_time, want))) in msgs.iter_mut().zip(&original[topic]).enumerate()
        {
            adjust(g);
            assert_eq!(time, want_time, "{topic}[{k}]");
            if let Some(d) = diff(&format!("{topic}[{k}]"), g, want) {
                panic!("{d}");
            }
        }
    }
}

/// The shipped log through rosbags into a sqlite3 bag, plain and compressed with zstd in file
/// and in message mode: every message decodes as in the MCAP.
#[test]
fn shipped_log_through_rosbags_sqlite_decodes_as_the_mcap() {
    for name in [
        "run_sqlite",
        "run_sqlite_zstd_file",
        "run_sqlite_zstd_message",
    ] {
        let Some(bag) = shipped_converted(name) else {
            return;
        };
        let (mcap, converted) = to_mcap(&bag, |out| rosbag2::convert(&bag, &[], out)).unwrap();
        assert_eq!(converted.warnings, Vec::<String>::new(), "{name}");
        same_as_shipped(&McapLog::open(&mcap.path).unwrap(), |_| {});
    }
}

/// The name of the one file in `dir` whose name ends with `suffix`.
fn only_file(dir: &Path, suffix: &str) -> String {
    let names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(suffix))
        .collect();
    assert_eq!(names.len(), 1, "{}: {names:?}", dir.display());
    names[0].clone()
}

/// A file-mode bag whose .db3.zstd is cut: the part that decompressed is read, with a warning
/// naming the file; a message-mode bag with damaged frames leaves those messages out, saying how
/// many. Through the binary: `doctor` reports, never panics.
#[test]
fn a_compressed_bag_cut_or_damaged_gives_its_readable_part_with_a_warning() {
    let (Some(file), Some(message)) = (
        shipped_converted("run_sqlite_zstd_file"),
        shipped_converted("run_sqlite_zstd_message"),
    ) else {
        return;
    };
    let dir = super::common::tmp("zstd-damaged");
    let cut = dir.join("cut");
    std::fs::create_dir_all(&cut).unwrap();
    std::fs::copy(file.join("metadata.yaml"), cut.join("metadata.yaml")).unwrap();
    let packed_name = only_file(&file, ".db3.zstd");
    let packed = std::fs::read(file.join(&packed_name)).unwrap();
    std::fs::write(cut.join(&packed_name), &packed[..packed.len() * 3 / 4]).unwrap();
    match to_mcap(&cut, |out| rosbag2::convert(&cut, &[], out)) {
        Ok((_, c)) => assert!(
            c.warnings.iter().any(|w| w.contains("was cut or damaged")) && c.messages > 0,
            "{:?}",
            c.warnings
        ),
        Err(e) => assert!(e.to_string().contains(&packed_name), "{e}"),
    }
    let (_, _, err) = super::common::run(&["doctor", cut.to_str().unwrap()]);
    assert!(!err.contains("panicked"), "{err}");
    // Message mode: the first bytes of every 50th message's frame overwritten.
    let bad = dir.join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::copy(message.join("metadata.yaml"), bad.join("metadata.yaml")).unwrap();
    let db_name = only_file(&message, ".db3");
    let db = bad.join(&db_name);
    std::fs::copy(message.join(&db_name), &db).unwrap();
    let conn = rusqlite::Connection::open(&db).unwrap();
    let n = conn
        .execute(
            "UPDATE messages SET data = CAST(X'00000000' || substr(data, 5) AS BLOB) WHERE id % 50 = 0",
            [],
        )
        .unwrap();
    drop(conn);
    let (_, c) = to_mcap(&bad, |out| rosbag2::convert(&bad, &[], out)).unwrap();
    assert!(
        c.warnings
            .iter()
            .any(|w| w.contains(&format!("{n} messages whose zstd frame does not unpack"))),
        "{n}: {:?}",
        c.warnings
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Conversion speed; run with `cargo test --release --test it sqlite_bags::throughput --
/// --ignored --nocapture`. MB/s of input (the .db3 files' size) over the whole conversion,
/// the MCAP written and finished.
#[test]
#[ignore]
fn throughput() {
    let Some(bag) = shipped_converted("run_sqlite") else {
        return;
    };
    let size: u64 = std::fs::read_dir(&bag)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    for _ in 0..3 {
        let t = Instant::now();
        let (_mcap, c) = to_mcap(&bag, |out| rosbag2::convert(&bag, &[], out)).unwrap();
        let s = t.elapsed().as_secs_f64();
        println!(
            "run_sqlite: {:.1} MB in {s:.3} s: {:.0} MB/s, {:.0} messages/s",
            size as f64 / 1e6,
            size as f64 / 1e6 / s,
            c.messages as f64 / s
        );
    }
}

/// Any of many bytes of a .db3 flipped: a result or an error, never a panic.
#[test]
fn a_flipped_byte_anywhere_never_panics() {
    let Some(dir) = data_dir("ros2_sqlite3") else {
        return;
    };
    let bytes = std::fs::read(dir.join("talker/talker.db3")).unwrap();
    let work = tmp("sqlite_flipped");
    let bad = work.join("bad.db3");
    let (mut ok, mut errors) = (0, 0);
    for pos in (0..bytes.len()).step_by(37) {
        let mut b = bytes.clone();
        b[pos] ^= 0xff;
        std::fs::write(&bad, &b).unwrap();
        match to_mcap(&bad, |out| rosbag2::convert(&bad, &[], out)) {
            Ok(_) => ok += 1,
            Err(_) => errors += 1,
        }
    }
    println!("{ok} converted, {errors} refused");
    assert!(ok > 0 && errors > 0);
    std::fs::remove_dir_all(&work).unwrap();
}

/// The gains of `fit LOG --spec SPEC` without the lines that name the log (the header comments
/// and the gain set's name).
fn fitted_gains(log: &Path, spec: &Path, out: &Path) -> String {
    let (ok, _, err) = super::common::run(&[
        "fit",
        log.to_str().unwrap(),
        "--spec",
        spec.to_str().unwrap(),
        "--no-rrd",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(ok, "fit {}: {err}", log.display());
    std::fs::read_to_string(out.join("gains.toml"))
        .unwrap()
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("name = "))
        .map(|l| format!("{l}\n"))
        .collect()
}

/// The shipped log converted by an independent writer (rosbags) to a sqlite3 bag (plain, and
/// compressed with zstd in file and message mode) and to a ROS 1 bag fits to the same gains as
/// the MCAP. rosbags does not carry MCAP metadata records over, so
/// the vehicle's limits (which the MCAP declares in its metadata) are given in the spec to all
/// three; without them the limits of the converted logs are guessed from the data.
#[test]
fn logs_converted_by_rosbags_fit_to_the_gains_of_the_mcap() {
    let Some(sqlite) = shipped_converted("run_sqlite") else {
        return;
    };
    let Some(ros1) = shipped_converted("run.bag") else {
        return;
    };
    let dir = super::common::tmp("converted-fit");
    let spec = dir.join("limits.toml");
    std::fs::write(
        &spec,
        "[limits]\nmax_rpm = 1000\nmin_rpm = -1000\nfin_limit_deg = 20\nfin_rate_deg_s = 30\n",
    )
    .unwrap();
    let want = fitted_gains(&shipped_log(), &spec, &dir.join("mcap.fit"));
    assert!(want.contains("kp = "), "{want}");
    let compressed = ["run_sqlite_zstd_file", "run_sqlite_zstd_message"].map(shipped_converted);
    let [Some(zfile), Some(zmessage)] = compressed else {
        return;
    };
    for (name, log) in [
        ("sqlite3", &sqlite),
        ("ros1", &ros1),
        ("sqlite3 zstd file", &zfile),
        ("sqlite3 zstd message", &zmessage),
    ] {
        let got = fitted_gains(log, &spec, &dir.join(format!("{name}.fit")));
        assert_eq!(got, want, "{name}: {}", log.display());
    }
}

/// Through the binary: `doctor` on a bag whose types lolo-id does not know says to give
/// `--msg-path`, and with the folder of their .msg files lists the topics.
#[test]
fn doctor_takes_msg_path_for_types_it_does_not_know() {
    let Some(dir) = data_dir("ros2_sqlite3") else {
        return;
    };
    let bag = dir.join("convert_a");
    let (ok, _, err) = super::common::run(&["doctor", bag.to_str().unwrap()]);
    assert!(!ok);
    assert!(
        err.contains("give --msg-path DIR with DIR/test_msgs/msg/BasicTypes.msg"),
        "{err}"
    );
    let msgs = tmp("convert_a_msgs_cli");
    std::fs::create_dir_all(msgs.join("test_msgs/msg")).unwrap();
    let reference = McapLog::open(dir.join("../ros2/cdr_test_0.mcap")).unwrap();
    let basic = schema_record(&reference, "test_msgs/msg/BasicTypes");
    std::fs::write(msgs.join("test_msgs/msg/BasicTypes.msg"), basic).unwrap();
    std::fs::write(msgs.join("test_msgs/msg/Empty.msg"), "").unwrap();
    let (ok, out, err) = super::common::run(&[
        "doctor",
        bag.to_str().unwrap(),
        "--msg-path",
        msgs.to_str().unwrap(),
    ]);
    assert!(ok, "{err}");
    assert!(out.contains("test_msgs/msg/BasicTypes"), "{out}");
    std::fs::remove_dir_all(&msgs).unwrap();
}

/// `doctor` on a bag folder gives the size of its files (metadata.yaml and the .db3 files),
/// not the folder entry's.
#[test]
fn doctor_gives_a_bag_folders_size() {
    let Some(bag) = shipped_converted("run_sqlite") else {
        return;
    };
    let bytes: u64 = std::fs::read_dir(&bag)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    let (ok, out, err) = super::common::run(&["doctor", bag.to_str().unwrap()]);
    assert!(ok, "{err}");
    let want = format!("{}: {:.2} MB, ROS 2 bag", bag.display(), bytes as f64 / 1e6);
    assert!(bytes > 1_000_000 && out.contains(&want), "{want}\n{out}");
}
