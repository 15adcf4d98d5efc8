//! Reading a large bag in bounded memory (issue 12). A bag is generated into a temporary
//! folder (`tests/it/big_bag.rs`: the shipped log's topics sharing every chunk with 1 MiB
//! camera images, so that reading the LoLo topics must decompress every chunk), then:
//!
//! (a) the floor: every chunk read (`pread` into one buffer) and zstd-decompressed, nothing
//!     else: what any reader of these topics must do;
//! (b) the reader, in a child process (this benchmark run again), opening the bag and reading
//!     the shipped log's topics: wall time and peak resident set (`ru_maxrss`);
//! (c) the same reading every topic, the images too (each copied out of its chunk);
//! (d) `lolo-id estimate` on the bag, end to end (hashing the file for provenance included).
//!
//! (a) and (b) are each the best of two, alternated, from a warm page cache. Run with
//! `cargo bench --bench large_bag`; `LOLO_ID_BAG_GB` sets the size (default 2),
//! `LOLO_ID_BAG_DIR` the folder (default the temporary one). The bag is removed at the end,
//! unless `LOLO_ID_BAG_KEEP` is set.
//! Goal: peak resident set under 250 MB for a 10 GB bag, and (b) within 2× of (a).

#[path = "../tests/it/big_bag.rs"]
mod big_bag;

use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use big_bag::{run_measured, write_big_bag, Measured, IMAGE_TOPIC};
use lolo_id::log::reader::McapLog;

/// Set in the child of (b) and (c): the bag to read, and `lolo` or `all` for its topics.
const CHILD_BAG: &str = "LOLO_ID_BENCH_READ_BAG";
const CHILD_TOPICS: &str = "LOLO_ID_BENCH_READ_TOPICS";

fn shipped_log() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("logs/run.mcap")
}

/// (a): `(chunks, uncompressed bytes)`.
fn floor(path: &Path) -> (u64, u64) {
    let file = std::fs::File::open(path).expect("opening the bag");
    // SAFETY: the benchmark's own file, not changed while mapped; only the summary is read
    // through the map.
    let map = unsafe { memmap2::Mmap::map(&file) }.expect("mapping the bag");
    let summary = mcap::Summary::read(&map)
        .expect("reading the summary")
        .expect("a summary");
    drop(map);
    let mut indexes: Vec<_> = summary.chunk_indexes.iter().collect();
    indexes.sort_by_key(|ci| ci.chunk_start_offset);
    let mut zstd = zstd::bulk::Decompressor::new().expect("a zstd decompressor");
    let (mut record, mut out) = (Vec::new(), Vec::new());
    let mut bytes = 0u64;
    for ci in &indexes {
        record.resize(ci.chunk_length as usize, 0);
        file.read_exact_at(&mut record, ci.chunk_start_offset)
            .expect("reading a chunk");
        // Opcode and length, then start, end, uncompressed size, CRC, compression, size.
        let name_len = u32::from_le_bytes(record[37..41].try_into().expect("4 bytes")) as usize;
        let data = &record[41 + name_len + 8..];
        out.clear();
        out.reserve(ci.uncompressed_size as usize);
        bytes += zstd
            .decompress_to_buffer(data, &mut out)
            .expect("decompressing a chunk") as u64;
    }
    (indexes.len() as u64, bytes)
}

/// The child of (b) and (c): opens the bag, reads the topics, prints what it read.
fn child(bag: &Path, topics: &str) {
    let t = Instant::now();
    let log = McapLog::open(bag).expect("opening the bag");
    let opened_s = t.elapsed().as_secs_f64();
    let wanted: Vec<String> = match topics {
        "all" => log.topics().iter().map(|t| t.name.clone()).collect(),
        _ => {
            let shipped = McapLog::open(shipped_log()).expect("opening the shipped log");
            shipped.topics().iter().map(|t| t.name.clone()).collect()
        }
    };
    let wanted: Vec<&str> = wanted.iter().map(String::as_str).collect();
    let (mut n, mut bytes) = (0u64, 0u64);
    for m in log.raw_messages(Some(&wanted)) {
        let m = m.expect("a message");
        n += 1;
        bytes += m.data.len() as u64;
    }
    println!(
        "{n} messages, {:.1} MB of payload; open {opened_s:.3} s, open + read {:.3} s",
        bytes as f64 / 1e6,
        t.elapsed().as_secs_f64()
    );
    if let Some(bytes) = lolo_id::pipeline::peak_resident_bytes() {
        eprintln!("timing: peak resident {:.1} MB", bytes as f64 / 1e6);
    }
}

/// Runs (b) or (c) in a child process.
fn read_in_child(bag: &Path, topics: &str) -> Measured {
    let mut cmd = Command::new(std::env::current_exe().expect("this benchmark's path"));
    cmd.env(CHILD_BAG, bag).env(CHILD_TOPICS, topics);
    let m = run_measured(cmd);
    assert!(m.success, "the reading child failed: {}", m.stderr);
    m
}

fn mb(bytes: u64) -> f64 {
    bytes as f64 / 1e6
}

fn main() {
    if let Some(bag) = std::env::var_os(CHILD_BAG) {
        let topics = std::env::var(CHILD_TOPICS).unwrap_or_default();
        child(Path::new(&bag), &topics);
        return;
    }
    let gb: f64 = std::env::var("LOLO_ID_BAG_GB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(2.0);
    let base = std::env::var_os("LOLO_ID_BAG_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(std::env::temp_dir);
    let dir = base.join(format!("lolo-id-bench-large-bag-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("creating the bag's folder");
    let bag_path = dir.join("big.mcap");

    let t = Instant::now();
    let bag = write_big_bag(&shipped_log(), &bag_path, (gb * 1e9) as u64);
    let log = McapLog::open(&bag_path).expect("opening the bag");
    let messages = log.topics().iter().map(|t| t.count).sum::<u64>();
    println!(
        "bag: {:.2} GB, {} images of 1 MiB ({IMAGE_TOPIC}, {:.1} Hz) sharing the chunks with \
         {} messages of logs/run.mcap ({messages} messages in all); written in {:.1} s",
        bag.bytes as f64 / 1e9,
        bag.images,
        bag.image_hz,
        bag.source_messages,
        t.elapsed().as_secs_f64()
    );
    drop(log);

    let (mut floor_s, mut floor_out) = (f64::MAX, (0, 0));
    let mut lolo: Option<Measured> = None;
    for _ in 0..2 {
        let t = Instant::now();
        floor_out = floor(&bag_path);
        floor_s = floor_s.min(t.elapsed().as_secs_f64());
        let m = read_in_child(&bag_path, "lolo");
        if lolo.as_ref().is_none_or(|best| m.wall_s < best.wall_s) {
            lolo = Some(m);
        }
    }
    let (n_chunks, uncompressed) = floor_out;
    println!(
        "(a) floor, pread + zstd-decompress every chunk: {floor_s:.2} s for {n_chunks} chunks, \
         {:.2} GB uncompressed ({:.2} GB/s of file)",
        uncompressed as f64 / 1e9,
        bag.bytes as f64 / 1e9 / floor_s
    );
    if let Some(m) = &lolo {
        println!(
            "(b) reader, the shipped log's topics: {:.2} s ({:.2}x the floor), peak resident {:.0} MB; {}",
            m.wall_s,
            m.wall_s / floor_s,
            mb(m.peak_rss),
            m.stdout.trim()
        );
    }
    let all = read_in_child(&bag_path, "all");
    println!(
        "(c) reader, every topic (images copied out): {:.2} s ({:.2}x the floor), peak resident {:.0} MB; {}",
        all.wall_s,
        all.wall_s / floor_s,
        mb(all.peak_rss),
        all.stdout.trim()
    );
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_lolo-id"));
    cmd.arg("estimate")
        .arg(&bag_path)
        .arg("-o")
        .arg(dir.join("big.models.json"));
    let est = run_measured(cmd);
    assert!(est.success, "lolo-id estimate failed: {}", est.stderr);
    let timing: Vec<&str> = est
        .stderr
        .lines()
        .filter(|l| l.starts_with("timing:") && !l.contains("peak resident"))
        .collect();
    println!(
        "(d) lolo-id estimate on the bag: {:.2} s, peak resident {:.0} MB ({})",
        est.wall_s,
        mb(est.peak_rss),
        timing.join("; ")
    );
    if std::env::var_os("LOLO_ID_BAG_KEEP").is_some() {
        println!("kept {}", bag_path.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
