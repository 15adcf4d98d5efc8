//! Reading ROS 2 MCAP logs: the file is memory-mapped and read a chunk at a time, each
//! channel is checked to carry CDR messages with a `ros2msg` schema, each schema is parsed
//! once, and messages come out in log-time order.
//!
//! Two ways through a file, chosen at open:
//!
//! - **Indexed**, when the file ends with a summary section whose chunk indexes and channels
//!   are intact (CRC-checked): a read decompresses only the chunks that hold the wanted topics
//!   (the chunk index says which channels each chunk has) and overlap the wanted time range,
//!   each chunk once, and merges chunks that overlap in time (rosbag2 files may have them).
//! - **Linear**, when there is no summary (a recording that was cut short: the writer writes
//!   the summary last), or it is damaged: open walks the records from the start and lists each
//!   chunk's channels and times from the message indexes that follow it (decompressing the
//!   chunk, once, only when they are missing or damaged), and builds the same chunk list, so
//!   later reads are as selective as indexed ones.
//!
//! Memory stays bounded whatever the file's size (a day's bag with a camera or sidescan sonar
//! is tens of GB): the file is mapped, not read, and the pages of a chunk are released
//! ([`Storage::release`]) once it has been decompressed, as are those behind a walk over the
//! file at open; only the chunks that overlap in log time are decompressed at once, and only
//! the wanted messages are copied out of them (the others are skipped by their header). What
//! stays resident is the chunk list, the chunks being merged and the messages not yet handed
//! out: 28 MB for a 10 GB bag that is mostly camera images (docs/results.md, "Large bags").
//!
//! A field log is often the only copy of a sea trial, so damage loses as little as possible
//! and says what was lost ([`McapLog::warnings`]): a truncated file yields every message of the
//! complete chunks before the cut, and a chunk whose CRC (or compressed data) is wrong is
//! skipped, naming its byte offset, instead of failing the whole file. Every length read from
//! the file is checked before it is used, so no input makes the reader panic, loop, or
//! allocate more than the file's own size suggests.
//!
//! The parts: `storage` holds the bytes (mapped, with the release of pages behind a walk),
//! `records` parses single records, `chunk` decompresses and checks a chunk, `summary` reads
//! the footer and the summary section, `linear_scan` walks a file without a usable summary,
//! `open` chooses between the two, `messages` reads the messages out in log-time order, and
//! `file_order` walks them in the order the file stores them.

mod chunk;
mod crc32;
mod file_order;
mod linear_scan;
mod messages;
mod open;
mod records;
mod storage;
mod summary;
#[cfg(test)]
mod tests;

use std::borrow::Cow;
use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use mcap::records::op;

use super::cdr::Value;
use super::msgdef::Schema;
use super::LogError;
use chunk::{chunk_records, ChunkSizes};
use records::{message_header, walk_records, ChannelDef, RecordFn};
use storage::Storage;

pub use file_order::StoredMessage;
pub use messages::{Messages, RawMessages};

/// How warnings and errors say that a damaged file gave nothing.
const NOTHING_RECOVERED: &str = "no message could be recovered";

/// The key → value map of an MCAP metadata record.
pub type Metadata = BTreeMap<String, String>;

/// One topic of a log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    pub name: String,
    /// The schema's name, e.g. `nav_msgs/msg/Odometry`; empty if the channel has none.
    pub type_name: String,
    pub message_encoding: String,
    pub schema_encoding: String,
    /// Number of messages (from the summary's statistics or message indexes, else counted).
    pub count: u64,
    schema_data: Option<Arc<[u8]>>,
}

/// How to open a log.
#[derive(Debug, Clone, Copy, Default)]
pub struct OpenOptions {
    /// Read the file linearly even when it has a usable summary, as if it had none: to check
    /// the indexed reading against, or when the summary itself is suspect.
    pub ignore_summary: bool,
}

/// A stretch of the file read as a unit: one chunk record, or a run of messages written
/// outside chunks.
#[derive(Debug, Clone)]
struct Block {
    /// Byte offset of the chunk record (or of the run's first record).
    offset: usize,
    /// One past the last byte.
    end: usize,
    chunk: bool,
    /// Log times of its first and last messages (inclusive), to skip it for a time range and
    /// to merge it in log-time order with the blocks that overlap it.
    start_ns: u64,
    end_ns: u64,
    /// Sorted ids of the channels it holds messages of; `None` when the index does not say.
    /// Shared with the blocks of the same channels ([`Shared`]).
    channels: Option<Arc<[u16]>>,
    /// What the chunk index says of the chunk (compression, compressed and uncompressed
    /// sizes), checked against the chunk's own header before decompressing.
    indexed: Option<ChunkSizes>,
    /// Whether open already read it whole (a linear scan that decompressed it), so that
    /// reads need not report again what open reported.
    checked: bool,
}

/// The channel sets and compression names of the blocks, each kept once however many blocks
/// share it: a day's bag has hundreds of thousands of chunks and a handful of distinct ones,
/// so that a block costs its fixed-size fields alone (docs/results.md, "Large bags").
#[derive(Debug, Default)]
struct Shared {
    sets: HashSet<Arc<[u16]>>,
    names: HashSet<Arc<str>>,
}

impl Shared {
    /// The shared copy of the sorted channel ids `ids`.
    fn channels(&mut self, ids: &[u16]) -> Arc<[u16]> {
        if let Some(s) = self.sets.get(ids) {
            return s.clone();
        }
        let s: Arc<[u16]> = ids.into();
        self.sets.insert(s.clone());
        s
    }

    /// The shared copy of the name `name`.
    fn name(&mut self, name: &str) -> Arc<str> {
        if let Some(s) = self.names.get(name) {
            return s.clone();
        }
        let s: Arc<str> = name.into();
        self.names.insert(s.clone());
        s
    }
}

/// Warnings, and the blocks already reported as damaged (a damaged chunk found while
/// reading is reported once, however many reads skip it).
#[derive(Debug, Default)]
struct Notes {
    warnings: Vec<String>,
    reported: HashSet<usize>,
}

/// An MCAP log, its file mapped and read a chunk at a time.
#[derive(Debug)]
pub struct McapLog {
    path: PathBuf,
    /// The path as shown in errors.
    label: String,
    data: Storage,
    topics: Vec<TopicInfo>,
    channels: BTreeMap<u16, ChannelDef>,
    /// In the order reads visit them: by first log time, then by position in the file.
    blocks: Vec<Block>,
    metadata: Vec<(String, Metadata)>,
    indexed: bool,
    time_range: Option<(u64, u64)>,
    notes: Mutex<Notes>,
    /// Set when the file given was another format, converted into the MCAP mapped here.
    converted: Option<ConvertedFrom>,
}

/// A log converted from another format: which, and the temporary MCAP it became (removed with
/// the log).
#[derive(Debug)]
struct ConvertedFrom {
    format: crate::log::convert::Format,
    file: crate::log::convert::TempMcap,
}

/// A decoded message.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodedMessage {
    pub topic: Arc<str>,
    pub log_time: u64,
    pub value: Value,
}

/// A message still in CDR, with the parsed schema of its channel: what
/// [`super::cdr::FieldPicker`] works on.
#[derive(Debug, Clone)]
pub struct RawMessage<'a> {
    pub topic: Arc<str>,
    pub log_time: u64,
    pub publish_time: u64,
    pub data: Cow<'a, [u8]>,
    pub schema: Arc<Schema>,
}

impl McapLog {
    /// The file given (for a converted log: the bag or ULog file, not the MCAP it became).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The MCAP file that is mapped: the file given, or the temporary conversion of it.
    pub fn mcap_path(&self) -> &Path {
        self.converted.as_ref().map_or(&self.path, |c| &c.file.path)
    }

    /// The format of the file given.
    pub fn format(&self) -> crate::log::convert::Format {
        self.converted
            .as_ref()
            .map_or(crate::log::convert::Format::Mcap, |c| c.format)
    }

    /// Topics by channel id.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// Whether reads go through the summary's chunk index (else the file was read linearly
    /// at open; [`Self::warnings`] says why).
    pub fn is_indexed(&self) -> bool {
        self.indexed
    }

    /// Log times (ns) of the first and last messages, from the summary's statistics or the
    /// chunks' time ranges; `None` for a log without messages.
    pub fn log_time_range(&self) -> Option<(u64, u64)> {
        self.time_range
    }

    /// What was wrong with the file and what was lost because of it, in plain words: found
    /// at open (no summary, truncation, damaged chunks when read linearly) and while reading
    /// (a damaged chunk met by a read of an indexed file). Empty for a sound file.
    pub fn warnings(&self) -> Vec<String> {
        self.notes().warnings.clone()
    }

    fn notes(&self) -> std::sync::MutexGuard<'_, Notes> {
        // A panic while the lock was held cannot leave the notes inconsistent.
        self.notes.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Records `msg` about the block at `offset`, once.
    fn warn_once(&self, offset: usize, msg: impl FnOnce() -> String) {
        let mut notes = self.notes();
        if notes.reported.insert(offset) {
            let m = msg();
            notes.warnings.push(m);
        }
    }

    /// The file's metadata records as `(name, key → value)`, in file order (e.g. the
    /// simulator's scenario written by lolo-id record).
    pub fn metadata(&self) -> Result<Vec<(String, Metadata)>, LogError> {
        Ok(self.metadata.clone())
    }

    /// Per channel, the number of messages in the blocks (used when the summary does not
    /// say): decompresses every chunk, one at a time.
    fn count_messages(&self) -> BTreeMap<u16, u64> {
        let mut counts = BTreeMap::new();
        for b in &self.blocks {
            let mut here: BTreeMap<u16, u64> = BTreeMap::new();
            let res = self.block_records(b, &mut |opcode, body| {
                if opcode == op::MESSAGE {
                    *here.entry(message_header(body)?.channel_id).or_default() += 1;
                }
                Ok(())
            });
            self.data.release(b.offset..b.end);
            match res {
                Ok(()) => {
                    for (id, n) in here {
                        *counts.entry(id).or_default() += n;
                    }
                }
                Err(e) => self.warn_once(b.offset, || damaged_chunk(b, &e)),
            }
        }
        counts
    }

    /// Calls `f(opcode, body)` for each record of the block, decompressing a chunk and
    /// checking its CRC first.
    fn block_records(&self, b: &Block, f: &mut RecordFn<'_>) -> Result<(), String> {
        let rec = self
            .data
            .get(b.offset..b.end)
            .ok_or_else(|| format!("it lies outside the file ({} bytes)", self.data.len()))?;
        if b.chunk {
            chunk_records(rec, b.indexed.as_ref(), f)
        } else {
            walk_records(rec, f)
        }
    }

    fn unknown_topic(&self, topic: &str) -> LogError {
        let names: Vec<&str> = self.topics.iter().map(|t| t.name.as_str()).collect();
        LogError::Other(format!(
            "{}: no topic {topic}; the log has {}",
            self.label,
            names.join(", ")
        ))
    }
}

fn blocks_time_range(blocks: &[Block]) -> Option<(u64, u64)> {
    let lo = blocks.iter().map(|b| b.start_ns).min()?;
    let hi = blocks.iter().map(|b| b.end_ns).max()?;
    Some((lo, hi))
}

fn damaged_chunk(b: &Block, reason: &str) -> String {
    format!(
        "the chunk at byte {} ({} bytes, log times {} to {}) is damaged ({reason}): it was skipped, and its messages are missing",
        b.offset,
        b.end - b.offset,
        seconds(b.start_ns),
        seconds(b.end_ns)
    )
}

/// A log time in seconds, exact to the nanosecond.
fn seconds(ns: u64) -> String {
    format!("{}.{:09} s", ns / 1_000_000_000, ns % 1_000_000_000)
}
