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

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use mcap::records::op;
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use super::cdr::{decode, Value};
use super::msgdef::Schema;
use super::LogError;

/// The 8 bytes an MCAP file starts and ends with.
const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// Opcode and length that start every record.
const RECORD_HEADER: usize = 1 + 8;

/// The footer record (opcode, length, summary start, summary offset start, summary CRC).
const FOOTER_RECORD: usize = RECORD_HEADER + 8 + 8 + 4;

/// Channel id, sequence, log time and publish time that start a message record's body.
const MESSAGE_HEADER: usize = 2 + 4 + 8 + 8;

/// A chunk claiming more uncompressed bytes than this, or more than 64 MiB at over 1024 times
/// its compressed size, is taken as damaged rather than allocated: writers use chunks of a
/// few MB (a chunk is larger only to hold one large message).
const MAX_PLAUSIBLE_CHUNK: u64 = 1 << 30;

/// Top-level messages (a file written without chunks) are read in blocks of about this size.
const LOOSE_BLOCK_BYTES: usize = 4 << 20;

/// A walk over the file at open releases the pages it touched once they span this many
/// bytes, or once it touched [`RELEASE_TOUCHES`] places: each touch maps up to 64 KiB around
/// it (the kernel's fault-around), so a walk that reads only the record headers of a 10 GB
/// bag would otherwise keep hundreds of MB of it resident.
const RELEASE_STEP: usize = 16 << 20;
const RELEASE_TOUCHES: u32 = 256;

/// Released ranges are widened to this alignment (a huge page, which the kernel's fault-around
/// never crosses), so that pages mapped around a touched one go too.
const RELEASE_ALIGN: usize = 2 << 20;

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

/// A schema record.
#[derive(Debug)]
struct SchemaDef {
    name: String,
    encoding: String,
    data: Arc<[u8]>,
}

/// A channel record, linked to its schema.
#[derive(Debug)]
struct ChannelDef {
    topic: Arc<str>,
    message_encoding: String,
    /// 0 for none.
    schema_id: u16,
    schema: Option<Arc<SchemaDef>>,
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
    channels: Option<Vec<u16>>,
    /// What the chunk index says of the chunk (compression, compressed and uncompressed
    /// sizes), checked against the chunk's own header before decompressing.
    indexed: Option<(String, u64, u64)>,
    /// Whether open already read it whole (a linear scan that decompressed it), so that
    /// reads need not report again what open reported.
    checked: bool,
}

/// Warnings, and the blocks already reported as damaged (a damaged chunk found while
/// reading is reported once, however many reads skip it).
#[derive(Debug, Default)]
struct Notes {
    warnings: Vec<String>,
    reported: HashSet<usize>,
}

/// The bytes of a log: its file mapped read-only, or bytes handed in.
enum Storage {
    /// Pages come from the file (through the page cache) as they are touched, and count in the
    /// resident set until [`Storage::release`] drops them.
    Mapped(memmap2::Mmap),
    Owned(Vec<u8>),
}

impl Storage {
    /// Maps the file at `path` read-only.
    fn map(path: &Path) -> std::io::Result<Storage> {
        let file = std::fs::File::open(path)?;
        // SAFETY: the map is read-only and private; it is undefined behaviour only if another
        // process changes or shortens the file while it is mapped. A log is not rewritten in
        // place, and a recording still being written only grows, past the mapped length. A
        // file cut shorter meanwhile ends the process with SIGBUS (as with any mapping
        // reader, e.g. ripgrep's).
        let map = unsafe { memmap2::Mmap::map(&file)? };
        Ok(Storage::Mapped(map))
    }

    /// Drops the pages of `range` (widened to [`RELEASE_ALIGN`]) from the resident set of a
    /// mapped file; nothing for bytes in memory. Touched again, they are read again from the
    /// page cache or the file, unchanged: this only bounds memory, never changes what is read.
    fn release(&self, range: Range<usize>) {
        #[cfg(unix)]
        if let Storage::Mapped(map) = self {
            let start = range.start / RELEASE_ALIGN * RELEASE_ALIGN;
            let end = range.end.next_multiple_of(RELEASE_ALIGN).min(map.len());
            if start < end {
                // SAFETY: MADV_DONTNEED on a private read-only file mapping that was never
                // written discards only clean copies of file pages; a later access reads the
                // same bytes from the file again, so every borrow of the map stays valid.
                // A failure only leaves the pages resident: it is ignored.
                let _ = unsafe {
                    map.unchecked_advise_range(
                        memmap2::UncheckedAdvice::DontNeed,
                        start,
                        end - start,
                    )
                };
            }
        }
        #[cfg(not(unix))]
        let _ = range;
    }

    /// Releases all pages of a mapped file (at the end of open, after the walks over it).
    fn release_all(&self) {
        self.release(0..self.len());
    }
}

impl std::ops::Deref for Storage {
    type Target = [u8];

    fn deref(&self) -> &[u8] {
        match self {
            Storage::Mapped(map) => map,
            Storage::Owned(bytes) => bytes,
        }
    }
}

impl std::fmt::Debug for Storage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let kind = match self {
            Storage::Mapped(_) => "Mapped",
            Storage::Owned(_) => "Owned",
        };
        write!(f, "{kind}({} bytes)", self.len())
    }
}

/// Releases the pages a walk over the file has touched, every [`RELEASE_STEP`] bytes or
/// [`RELEASE_TOUCHES`] touches, so that a walk over a file of tens of GB keeps a few MB of it
/// resident.
struct ReleaseBehind<'s> {
    data: &'s Storage,
    /// The span of the places touched since the last release (`lo > hi` when none), and
    /// their number.
    lo: usize,
    hi: usize,
    touches: u32,
}

impl<'s> ReleaseBehind<'s> {
    fn new(data: &'s Storage) -> Self {
        ReleaseBehind {
            data,
            lo: usize::MAX,
            hi: 0,
            touches: 0,
        }
    }

    /// The walk reads at byte `pos` (now, or it just did).
    fn at(&mut self, pos: usize) {
        self.lo = self.lo.min(pos);
        self.hi = self.hi.max(pos);
        self.touches += 1;
        if self.hi - self.lo >= RELEASE_STEP || self.touches >= RELEASE_TOUCHES {
            self.data.release(self.lo..self.hi.saturating_add(1));
            *self = ReleaseBehind::new(self.data);
        }
    }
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
    /// Maps the file and lists its topics (reading its summary, or walking its records when
    /// it has none: see the module doc).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        Self::open_with(path, OpenOptions::default())
    }

    /// [`Self::open`] with options.
    pub fn open_with(path: impl AsRef<Path>, opts: OpenOptions) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        let data = Storage::map(&path).map_err(|source| LogError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_storage(path, data, opts)
    }

    /// A log from bytes already in memory (e.g. made by a test); `path` is only used in
    /// messages.
    pub fn from_bytes(path: impl Into<PathBuf>, data: Vec<u8>) -> Result<Self, LogError> {
        Self::from_bytes_with(path, data, OpenOptions::default())
    }

    /// [`Self::from_bytes`] with options.
    pub fn from_bytes_with(
        path: impl Into<PathBuf>,
        data: Vec<u8>,
        opts: OpenOptions,
    ) -> Result<Self, LogError> {
        Self::from_storage(path.into(), Storage::Owned(data), opts)
    }

    /// Opens the log in `data`: by its summary when usable, else by a walk over its records.
    /// The pages the opening touched are released before it returns.
    fn from_storage(path: PathBuf, data: Storage, opts: OpenOptions) -> Result<Self, LogError> {
        let label = path.display().to_string();
        check_magic(&label, &data)?;
        let mut warnings = Vec::new();
        let summary = if opts.ignore_summary {
            None
        } else {
            match read_footer(&data) {
                None => {
                    warnings.push(
                        "no summary section: the file was read linearly (was the recording interrupted?)"
                            .to_string(),
                    );
                    None
                }
                Some(Err(e)) => {
                    warnings.push(format!(
                        "the footer is damaged ({e}): the file was read linearly"
                    ));
                    None
                }
                Some(Ok(f)) if f.summary_start == 0 => {
                    warnings.push(
                        "no summary section (the writer wrote none): the file was read linearly"
                            .to_string(),
                    );
                    None
                }
                Some(Ok(f)) => match read_summary(&data, &f) {
                    Ok(s) => Some(s),
                    Err(e) => {
                        warnings.push(format!(
                            "the summary section is damaged ({e}): the file was read linearly"
                        ));
                        None
                    }
                },
            }
        };
        let log = match summary.filter(Summary::is_usable) {
            Some(s) => Self::indexed(path, label, data, s, warnings),
            None => Self::linear(path, label, data, warnings)?,
        };
        log.data.release_all();
        Ok(log)
    }

    /// The log from its summary: channels and chunk list as the summary gives them.
    fn indexed(
        path: PathBuf,
        label: String,
        data: Storage,
        s: Summary,
        mut warnings: Vec<String>,
    ) -> Self {
        let counts = s.counts(&data);
        let Summary {
            data_end,
            schemas,
            channels: defs,
            chunk_indexes,
            stats,
            metadata_indexes,
        } = s;
        let mut channels = BTreeMap::new();
        for (id, ch) in defs {
            let schema = link_schema(&schemas, &ch, &mut warnings);
            channels.insert(id, ChannelDef { schema, ..ch });
        }
        let mut blocks = Vec::new();
        let mut behind = ReleaseBehind::new(&data);
        for ci in &chunk_indexes {
            behind.at(usize::try_from(ci.chunk_start_offset).unwrap_or(usize::MAX));
            match check_chunk_index(&data, ci, data_end) {
                Ok(end) => blocks.push(Block {
                    offset: ci.chunk_start_offset as usize,
                    end,
                    chunk: true,
                    start_ns: ci.start_ns,
                    end_ns: ci.end_ns,
                    channels: (!ci.message_index_offsets.is_empty())
                        .then(|| ci.message_index_offsets.iter().map(|&(id, _)| id).collect()),
                    indexed: Some((
                        ci.compression.clone(),
                        ci.compressed_size,
                        ci.uncompressed_size,
                    )),
                    checked: false,
                }),
                Err(e) => warnings.push(format!(
                    "the chunk index entry for byte {} is wrong ({e}): that chunk was skipped, and its messages are missing",
                    ci.chunk_start_offset
                )),
            }
        }
        blocks.sort_by_key(|b| (b.start_ns, b.offset));
        let time_range = match &stats {
            Some(st) if st.message_count > 0 => Some((st.start_ns, st.end_ns)),
            _ => blocks_time_range(&blocks),
        };
        let mut log = McapLog {
            path,
            label,
            topics: Vec::new(),
            channels,
            blocks,
            metadata: Vec::new(),
            indexed: true,
            time_range,
            notes: Mutex::new(Notes {
                warnings,
                ..Notes::default()
            }),
            data,
        };
        log.metadata = match metadata_from_index(&log.data, &metadata_indexes) {
            Some(m) => m,
            None => metadata_by_walking(&log.data, data_end),
        };
        let counts = counts.unwrap_or_else(|| log.count_messages());
        log.topics = list_topics(&log.channels, &counts);
        log
    }

    /// The log from a walk over all its records.
    fn linear(
        path: PathBuf,
        label: String,
        data: Storage,
        mut warnings: Vec<String>,
    ) -> Result<Self, LogError> {
        let scan = Scan::run(&data);
        warnings.extend(scan.warnings);
        if scan.damaged && scan.counts.values().all(|&n| n == 0) {
            let mut msg = warnings.join("; ");
            if !msg.contains(NOTHING_RECOVERED) {
                msg.push_str("; ");
                msg.push_str(NOTHING_RECOVERED);
            }
            return Err(LogError::Other(format!("{label}: {msg}")));
        }
        let mut blocks = scan.blocks;
        blocks.sort_by_key(|b| (b.start_ns, b.offset));
        let topics = list_topics(&scan.channels, &scan.counts);
        Ok(McapLog {
            path,
            label,
            data,
            topics,
            channels: scan.channels,
            time_range: blocks_time_range(&blocks),
            blocks,
            metadata: scan.metadata,
            indexed: false,
            notes: Mutex::new(Notes {
                warnings,
                ..Notes::default()
            }),
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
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

    /// The parsed schema of `topic`, after checking its encodings: what a
    /// [`super::cdr::FieldPicker`] is built from.
    pub fn schema(&self, topic: &str) -> Result<Schema, LogError> {
        let t = self.topic(topic).ok_or_else(|| self.unknown_topic(topic))?;
        let schema = t
            .schema_data
            .as_ref()
            .map(|d| (t.type_name.as_str(), t.schema_encoding.as_str(), &d[..]));
        load_schema(&self.label, topic, &t.message_encoding, schema)
    }

    /// Decoded messages of the given topics (all if `None`), in log-time order. The first
    /// error ends the iteration; a topic with an unsupported encoding is an error only when
    /// it is not filtered out.
    pub fn messages<'a>(&'a self, topics: Option<&[&str]>) -> Messages<'a> {
        self.messages_in(topics, None)
    }

    /// [`Self::messages`] restricted to log times in `[start, end)` ns.
    pub fn messages_in<'a>(
        &'a self,
        topics: Option<&[&str]>,
        range_ns: Option<(u64, u64)>,
    ) -> Messages<'a> {
        Messages {
            raw: self.raw_messages_in(topics, range_ns),
        }
    }

    /// Like [`Self::messages`], without decoding.
    pub fn raw_messages<'a>(&'a self, topics: Option<&[&str]>) -> RawMessages<'a> {
        self.raw_messages_in(topics, None)
    }

    /// [`Self::raw_messages`] restricted to log times in `[start, end)` ns. Only the chunks
    /// that hold one of the topics and overlap the range are decompressed.
    pub fn raw_messages_in<'a>(
        &'a self,
        topics: Option<&[&str]>,
        range_ns: Option<(u64, u64)>,
    ) -> RawMessages<'a> {
        let mut pending = topics
            .into_iter()
            .flatten()
            .find(|t| self.topic(t).is_none())
            .map(|t| self.unknown_topic(t));
        // Inclusive bounds inside; `None` when the range is empty.
        let range = match range_ns {
            None => Some((0, u64::MAX)),
            Some((a, b)) if a < b => Some((a, b - 1)),
            Some((a, b)) if a == b => None,
            Some((a, b)) => {
                pending = pending.or(Some(LogError::Other(format!(
                    "{}: the time range {a}..{b} ns ends before it starts",
                    self.label
                ))));
                None
            }
        };
        let max_id = self
            .channels
            .keys()
            .next_back()
            .map_or(0, |&id| id as usize + 1);
        let mut lookup = vec![UNDEFINED; max_id];
        let mut chans = Vec::new();
        for (&id, ch) in &self.channels {
            let wanted = topics.is_none_or(|f| f.iter().any(|t| **t == *ch.topic));
            lookup[id as usize] = if wanted {
                chans.push(Chan {
                    id,
                    ready: None,
                    latest: 0,
                    out_of_order: 0,
                });
                chans.len() as u32 - 1
            } else {
                UNWANTED
            };
        }
        let blocks = match range {
            None => Vec::new(),
            Some((lo, hi)) => self
                .blocks
                .iter()
                .enumerate()
                .filter(|(_, b)| b.start_ns <= hi && b.end_ns >= lo)
                .filter(|(_, b)| {
                    b.channels.as_ref().is_none_or(|ids| {
                        ids.iter().any(|&id| {
                            lookup
                                .get(id as usize)
                                .is_some_and(|&s| s != UNDEFINED && s != UNWANTED)
                        })
                    })
                })
                .map(|(i, _)| i)
                .collect(),
        };
        RawMessages {
            log: self,
            pending,
            range: range.unwrap_or((1, 0)),
            lookup,
            chans,
            schemas: HashMap::new(),
            blocks,
            next_block: 0,
            queue: Vec::new(),
            head: 0,
            done: false,
        }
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

/// Checks the leading magic, saying what the file is when it is not MCAP.
fn check_magic(file: &str, data: &[u8]) -> Result<(), LogError> {
    let fail = |msg: String| Err(LogError::Other(format!("{file}: {msg}")));
    if data.is_empty() {
        return fail("the file is empty (0 bytes): not an MCAP log".into());
    }
    if data.len() < MAGIC.len() {
        return fail(format!(
            "only {} bytes: too short to be an MCAP log (which starts with the 8 bytes {})",
            data.len(),
            hex(MAGIC)
        ));
    }
    if data.starts_with(MAGIC) {
        return Ok(());
    }
    let hint = if data.starts_with(b"#ROSBAG") {
        " (this is a ROS 1 bag; convert it to MCAP first, e.g. with `mcap convert`)"
    } else if data.starts_with(b"SQLite format 3\0") {
        " (this is an SQLite file, e.g. a rosbag2 .db3 bag; convert it with `ros2 bag convert`)"
    } else {
        ""
    };
    let head = &data[..data.len().min(16)];
    let shown = if head.iter().all(|b| b.is_ascii_graphic() || *b == b' ') {
        format!("`{}`", String::from_utf8_lossy(head))
    } else {
        hex(head)
    };
    fail(format!(
        "not an MCAP file: it starts with {shown}, not the MCAP magic {}{hint}",
        hex(MAGIC)
    ))
}

fn hex(bytes: &[u8]) -> String {
    bytes
        .iter()
        .map(|b| format!("{b:02X}"))
        .collect::<Vec<_>>()
        .join(" ")
}

/// The links from a channel to its schema, warning when the schema is missing.
fn link_schema(
    schemas: &HashMap<u16, Arc<SchemaDef>>,
    ch: &ChannelDef,
    warnings: &mut Vec<String>,
) -> Option<Arc<SchemaDef>> {
    if ch.schema_id == 0 {
        return None;
    }
    let s = schemas.get(&ch.schema_id).cloned();
    if s.is_none() {
        warnings.push(format!(
            "topic {}: its channel refers to schema id {}, which the file does not define",
            ch.topic, ch.schema_id
        ));
    }
    s
}

/// Topics from the channels, by channel id; a topic recorded on several channels (merged
/// files) is listed once.
fn list_topics(
    channels: &BTreeMap<u16, ChannelDef>,
    counts: &BTreeMap<u16, u64>,
) -> Vec<TopicInfo> {
    let mut topics: Vec<TopicInfo> = Vec::new();
    for (id, ch) in channels {
        let n = counts.get(id).copied().unwrap_or(0);
        if let Some(t) = topics.iter_mut().find(|t| *t.name == *ch.topic) {
            t.count += n;
            continue;
        }
        topics.push(TopicInfo {
            name: ch.topic.to_string(),
            type_name: ch
                .schema
                .as_ref()
                .map(|s| s.name.clone())
                .unwrap_or_default(),
            message_encoding: ch.message_encoding.clone(),
            schema_encoding: ch
                .schema
                .as_ref()
                .map(|s| s.encoding.clone())
                .unwrap_or_default(),
            count: n,
            schema_data: ch.schema.as_ref().map(|s| s.data.clone()),
        });
    }
    topics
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

/// Checks the leading length fields of a record that the summary points at.
fn check_record_at(
    data: &[u8],
    offset: u64,
    length: u64,
    opcode: u8,
    limit: usize,
) -> Result<usize, String> {
    let start = usize::try_from(offset).map_err(|_| "offset too large".to_string())?;
    let end = usize::try_from(length)
        .ok()
        .and_then(|l| start.checked_add(l))
        .filter(|&e| e <= limit && start >= MAGIC.len())
        .ok_or_else(|| format!("{length} bytes at byte {offset} lie outside the data section"))?;
    let head = data
        .get(start..start + RECORD_HEADER)
        .filter(|_| end >= start + RECORD_HEADER)
        .ok_or_else(|| format!("no record fits at byte {offset}"))?;
    if head[0] != opcode {
        return Err(format!(
            "the record there has opcode 0x{:02x}, not 0x{opcode:02x}",
            head[0]
        ));
    }
    let len = u64::from_le_bytes(head[1..9].try_into().unwrap_or_default());
    if len != length - RECORD_HEADER as u64 {
        return Err(format!(
            "the record there is {} bytes long, the index says {length}",
            len.saturating_add(RECORD_HEADER as u64)
        ));
    }
    Ok(end)
}

fn check_chunk_index(data: &[u8], ci: &ChunkIndexRec, data_end: usize) -> Result<usize, String> {
    check_record_at(
        data,
        ci.chunk_start_offset,
        ci.chunk_length,
        op::CHUNK,
        data_end,
    )
}

/// Metadata records through the summary's metadata index; `None` when there is none or it
/// does not point at metadata records.
fn metadata_from_index(data: &[u8], idx: &[(u64, u64)]) -> Option<Vec<(String, Metadata)>> {
    if idx.is_empty() {
        return None;
    }
    let mut out = Vec::new();
    for &(offset, length) in idx {
        let end = check_record_at(data, offset, length, op::METADATA, data.len()).ok()?;
        let body = data.get(offset as usize + RECORD_HEADER..end)?;
        out.push(parse_metadata(body).ok()?);
    }
    Some(out)
}

/// Metadata records found by walking the top-level records of `data` up to `end` (chunks are
/// stepped over, not decompressed); the walk ends at the first damaged record.
fn metadata_by_walking(data: &Storage, end: usize) -> Vec<(String, Metadata)> {
    let mut out = Vec::new();
    let mut behind = ReleaseBehind::new(data);
    let data = &data[..end.min(data.len())];
    let mut pos = MAGIC.len();
    while let Some((opcode, body, next)) = record_at(data, pos) {
        behind.at(pos);
        match opcode {
            op::METADATA => {
                if let Ok(m) = parse_metadata(body) {
                    out.push(m);
                }
            }
            op::DATA_END | op::FOOTER => break,
            _ => {}
        }
        pos = next;
    }
    out
}

/// The record at `pos`: `(opcode, body, next position)`, or `None` if it does not fit.
fn record_at(data: &[u8], pos: usize) -> Option<(u8, &[u8], usize)> {
    let head = data.get(pos..pos.checked_add(RECORD_HEADER)?)?;
    let len = usize::try_from(u64::from_le_bytes(head[1..9].try_into().ok()?)).ok()?;
    let end = (pos + RECORD_HEADER).checked_add(len)?;
    Some((head[0], data.get(pos + RECORD_HEADER..end)?, end))
}

/// What a block decoder calls per record: `(opcode, body)`; an error marks the block
/// damaged.
type RecordFn<'f> = dyn FnMut(u8, &[u8]) -> Result<(), String> + 'f;

/// The records of a run of records (an uncompressed chunk's content, or top-level records).
fn walk_records(buf: &[u8], f: &mut RecordFn<'_>) -> Result<(), String> {
    let mut pos = 0;
    while pos < buf.len() {
        let Some((opcode, body, next)) = record_at(buf, pos) else {
            return Err(format!(
                "the record at byte {pos} of its {} bytes runs past their end",
                buf.len()
            ));
        };
        f(opcode, body)?;
        pos = next;
    }
    Ok(())
}

/// The records of a chunk record `rec` (opcode and length included): decompressed once,
/// CRC-checked before any record is passed on, and checked against the chunk index when
/// there is one.
fn chunk_records(
    rec: &[u8],
    index: Option<&(String, u64, u64)>,
    f: &mut RecordFn<'_>,
) -> Result<(), String> {
    let body = rec.get(RECORD_HEADER..).unwrap_or_default();
    let mut r = Rd::new(body);
    let _start = r.u64("message start time")?;
    let _end = r.u64("message end time")?;
    let uncompressed = r.u64("uncompressed size")?;
    let crc = r.u32("uncompressed CRC")?;
    let compression = r.string("compression")?;
    let compressed = r.u64("compressed size")?;
    let payload = r.bytes(compressed, "compressed records")?;
    if let Some((c, cs, us)) = index {
        if *c != compression || *cs != compressed || *us != uncompressed {
            return Err(format!(
                "its header (compression `{compression}`, {compressed} → {uncompressed} bytes) disagrees with the chunk index (`{c}`, {cs} → {us} bytes)"
            ));
        }
    }
    if uncompressed > MAX_PLAUSIBLE_CHUNK
        || (uncompressed > 64 << 20 && uncompressed / 1024 > compressed)
    {
        return Err(format!(
            "it claims {uncompressed} uncompressed bytes from {compressed} compressed ones"
        ));
    }
    if compression.is_empty() {
        if compressed != uncompressed {
            return Err(format!(
                "it is uncompressed but gives {compressed} compressed and {uncompressed} uncompressed bytes"
            ));
        }
        if crc != 0 {
            let calculated = crc32(payload);
            if calculated != crc {
                return Err(crc_mismatch(crc, calculated));
            }
        }
        return walk_records(payload, f);
    }
    // Decompression is mcap's (the decoders are not public otherwise): its linear reader,
    // fed this one chunk record, decompresses it whole into one buffer, checks the CRC and
    // then hands out the records from that buffer.
    let limit = usize::try_from(uncompressed.max(rec.len() as u64))
        .map_err(|_| format!("it claims {uncompressed} uncompressed bytes"))?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut fed = false;
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| mcap_reason(&e, &compression))? {
            LinearReadEvent::ReadRequest(_) if !fed => {
                reader.insert(rec.len()).copy_from_slice(rec);
                reader.notify_read(rec.len());
                fed = true;
            }
            // Asking for more than the whole record: the chunk is short of data.
            LinearReadEvent::ReadRequest(_) => reader.notify_read(0),
            LinearReadEvent::Record { data, opcode } => f(opcode, data)?,
        }
    }
    Ok(())
}

fn crc_mismatch(saved: u32, calculated: u32) -> String {
    format!("its CRC does not match: stored {saved:08x}, computed {calculated:08x}")
}

/// A reason in words for an error of mcap's chunk reader.
fn mcap_reason(e: &mcap::McapError, compression: &str) -> String {
    use mcap::McapError as E;
    match e {
        E::BadChunkCrc { saved, calculated } => crc_mismatch(*saved, *calculated),
        E::UnsupportedCompression(_) => format!(
            "compression `{compression}` is not supported: this build reads zstd and uncompressed chunks"
        ),
        E::DecompressionError(m) => format!("{compression} decompression failed: {m}"),
        E::UnexpectedEof | E::UnexpectedEoc => {
            "its compressed data ends before its records do".to_string()
        }
        other => other.to_string(),
    }
}

/// The fields of a message record's header.
#[derive(Debug, Clone, Copy)]
struct MessageHeader {
    channel_id: u16,
    log_time: u64,
    publish_time: u64,
}

fn message_header(body: &[u8]) -> Result<MessageHeader, String> {
    let h = body.get(..MESSAGE_HEADER).ok_or_else(|| {
        format!(
            "a message record of {} bytes is shorter than a message header",
            body.len()
        )
    })?;
    let u64_at = |i: usize| u64::from_le_bytes(h[i..i + 8].try_into().unwrap_or_default());
    Ok(MessageHeader {
        channel_id: u16::from_le_bytes([h[0], h[1]]),
        log_time: u64_at(6),
        publish_time: u64_at(14),
    })
}

// ---------------------------------------------------------------------------------------
// Record parsing. The mcap crate's parsers trust the length prefixes of strings (a damaged
// one can ask for gigabytes); these check every length against what is left of the record.

/// A little-endian reader over one record body; errors name the field that does not fit.
struct Rd<'b> {
    buf: &'b [u8],
    pos: usize,
}

impl<'b> Rd<'b> {
    fn new(buf: &'b [u8]) -> Self {
        Rd { buf, pos: 0 }
    }

    fn left(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn bytes(&mut self, n: u64, what: &str) -> Result<&'b [u8], String> {
        let n = usize::try_from(n)
            .ok()
            .filter(|&n| n <= self.left())
            .ok_or_else(|| {
                format!(
                    "{what}: {n} bytes, but the record has {} left at byte {}",
                    self.left(),
                    self.pos
                )
            })?;
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self, what: &str) -> Result<[u8; N], String> {
        let b = self.bytes(N as u64, what)?;
        let mut a = [0; N];
        a.copy_from_slice(b);
        Ok(a)
    }

    fn u16(&mut self, what: &str) -> Result<u16, String> {
        self.array(what).map(u16::from_le_bytes)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        self.array(what).map(u32::from_le_bytes)
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        self.array(what).map(u64::from_le_bytes)
    }

    fn string(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)?;
        let b = self.bytes(n.into(), what)?;
        String::from_utf8(b.to_vec()).map_err(|_| format!("{what} is not UTF-8"))
    }

    /// A map prefixed by its length in bytes, entries read by `entry`.
    fn map<K: Ord, V>(
        &mut self,
        what: &str,
        mut entry: impl FnMut(&mut Rd<'b>) -> Result<(K, V), String>,
    ) -> Result<BTreeMap<K, V>, String> {
        let n = self.u32(what)?;
        let mut inner = Rd::new(self.bytes(n.into(), what)?);
        let mut out = BTreeMap::new();
        while inner.left() > 0 {
            let (k, v) = entry(&mut inner)?;
            out.insert(k, v);
        }
        Ok(out)
    }
}

fn parse_metadata(body: &[u8]) -> Result<(String, Metadata), String> {
    let mut r = Rd::new(body);
    let name = r.string("metadata name")?;
    let map = r.map("metadata", |r| Ok((r.string("key")?, r.string("value")?)))?;
    Ok((name, map))
}

fn parse_schema(body: &[u8]) -> Result<(u16, SchemaDef), String> {
    let mut r = Rd::new(body);
    let id = r.u16("schema id")?;
    let name = r.string("schema name")?;
    let encoding = r.string("schema encoding")?;
    let n = r.u32("schema data length")?;
    let data = r.bytes(n.into(), "schema data")?;
    if id == 0 {
        return Err(format!("schema {name} has id 0, which means no schema"));
    }
    Ok((
        id,
        SchemaDef {
            name,
            encoding,
            data: Arc::from(data),
        },
    ))
}

fn parse_channel(body: &[u8]) -> Result<(u16, ChannelDef), String> {
    let mut r = Rd::new(body);
    let id = r.u16("channel id")?;
    let schema_id = r.u16("schema id")?;
    let topic = r.string("topic")?;
    let message_encoding = r.string("message encoding")?;
    Ok((
        id,
        ChannelDef {
            topic: Arc::from(topic),
            message_encoding,
            schema_id,
            schema: None,
        },
    ))
}

/// The footer's fields.
struct Footer {
    summary_start: u64,
    /// Where the footer record starts.
    at: usize,
    crc: u32,
}

/// The footer, `None` when the file does not end with the magic (a recording cut short).
fn read_footer(data: &[u8]) -> Option<Result<Footer, String>> {
    let n = data.len();
    if n < MAGIC.len() * 2 + FOOTER_RECORD || !data.ends_with(MAGIC) {
        return None;
    }
    let at = n - MAGIC.len() - FOOTER_RECORD;
    let rec = &data[at..n - MAGIC.len()];
    let mut r = Rd::new(rec);
    let parsed = (|| {
        let opcode = r.array::<1>("opcode")?[0];
        let len = r.u64("footer length")?;
        if opcode != op::FOOTER || len != 20 {
            return Err(format!(
                "the 29 bytes before the end magic are not a footer record (opcode 0x{opcode:02x}, length {len})"
            ));
        }
        let summary_start = r.u64("summary start")?;
        let _offsets = r.u64("summary offset start")?;
        let crc = r.u32("summary CRC")?;
        if summary_start != 0 && !(MAGIC.len() as u64..at as u64).contains(&summary_start) {
            return Err(format!(
                "it puts the summary at byte {summary_start}, outside the file"
            ));
        }
        Ok(Footer {
            summary_start,
            at,
            crc,
        })
    })();
    Some(parsed)
}

/// A chunk index record.
#[derive(Debug)]
struct ChunkIndexRec {
    start_ns: u64,
    end_ns: u64,
    chunk_start_offset: u64,
    chunk_length: u64,
    /// `(channel id, offset of its message index record)`, sorted by channel id: a vector,
    /// not a map, as a bag of tens of GB has tens of thousands of these.
    message_index_offsets: Vec<(u16, u64)>,
    compression: String,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// A statistics record (what this reader uses of it).
#[derive(Debug)]
struct Stats {
    message_count: u64,
    start_ns: u64,
    end_ns: u64,
    channel_message_counts: BTreeMap<u16, u64>,
}

/// The summary section.
struct Summary {
    /// Where the data section ends (the summary starts).
    data_end: usize,
    schemas: HashMap<u16, Arc<SchemaDef>>,
    channels: BTreeMap<u16, ChannelDef>,
    chunk_indexes: Vec<ChunkIndexRec>,
    stats: Option<Stats>,
    /// (offset, length) of each metadata record.
    metadata_indexes: Vec<(u64, u64)>,
}

impl Summary {
    /// Whether reads can go by it: it has chunk indexes, and every channel they refer to.
    fn is_usable(&self) -> bool {
        !self.chunk_indexes.is_empty()
            && !self.channels.is_empty()
            && self.chunk_indexes.iter().all(|ci| {
                ci.message_index_offsets
                    .iter()
                    .all(|(id, _)| self.channels.contains_key(id))
            })
    }

    /// Per-channel message counts from the statistics, else from the message indexes (whose
    /// length gives the count without reading a chunk); `None` if neither is whole.
    fn counts(&self, data: &Storage) -> Option<BTreeMap<u16, u64>> {
        if let Some(st) = &self.stats {
            if st.message_count == 0 || !st.channel_message_counts.is_empty() {
                return Some(st.channel_message_counts.clone());
            }
        }
        let mut counts = BTreeMap::new();
        let mut behind = ReleaseBehind::new(data);
        for ci in &self.chunk_indexes {
            if ci.message_index_offsets.is_empty() {
                return None;
            }
            for &(id, offset) in &ci.message_index_offsets {
                behind.at(usize::try_from(offset).ok()?);
                let (opcode, body, _) = record_at(data, usize::try_from(offset).ok()?)?;
                let mut r = Rd::new(body);
                if opcode != op::MESSAGE_INDEX || r.u16("").ok()? != id {
                    return None;
                }
                let bytes = r.u32("").ok()?;
                *counts.entry(id).or_default() += u64::from(bytes) / 16;
            }
        }
        Some(counts)
    }
}

/// Reads the summary section the footer points at, checking its CRC.
fn read_summary(data: &[u8], f: &Footer) -> Result<Summary, String> {
    let start = f.summary_start as usize;
    if f.crc != 0 {
        // Over the summary and the footer up to its CRC field.
        let calculated = crc32(&data[start..f.at + RECORD_HEADER + 16]);
        if calculated != f.crc {
            return Err(format!(
                "its CRC does not match: stored {:08x}, computed {calculated:08x}",
                f.crc
            ));
        }
    }
    let mut s = Summary {
        data_end: start,
        schemas: HashMap::new(),
        channels: BTreeMap::new(),
        chunk_indexes: Vec::new(),
        stats: None,
        metadata_indexes: Vec::new(),
    };
    let section = &data[start..f.at];
    let mut pos = 0;
    while pos < section.len() {
        let at = start + pos;
        let (opcode, body, next) = record_at(section, pos)
            .ok_or_else(|| format!("the record at byte {at} runs past the footer"))?;
        let in_record = |e: String| format!("the record at byte {at}: {e}");
        match opcode {
            op::SCHEMA => {
                let (id, def) = parse_schema(body).map_err(in_record)?;
                s.schemas.insert(id, Arc::new(def));
            }
            op::CHANNEL => {
                let (id, def) = parse_channel(body).map_err(in_record)?;
                s.channels.insert(id, def);
            }
            op::CHUNK_INDEX => s
                .chunk_indexes
                .push(parse_chunk_index(body).map_err(in_record)?),
            op::STATISTICS => s.stats = Some(parse_stats(body).map_err(in_record)?),
            op::METADATA_INDEX => {
                let mut r = Rd::new(body);
                let offset = r.u64("offset").map_err(in_record)?;
                let length = r.u64("length").map_err(in_record)?;
                s.metadata_indexes.push((offset, length));
            }
            _ => {}
        }
        pos = next;
    }
    Ok(s)
}

fn parse_chunk_index(body: &[u8]) -> Result<ChunkIndexRec, String> {
    let mut r = Rd::new(body);
    let start_ns = r.u64("message start time")?;
    let end_ns = r.u64("message end time")?;
    let chunk_start_offset = r.u64("chunk start offset")?;
    let chunk_length = r.u64("chunk length")?;
    let message_index_offsets = r
        .map("message index offsets", |r| {
            Ok((r.u16("channel id")?, r.u64("offset")?))
        })?
        .into_iter()
        .collect();
    let _message_index_length = r.u64("message index length")?;
    let compression = r.string("compression")?;
    let compressed_size = r.u64("compressed size")?;
    let uncompressed_size = r.u64("uncompressed size")?;
    Ok(ChunkIndexRec {
        start_ns,
        end_ns,
        chunk_start_offset,
        chunk_length,
        message_index_offsets,
        compression,
        compressed_size,
        uncompressed_size,
    })
}

fn parse_stats(body: &[u8]) -> Result<Stats, String> {
    let mut r = Rd::new(body);
    let message_count = r.u64("message count")?;
    let _schemas = r.u16("schema count")?;
    let _channels = r.u32("channel count")?;
    let _attachments = r.u32("attachment count")?;
    let _metadata = r.u32("metadata count")?;
    let _chunks = r.u32("chunk count")?;
    let start_ns = r.u64("message start time")?;
    let end_ns = r.u64("message end time")?;
    let channel_message_counts = r.map("channel message counts", |r| {
        Ok((r.u16("channel id")?, r.u64("count")?))
    })?;
    Ok(Stats {
        message_count,
        start_ns,
        end_ns,
        channel_message_counts,
    })
}

// ---------------------------------------------------------------------------------------
// The linear scan.

/// What a walk over the whole file found.
#[derive(Default)]
struct Scan {
    channels: BTreeMap<u16, ChannelDef>,
    counts: BTreeMap<u16, u64>,
    blocks: Vec<Block>,
    metadata: Vec<(String, Metadata)>,
    warnings: Vec<String>,
    /// Whether anything was lost (truncation, a damaged chunk).
    damaged: bool,
}

/// Per-block findings, committed only when the whole block reads.
#[derive(Default)]
struct BlockFinds {
    schemas: Vec<(u16, SchemaDef)>,
    channels: Vec<(u16, ChannelDef)>,
    counts: BTreeMap<u16, u64>,
    times: Option<(u64, u64)>,
}

impl BlockFinds {
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), String> {
        match opcode {
            op::SCHEMA => self.schemas.push(parse_schema(body)?),
            op::CHANNEL => self.channels.push(parse_channel(body)?),
            op::MESSAGE => {
                let h = message_header(body)?;
                *self.counts.entry(h.channel_id).or_default() += 1;
                let t = h.log_time;
                self.times = Some(self.times.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
            }
            _ => {}
        }
        Ok(())
    }
}

impl Scan {
    fn run(storage: &Storage) -> Scan {
        let data: &[u8] = storage;
        let mut behind = ReleaseBehind::new(storage);
        let mut scan = Scan::default();
        let mut schemas: HashMap<u16, Arc<SchemaDef>> = HashMap::new();
        // Top-level messages since the last chunk, and where their run started.
        let mut loose: Option<(usize, usize, BlockFinds)> = None;
        let mut last_ns: Option<u64> = None;
        let mut first_ns: Option<u64> = None;
        let mut pos = MAGIC.len();
        let mut ended = false;
        let mut commit = |scan: &mut Scan,
                          schemas: &mut HashMap<u16, Arc<SchemaDef>>,
                          block: Option<Block>,
                          finds: BlockFinds| {
            for (id, def) in finds.schemas {
                if let Some(old) = schemas.get(&id) {
                    if old.name != def.name || old.encoding != def.encoding || old.data != def.data
                    {
                        scan.warnings.push(format!(
                            "schema id {id} is defined twice, as {} and {}: the first is used",
                            old.name, def.name
                        ));
                    }
                    continue;
                }
                schemas.insert(id, Arc::new(def));
            }
            for (id, def) in finds.channels {
                if let Some(old) = scan.channels.get(&id) {
                    if old.topic != def.topic || old.schema_id != def.schema_id {
                        scan.warnings.push(format!(
                            "channel id {id} is defined twice, as {} and {}: the first is used",
                            old.topic, def.topic
                        ));
                    }
                    continue;
                }
                scan.channels.insert(id, def);
            }
            for (id, n) in &finds.counts {
                *scan.counts.entry(*id).or_default() += n;
            }
            if let (Some(mut b), Some((lo, hi))) = (block, finds.times) {
                b.start_ns = lo;
                b.end_ns = hi;
                b.channels = Some(finds.counts.keys().copied().collect());
                first_ns = Some(first_ns.map_or(lo, |f| f.min(lo)));
                last_ns = Some(last_ns.map_or(hi, |l| l.max(hi)));
                scan.blocks.push(b);
            }
        };
        let flush = |loose: &mut Option<(usize, usize, BlockFinds)>| {
            loose.take().map(|(offset, end, finds)| {
                (
                    Block {
                        offset,
                        end,
                        chunk: false,
                        start_ns: 0,
                        end_ns: 0,
                        channels: None,
                        indexed: None,
                        checked: true,
                    },
                    finds,
                )
            })
        };
        while pos < data.len() {
            behind.at(pos);
            let Some((opcode, body, next)) = record_at(data, pos) else {
                break;
            };
            let in_record =
                |e: String| format!("the record at byte {pos} is malformed ({e}): it was skipped");
            match opcode {
                op::CHUNK => {
                    if let Some((b, f)) = flush(&mut loose) {
                        commit(&mut scan, &mut schemas, Some(b), f);
                    }
                    let mut finds = BlockFinds::default();
                    let block = Block {
                        offset: pos,
                        end: next,
                        chunk: true,
                        start_ns: 0,
                        end_ns: 0,
                        channels: None,
                        indexed: None,
                        checked: false,
                    };
                    // Listed from its message indexes when they allow it, else decompressed.
                    let listed =
                        chunk_from_message_indexes(data, &data[pos..next], next, &scan.channels);
                    if let Some(finds) = listed {
                        commit(&mut scan, &mut schemas, Some(block), finds);
                    } else {
                        match chunk_records(&data[pos..next], None, &mut |o, b| finds.record(o, b))
                        {
                            Ok(()) => commit(
                                &mut scan,
                                &mut schemas,
                                Some(Block {
                                    checked: true,
                                    ..block
                                }),
                                finds,
                            ),
                            Err(e) => {
                                scan.damaged = true;
                                scan.warnings
                                    .push(damaged_chunk_linear(pos, next - pos, &e));
                            }
                        }
                    }
                }
                op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                    // (`record` changes nothing when it fails.)
                    let entry = loose.get_or_insert_with(|| (pos, pos, BlockFinds::default()));
                    match entry.2.record(opcode, body) {
                        Ok(()) => {
                            entry.1 = next;
                            // Runs are cut into blocks of a few MB, so that a file written
                            // without chunks is not read into the queue whole.
                            if entry.1 - entry.0 >= LOOSE_BLOCK_BYTES {
                                if let Some((b, f)) = flush(&mut loose) {
                                    commit(&mut scan, &mut schemas, Some(b), f);
                                }
                            }
                        }
                        Err(e) => {
                            // The run ends before the bad record, so reads never meet it.
                            if let Some((b, f)) = flush(&mut loose) {
                                commit(&mut scan, &mut schemas, Some(b), f);
                            }
                            scan.damaged = true;
                            scan.warnings.push(in_record(e));
                        }
                    }
                }
                op::METADATA => match parse_metadata(body) {
                    Ok(m) => scan.metadata.push(m),
                    Err(e) => scan.warnings.push(in_record(e)),
                },
                op::DATA_END | op::FOOTER => {
                    ended = true;
                    break;
                }
                _ => {}
            }
            pos = next;
        }
        if let Some((b, f)) = flush(&mut loose) {
            commit(&mut scan, &mut schemas, Some(b), f);
        }
        // Link channels to schemas; drop what no channel defines.
        let mut link_warnings = Vec::new();
        for ch in scan.channels.values_mut() {
            ch.schema = link_schema(&schemas, ch, &mut link_warnings);
        }
        scan.warnings.extend(link_warnings);
        let undefined: Vec<(u16, u64)> = scan
            .counts
            .iter()
            .filter(|(id, _)| !scan.channels.contains_key(id))
            .map(|(id, n)| (*id, *n))
            .collect();
        for (id, n) in undefined {
            scan.counts.remove(&id);
            scan.warnings.push(format!(
                "{n} messages are on channel id {id}, which no channel record defines: they were skipped"
            ));
        }
        let recovered = match (first_ns, last_ns) {
            (Some(a), Some(b)) => format!(
                "messages up to log time {} ({:.1} s after the first) were recovered",
                seconds(b),
                (b - a) as f64 * 1e-9
            ),
            _ => NOTHING_RECOVERED.to_string(),
        };
        if pos < data.len() && !ended {
            scan.damaged = true;
            let what = match data.get(pos..pos + RECORD_HEADER).map(|h| h[0]) {
                None => "a partial record header".to_string(),
                Some(op::CHUNK) => "an incomplete chunk".to_string(),
                Some(op::MESSAGE) => "an incomplete message record".to_string(),
                Some(o) => format!("an incomplete record, opcode 0x{o:02x}"),
            };
            scan.warnings.push(format!(
                "the file is truncated at byte {pos} of {}: the last {} bytes ({what}) were dropped; {recovered}",
                data.len(),
                data.len() - pos
            ));
        } else if !ended {
            scan.damaged = true;
            scan.warnings.push(format!(
                "the file ends at byte {} without a data end record or footer: the recording was not finished; {recovered}",
                data.len()
            ));
        }
        scan
    }
}

/// A chunk listed from the message index records that follow it (where writers put them):
/// per channel the number of messages, and the log times of the first and last: enough to
/// read the chunk later without decompressing it at open. `None` (decompress it) unless the
/// indexes are whole (a complete record follows them), name distinct channels already
/// defined, and agree with the chunk header's time range. Its CRC is then checked when a
/// read decompresses it.
fn chunk_from_message_indexes(
    data: &[u8],
    chunk: &[u8],
    next: usize,
    known: &BTreeMap<u16, ChannelDef>,
) -> Option<BlockFinds> {
    let mut r = Rd::new(chunk.get(RECORD_HEADER..)?);
    let start = r.u64("").ok()?;
    let end = r.u64("").ok()?;
    let mut finds = BlockFinds::default();
    let mut pos = next;
    loop {
        let (opcode, body, after) = record_at(data, pos)?;
        if opcode != op::MESSAGE_INDEX {
            break;
        }
        let mut r = Rd::new(body);
        let id = r.u16("").ok()?;
        let n = r.u32("").ok()?;
        let entries = r.bytes(n.into(), "").ok()?;
        if r.left() != 0
            || entries.len() % 16 != 0
            || !known.contains_key(&id)
            || finds.counts.contains_key(&id)
        {
            return None;
        }
        for e in entries.chunks_exact(16) {
            let t = u64::from_le_bytes(e[..8].try_into().ok()?);
            finds.times = Some(finds.times.map_or((t, t), |(a, b)| (a.min(t), b.max(t))));
        }
        if !entries.is_empty() {
            finds.counts.insert(id, entries.len() as u64 / 16);
        }
        pos = after;
    }
    (!finds.counts.is_empty() && finds.times == Some((start, end))).then_some(finds)
}

fn damaged_chunk_linear(offset: usize, len: usize, reason: &str) -> String {
    format!(
        "the chunk at byte {offset} ({len} bytes) is damaged ({reason}): it was skipped, and its messages are missing"
    )
}

// ---------------------------------------------------------------------------------------
// CRC-32 (ISO-HDLC, as MCAP uses), slicing by 8: for the summary section and uncompressed
// chunks (mcap checks compressed chunks itself, and its crc32 is not public).

const CRC_TABLES: [[u32; 256]; 8] = crc_tables();

const fn crc_tables() -> [[u32; 256]; 8] {
    let mut t = [[0u32; 256]; 8];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[0][i] = c;
        i += 1;
    }
    let mut i = 0;
    while i < 256 {
        let mut j = 1;
        while j < 8 {
            t[j][i] = (t[j - 1][i] >> 8) ^ t[0][(t[j - 1][i] & 0xFF) as usize];
            j += 1;
        }
        i += 1;
    }
    t
}

fn crc32(data: &[u8]) -> u32 {
    let t = &CRC_TABLES;
    let mut c = !0u32;
    let mut chunks = data.chunks_exact(8);
    for b in &mut chunks {
        let lo = u32::from_le_bytes([b[0], b[1], b[2], b[3]]) ^ c;
        let hi = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        c = t[7][(lo & 0xFF) as usize]
            ^ t[6][((lo >> 8) & 0xFF) as usize]
            ^ t[5][((lo >> 16) & 0xFF) as usize]
            ^ t[4][(lo >> 24) as usize]
            ^ t[3][(hi & 0xFF) as usize]
            ^ t[2][((hi >> 8) & 0xFF) as usize]
            ^ t[1][((hi >> 16) & 0xFF) as usize]
            ^ t[0][(hi >> 24) as usize];
    }
    for &b in chunks.remainder() {
        c = t[0][((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
    }
    !c
}

// ---------------------------------------------------------------------------------------
// Reading messages.

/// Checks a channel's encodings and parses its schema `(name, encoding, data)`.
fn load_schema(
    file: &str,
    topic: &str,
    message_encoding: &str,
    schema: Option<(&str, &str, &[u8])>,
) -> Result<Schema, LogError> {
    let in_topic = |e: LogError| LogError::Topic {
        path: file.to_string(),
        topic: topic.to_string(),
        source: Box::new(e),
    };
    let encoding = |what, found: &str, expected| LogError::Encoding {
        path: file.to_string(),
        topic: topic.to_string(),
        what,
        found: found.to_string(),
        expected,
    };
    if message_encoding != "cdr" {
        return Err(encoding("message", message_encoding, "cdr"));
    }
    let Some((name, schema_encoding, data)) = schema else {
        return Err(in_topic(LogError::Other(
            "the channel has no schema".into(),
        )));
    };
    if schema_encoding != "ros2msg" {
        return Err(encoding("schema", schema_encoding, "ros2msg"));
    }
    let text = std::str::from_utf8(data)
        .map_err(|e| in_topic(LogError::Other(format!("schema {name} is not UTF-8: {e}"))))?;
    Schema::parse(name, text).map_err(in_topic)
}

/// `lookup` value of a channel that is defined but not wanted.
const UNWANTED: u32 = u32::MAX - 1;
/// `lookup` value of a channel id no channel record defines.
const UNDEFINED: u32 = u32::MAX;

/// A wanted channel, its topic and schema resolved at its first message (so that a channel
/// with an unsupported encoding is an error only if it has messages in the read).
struct Chan {
    id: u16,
    ready: Option<TopicSchema>,
    /// The latest log time met so far in file order, and how many messages were stored
    /// after one with a later log time (see [`RawMessages::out_of_order`]).
    latest: u64,
    out_of_order: u64,
}

/// A channel's topic and parsed schema.
type TopicSchema = (Arc<str>, Arc<Schema>);

/// A message taken out of its chunk, waiting its turn.
struct Pending {
    log_time: u64,
    publish_time: u64,
    /// Index into [`RawMessages::chans`].
    chan: u32,
    /// The block's offset: ties in log time go in file order.
    block: usize,
    data: Vec<u8>,
}

impl Pending {
    fn key(&self) -> (u64, usize) {
        (self.log_time, self.block)
    }
}

/// Iterator over [`RawMessage`]s; see [`McapLog::raw_messages`].
pub struct RawMessages<'a> {
    log: &'a McapLog,
    pending: Option<LogError>,
    /// Inclusive log-time bounds (an empty range reads no block).
    range: (u64, u64),
    /// Per channel id: index into `chans`, or [`UNWANTED`] / [`UNDEFINED`].
    lookup: Vec<u32>,
    chans: Vec<Chan>,
    /// Parsed schemas by schema id, shared by the channels that use them.
    schemas: HashMap<u16, Arc<Schema>>,
    /// Indexes into the log's blocks still to read, in order.
    blocks: Vec<usize>,
    next_block: usize,
    /// Messages of the blocks read so far, in log-time order, from `head` on (a vector and
    /// an index rather than a deque, so that a block's messages are pushed in place).
    queue: Vec<Pending>,
    head: usize,
    done: bool,
}

impl<'a> RawMessages<'a> {
    /// Per topic, how many of the messages read so far were stored in the file after one
    /// with a later log time: they come out in log-time order all the same, and this says
    /// that the recording had them out of order (e.g. to report it as a data issue).
    pub fn out_of_order(&self) -> Vec<(String, u64)> {
        let mut out: Vec<(String, u64)> = Vec::new();
        for c in self.chans.iter().filter(|c| c.out_of_order > 0) {
            let Some(ch) = self.log.channels.get(&c.id) else {
                continue;
            };
            match out.iter_mut().find(|(t, _)| *t == *ch.topic) {
                Some((_, n)) => *n += c.out_of_order,
                None => out.push((ch.topic.to_string(), c.out_of_order)),
            }
        }
        out
    }

    fn next_inner(&mut self) -> Option<Result<RawMessage<'a>, LogError>> {
        if let Some(e) = self.pending.take() {
            return Some(Err(e));
        }
        // Before the first queued message goes out, read every block that may hold an
        // earlier one (blocks are in order of their first log time).
        while let Some(&bi) = self.blocks.get(self.next_block) {
            let first = self.log.blocks[bi].start_ns;
            if self
                .queue
                .get(self.head)
                .is_some_and(|m| first > m.log_time)
            {
                break;
            }
            self.next_block += 1;
            self.load(bi);
        }
        let m = self.queue.get_mut(self.head)?;
        self.head += 1;
        let (log_time, publish_time, chan) = (m.log_time, m.publish_time, m.chan);
        let data = std::mem::take(&mut m.data);
        let (topic, schema) = match self.resolve(chan) {
            Ok(ts) => ts,
            Err(e) => return Some(Err(e)),
        };
        Some(Ok(RawMessage {
            topic,
            log_time,
            publish_time,
            data: Cow::Owned(data),
            schema,
        }))
    }

    /// The topic and schema of wanted channel `chan`, parsed once per schema id.
    fn resolve(&mut self, chan: u32) -> Result<TopicSchema, LogError> {
        let c = &self.chans[chan as usize];
        if let Some(ts) = &c.ready {
            return Ok(ts.clone());
        }
        let log = self.log;
        let ch = log.channels.get(&c.id).ok_or_else(|| {
            LogError::Other(format!(
                "{}: message on undefined channel {}",
                log.label, c.id
            ))
        })?;
        let cached = self
            .schemas
            .get(&ch.schema_id)
            .filter(|_| ch.schema_id != 0);
        let schema = match cached {
            Some(s) if ch.message_encoding == "cdr" => s.clone(),
            _ => {
                let desc = ch
                    .schema
                    .as_ref()
                    .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
                let s = Arc::new(load_schema(
                    &log.label,
                    &ch.topic,
                    &ch.message_encoding,
                    desc,
                )?);
                if ch.schema_id != 0 {
                    self.schemas.insert(ch.schema_id, s.clone());
                }
                s
            }
        };
        let ts = (ch.topic.clone(), schema);
        self.chans[chan as usize].ready = Some(ts.clone());
        Ok(ts)
    }

    /// Reads block `bi` and merges its wanted messages into the queue; a damaged block is
    /// skipped with a warning.
    fn load(&mut self, bi: usize) {
        let log = self.log;
        let block = &log.blocks[bi];
        let (lo, hi) = self.range;
        let lookup = &self.lookup;
        let chans = &mut self.chans;
        if self.head == self.queue.len() {
            self.queue.clear();
            self.head = 0;
        }
        let base = self.queue.len();
        let got = &mut self.queue;
        let mut undefined = 0u64;
        let res = log.block_records(block, &mut |opcode, body| {
            if opcode != op::MESSAGE {
                return Ok(());
            }
            let h = message_header(body)?;
            let chan = lookup
                .get(h.channel_id as usize)
                .copied()
                .unwrap_or(UNDEFINED);
            if chan == UNDEFINED {
                undefined += 1;
            } else if chan != UNWANTED && h.log_time >= lo && h.log_time <= hi {
                let c = &mut chans[chan as usize];
                if h.log_time < c.latest {
                    c.out_of_order += 1;
                }
                c.latest = c.latest.max(h.log_time);
                got.push(Pending {
                    log_time: h.log_time,
                    publish_time: h.publish_time,
                    chan,
                    block: block.offset,
                    data: body[MESSAGE_HEADER..].to_vec(),
                });
            }
            Ok(())
        });
        // Its wanted messages are copied out: the chunk's pages may go.
        log.data.release(block.offset..block.end);
        if let Err(e) = res {
            self.queue.truncate(base);
            log.warn_once(block.offset, || damaged_chunk(block, &e));
            return;
        }
        if undefined > 0 && !block.checked {
            log.warn_once(block.offset, || {
                format!(
                    "the chunk at byte {} holds {undefined} messages on channel ids the summary does not define: they were skipped",
                    block.offset
                )
            });
        }
        let new = &mut self.queue[base..];
        if !new.is_sorted_by_key(|m| m.log_time) {
            new.sort_by_key(|m| m.log_time);
        }
        let in_order = base == self.head
            || base == self.queue.len()
            || self.queue[base - 1].key() <= self.queue[base].key();
        if in_order {
            return;
        }
        // Chunks that overlap in time: merge what was waiting with the new messages.
        let new = self.queue.split_off(base);
        let old: Vec<Pending> = self.queue.drain(self.head..).collect();
        self.queue.clear();
        self.head = 0;
        let mut merged = Vec::with_capacity(old.len() + new.len());
        let mut a = old.into_iter().peekable();
        let mut b = new.into_iter().peekable();
        loop {
            let take_a = match (a.peek(), b.peek()) {
                (Some(x), Some(y)) => x.key() <= y.key(),
                (Some(_), None) => true,
                (None, Some(_)) => false,
                (None, None) => break,
            };
            merged.extend(if take_a { a.next() } else { b.next() });
        }
        self.queue = merged;
    }
}

impl<'a> Iterator for RawMessages<'a> {
    type Item = Result<RawMessage<'a>, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_inner();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}

/// Iterator over [`DecodedMessage`]s; see [`McapLog::messages`].
pub struct Messages<'a> {
    raw: RawMessages<'a>,
}

impl Iterator for Messages<'_> {
    type Item = Result<DecodedMessage, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        let raw = match self.raw.next()? {
            Ok(raw) => raw,
            Err(e) => return Some(Err(e)),
        };
        Some(match decode(&raw.schema, &raw.data) {
            Ok(value) => Ok(DecodedMessage {
                topic: raw.topic,
                log_time: raw.log_time,
                value,
            }),
            Err(e) => {
                self.raw.done = true;
                Err(LogError::Message {
                    path: self.raw.log.label.clone(),
                    topic: raw.topic.to_string(),
                    log_time: raw.log_time,
                    source: Box::new(e),
                })
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::cdr::CdrWriter;
    use crate::log::schemas::schema_text;

    /// A small MCAP in memory: two topics, one of them with a foreign encoding.
    fn sample(indexed: bool, crcs: bool) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .compression(None)
            .calculate_chunk_crcs(crcs);
        let opts = if indexed {
            opts
        } else {
            opts.emit_summary_records(false).emit_statistics(false)
        };
        let mut w = opts.create(&mut buf).unwrap();
        let text = schema_text("smarc_msgs/msg/ThrusterRPM").unwrap();
        let sid = w
            .add_schema("smarc_msgs/msg/ThrusterRPM", "ros2msg", text.as_bytes())
            .unwrap();
        let rpm = w
            .add_channel(sid, "/rpm", "cdr", &Default::default())
            .unwrap();
        let json = w
            .add_channel(0, "/json", "json", &Default::default())
            .unwrap();
        for k in 0..3 {
            let mut c = CdrWriter::new();
            c.i32(100 * k);
            let header = mcap::records::MessageHeader {
                channel_id: rpm,
                sequence: k as u32,
                log_time: 10 + k as u64,
                publish_time: 10 + k as u64,
            };
            w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
        }
        let header = mcap::records::MessageHeader {
            channel_id: json,
            sequence: 0,
            log_time: 20,
            publish_time: 20,
        };
        w.write_to_known_channel(&header, b"{}").unwrap();
        let map = BTreeMap::from([("k".to_string(), "v".to_string())]);
        w.write_metadata(&mcap::records::Metadata {
            name: "scenario".into(),
            metadata: map,
        })
        .unwrap();
        w.finish().unwrap();
        drop(w);
        buf.into_inner()
    }

    #[test]
    fn crc32_check_value() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
    }

    #[test]
    fn topics_filters_and_encoding_errors() {
        for (indexed, ignore_summary) in [(true, false), (false, false), (true, true)] {
            let log = McapLog::from_bytes_with(
                "mem.mcap",
                sample(indexed, true),
                OpenOptions { ignore_summary },
            )
            .unwrap();
            let case = format!("indexed {indexed}, ignore_summary {ignore_summary}");
            assert_eq!(log.is_indexed(), indexed && !ignore_summary, "{case}");
            let topics: Vec<_> = log
                .topics()
                .iter()
                .map(|t| (t.name.as_str(), t.type_name.as_str(), t.count))
                .collect();
            assert_eq!(
                topics,
                [("/rpm", "smarc_msgs/msg/ThrusterRPM", 3), ("/json", "", 1)],
                "{case}"
            );
            assert_eq!(log.log_time_range(), Some((10, 20)), "{case}");

            let rpm: Vec<_> = log
                .messages(Some(&["/rpm"]))
                .map(|m| m.map(|m| (m.log_time, m.value.get("rpm").and_then(Value::as_i64))))
                .collect::<Result<_, _>>()
                .unwrap();
            assert_eq!(rpm, [(10, Some(0)), (11, Some(100)), (12, Some(200))]);
            let some: Vec<_> = log
                .raw_messages_in(Some(&["/rpm"]), Some((11, 12)))
                .map(|m| m.unwrap().log_time)
                .collect();
            assert_eq!(some, [11], "{case}");
            assert_eq!(log.raw_messages_in(None, Some((12, 12))).count(), 0);
            let e = log
                .raw_messages_in(None, Some((12, 11)))
                .next()
                .unwrap()
                .unwrap_err()
                .to_string();
            assert_eq!(
                e,
                "mem.mcap: the time range 12..11 ns ends before it starts"
            );

            let all: Vec<_> = log.messages(None).collect();
            assert_eq!(all.len(), 4);
            let e = all[3].as_ref().unwrap_err().to_string();
            assert_eq!(
                e,
                "mem.mcap: topic /json: message encoding is `json`, expected `cdr`"
            );
            let e = log
                .messages(Some(&["/rmp"]))
                .next()
                .unwrap()
                .unwrap_err()
                .to_string();
            assert_eq!(e, "mem.mcap: no topic /rmp; the log has /rpm, /json");
            assert!(log.schema("/rpm").is_ok());
            let meta = log.metadata().unwrap();
            assert_eq!(
                meta,
                [(
                    "scenario".to_string(),
                    BTreeMap::from([("k".to_string(), "v".to_string())])
                )]
            );
            let quiet: &[&str] = if indexed {
                &[]
            } else {
                &["no summary section (the writer wrote none): the file was read linearly"]
            };
            assert_eq!(log.warnings(), quiet, "{case}");
        }
    }

    #[test]
    fn bad_files_name_the_file() {
        let e = McapLog::open("/nonexistent/x.mcap")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("/nonexistent/x.mcap: "), "{e}");
        let e = McapLog::from_bytes("junk.mcap", b"not an mcap file".to_vec())
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "junk.mcap: not an MCAP file: it starts with `not an mcap file`, not the MCAP magic 89 4D 43 41 50 30 0D 0A"
        );
        let e = McapLog::from_bytes("e.mcap", Vec::new())
            .unwrap_err()
            .to_string();
        assert_eq!(e, "e.mcap: the file is empty (0 bytes): not an MCAP log");
        let e = McapLog::from_bytes("t.mcap", b"\x89MC".to_vec())
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.mcap: only 3 bytes: too short"), "{e}");
        let e = McapLog::from_bytes("b.bag", b"#ROSBAG V2.0\n....".to_vec())
            .unwrap_err()
            .to_string();
        assert!(e.contains("ROS 1 bag"), "{e}");
        // A payload that does not match its schema (in a chunk without CRC, so that it is
        // read): the error has file, topic, time, field.
        let mut data = sample(true, false);
        let at = data
            .windows(8)
            .position(|w| w == [0, 1, 0, 0, 100, 0, 0, 0])
            .unwrap();
        data[at] = 9;
        let log = McapLog::from_bytes("bad.mcap", data).unwrap();
        let e = log
            .messages(None)
            .find_map(Result::err)
            .unwrap()
            .to_string();
        assert_eq!(
            e,
            "bad.mcap: topic /rpm, message at log time 11 ns: decoding smarc_msgs/msg/ThrusterRPM: \
             field `(CDR header)` at byte 0: unsupported encapsulation 09 01: only plain CDR, 00 01 (little endian) or 00 00 (big endian)"
        );
    }

    #[test]
    fn a_chunk_with_a_wrong_crc_is_skipped_with_a_warning() {
        let mut data = sample(true, true);
        let at = data
            .windows(8)
            .position(|w| w == [0, 1, 0, 0, 100, 0, 0, 0])
            .unwrap();
        data[at] = 9;
        for ignore_summary in [false, true] {
            let opts = OpenOptions { ignore_summary };
            match McapLog::from_bytes_with("crc.mcap", data.clone(), opts) {
                Ok(log) => {
                    assert_eq!(log.raw_messages(None).count(), 0);
                    let w = log.warnings();
                    assert_eq!(w.len(), 1, "{w:?}");
                    assert!(w[0].starts_with("the chunk at byte "), "{w:?}");
                    assert!(w[0].contains("its CRC does not match"), "{w:?}");
                }
                // Read linearly, the only chunk is lost: nothing is left to read.
                Err(e) => {
                    assert!(ignore_summary);
                    let e = e.to_string();
                    assert!(
                        e.starts_with("crc.mcap: the chunk at byte ")
                            && e.ends_with("; no message could be recovered"),
                        "{e}"
                    );
                }
            }
        }
    }

    /// Chunks that overlap in log time come out merged, ties in file order.
    #[test]
    fn overlapping_chunks_are_merged() {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .create(&mut buf)
            .unwrap();
        let text = schema_text("std_msgs/msg/Float64").unwrap();
        let sid = w
            .add_schema("std_msgs/msg/Float64", "ros2msg", text.as_bytes())
            .unwrap();
        let a = w
            .add_channel(sid, "/a", "cdr", &Default::default())
            .unwrap();
        let b = w
            .add_channel(sid, "/b", "cdr", &Default::default())
            .unwrap();
        let chunks: [&[(u16, u64)]; 3] = [
            &[(a, 0), (a, 10), (a, 20), (a, 30)],
            &[(b, 5), (b, 10), (b, 25)],
            &[(a, 40), (b, 31), (a, 35)],
        ];
        for chunk in chunks {
            for &(ch, t) in chunk {
                let mut c = CdrWriter::new();
                c.f64(t as f64 + if ch == a { 0.0 } else { 0.5 });
                let header = mcap::records::MessageHeader {
                    channel_id: ch,
                    sequence: 0,
                    log_time: t,
                    publish_time: t,
                };
                w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
            }
            w.flush().unwrap();
        }
        w.finish().unwrap();
        drop(w);
        let data = buf.into_inner();
        for ignore_summary in [false, true] {
            let log =
                McapLog::from_bytes_with("o.mcap", data.clone(), OpenOptions { ignore_summary })
                    .unwrap();
            assert_eq!(log.is_indexed(), !ignore_summary);
            let got: Vec<f64> = log
                .messages(None)
                .map(|m| {
                    m.unwrap()
                        .value
                        .get("data")
                        .and_then(Value::as_f64)
                        .unwrap()
                })
                .collect();
            assert_eq!(
                got,
                [0.0, 5.5, 10.0, 10.5, 20.0, 25.5, 30.0, 31.5, 35.0, 40.0],
                "ignore_summary {ignore_summary}"
            );
            let b_only: Vec<u64> = log
                .raw_messages_in(Some(&["/b"]), Some((10, 31)))
                .map(|m| m.unwrap().log_time)
                .collect();
            assert_eq!(b_only, [10, 25]);
            assert!(log.warnings().is_empty());
        }
    }

    /// Messages written outside chunks (allowed by MCAP) are read too, in log-time order.
    #[test]
    fn unchunked_files_are_read() {
        for summary in [true, false] {
            let mut buf = std::io::Cursor::new(Vec::new());
            let mut w = mcap::WriteOptions::new()
                .use_chunks(false)
                .emit_summary_records(summary)
                .create(&mut buf)
                .unwrap();
            let text = schema_text("std_msgs/msg/Float64").unwrap();
            let sid = w
                .add_schema("std_msgs/msg/Float64", "ros2msg", text.as_bytes())
                .unwrap();
            let a = w
                .add_channel(sid, "/a", "cdr", &Default::default())
                .unwrap();
            for t in [3u64, 1, 2] {
                let mut c = CdrWriter::new();
                c.f64(t as f64);
                let header = mcap::records::MessageHeader {
                    channel_id: a,
                    sequence: 0,
                    log_time: t,
                    publish_time: t,
                };
                w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
            }
            w.finish().unwrap();
            drop(w);
            let log = McapLog::from_bytes("u.mcap", buf.into_inner()).unwrap();
            assert!(!log.is_indexed());
            assert_eq!(log.topic("/a").unwrap().count, 3);
            let mut it = log.raw_messages(None);
            let times: Vec<u64> = it.by_ref().map(|m| m.unwrap().log_time).collect();
            assert_eq!(times, [1, 2, 3], "summary {summary}");
            assert_eq!(it.out_of_order(), [("/a".to_string(), 2)]);
        }
    }

    #[test]
    fn truncation_keeps_the_complete_chunks() {
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .create(&mut buf)
            .unwrap();
        let text = schema_text("std_msgs/msg/Float64").unwrap();
        let sid = w
            .add_schema("std_msgs/msg/Float64", "ros2msg", text.as_bytes())
            .unwrap();
        let a = w
            .add_channel(sid, "/a", "cdr", &Default::default())
            .unwrap();
        for t in 0..30u64 {
            let mut c = CdrWriter::new();
            c.f64(t as f64);
            let header = mcap::records::MessageHeader {
                channel_id: a,
                sequence: 0,
                log_time: t * 1_000_000_000,
                publish_time: 0,
            };
            w.write_to_known_channel(&header, &c.into_bytes()).unwrap();
            if t % 10 == 9 {
                w.flush().unwrap();
            }
        }
        w.finish().unwrap();
        drop(w);
        let data = buf.into_inner();
        let full = McapLog::from_bytes("f.mcap", data.clone()).unwrap();
        let third = full.blocks.iter().map(|b| b.offset).max().unwrap();
        let cut = third + 30;
        let log = McapLog::from_bytes("cut.mcap", data[..cut].to_vec()).unwrap();
        assert!(!log.is_indexed());
        assert_eq!(log.raw_messages(None).count(), 20);
        assert_eq!(log.topic("/a").unwrap().count, 20);
        let w = log.warnings();
        assert_eq!(
            w,
            [
                "no summary section: the file was read linearly (was the recording interrupted?)"
                    .to_string(),
                format!(
                    "the file is truncated at byte {third} of {cut}: the last 30 bytes (an incomplete chunk) were dropped; \
                     messages up to log time 19.000000000 s (19.0 s after the first) were recovered"
                )
            ]
        );
    }
}
