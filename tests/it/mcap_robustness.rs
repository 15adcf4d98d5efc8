//! The MCAP reader against the mcap crate's own reader, and against damaged files: indexed
//! reads give what a linear scan gives, time ranges are exact, and truncated, bit-flipped or
//! foreign files never panic or hang — they recover what can be recovered and say so, or fail
//! with an error that names the file.
//!
//! Every test runs its body on a thread with a time limit ([`within`]), so that a reader that
//! loops on damaged input fails the test instead of hanging it.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{mpsc, OnceLock};
use std::time::Duration;

use lolo_id::log::cdr::decode;
use lolo_id::log::reader::{McapLog, OpenOptions};
use lolo_id::record::{record, RecordOptions};

/// `(topic, log time, payload)`.
type Msg = (String, u64, Vec<u8>);

const LIMIT: Duration = Duration::from_secs(120);

fn example_log() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("logs/run.mcap")
}

fn tmp_dir(name: &str) -> PathBuf {
    crate::common::tmp(name)
}

/// Runs `f` on its own thread; fails if it panics or takes longer than `limit`.
fn within<T: Send + 'static>(limit: Duration, f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    match rx.recv_timeout(limit) {
        Ok(v) => v,
        Err(mpsc::RecvTimeoutError::Timeout) => {
            panic!("still running after {limit:?}: the reader loops on this input")
        }
        Err(mpsc::RecvTimeoutError::Disconnected) => match handle.join() {
            Err(p) => std::panic::resume_unwind(p),
            Ok(()) => unreachable!("the thread ended without sending"),
        },
    }
}

/// Every message as the mcap crate's own reader gives it (file order).
fn reference(data: &[u8]) -> Vec<Msg> {
    mcap::MessageStream::new(data)
        .unwrap()
        .map(|m| {
            let m = m.unwrap();
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

/// `msgs` in log-time order, ties in file order: the order the reader promises.
fn by_time(msgs: impl IntoIterator<Item = Msg>) -> Vec<Msg> {
    let mut v: Vec<Msg> = msgs.into_iter().collect();
    v.sort_by_key(|m| m.1);
    v
}

fn read(
    log: &McapLog,
    topics: Option<&[&str]>,
    range: Option<(u64, u64)>,
) -> Result<Vec<Msg>, String> {
    log.raw_messages_in(topics, range)
        .map(|m| {
            m.map(|m| (m.topic.to_string(), m.log_time, m.data.into_owned()))
                .map_err(|e| e.to_string())
        })
        .collect()
}

/// Asserts equality without printing megabytes: says where the first difference is.
fn assert_same(got: &[Msg], want: &[Msg], what: &str) {
    if let Some(i) = (0..got.len().min(want.len())).find(|&i| got[i] != want[i]) {
        panic!(
            "{what}: message {i} differs: got {} at {} ns ({} bytes), want {} at {} ns ({} bytes)",
            got[i].0,
            got[i].1,
            got[i].2.len(),
            want[i].0,
            want[i].1,
            want[i].2.len()
        );
    }
    assert_eq!(got.len(), want.len(), "{what}: number of messages");
}

#[test]
fn indexed_reads_match_the_linear_scan() {
    within(LIMIT, || {
        let path = example_log();
        let data = std::fs::read(&path).unwrap();
        let all = by_time(reference(&data));
        let indexed = McapLog::open(&path).unwrap();
        let linear = McapLog::open_with(
            &path,
            OpenOptions {
                ignore_summary: true,
            },
        )
        .unwrap();
        assert!(indexed.is_indexed() && !linear.is_indexed());
        assert_eq!(indexed.warnings(), Vec::<String>::new());
        assert_eq!(linear.warnings(), Vec::<String>::new());
        assert_eq!(indexed.topics(), linear.topics());
        for topic in [
            "/lolo/dr/odom",
            "/lolo_id/maneuver",
            "/lolo/core/thruster1_fb",
        ] {
            let want: Vec<Msg> = all.iter().filter(|m| m.0 == topic).cloned().collect();
            assert!(!want.is_empty(), "{topic} is in the example log");
            assert_eq!(indexed.topic(topic).unwrap().count, want.len() as u64);
            for (log, how) in [(&indexed, "indexed"), (&linear, "linear")] {
                let got = read(log, Some(&[topic]), None).unwrap();
                assert_same(&got, &want, &format!("{how} {topic}"));
            }
        }
        let got = read(&indexed, None, None).unwrap();
        assert_same(&got, &all, "indexed, all topics");
        println!(
            "{} messages, {} topics: indexed = linear = mcap",
            all.len(),
            indexed.topics().len()
        );
    })
}

#[test]
fn a_time_range_gives_exactly_the_messages_in_it() {
    within(LIMIT, || {
        let path = example_log();
        let data = std::fs::read(&path).unwrap();
        let all = by_time(reference(&data));
        let log = McapLog::open(&path).unwrap();
        let (t0, t1) = log.log_time_range().unwrap();
        assert_eq!((t0, t1), (all[0].1, all[all.len() - 1].1));
        let s = 1_000_000_000;
        let topics: &[&str] = &["/lolo/dr/depth", "/lolo/core/rudder_cmd"];
        for (a, b) in [
            (t0 + 100 * s + 1, t0 + 250 * s),
            (t0, t0 + 1),
            (t1, t1 + 1),
            (0, t0),
            (t1 + 1, u64::MAX),
            (t0 + 400 * s, t0 + 400 * s),
            (0, u64::MAX),
        ] {
            let want: Vec<Msg> = all
                .iter()
                .filter(|m| (a..b).contains(&m.1))
                .cloned()
                .collect();
            let got = read(&log, None, Some((a, b))).unwrap();
            assert_same(&got, &want, &format!("all topics in [{a}, {b})"));
            let want: Vec<Msg> = want
                .into_iter()
                .filter(|m| topics.contains(&m.0.as_str()))
                .collect();
            let got = read(&log, Some(topics), Some((a, b))).unwrap();
            assert_same(&got, &want, &format!("{topics:?} in [{a}, {b})"));
        }
        assert!(log.warnings().is_empty());
    })
}

#[test]
fn truncated_files_give_a_prefix_and_say_so() {
    within(LIMIT, || {
        let path = example_log();
        let data = std::fs::read(&path).unwrap();
        let full = read(&McapLog::open(&path).unwrap(), None, None).unwrap();
        let summary = mcap::Summary::read(&data).unwrap().unwrap();
        let last_chunk_end = summary
            .chunk_indexes
            .iter()
            .map(|c| (c.chunk_start_offset + c.chunk_length) as usize)
            .max()
            .unwrap();
        let first_chunk = summary.chunk_indexes[0].chunk_start_offset as usize;
        let n = data.len();
        let mut cuts: Vec<usize> = (1..=50).map(|k| n * k / 51).collect();
        cuts.extend([
            0,
            1,
            7,
            8,
            9,
            16,
            first_chunk - 1,
            first_chunk,
            first_chunk + 9,
        ]);
        cuts.extend([last_chunk_end - 1, last_chunk_end, last_chunk_end + 1]);
        cuts.extend([n - 1, n - 8, n - 9, n - 29, n - 37, n - 38, n - 100]);
        cuts.sort();
        cuts.dedup();
        let mut last_recovered = 0;
        for cut in cuts {
            let label = format!("cut{cut}.mcap");
            match McapLog::from_bytes(&label, data[..cut].to_vec()) {
                Err(e) => {
                    let e = e.to_string();
                    assert!(e.starts_with(&format!("{label}: ")), "{e}");
                    assert!(
                        e.contains("no message could be recovered")
                            || e.contains("too short")
                            || e.contains("empty"),
                        "{e}"
                    );
                    assert!(cut <= first_chunk + (n - first_chunk) / 4, "{cut}: {e}");
                }
                Ok(log) => {
                    let w = log.warnings();
                    assert!(!w.is_empty(), "cut at {cut} of {n}: no warning");
                    let got =
                        read(&log, None, None).unwrap_or_else(|e| panic!("cut at {cut}: {e}"));
                    assert!(!got.is_empty(), "cut at {cut}");
                    assert_same(&got, &full[..got.len()], &format!("cut at {cut}"));
                    let counted: u64 = log.topics().iter().map(|t| t.count).sum();
                    assert_eq!(counted, got.len() as u64, "cut at {cut}");
                    assert!(got.len() >= last_recovered, "cut at {cut}");
                    last_recovered = got.len();
                    if cut < last_chunk_end {
                        assert!(
                            w.iter()
                                .any(|w| w.starts_with("the file is truncated at byte ")
                                    && w.contains(&format!(" of {cut}: "))),
                            "cut at {cut}: {w:?}"
                        );
                        assert!(got.len() < full.len());
                    } else {
                        // Only message indexes and the summary are lost: every message is there.
                        assert_eq!(got.len(), full.len(), "cut at {cut}: {w:?}");
                    }
                }
            }
        }
        assert_eq!(last_recovered, full.len());
    })
}

/// The `quick` plan without noise, recorded once for all the tests that need it.
fn quick_log() -> &'static [u8] {
    static LOG: OnceLock<Vec<u8>> = OnceLock::new();
    LOG.get_or_init(|| {
        let dir = tmp_dir("robust");
        let out = dir.join("quick.mcap");
        let opts = RecordOptions {
            output: out.clone(),
            plan: "quick".into(),
            noise: "none".into(),
            force: true,
            ..RecordOptions::default()
        };
        record(&opts, &AtomicBool::new(false), |_| {}).unwrap();
        let data = std::fs::read(&out).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        data
    })
}

/// A small log with many small chunks: the first 40 s of [`quick_log`], re-written.
fn small_log(compression: Option<mcap::Compression>, crcs: bool) -> Vec<u8> {
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(compression)
        .calculate_chunk_crcs(crcs)
        .chunk_size(Some(16 * 1024))
        .create(&mut buf)
        .unwrap();
    let mut t0 = None;
    for m in mcap::MessageStream::new(quick_log()).unwrap() {
        let m = m.unwrap();
        let t0 = *t0.get_or_insert(m.log_time);
        if m.log_time < t0 + 40_000_000_000 {
            w.write(&m).unwrap();
        }
    }
    w.finish().unwrap();
    drop(w);
    buf.into_inner()
}

/// Whether `got` is `want` with some messages left out (both in the reader's order).
fn is_subsequence(got: &[Msg], want: &[Msg]) -> bool {
    let mut w = want.iter();
    got.iter().all(|g| w.any(|x| x == g))
}

/// SplitMix64: a deterministic sequence without a dependency.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

/// Random bytes flipped in small logs, a third of the trials in the summary and footer.
/// With CRCs, what comes out is either exactly the original (no warning) or the original
/// with messages missing (with a warning); without CRCs, damage may change messages, and
/// the only demand is no panic and no hang.
#[test]
fn flipped_bytes_never_panic() {
    within(LIMIT, || {
        let mut rng = Rng(20_240_611);
        let (mut opened, mut refused, mut warned, mut lost) = (0, 0, 0, 0);
        let variants = [
            ("zstd", Some(mcap::Compression::Zstd), true, 150),
            ("uncompressed", None, true, 100),
            (
                "zstd without CRCs",
                Some(mcap::Compression::Zstd),
                false,
                50,
            ),
        ];
        for (name, compression, crcs, trials) in variants {
            let data = small_log(compression, crcs);
            let original = by_time(reference(&data));
            let summary = mcap::Summary::read(&data).unwrap().unwrap();
            assert!(
                summary.chunk_indexes.len() > 20,
                "{name}: {} chunks",
                summary.chunk_indexes.len()
            );
            let summary_start = summary
                .chunk_indexes
                .iter()
                .map(|c| (c.chunk_start_offset + c.chunk_length) as usize)
                .max()
                .unwrap();
            for trial in 0..trials {
                let mut bad = data.clone();
                let mut at = Vec::new();
                for _ in 0..1 + rng.below(3) {
                    let i = if trial % 3 == 0 {
                        summary_start + rng.below(bad.len() - summary_start)
                    } else {
                        rng.below(bad.len())
                    };
                    bad[i] ^= 1 + rng.below(255) as u8;
                    at.push(i);
                }
                let what = format!("{name}, trial {trial}, flips at {at:?}");
                let opts = OpenOptions {
                    ignore_summary: trial % 4 == 1,
                };
                let log = match McapLog::from_bytes_with("flip.mcap", bad, opts) {
                    Ok(log) => log,
                    Err(e) => {
                        let e = e.to_string();
                        assert!(e.starts_with("flip.mcap: "), "{what}: {e}");
                        refused += 1;
                        continue;
                    }
                };
                opened += 1;
                let mut got = Vec::new();
                let mut failed = None;
                for m in log.raw_messages(None) {
                    match m {
                        Ok(m) => {
                            // Only damage that no CRC caught can reach the decoder.
                            if !crcs {
                                let _ = decode(&m.schema, &m.data);
                            }
                            got.push((m.topic.to_string(), m.log_time, m.data.into_owned()));
                        }
                        Err(e) => failed = Some(e.to_string()),
                    }
                }
                let _ = log.metadata();
                if !crcs {
                    continue;
                }
                let w = log.warnings();
                if w.is_empty() && failed.is_none() {
                    assert_same(&got, &original, &what);
                } else {
                    warned += 1;
                    assert!(
                        is_subsequence(&got, &original),
                        "{what}: messages that are not the original's ({w:?})"
                    );
                    lost += usize::from(got.len() < original.len());
                }
            }
        }
        println!("{opened} damaged files opened ({warned} with warnings, {lost} with messages lost), {refused} refused");
        assert!(opened > 0 && warned > 0);
    })
}

/// Damage in one chunk costs that chunk only, and a read that does not need the chunk does
/// not even see it.
#[test]
fn a_damaged_chunk_is_skipped_and_named() {
    within(LIMIT, || {
        let mut data = small_log(Some(mcap::Compression::Zstd), true);
        let original = by_time(reference(&data));
        let summary = mcap::Summary::read(&data).unwrap().unwrap();
        let mut chunks = summary.chunk_indexes.clone();
        chunks.sort_by_key(|c| c.chunk_start_offset);
        let victim = &chunks[chunks.len() / 2];
        let in_victim: Vec<Msg> = summary
            .stream_chunk(&data, victim)
            .unwrap()
            .map(|m| {
                let m = m.unwrap();
                (m.channel.topic.clone(), m.log_time, m.data.into_owned())
            })
            .collect();
        let middle =
            (victim.compressed_data_offset().unwrap() + victim.compressed_size / 2) as usize;
        data[middle] ^= 0x55;
        let log = McapLog::from_bytes("damaged.mcap", data).unwrap();
        assert!(log.is_indexed());
        // Before the damaged chunk: nothing is missing, nothing to say.
        let before = (0, victim.message_start_time);
        let want: Vec<Msg> = original
            .iter()
            .filter(|m| m.1 < victim.message_start_time)
            .cloned()
            .collect();
        assert_same(
            &read(&log, None, Some(before)).unwrap(),
            &want,
            "before the damage",
        );
        assert_eq!(log.warnings(), Vec::<String>::new());
        // All of it: the chunk's messages are missing, and the warning says which chunk.
        let got = read(&log, None, None).unwrap();
        let mut want = original.clone();
        for m in &in_victim {
            let i = want.iter().position(|w| w == m).unwrap();
            want.remove(i);
        }
        assert_same(&got, &want, "all but the damaged chunk");
        let w = log.warnings();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with(&format!(
                "the chunk at byte {} (",
                victim.chunk_start_offset
            )) && w[0].contains("it was skipped"),
            "{w:?}"
        );
        // Read again: said once.
        assert_eq!(read(&log, None, None).unwrap().len(), got.len());
        assert_eq!(log.warnings().len(), 1);
        println!("{}", w[0]);
    })
}

#[test]
fn files_that_are_not_mcap_are_refused_clearly() {
    within(LIMIT, || {
        let dir = tmp_dir("notmcap");
        let cases: [(&str, &[u8], &str); 7] = [
            ("empty.mcap", b"", "the file is empty (0 bytes): not an MCAP log"),
            (
                "tiny.mcap",
                b"\x89MCA",
                "only 4 bytes: too short to be an MCAP log (which starts with the 8 bytes 89 4D 43 41 50 30 0D 0A)",
            ),
            (
                "text.mcap",
                b"time,depth\n0.0,15.0\n",
                "not an MCAP file: it starts with 74 69 6D 65 2C 64 65 70 74 68 0A 30 2E 30 2C 31, not the MCAP magic 89 4D 43 41 50 30 0D 0A",
            ),
            (
                "words.mcap",
                b"hello world",
                "not an MCAP file: it starts with `hello world`, not the MCAP magic 89 4D 43 41 50 30 0D 0A",
            ),
            // Other formats are read through a conversion: a stub of one says what is wrong.
            ("ros1.bag", b"#ROSBAG V2.0\nxxxxxxxx", "the bag header record is cut"),
            ("bag.db3", b"SQLite format 3\0xxxxxxxxxxxx", "the file is damaged or was cut short"),
            ("magic.mcap", b"\x89MCAP0\r\n", "no message could be recovered"),
        ];
        for (name, bytes, want) in cases {
            let path = dir.join(name);
            std::fs::write(&path, bytes).unwrap();
            let e = McapLog::open(&path).unwrap_err().to_string();
            assert!(e.starts_with(&format!("{}: ", path.display())), "{e}");
            assert!(e.contains(want), "{name}: {e}");
            println!("{e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    })
}
