//! Shared test helpers: temporary folders, the binary, and rewriting a log with changes
//! (dropped topics, gaps, duplicates, NaN) the way real recordings go wrong.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_lolo-id"))
}

/// A fresh folder `name` in this test run's own folder.
pub fn tmp(name: &str) -> PathBuf {
    let d = run_dir().join(name);
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

const RUN_PREFIX: &str = "lolo-id-test-";

/// This test run's folder, `lolo-id-test-PID` in the system's temporary folder. A test binary
/// has no exit hook, so the first call removes the folders of runs no longer alive instead: a
/// suite that left its 1–2 GB behind on every run would fill a shared disk.
pub fn run_dir() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        remove_dead_runs();
        let d = std::env::temp_dir().join(format!("{RUN_PREFIX}{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    })
}

/// Removes `lolo-id-test-PID…` folders whose process has ended (Linux's /proc tells; elsewhere
/// nothing is removed).
fn remove_dead_runs() {
    let proc = Path::new("/proc");
    if !proc.join("self").exists() {
        return;
    }
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(rest) = name.strip_prefix(RUN_PREFIX) else {
            continue;
        };
        let pid = rest.split('-').next().unwrap_or("");
        if pid.parse::<u32>().is_ok() && !proc.join(pid).exists() {
            let _ = std::fs::remove_dir_all(entry.path());
        }
    }
}

/// Runs the binary: (success, stdout, stderr).
pub fn run(args: &[&str]) -> (bool, String, String) {
    let out = bin().args(args).output().expect("the binary runs");
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stdout).into(),
        String::from_utf8_lossy(&out.stderr).into(),
    )
}

pub fn shipped_log() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("logs/run.mcap")
}

pub fn shared_data() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/ros2");
    if p.is_dir() {
        Some(p)
    } else {
        eprintln!("skipping: {} is absent", p.display());
        None
    }
}

/// What to do with each message when rewriting a log.
pub enum Edit {
    Keep,
    Drop,
    /// Write it twice.
    Duplicate,
    /// Replace its payload.
    Payload(Vec<u8>),
    /// Change its log time.
    Time(u64),
}

/// Rewrites `src` into `dst` (same schemas, channels and metadata), message by message.
pub fn rewrite(src: &Path, dst: &Path, mut edit: impl FnMut(&str, u64, &[u8]) -> Edit) {
    let data = std::fs::read(src).unwrap();
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .create(std::io::BufWriter::new(std::fs::File::create(dst).unwrap()))
        .unwrap();
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut schemas: BTreeMap<u16, u16> = BTreeMap::new();
    for m in mcap::MessageStream::new(&data).unwrap() {
        let m = m.unwrap();
        let ch = &m.channel;
        let cid = match channels.get(&ch.id) {
            Some(c) => *c,
            None => {
                let sid = match &ch.schema {
                    Some(s) => match schemas.get(&s.id) {
                        Some(id) => *id,
                        None => {
                            let id = w.add_schema(&s.name, &s.encoding, &s.data).unwrap();
                            schemas.insert(s.id, id);
                            id
                        }
                    },
                    None => 0,
                };
                let c = w
                    .add_channel(sid, &ch.topic, &ch.message_encoding, &ch.metadata)
                    .unwrap();
                channels.insert(ch.id, c);
                c
            }
        };
        let header = |t: u64, seq: u32| mcap::records::MessageHeader {
            channel_id: cid,
            sequence: seq,
            log_time: t,
            publish_time: t,
        };
        match edit(&ch.topic, m.log_time, &m.data) {
            Edit::Keep => w
                .write_to_known_channel(&header(m.log_time, m.sequence), &m.data)
                .unwrap(),
            Edit::Drop => {}
            Edit::Duplicate => {
                w.write_to_known_channel(&header(m.log_time, m.sequence), &m.data)
                    .unwrap();
                w.write_to_known_channel(&header(m.log_time, m.sequence), &m.data)
                    .unwrap();
            }
            Edit::Payload(p) => w
                .write_to_known_channel(&header(m.log_time, m.sequence), &p)
                .unwrap(),
            Edit::Time(t) => w
                .write_to_known_channel(&header(t, m.sequence), &m.data)
                .unwrap(),
        }
    }
    let log = lolo_id::log::reader::McapLog::open(src).unwrap();
    for (name, meta) in log.metadata().unwrap() {
        w.write_metadata(&mcap::records::Metadata {
            name,
            metadata: meta,
        })
        .unwrap();
    }
    w.finish().unwrap();
}

/// The entry of loop `name` in a gains.json's `loops`.
pub fn json_loop<'a>(j: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    j["loops"]
        .as_array()
        .and_then(|a| a.iter().find(|l| l["name"] == name))
        .unwrap_or_else(|| panic!("no loop {name} in {j}"))
}

/// The gains.json in the folder `out`.
pub fn gains_json(out: &Path) -> serde_json::Value {
    let p = out.join("gains.json");
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}
