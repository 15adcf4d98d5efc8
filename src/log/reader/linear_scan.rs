//! The linear scan: a walk over all the records of a file without a usable summary, which
//! lists the chunks and top-level message runs (blocks), channels, counts and metadata.

use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use mcap::records::op;

use super::chunk::chunk_records;
use super::open::link_schema;
use super::records::{
    message_header, parse_channel, parse_metadata, parse_schema, record_at, ChannelDef, Rd,
    SchemaDef, MAGIC, RECORD_HEADER,
};
use super::storage::{ReleaseBehind, Storage};
use super::{seconds, Block, Metadata, Shared, NOTHING_RECOVERED};

/// Top-level messages (a file written without chunks) are read in blocks of about this size.
const LOOSE_BLOCK_BYTES: usize = 4 << 20;

/// What a walk over the whole file found.
#[derive(Default)]
pub(super) struct Scan {
    pub(super) channels: BTreeMap<u16, ChannelDef>,
    pub(super) counts: BTreeMap<u16, u64>,
    pub(super) blocks: Vec<Block>,
    pub(super) metadata: Vec<(String, Metadata)>,
    pub(super) warnings: Vec<String>,
    /// Whether anything was lost (truncation, a damaged chunk).
    pub(super) damaged: bool,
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

/// A walk in progress: what it found so far, and the loose records not yet a block.
struct Walk<'d> {
    data: &'d Storage,
    scan: Scan,
    /// Schemas by id, as first defined.
    schemas: HashMap<u16, Arc<SchemaDef>>,
    /// Top-level messages since the last chunk.
    loose: Option<LooseRun>,
    /// Log times of the first and last messages in the blocks listed so far.
    recovered: Option<(u64, u64)>,
    /// The blocks' channel sets, each kept once.
    shared: Shared,
}

/// A run of records written outside chunks (schemas, channels, messages), not yet a block.
struct LooseRun {
    /// Where its first record starts, and one past its last.
    offset: usize,
    end: usize,
    finds: BlockFinds,
}

/// How the walk over the top-level records ended.
enum WalkEnd {
    /// At a data end record or the footer: the recording was finished.
    Finished,
    /// At byte `at`, where no whole record fits: the file was cut there.
    Truncated { at: usize },
    /// At the end of the file, after a whole record, without a data end record or footer.
    Unfinished,
}

impl Scan {
    /// Walks all the records of the file: lists its blocks (each chunk, from its message
    /// indexes or by decompressing it, and runs of top-level messages), its channels linked
    /// to their schemas, and its metadata, and says what damage or a cut lost.
    pub(super) fn run(storage: &Storage) -> Scan {
        let mut walk = Walk::new(storage);
        let end = walk.top_level_records();
        walk.flush_loose();
        walk.link_schemas();
        walk.drop_undefined_channels();
        walk.note_end(end);
        walk.scan
    }
}

impl<'d> Walk<'d> {
    fn new(data: &'d Storage) -> Self {
        Walk {
            data,
            scan: Scan::default(),
            schemas: HashMap::new(),
            loose: None,
            recovered: None,
            shared: Shared::default(),
        }
    }

    /// Visits the top-level records from the start magic on, until a data end record, the
    /// footer, a record that does not fit, or the end of the file; says which it was.
    fn top_level_records(&mut self) -> WalkEnd {
        let data: &'d [u8] = self.data;
        let mut behind = ReleaseBehind::new(self.data);
        let mut pos = MAGIC.len();
        while pos < data.len() {
            behind.at(pos);
            let Some((opcode, body, next)) = record_at(data, pos) else {
                return WalkEnd::Truncated { at: pos };
            };
            match opcode {
                op::CHUNK => self.chunk(pos, next),
                op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                    self.loose_record(opcode, body, pos, next)
                }
                op::METADATA => self.metadata(body, pos),
                op::DATA_END | op::FOOTER => return WalkEnd::Finished,
                _ => {}
            }
            pos = next;
        }
        WalkEnd::Unfinished
    }

    /// The chunk record at `pos..next`, after the run of loose records before it; a damaged
    /// one is skipped with a warning.
    fn chunk(&mut self, pos: usize, next: usize) {
        self.flush_loose();
        let data: &'d [u8] = self.data;
        let record = &data[pos..next];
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
        if let Some(finds) = chunk_from_message_indexes(data, record, next, &self.scan.channels) {
            self.commit(block, finds);
            return;
        }
        let mut finds = BlockFinds::default();
        match chunk_records(record, None, &mut |o, b| finds.record(o, b)) {
            Ok(()) => self.commit(
                Block {
                    checked: true,
                    ..block
                },
                finds,
            ),
            Err(e) => {
                self.scan.damaged = true;
                let warning = damaged_chunk_linear(pos, next - pos, &e);
                self.scan.warnings.push(warning);
            }
        }
    }

    /// A schema, channel or message record outside chunks, at `pos..next`: added to the run
    /// of loose records. A malformed one is skipped with a warning.
    fn loose_record(&mut self, opcode: u8, body: &[u8], pos: usize, next: usize) {
        let run = self.loose.get_or_insert_with(|| LooseRun {
            offset: pos,
            end: pos,
            finds: BlockFinds::default(),
        });
        // (`record` changes nothing when it fails.)
        match run.finds.record(opcode, body) {
            Ok(()) => {
                run.end = next;
                // Runs are cut into blocks of a few MB, so that a file written
                // without chunks is not read into the queue whole.
                if run.end - run.offset >= LOOSE_BLOCK_BYTES {
                    self.flush_loose();
                }
            }
            Err(e) => {
                // The run ends before the bad record, so reads never meet it.
                self.flush_loose();
                self.scan.damaged = true;
                self.scan.warnings.push(malformed(pos, &e));
            }
        }
    }

    /// A metadata record; a malformed one is skipped with a warning.
    fn metadata(&mut self, body: &[u8], pos: usize) {
        match parse_metadata(body) {
            Ok(m) => self.scan.metadata.push(m),
            Err(e) => self.scan.warnings.push(malformed(pos, &e)),
        }
    }

    /// Ends the run of loose records, if any, as a block.
    fn flush_loose(&mut self) {
        let Some(run) = self.loose.take() else {
            return;
        };
        let block = Block {
            offset: run.offset,
            end: run.end,
            chunk: false,
            start_ns: 0,
            end_ns: 0,
            channels: None,
            indexed: None,
            checked: true,
        };
        self.commit(block, run.finds);
    }

    /// Adds what a block that read whole holds: its schemas and channels, its message
    /// counts, and the block itself, with its time range and channels, when it has messages.
    fn commit(&mut self, mut block: Block, finds: BlockFinds) {
        self.add_schemas(finds.schemas);
        self.add_channels(finds.channels);
        for (id, n) in &finds.counts {
            *self.scan.counts.entry(*id).or_default() += n;
        }
        let Some((lo, hi)) = finds.times else {
            return;
        };
        block.start_ns = lo;
        block.end_ns = hi;
        let ids: Vec<u16> = finds.counts.keys().copied().collect();
        block.channels = Some(self.shared.channels(&ids));
        self.recovered = Some(
            self.recovered
                .map_or((lo, hi), |(a, b)| (a.min(lo), b.max(hi))),
        );
        self.scan.blocks.push(block);
    }

    /// Schemas by id: the first definition of an id is used, a different later one warned
    /// about.
    fn add_schemas(&mut self, defs: Vec<(u16, SchemaDef)>) {
        for (id, def) in defs {
            if let Some(old) = self.schemas.get(&id) {
                if old.name != def.name || old.encoding != def.encoding || old.data != def.data {
                    self.scan.warnings.push(format!(
                        "schema id {id} is defined twice, as {} and {}: the first is used",
                        old.name, def.name
                    ));
                }
                continue;
            }
            self.schemas.insert(id, Arc::new(def));
        }
    }

    /// Channels by id: the first definition of an id is used, a different later one warned
    /// about.
    fn add_channels(&mut self, defs: Vec<(u16, ChannelDef)>) {
        let scan = &mut self.scan;
        for (id, def) in defs {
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
    }

    /// Links each channel to its schema, warning about those whose schema is missing.
    fn link_schemas(&mut self) {
        for ch in self.scan.channels.values_mut() {
            ch.schema = link_schema(&self.schemas, ch, &mut self.scan.warnings);
        }
    }

    /// Drops the messages on channel ids that no channel record defines, with a warning.
    fn drop_undefined_channels(&mut self) {
        let scan = &mut self.scan;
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
    }

    /// Says, unless the recording was finished, where the file ends and what was recovered.
    fn note_end(&mut self, end: WalkEnd) {
        let data: &[u8] = self.data;
        let recovered = match self.recovered {
            Some((a, b)) => format!(
                "messages up to log time {} ({:.1} s after the first) were recovered",
                seconds(b),
                (b - a) as f64 * 1e-9
            ),
            None => NOTHING_RECOVERED.to_string(),
        };
        let warning = match end {
            WalkEnd::Finished => return,
            WalkEnd::Truncated { at } => {
                let what = match data.get(at..at + RECORD_HEADER).map(|h| h[0]) {
                    None => "a partial record header".to_string(),
                    Some(op::CHUNK) => "an incomplete chunk".to_string(),
                    Some(op::MESSAGE) => "an incomplete message record".to_string(),
                    Some(o) => format!("an incomplete record, opcode 0x{o:02x}"),
                };
                format!(
                    "the file is truncated at byte {at} of {}: the last {} bytes ({what}) were dropped; {recovered}",
                    data.len(),
                    data.len() - at
                )
            }
            WalkEnd::Unfinished => format!(
                "the file ends at byte {} without a data end record or footer: the recording was not finished; {recovered}",
                data.len()
            ),
        };
        self.scan.damaged = true;
        self.scan.warnings.push(warning);
    }
}

/// The warning for a top-level record at byte `pos` that does not parse.
fn malformed(pos: usize, e: &str) -> String {
    format!("the record at byte {pos} is malformed ({e}): it was skipped")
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
