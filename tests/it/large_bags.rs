//! Bounded memory on a large bag (issue 12): a bag generated here ([`write_big_bag`]: the
//! shipped log's topics sharing every chunk with 1 MiB camera images, about 500 MB, or
//! `LOLO_ID_LARGE_BAG_MB`) is read by every command that reads a log (doctor, segment,
//! estimate, fit, survey) in well under [`PEAK_RSS_LIMIT`] of resident memory, gives the
//! models the shipped log alone gives, and, cut in the middle, still yields every message of
//! the chunks before the cut; a bag of 200 000 small chunks is read with a chunk index of a
//! few dozen bytes a chunk. The files live in a temporary folder and are removed at the end
//! (kept, and named, with `LOLO_ID_KEEP_BAGS` set). The figures for a 10 GB bag:
//! `cargo bench --bench large_bag`.

use std::collections::BTreeMap;
use std::path::Path;

use lolo_id::log::reader::McapLog;

use crate::big_bag::{
    run_measured, write_big_bag, write_many_chunks, BigBag, Measured, IMAGE_TOPIC,
};
use crate::common::{bin, shipped_log, tmp};

/// The goal for a 10 GB bag; the reader's resident set does not grow with the size of
/// the file, so a 500 MB bag must stay under it too (`estimate` peaks at about 44 MB here;
/// before, the reader held the whole file; `doctor` held it until issue 20: 485–503 MB on a
/// 466 MB bag).
const PEAK_RSS_LIMIT: u64 = 250_000_000;

/// Size of the generated bag: 500 MB by default (above the limit, so that a command holding
/// the file would fail), a few seconds to write and to read.
fn bag_bytes() -> u64 {
    std::env::var("LOLO_ID_LARGE_BAG_MB")
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .unwrap_or(500)
        * 1_000_000
}

/// Removes the test's folder, unless `LOLO_ID_KEEP_BAGS` is set (to measure other builds on
/// the same files).
fn remove(dir: &Path) {
    if std::env::var_os("LOLO_ID_KEEP_BAGS").is_some() {
        eprintln!("kept {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(dir);
    }
}

/// `lolo-id ARGS`, measured.
fn lolo_id(name: &str, args: &[&str]) -> Measured {
    let mut cmd = bin();
    cmd.args(args);
    let m = run_measured(cmd);
    assert!(
        m.success,
        "lolo-id {args:?} failed:\n{}\n{}",
        m.stdout, m.stderr
    );
    assert!(
        m.peak_rss > 0,
        "lolo-id {args:?} did not report its peak resident set"
    );
    eprintln!(
        "{name}: peak resident {:.0} MB, {:.1} s",
        m.peak_rss as f64 / 1e6,
        m.wall_s
    );
    m
}

/// A models file without what names the log (its path and hash).
fn models_without_provenance(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let top = v.as_object_mut().unwrap();
    top.remove("source");
    top.remove("log_sha256");
    v
}

/// Per topic of the shipped log, the messages of the large bag's chunks that end before byte
/// `cut` (from the mcap crate's reading of the summary and message indexes).
fn counts_before(big: &Path, cut: u64, topics: &[String]) -> BTreeMap<String, u64> {
    let file = std::fs::File::open(big).unwrap();
    // SAFETY: the test's own file, not changed while mapped.
    let map = unsafe { memmap2::Mmap::map(&file) }.unwrap();
    let summary = mcap::Summary::read(&map).unwrap().unwrap();
    let mut counts: BTreeMap<String, u64> = topics.iter().map(|t| (t.clone(), 0)).collect();
    for ci in &summary.chunk_indexes {
        if ci.chunk_start_offset + ci.chunk_length > cut {
            continue;
        }
        for (ch, entries) in summary.read_message_indexes(&map, ci).unwrap() {
            if let Some(n) = counts.get_mut(&ch.topic) {
                *n += entries.len() as u64;
            }
        }
    }
    counts
}

/// Per topic, the messages a read of `topics` gives.
fn counts_read(log: &McapLog, topics: &[String]) -> BTreeMap<String, u64> {
    let wanted: Vec<&str> = topics.iter().map(String::as_str).collect();
    let mut counts: BTreeMap<String, u64> = topics.iter().map(|t| (t.clone(), 0)).collect();
    for m in log.raw_messages(Some(&wanted)) {
        *counts.entry(m.unwrap().topic.to_string()).or_default() += 1;
    }
    counts
}

#[test]
fn a_large_bag_is_read_in_bounded_memory_and_gives_the_shipped_logs_models() {
    let dir = tmp("large-bag");
    let big = dir.join("big.mcap");
    let bag: BigBag = write_big_bag(&shipped_log(), &big, bag_bytes());
    eprintln!(
        "large bag: {:.0} MB, {} images at {:.2} Hz, {} messages of the shipped log",
        bag.bytes as f64 / 1e6,
        bag.images,
        bag.image_hz,
        bag.source_messages
    );
    let small = dir.join("run.mcap");
    std::fs::copy(shipped_log(), &small).unwrap();

    // Estimate from both: the images change nothing.
    let (small_models, big_models) = (dir.join("run.models.json"), dir.join("big.models.json"));
    let s = |p: &Path| p.to_str().unwrap().to_string();
    lolo_id(
        "estimate-shipped",
        &["estimate", &s(&small), "-o", &s(&small_models)],
    );
    // Every command that reads a log, on the large bag: its memory stays small.
    let out = |name: &str| s(&dir.join(name));
    let commands: [(&str, Vec<String>); 5] = [
        ("doctor", vec!["doctor".into(), s(&big)]),
        (
            "segment",
            vec![
                "segment".into(),
                s(&big),
                "-o".into(),
                out("big.segments.json"),
            ],
        ),
        (
            "estimate",
            vec!["estimate".into(), s(&big), "-o".into(), s(&big_models)],
        ),
        (
            "fit",
            vec![
                "fit".into(),
                s(&big),
                "-o".into(),
                out("big.fit"),
                "--no-rrd".into(),
            ],
        ),
        (
            "survey",
            vec!["survey".into(), s(&big), "-o".into(), out("survey")],
        ),
    ];
    for (name, args) in &commands {
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let m = lolo_id(&format!("{name}-large"), &args);
        assert!(
            m.peak_rss < PEAK_RSS_LIMIT,
            "{name} on a {} MB bag peaked at {} MB resident",
            bag.bytes / 1_000_000,
            m.peak_rss / 1_000_000
        );
    }
    assert!(
        models_without_provenance(&small_models) == models_without_provenance(&big_models),
        "the models of the large bag differ from the shipped log's"
    );

    // Cut in the middle (as a recording stops): read linearly, in bounded memory too, with
    // every message of the chunks before the cut.
    let shipped = McapLog::open(shipped_log()).unwrap();
    let topics: Vec<String> = shipped.topics().iter().map(|t| t.name.clone()).collect();
    let cut = bag.bytes / 2;
    let expected = counts_before(&big, cut, &topics);
    std::fs::OpenOptions::new()
        .write(true)
        .open(&big)
        .unwrap()
        .set_len(cut)
        .unwrap();
    let segs = dir.join("cut.segments.json");
    let m = lolo_id("segment-cut", &["segment", &s(&big), "-o", &s(&segs)]);
    assert!(
        m.peak_rss < PEAK_RSS_LIMIT,
        "segment on the cut bag peaked at {} MB resident",
        m.peak_rss / 1_000_000
    );
    let log = McapLog::open(&big).unwrap();
    assert!(!log.is_indexed());
    assert!(
        log.warnings()
            .iter()
            .any(|w| w.starts_with("the file is truncated at byte ")),
        "{:?}",
        log.warnings()
    );
    assert!(log.topic(IMAGE_TOPIC).is_some_and(|t| t.count > 0));
    let got = counts_read(&log, &topics);
    assert!(expected.values().all(|&n| n > 0), "{expected:?}");
    assert_eq!(got, expected, "messages of the chunks before the cut");
    drop(log);
    remove(&dir);
}

/// Chunks of the bag of many small chunks.
const MANY_CHUNKS: u64 = 200_000;

/// What `estimate` may keep a chunk at its peak, bytes: the reader's entry (its place,
/// times, sizes and channels), what opening reads of it (the summary's entry, transient), and
/// the read's list of chunks.
const BYTES_PER_CHUNK_LIMIT: f64 = 120.0;

#[test]
fn a_bag_of_200k_small_chunks_is_read_with_a_compact_chunk_index() {
    // The shipped log's messages written twice the same way, in 100 chunks and in 200 000:
    // what estimate's peak grows by, per chunk, is what the reader keeps of a chunk.
    let dir = tmp("many-chunks");
    let (few, many) = (dir.join("few.mcap"), dir.join("many.mcap"));
    let (few_chunks, _) = write_many_chunks(&shipped_log(), &few, 100);
    let (chunks, bytes) = write_many_chunks(&shipped_log(), &many, MANY_CHUNKS);
    eprintln!(
        "many chunks: {chunks} chunks, {:.0} MB (and {few_chunks} chunks)",
        bytes as f64 / 1e6
    );
    assert!(
        chunks.abs_diff(MANY_CHUNKS) < MANY_CHUNKS / 100,
        "{chunks} chunks"
    );
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let out = |name: &str| s(&dir.join(name));
    let a = lolo_id(
        "estimate-few",
        &["estimate", &s(&few), "-o", &out("few.json")],
    );
    let b = lolo_id(
        "estimate-many",
        &["estimate", &s(&many), "-o", &out("many.json")],
    );
    let per_chunk = (b.peak_rss as f64 - a.peak_rss as f64) / (chunks - few_chunks) as f64;
    eprintln!(
        "estimate: peak resident {:.1} MB with {chunks} chunks, {:.1} MB with {few_chunks}: {per_chunk:.0} bytes a chunk",
        b.peak_rss as f64 / 1e6,
        a.peak_rss as f64 / 1e6
    );
    assert!(
        per_chunk < BYTES_PER_CHUNK_LIMIT,
        "estimate keeps {per_chunk:.0} bytes a chunk"
    );
    remove(&dir);
}
