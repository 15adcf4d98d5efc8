//! A large bag, generated (never committed): the shipped log's messages, metadata and
//! annotations, plus a large unrelated topic, camera images, written into the same chunks, the
//! way a vehicle with a camera or a sonar records. Shared by the large-bag test
//! (`tests/it/large_bags.rs`) and the benchmark (`benches/large_bag.rs`).

use std::cell::Cell;
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;
use std::rc::Rc;

use lolo_id::log::cdr::CdrWriter;
use lolo_id::log::reader::McapLog;

/// The unrelated topic.
pub const IMAGE_TOPIC: &str = "/camera/image_raw";

/// Pixels of one image: 1024 × 1024 mono8, 1 MiB.
pub const IMAGE_SIDE: u32 = 1024;

/// The `ros2msg` schema of `sensor_msgs/msg/Image`, as rosbag2 writes it.
const IMAGE_SCHEMA: &str = "std_msgs/Header header
uint32 height
uint32 width
string encoding
uint8 is_bigendian
uint32 step
uint8[] data

================================================================================
MSG: std_msgs/Header
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec
";

/// zstd level of the chunks: rosbag2's and the fast end of what recorders use.
const ZSTD_LEVEL: u32 = 1;

/// What was written.
#[derive(Debug, Clone, Copy)]
pub struct BigBag {
    /// Size of the file, bytes.
    pub bytes: u64,
    /// Images written, and their rate (Hz).
    pub images: u64,
    pub image_hz: f64,
    /// Messages of the source log written.
    pub source_messages: u64,
}

/// Writes to `dst` every message of `src` (in its order, on channels of the same topics and
/// schemas, with its metadata) and, between them, mono8 images of 1 MiB on [`IMAGE_TOPIC`] at
/// the rate that makes the file about `target_bytes` long (an image is written whenever the
/// file is shorter than that share of `target_bytes` which the log time has reached). The writer is the mcap crate's with
/// its default 1 MiB chunks, so that each chunk holds an image and the source's messages of
/// the same time: reading the source's topics must decompress every chunk, and skip the
/// images inside.
pub fn write_big_bag(src: &Path, dst: &Path, target_bytes: u64) -> BigBag {
    let data = std::fs::read(src).expect("reading the source log");
    let source = McapLog::open(src).expect("opening the source log");
    let (t0, t1) = source.log_time_range().expect("a log with messages");
    let duration_ns = (t1 - t0).max(1) as f64;
    let file = std::fs::File::create(dst).expect("creating the large bag");
    let written = Rc::new(Cell::new(0));
    let out = Counting {
        inner: BufWriter::with_capacity(1 << 20, file),
        pos: 0,
        end: written.clone(),
    };
    let mut w = writer_options().create(out).expect("an mcap writer");
    let camera = add_camera(&mut w);
    let mut channels: BTreeMap<u16, u16> = BTreeMap::new();
    let mut schemas: BTreeMap<u16, u16> = BTreeMap::new();
    let mut bag = BigBag {
        bytes: 0,
        images: 0,
        image_hz: 0.0,
        source_messages: 0,
    };
    for m in mcap::MessageStream::new(&data).expect("reading the source log") {
        let m = m.expect("a message of the source log");
        // An image, if the file is behind its share of the target.
        let share = (m.log_time.saturating_sub(t0)) as f64 / duration_ns;
        if (written.get() as f64) < share * target_bytes as f64 {
            let t = m.log_time;
            let header = mcap::records::MessageHeader {
                channel_id: camera,
                sequence: bag.images as u32,
                log_time: t,
                publish_time: t,
            };
            w.write_to_known_channel(&header, &image_payload(bag.images, t))
                .expect("writing an image");
            bag.images += 1;
        }
        let cid = channel_of(&mut w, &m.channel, &mut channels, &mut schemas);
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data)
            .expect("writing a message");
        bag.source_messages += 1;
    }
    for (name, metadata) in source.metadata().expect("the source's metadata") {
        w.write_metadata(&mcap::records::Metadata { name, metadata })
            .expect("writing metadata");
    }
    w.finish().expect("finishing the large bag");
    drop(w);
    bag.bytes = std::fs::metadata(dst).expect("the large bag").len();
    bag.image_hz = bag.images as f64 / (duration_ns * 1e-9);
    bag
}

/// Writes to `dst` every message of `src` (in its order, on channels of the same topics and
/// schemas, with its metadata) in about `chunks` chunks of a message or two each, uncompressed:
/// a bag whose chunk index is as long as a day's recording with small chunks. Returns the
/// chunks written and the size of the file, bytes.
// benches/large_bag.rs includes this file and does not use it.
#[allow(dead_code)]
pub fn write_many_chunks(src: &Path, dst: &Path, chunks: u64) -> (u64, u64) {
    let data = std::fs::read(src).expect("reading the source log");
    let source = McapLog::open(src).expect("opening the source log");
    let total: u64 = source.topics().iter().map(|t| t.count).sum();
    let file = std::fs::File::create(dst).expect("creating the bag");
    let opts = mcap::WriteOptions::new()
        .profile("ros2")
        .compression(None)
        .chunk_size(None);
    let mut w = opts
        .create(BufWriter::with_capacity(1 << 20, file))
        .expect("an mcap writer");
    let (mut channels, mut schemas) = (BTreeMap::new(), BTreeMap::new());
    let mut written = 0u64;
    for (i, m) in mcap::MessageStream::new(&data)
        .expect("reading the source log")
        .enumerate()
    {
        let m = m.expect("a message of the source log");
        let cid = channel_of(&mut w, &m.channel, &mut channels, &mut schemas);
        let header = mcap::records::MessageHeader {
            channel_id: cid,
            sequence: m.sequence,
            log_time: m.log_time,
            publish_time: m.publish_time,
        };
        w.write_to_known_channel(&header, &m.data)
            .expect("writing a message");
        // End the chunk when the share of messages written reaches the next chunk's.
        let due = (i as u64 + 1) * chunks / total.max(1);
        if due > written {
            w.flush().expect("ending a chunk");
            written = due;
        }
    }
    for (name, metadata) in source.metadata().expect("the source's metadata") {
        w.write_metadata(&mcap::records::Metadata { name, metadata })
            .expect("writing metadata");
    }
    let summary = w.finish().expect("finishing the bag");
    drop(w);
    let bytes = std::fs::metadata(dst).expect("the bag").len();
    (summary.chunk_indexes.len() as u64, bytes)
}

/// The channel of `dst` for the source channel `ch`, added (with its schema) at its first
/// message.
fn channel_of<W: std::io::Write + std::io::Seek>(
    w: &mut mcap::Writer<W>,
    ch: &mcap::Channel,
    channels: &mut BTreeMap<u16, u16>,
    schemas: &mut BTreeMap<u16, u16>,
) -> u16 {
    if let Some(c) = channels.get(&ch.id) {
        return *c;
    }
    let sid = match &ch.schema {
        Some(s) => *schemas.entry(s.id).or_insert_with(|| {
            w.add_schema(&s.name, &s.encoding, &s.data)
                .expect("a schema")
        }),
        None => 0,
    };
    let c = w
        .add_channel(sid, &ch.topic, &ch.message_encoding, &ch.metadata)
        .expect("a channel");
    channels.insert(ch.id, c);
    c
}

/// How the bag is written: the mcap crate's defaults (1 MiB chunks) with zstd.
fn writer_options() -> mcap::WriteOptions {
    mcap::WriteOptions::new()
        .profile("ros2")
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(ZSTD_LEVEL)
}

/// The camera's schema and channel: the channel id.
fn add_camera<W: std::io::Write + std::io::Seek>(w: &mut mcap::Writer<W>) -> u16 {
    let sid = w
        .add_schema("sensor_msgs/msg/Image", "ros2msg", IMAGE_SCHEMA.as_bytes())
        .expect("the image schema");
    w.add_channel(sid, IMAGE_TOPIC, "cdr", &BTreeMap::new())
        .expect("the image channel")
}

/// A writer that counts the bytes it was given (up to the farthest position written), for
/// [`write_big_bag`] to follow the size of the file as the chunks are flushed.
struct Counting<W> {
    inner: W,
    pos: u64,
    end: Rc<Cell<u64>>,
}

impl<W: Write> Write for Counting<W> {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.pos += n as u64;
        self.end.set(self.end.get().max(self.pos));
        Ok(n)
    }

    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl<W: Seek> Seek for Counting<W> {
    fn seek(&mut self, to: SeekFrom) -> std::io::Result<u64> {
        self.pos = self.inner.seek(to)?;
        Ok(self.pos)
    }
}

/// An image's pixels: bands 64 rows high that move from frame to frame, in the high nibble,
/// and sensor noise in the low one, so that zstd packs it to a little over half, as it does
/// real camera frames (it cannot pack noise).
fn pixels(frame: u64) -> Vec<u8> {
    let side = IMAGE_SIDE as usize;
    let mut out = vec![0u8; side * side];
    let mut noise = 0x9E37_79B9_7F4A_7C15u64 ^ frame.wrapping_mul(0xD1B5_4A32_D192_ED03);
    for (y, row) in out.chunks_exact_mut(side).enumerate() {
        for px in row.chunks_exact_mut(8) {
            // xorshift64: eight pixels of noise a step.
            noise ^= noise << 13;
            noise ^= noise >> 7;
            noise ^= noise << 17;
            let level = (((y >> 6) as u64 + frame) as u8) << 4;
            for (i, p) in px.iter_mut().enumerate() {
                *p = level | ((noise >> (i * 8)) as u8 & 0x0F);
            }
        }
    }
    out
}

/// The CDR payload of image `frame` stamped `t_ns`.
fn image_payload(frame: u64, t_ns: u64) -> Vec<u8> {
    let mut c = CdrWriter::new();
    c.i32((t_ns / 1_000_000_000) as i32)
        .u32((t_ns % 1_000_000_000) as u32)
        .string("camera")
        .u32(IMAGE_SIDE)
        .u32(IMAGE_SIDE)
        .string("mono8")
        .u8(0)
        .u32(IMAGE_SIDE)
        .sequence_len((IMAGE_SIDE * IMAGE_SIDE) as usize);
    let mut payload = c.into_bytes();
    payload.extend_from_slice(&pixels(frame));
    payload
}

/// What a run of a child process took.
#[derive(Debug)]
pub struct Measured {
    pub success: bool,
    pub stdout: String,
    pub stderr: String,
    /// Peak resident set of the child, bytes, as it reports it on stderr (`timing: peak
    /// resident N MB`, its `VmHWM`: heap, and file pages mapped once touched).
    pub peak_rss: u64,
    pub wall_s: f64,
}

/// Runs `cmd` to its end (with `LOLO_ID_TIMING=1`, so that lolo-id reports its peak resident
/// set) and measures it. The peak is the child's own word: the `ru_maxrss` that `wait4` gives
/// of a child also counts its parent's peak (Linux carries the high-water mark of the memory
/// the child had before its exec, the parent's), the test process's here.
pub fn run_measured(mut cmd: std::process::Command) -> Measured {
    let started = std::time::Instant::now();
    let out = cmd
        .env("LOLO_ID_TIMING", "1")
        .stdin(std::process::Stdio::null())
        .output()
        .expect("the child runs");
    let wall_s = started.elapsed().as_secs_f64();
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let peak_mb: Option<f64> = stderr
        .lines()
        .find_map(|l| l.strip_prefix("timing: peak resident "))
        .and_then(|l| l.strip_suffix(" MB"))
        .and_then(|n| n.parse().ok());
    Measured {
        success: out.status.success(),
        stdout: String::from_utf8_lossy(&out.stdout).to_string(),
        peak_rss: (peak_mb.unwrap_or(f64::NAN) * 1e6) as u64,
        stderr,
        wall_s,
    }
}
