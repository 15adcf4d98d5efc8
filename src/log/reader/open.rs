//! Opening a log: by its summary when it is usable, else by a walk over all its records.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use mcap::records::op;

use super::linear_scan::Scan;
use super::records::{
    check_record_at, parse_metadata, record_at, ChannelDef, SchemaDef, MAGIC, RECORD_HEADER,
};
use super::storage::{ReleaseBehind, Storage};
use super::summary::{read_footer, read_summary, Summary};
use super::ConvertedFrom;
use super::{
    blocks_time_range, McapLog, Metadata, Notes, OpenOptions, TopicInfo, NOTHING_RECOVERED,
};
use crate::log::convert::{self, Format};
use crate::log::LogError;

impl McapLog {
    /// Maps the file and lists its topics (reading its summary, or walking its records when
    /// it has none: see the module doc).
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        Self::open_with(path, OpenOptions::default())
    }

    /// [`Self::open`] with options.
    /// A ROS 2 sqlite3 bag, a ROS 1 bag or a PX4 ULog file is converted first into a
    /// temporary MCAP (crate::log::convert), which is what is mapped; errors and warnings
    /// still name the file given.
    pub fn open_with(path: impl AsRef<Path>, opts: OpenOptions) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        match convert::detect(&path) {
            Some(format) if format != Format::Mcap => {
                return Self::open_converted(path, format, opts)
            }
            _ => {}
        }
        let data = Storage::map(&path).map_err(|source| LogError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_storage(path, data, opts)
    }

    /// A log of another format, converted into a temporary MCAP and opened from there.
    fn open_converted(path: PathBuf, format: Format, opts: OpenOptions) -> Result<Self, LogError> {
        let (tmp, converted) = convert::to_temp_mcap(&path, format)?;
        let data = Storage::map(&tmp.path).map_err(|source| LogError::Io {
            path: tmp.path.display().to_string(),
            source,
        })?;
        let mut log = Self::from_storage(path, data, opts)?;
        let notes = log.notes.get_mut().unwrap_or_else(PoisonError::into_inner);
        for w in converted.warnings.iter().rev() {
            notes.warnings.insert(0, format!("{}: {w}", format.name()));
        }
        log.converted = Some(ConvertedFrom { format, file: tmp });
        Ok(log)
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
            summary_of(&data, &mut warnings)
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
            mut blocks,
            skipped,
            stats,
            metadata_indexes,
            ..
        } = s;
        warnings.extend(skipped);
        let mut channels = BTreeMap::new();
        for (id, ch) in defs {
            let schema = link_schema(&schemas, &ch, &mut warnings);
            channels.insert(id, ChannelDef { schema, ..ch });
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
            converted: None,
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
            converted: None,
            notes: Mutex::new(Notes {
                warnings,
                ..Notes::default()
            }),
        })
    }
}

/// The summary section the footer points at; `None`, with a warning that says why the file is
/// read linearly, when there is none or it (or the footer) is damaged.
fn summary_of(data: &Storage, warnings: &mut Vec<String>) -> Option<Summary> {
    match read_footer(data) {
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
        Some(Ok(f)) => match read_summary(data, &f) {
            Ok(s) => Some(s),
            Err(e) => {
                warnings.push(format!(
                    "the summary section is damaged ({e}): the file was read linearly"
                ));
                None
            }
        },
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
pub(super) fn link_schema(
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
