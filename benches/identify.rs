//! Reading and identification benchmark on a one-hour log (plan `long`, recorded first into a
//! temporary folder):
//!
//! (a) the floor: reading the file and decompressing all its chunks (mcap's own indexed
//!     reader, walking the messages without copying or decoding them);
//! (b) messages per second end to end (open + read, from a warm page cache): raw, decoded in
//!     full by the schema-driven decoder, and picked by `FieldPicker` on the fields of the
//!     default topic map (what `estimate` does);
//! (c) the wall time of segment + estimate (`pipeline::estimate_models`);
//! (d) the recursive estimators (RLS and RIV together, as `estimate --recursive` runs them) over
//!     every model's rows of the same log (`ident::recursive::recursive_estimates`).
//!
//! Each figure is the best of three, so that a busy second core does not decide it. Run with
//! `cargo bench --bench identify` (`LOLO_ID_TIMING=1` also prints the stages of (c)). Targets on
//! a 2-core machine: >= 1e6 messages/s decoded, segment + estimate in under 2 s, and the
//! recursive estimators in under 2 s.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use lolo_id::ident::recursive::{recursive_estimates, RecursiveOptions};
use lolo_id::log::cdr::FieldPicker;
use lolo_id::log::reader::McapLog;
use lolo_id::log::topicmap::TopicMap;
use lolo_id::pipeline::{estimate_models, Input};
use lolo_id::record::{record, RecordOptions};
use mcap::sans_io::{IndexedReadEvent, IndexedReader};

/// The shortest of three runs of `f`, with what the last run returned.
fn best_of_3<T>(mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::MAX;
    let mut out = None;
    for _ in 0..3 {
        let t = Instant::now();
        let v = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(v);
    }
    match out {
        Some(v) => (best, v),
        None => unreachable!("three runs"),
    }
}

/// (a): the file read, every chunk decompressed once, the messages walked: `(messages,
/// uncompressed bytes)`.
fn floor(path: &Path) -> (u64, u64) {
    let data = std::fs::read(path).expect("reading the log");
    let summary = mcap::Summary::read(&data)
        .expect("reading the summary")
        .expect("a summary");
    let mut reader = IndexedReader::new(&summary).expect("an indexed reader");
    let (mut n, mut bytes) = (0u64, 0u64);
    while let Some(event) = reader.next_event() {
        match event.expect("reading a chunk") {
            IndexedReadEvent::ReadChunkRequest { offset, length } => {
                let chunk = &data[offset as usize..offset as usize + length];
                reader
                    .insert_chunk_record_data(offset, chunk)
                    .expect("decompressing a chunk");
            }
            IndexedReadEvent::Message { data, .. } => {
                n += 1;
                bytes += data.len() as u64;
            }
        }
    }
    (n, bytes)
}

/// (b), raw: open and read every message without decoding.
fn raw(path: &Path) -> u64 {
    let log = McapLog::open(path).expect("opening the log");
    let mut bytes = 0u64;
    for m in log.raw_messages(None) {
        bytes += m.expect("a message").data.len() as u64;
    }
    std::hint::black_box(bytes);
    log.topics().iter().map(|t| t.count).sum()
}

/// (b), full decoder: open and decode every message into a value tree.
fn full(path: &Path) -> u64 {
    let log = McapLog::open(path).expect("opening the log");
    let mut n = 0;
    for m in log.messages(None) {
        std::hint::black_box(m.expect("a decoded message"));
        n += 1;
    }
    n
}

/// (b), FieldPicker: open, read the topics of the default map and pick their fields.
fn picked(path: &Path, map: &TopicMap) -> u64 {
    let log = McapLog::open(path).expect("opening the log");
    let mut topics = Vec::new();
    let mut pickers = Vec::new();
    for topic in map.topics() {
        if log.topic(&topic).is_none() {
            continue;
        }
        let schema = log.schema(&topic).expect("a schema");
        let fields = map.fields_of(&topic);
        let refs: Vec<&str> = fields.iter().map(String::as_str).collect();
        pickers.push(FieldPicker::new(&schema, &refs).expect("a field picker"));
        topics.push(topic);
    }
    let wanted: Vec<&str> = topics.iter().map(String::as_str).collect();
    let mut out = vec![0.0; 64];
    let mut n = 0;
    for m in log.raw_messages(Some(&wanted)) {
        let m = m.expect("a message");
        let i = wanted
            .iter()
            .position(|t| **t == *m.topic)
            .expect("a wanted topic");
        pickers[i]
            .pick(&m.data, &mut out)
            .expect("picking the fields");
        n += 1;
    }
    std::hint::black_box(&out);
    n
}

fn main() {
    let dir = std::env::temp_dir().join(format!("lolo-id-bench-identify-{}", std::process::id()));
    let path = dir.join("long.mcap");
    let opts = RecordOptions {
        output: path.clone(),
        plan: "long".into(),
        force: true,
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {}).expect("recording the long plan");
    let log = McapLog::open(&path).expect("opening the log");
    let messages: u64 = log.topics().iter().map(|t| t.count).sum();
    println!(
        "log: plan long, {:.0} s simulated, {messages} messages, {:.1} MB ({} topics), recorded in {:.1} s",
        s.run.simulated_s,
        s.written.bytes as f64 / 1e6,
        log.topics().len(),
        s.wall_s
    );
    drop(log);

    let (t, (n, bytes)) = best_of_3(|| floor(&path));
    println!(
        "(a) read + decompress all chunks (mcap IndexedReader, no copy): {t:.3} s, {n} messages, \
         {:.1} MB uncompressed payload = {:.2e} messages/s",
        bytes as f64 / 1e6,
        n as f64 / t
    );
    let (t, n) = best_of_3(|| raw(&path));
    println!(
        "(b) open + raw_messages(None), no decoding:          {t:.3} s = {:.2e} messages/s",
        n as f64 / t
    );
    let (t, n) = best_of_3(|| full(&path));
    println!(
        "(b) open + messages(None), full schema decoder:      {t:.3} s = {:.2e} messages/s (target >= 1e6)",
        n as f64 / t
    );
    let map = TopicMap::lolo();
    let (t, n) = best_of_3(|| picked(&path, &map));
    println!(
        "(b) open + FieldPicker on the lolo map's topics:     {t:.3} s, {n} messages = {:.2e} messages/s (target >= 1e6)",
        n as f64 / t
    );
    let input = Input {
        logs: vec![path.clone()],
        map: None,
        rate_hz: None,
    };
    let (t, (segments, models)) = best_of_3(|| {
        let (_, segs, models) = estimate_models(&input, None).expect("segment + estimate");
        (segs.segments.len(), models.models.len())
    });
    println!(
        "(c) segment + estimate (pipeline::estimate_models):  {t:.3} s, {segments} segments, {models} models (target < 2 s)"
    );
    let (ds, _, fitted) = estimate_models(&input, None).expect("segment + estimate");
    let opts = RecursiveOptions::default();
    let (t, (models, rows)) = best_of_3(|| {
        let ts = recursive_estimates(&ds, &fitted, &opts).expect("the recursive estimators");
        (ts.len(), ts.iter().map(|t| t.samples).sum::<usize>())
    });
    println!(
        "(d) recursive RLS + RIV (recursive_estimates):       {t:.3} s, {models} models, {rows} rows = {:.2e} rows/s (target < 2 s)",
        rows as f64 / t
    );
    let _ = std::fs::remove_dir_all(dir);
}
