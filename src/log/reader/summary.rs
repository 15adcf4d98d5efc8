//! The footer and the summary section: the chunk indexes, channels and statistics that let a
//! read go straight to the chunks it needs.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use mcap::records::op;

use super::chunk::ChunkSizes;
use super::crc32::crc32;
use super::records::{
    check_record_at, parse_channel, parse_schema, record_at, ChannelDef, Rd, SchemaDef, MAGIC,
    RECORD_HEADER,
};
use super::storage::{ReleaseBehind, Storage};
use super::{Block, Shared};

/// The footer record (opcode, length, summary start, summary offset start, summary CRC).
const FOOTER_RECORD: usize = RECORD_HEADER + 8 + 8 + 4;

/// The footer's fields.
pub(super) struct Footer {
    pub(super) summary_start: u64,
    /// Where the footer record starts.
    at: usize,
    crc: u32,
}

/// The footer, `None` when the file does not end with the magic (a recording cut short).
pub(super) fn read_footer(data: &[u8]) -> Option<Result<Footer, String>> {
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

/// A chunk index record, in fixed-size fields (the channel set and compression shared). It
/// becomes a [`Block`] as soon as it is read: the summary keeps no list of them, so that at
/// open a chunk costs its block alone.
#[derive(Debug)]
struct ChunkIndexRec {
    start_ns: u64,
    end_ns: u64,
    chunk_start_offset: u64,
    chunk_length: u64,
    /// Sorted ids of the channels its message index offsets name (empty: it names none).
    channels: Arc<[u16]>,
    /// Length of the message index records that follow the chunk, bytes.
    message_index_length: u64,
    compression: Arc<str>,
    compressed_size: u64,
    uncompressed_size: u64,
}

/// A statistics record (what this reader uses of it).
#[derive(Debug)]
pub(super) struct Stats {
    pub(super) message_count: u64,
    pub(super) start_ns: u64,
    pub(super) end_ns: u64,
    channel_message_counts: BTreeMap<u16, u64>,
}

/// The summary section.
pub(super) struct Summary {
    /// Where the data section ends (the summary starts).
    pub(super) data_end: usize,
    pub(super) schemas: HashMap<u16, Arc<SchemaDef>>,
    pub(super) channels: BTreeMap<u16, ChannelDef>,
    /// The chunks the chunk index lists, in its order.
    pub(super) blocks: Vec<Block>,
    /// Why entries of the chunk index were skipped (for the warnings, if the summary is used).
    pub(super) skipped: Vec<String>,
    /// How many chunk index records the summary has.
    chunk_index_records: usize,
    /// Bytes `[start, end)` of the summary section, in the file.
    section: (usize, usize),
    pub(super) stats: Option<Stats>,
    /// (offset, length) of each metadata record.
    pub(super) metadata_indexes: Vec<(u64, u64)>,
}

impl Summary {
    /// Whether reads can go by it: it has chunk indexes, and every channel they refer to.
    pub(super) fn is_usable(&self) -> bool {
        self.chunk_index_records > 0
            && !self.channels.is_empty()
            && self.blocks.iter().all(|b| {
                b.channels
                    .iter()
                    .flat_map(|ids| ids.iter())
                    .all(|id| self.channels.contains_key(id))
            })
    }

    /// Per-channel message counts from the statistics, else from the message indexes (whose
    /// length gives the count without reading a chunk); `None` if neither is whole.
    pub(super) fn counts(&self, data: &Storage) -> Option<BTreeMap<u16, u64>> {
        if let Some(st) = &self.stats {
            if st.message_count == 0 || !st.channel_message_counts.is_empty() {
                return Some(st.channel_message_counts.clone());
            }
        }
        // The chunk index records are read again for where each chunk's message indexes are.
        let mut counts = BTreeMap::new();
        let (mut shared, mut behind) = (Shared::default(), ReleaseBehind::new(data));
        let (start, end) = self.section;
        let section = data.get(start..end)?;
        let mut pos = 0;
        while pos < section.len() {
            let (opcode, body, next) = record_at(section, pos)?;
            if opcode == op::CHUNK_INDEX {
                let ci = parse_chunk_index(body, &mut shared).ok()?;
                message_index_counts(data, &ci, &mut counts, &mut behind)?;
            }
            pos = next;
        }
        Some(counts)
    }
}

/// Adds to `counts` the messages per channel that the message index records following the
/// chunk of `ci` list (where every writer puts them); `None` when they are not there or do
/// not match the entry (the chunks are then counted by reading them).
fn message_index_counts(
    data: &Storage,
    ci: &ChunkIndexRec,
    counts: &mut BTreeMap<u16, u64>,
    behind: &mut ReleaseBehind<'_>,
) -> Option<()> {
    if ci.channels.is_empty() {
        return None;
    }
    let start = usize::try_from(ci.chunk_start_offset.checked_add(ci.chunk_length)?).ok()?;
    let end = start.checked_add(usize::try_from(ci.message_index_length).ok()?)?;
    let records = data.get(start..end)?;
    let mut pos = 0;
    while pos < records.len() {
        behind.at(start + pos);
        let (opcode, body, next) = record_at(records, pos)?;
        let mut r = Rd::new(body);
        let id = r.u16("").ok()?;
        if opcode != op::MESSAGE_INDEX || ci.channels.binary_search(&id).is_err() {
            return None;
        }
        let bytes = r.u32("").ok()?;
        *counts.entry(id).or_default() += u64::from(bytes) / 16;
        pos = next;
    }
    Some(())
}

/// Reads the summary section the footer points at, checking its CRC. The pages of the
/// section are released as it is read (a bag of 200 000 chunks has a summary of 20 MB).
pub(super) fn read_summary(data: &Storage, f: &Footer) -> Result<Summary, String> {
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
        data.release(start..f.at);
    }
    let section = &data[start..f.at];
    let mut s = Summary {
        data_end: start,
        schemas: HashMap::new(),
        channels: BTreeMap::new(),
        blocks: Vec::with_capacity(records_of(section, op::CHUNK_INDEX)),
        skipped: Vec::new(),
        chunk_index_records: 0,
        section: (start, f.at),
        stats: None,
        metadata_indexes: Vec::new(),
    };
    let (mut shared, mut behind) = (Shared::default(), ReleaseBehind::new(data));
    let mut chunk_headers = ReleaseBehind::new(data);
    let mut pos = 0;
    while pos < section.len() {
        let at = start + pos;
        behind.at(at);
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
            op::CHUNK_INDEX => {
                let ci = parse_chunk_index(body, &mut shared).map_err(in_record)?;
                s.chunk_index_records += 1;
                chunk_headers.at(usize::try_from(ci.chunk_start_offset).unwrap_or(usize::MAX));
                match block_of(data, &ci, start) {
                    Ok(b) => s.blocks.push(b),
                    Err(e) => s.skipped.push(format!(
                        "the chunk index entry for byte {} is wrong ({e}): that chunk was skipped, and its messages are missing",
                        ci.chunk_start_offset
                    )),
                }
            }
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

fn parse_chunk_index(body: &[u8], shared: &mut Shared) -> Result<ChunkIndexRec, String> {
    let mut r = Rd::new(body);
    let start_ns = r.u64("message start time")?;
    let end_ns = r.u64("message end time")?;
    let chunk_start_offset = r.u64("chunk start offset")?;
    let chunk_length = r.u64("chunk length")?;
    let ids: Vec<u16> = r
        .map("message index offsets", |r| {
            Ok((r.u16("channel id")?, r.u64("offset")?))
        })?
        .into_keys()
        .collect();
    let message_index_length = r.u64("message index length")?;
    let compression = r.string("compression")?;
    let compressed_size = r.u64("compressed size")?;
    let uncompressed_size = r.u64("uncompressed size")?;
    Ok(ChunkIndexRec {
        start_ns,
        end_ns,
        chunk_start_offset,
        chunk_length,
        channels: shared.channels(&ids),
        message_index_length,
        compression: shared.name(&compression),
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

/// How many records of `opcode` the run of records `section` has (headers only are read).
fn records_of(section: &[u8], opcode: u8) -> usize {
    let (mut n, mut pos) = (0, 0);
    while let Some((op, _, next)) = record_at(section, pos) {
        n += usize::from(op == opcode);
        pos = next;
    }
    n
}

/// The block of the chunk a chunk index entry points at, checked to be a chunk record inside
/// the data section (which ends at `data_end`).
fn block_of(data: &[u8], ci: &ChunkIndexRec, data_end: usize) -> Result<Block, String> {
    let end = check_record_at(
        data,
        ci.chunk_start_offset,
        ci.chunk_length,
        op::CHUNK,
        data_end,
    )?;
    Ok(Block {
        offset: ci.chunk_start_offset as usize,
        end,
        chunk: true,
        start_ns: ci.start_ns,
        end_ns: ci.end_ns,
        channels: (!ci.channels.is_empty()).then(|| ci.channels.clone()),
        indexed: Some(ChunkSizes {
            compression: ci.compression.clone(),
            compressed: ci.compressed_size,
            uncompressed: ci.uncompressed_size,
        }),
        checked: false,
    })
}
