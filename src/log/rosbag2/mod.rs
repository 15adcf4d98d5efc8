//! ROS 2 bags in rosbag2's sqlite3 storage (the default before Jazzy): a folder with
//! `metadata.yaml` and one or more `.db3` files, or a single `.db3` file, converted into an
//! MCAP with ros2msg schemas and the CDR payloads unchanged ([`convert`]); bags compressed with
//! zstd, in file or message mode, are unpacked as they are read ([`compressed`]).
//!
//! The files are read with SQLite itself, each with one streaming query in timestamp order,
//! merged across the files of a split bag by timestamp: one row per file is in memory at a
//! time. Each topic becomes a channel whose schema is its type's complete ros2msg definition
//! (see [`definitions`] for where it comes from) and whose metadata holds the topic's
//! `offered_qos_profiles`, as rosbag2's own MCAP storage writes them; each row becomes a
//! message with log time and publish time = the row's `timestamp` (ns).
//!
//! A damaged file gives what can be read: a file whose timestamp index is unreadable is read
//! in the order its rows were written, and a file that fails part-way keeps the messages
//! before, with a warning in [`Converted::warnings`]. A topic whose type has no definition
//! is left out with a warning when other topics convert, and is an error when none does.

mod compressed;
mod db3;
mod definitions;
mod files;

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};

use rusqlite::{Rows, Statement};

use super::builtin_msgs;
use super::convert::{Converted, McapOut};
use super::LogError;
use compressed::{Compression, Unpacked};
use db3::{next_message, Db3, DefinitionRow, MessageRow};

/// Converts the rosbag2 sqlite3 bag at `input` (a bag folder or one `.db3` file) into `out`,
/// which the caller then finishes. `msg_path`: folders of `.msg` files (`DIR/pkg/msg/Type.msg`)
/// for types the bag does not define and lolo-id does not know. Returns what was written and
/// the warnings the user should see.
pub fn convert(
    input: &Path,
    msg_path: &[PathBuf],
    out: &mut McapOut,
) -> Result<Converted, LogError> {
    builtin_msgs::check_msg_path(msg_path).map_err(LogError::Other)?;
    let (files, compression) = files::bag_files(input)?;
    let mut conv = Conversion::new(input, msg_path, out.messages(), compression)?;
    // Kept until the conversion ends: the unpacked files are removed when dropped.
    let unpacked = match compression {
        Compression::File => files
            .iter()
            .map(|f| compressed::unpack(f))
            .collect::<Result<Vec<_>, _>>()?,
        Compression::None | Compression::Message => Vec::new(),
    };
    conv.warnings
        .extend(unpacked.iter().filter_map(|u| u.warning.clone()));
    let dbs = files
        .iter()
        .enumerate()
        .map(|(k, f)| open(f, unpacked.get(k)))
        .collect::<Result<Vec<_>, _>>()?;
    for db in &dbs {
        conv.add_file(db)?;
    }
    let mut statements: Vec<Statement<'_>> = Vec::new();
    for db in &dbs {
        let (stmt, ordered) = db.messages()?;
        if !ordered {
            conv.warnings.push(format!(
                "{}: its timestamp index is damaged: its messages are read in the order they \
                 were written, which may differ from their time order",
                db.path.display()
            ));
        }
        statements.push(stmt);
    }
    let mut cursors = Vec::new();
    for (file, stmt) in statements.iter_mut().enumerate() {
        let rows = stmt
            .query([])
            .map_err(|e| dbs[file].error("its messages", &e))?;
        cursors.push(Cursor::new(file, &dbs[file], rows, &mut conv.warnings));
    }
    conv.stream(&mut cursors, out)?;
    conv.finish(out)
}

/// The storage file `file`, or the file it was unpacked into (named as the bag's file).
fn open(file: &Path, unpacked: Option<&Unpacked>) -> Result<Db3, LogError> {
    match unpacked {
        Some(u) => Db3::open(&u.path).map(|mut db| {
            db.path = file.to_path_buf();
            db
        }),
        None => Db3::open(file),
    }
}

/// A file's message query with its next row.
struct Cursor<'a> {
    file: usize,
    db: &'a Db3,
    rows: Rows<'a>,
    head: Option<MessageRow>,
    read: u64,
    last_time: Option<i64>,
}

impl<'a> Cursor<'a> {
    fn new(file: usize, db: &'a Db3, rows: Rows<'a>, warnings: &mut Vec<String>) -> Self {
        let mut c = Cursor {
            file,
            db,
            rows,
            head: None,
            read: 0,
            last_time: None,
        };
        c.advance(warnings);
        c
    }

    /// Reads the next row; a failure ends this file, with a warning.
    fn advance(&mut self, warnings: &mut Vec<String>) {
        match next_message(&mut self.rows) {
            Ok(head) => {
                self.read += u64::from(head.is_some());
                self.last_time = head.as_ref().map(|h| h.timestamp).or(self.last_time);
                self.head = head;
            }
            Err(e) => {
                let last = self
                    .last_time
                    .map(|t| format!(", the last at {t} ns"))
                    .unwrap_or_default();
                warnings.push(format!(
                    "{}: reading stopped after {} messages{last}: {e}{}; the messages before \
                     are converted",
                    self.db.path.display(),
                    self.read,
                    db3::damage_hint(&e)
                ));
                self.head = None;
            }
        }
    }
}

/// What becomes of a topic's messages.
#[derive(Debug)]
enum State {
    /// No message seen yet: the definition is chosen on the first.
    Pending,
    Channel(u16),
    /// Left out, and why.
    Skipped(String),
}

#[derive(Debug)]
struct Topic {
    name: String,
    type_name: String,
    format: String,
    qos: String,
    state: State,
    skipped: u64,
}

/// The state of one conversion: the topics of all files, the bag's definitions, warnings.
struct Conversion<'a> {
    input: &'a Path,
    msg_path: &'a [PathBuf],
    topics: Vec<Topic>,
    /// Per file: the `topics.id` of the file to an index into `topics`.
    ids: Vec<HashMap<i64, usize>>,
    table: HashMap<String, DefinitionRow>,
    /// The definition chosen for each type, kept for its other topics: an MCAP has one
    /// schema per type name.
    chosen: HashMap<String, String>,
    warnings: Vec<String>,
    /// Rows whose topic_id no topic has, and rows with a negative timestamp.
    orphans: u64,
    negative: u64,
    messages_before: u64,
    compression: Compression,
    unpacker: compressed::MessageUnpacker,
    /// Messages whose zstd frame did not unpack, and the first reason.
    damaged: u64,
    damage: Option<String>,
}

impl<'a> Conversion<'a> {
    fn new(
        input: &'a Path,
        msg_path: &'a [PathBuf],
        messages_before: u64,
        compression: Compression,
    ) -> Result<Self, LogError> {
        Ok(Conversion {
            input,
            msg_path,
            topics: Vec::new(),
            ids: Vec::new(),
            table: HashMap::new(),
            chosen: HashMap::new(),
            warnings: Vec::new(),
            orphans: 0,
            negative: 0,
            messages_before,
            compression,
            unpacker: compressed::MessageUnpacker::new()?,
            damaged: 0,
            damage: None,
        })
    }

    /// Adds a file's topics (the same name and type in several files is one topic) and
    /// definitions (the first file's win).
    fn add_file(&mut self, db: &Db3) -> Result<(), LogError> {
        let mut ids = HashMap::new();
        for row in db.topics()? {
            let known = self
                .topics
                .iter()
                .position(|t| t.name == row.name && t.type_name == row.type_name);
            let index = known.unwrap_or_else(|| {
                self.topics.push(Topic {
                    name: row.name,
                    type_name: row.type_name,
                    format: row.format,
                    qos: row.qos,
                    state: State::Pending,
                    skipped: 0,
                });
                self.topics.len() - 1
            });
            ids.insert(row.id, index);
        }
        self.ids.push(ids);
        for def in db.definitions()? {
            self.table.entry(def.type_name.clone()).or_insert(def);
        }
        Ok(())
    }

    /// Writes the messages of all files, merged in timestamp order.
    fn stream(&mut self, cursors: &mut [Cursor<'_>], out: &mut McapOut) -> Result<(), LogError> {
        loop {
            let next = cursors
                .iter()
                .enumerate()
                .filter_map(|(k, c)| c.head.as_ref().map(|h| (h.timestamp, c.file, k)))
                .min();
            let Some((_, _, k)) = next else {
                return Ok(());
            };
            if let Some(row) = cursors[k].head.take() {
                let file = cursors[k].file;
                self.message(file, row, out)?;
            }
            cursors[k].advance(&mut self.warnings);
        }
    }

    fn message(&mut self, file: usize, row: MessageRow, out: &mut McapOut) -> Result<(), LogError> {
        let Some(&t) = self.ids[file].get(&row.topic_id) else {
            self.orphans += 1;
            return Ok(());
        };
        let data = match self.compression {
            Compression::Message => match self.unpacker.unpack(&row.data) {
                Ok(d) => d,
                Err(e) => {
                    self.damaged += 1;
                    self.damage.get_or_insert(e);
                    return Ok(());
                }
            },
            Compression::None | Compression::File => row.data,
        };
        if matches!(self.topics[t].state, State::Pending) {
            self.topics[t].state = self.resolve(t, Some(&data), out)?;
        }
        let topic = &mut self.topics[t];
        match (&topic.state, u64::try_from(row.timestamp)) {
            (State::Channel(id), Ok(time)) => out.message(*id, time, time, &data)?,
            (State::Channel(_), Err(_)) => self.negative += 1,
            _ => topic.skipped += 1,
        }
        Ok(())
    }

    /// The channel of topic `t`, its definition chosen on `first` (its first message).
    fn resolve(
        &mut self,
        t: usize,
        first: Option<&[u8]>,
        out: &mut McapOut,
    ) -> Result<State, LogError> {
        let topic = &self.topics[t];
        if topic.format != "cdr" {
            return Ok(State::Skipped(format!(
                "its serialization format is `{}`; lolo-id reads cdr only",
                topic.format
            )));
        }
        let text = match self.chosen.get(&topic.type_name) {
            Some(text) => text.clone(),
            None => {
                let chosen = definitions::choose(
                    &topic.name,
                    &topic.type_name,
                    &self.table,
                    self.msg_path,
                    first,
                    &mut self.warnings,
                );
                match chosen {
                    Ok(c) => c.text,
                    Err(why) => return Ok(State::Skipped(why)),
                }
            }
        };
        self.chosen.insert(topic.type_name.clone(), text.clone());
        let mut metadata = BTreeMap::new();
        metadata.insert("offered_qos_profiles".to_string(), topic.qos.clone());
        let id = out.channel(&topic.name, &topic.type_name, &text, &metadata)?;
        Ok(State::Channel(id))
    }

    /// Channels for the topics without messages, the warnings, and an error when topics had
    /// messages but none could be converted.
    fn finish(mut self, out: &mut McapOut) -> Result<Converted, LogError> {
        for t in 0..self.topics.len() {
            if matches!(self.topics[t].state, State::Pending) {
                self.topics[t].state = self.resolve(t, None, out)?;
            }
        }
        let mut left_out = Vec::new();
        for t in &self.topics {
            if let (State::Skipped(why), true) = (&t.state, t.skipped > 0) {
                left_out.push(format!(
                    "topic {} ({}): {} messages left out: {why}",
                    t.name, t.type_name, t.skipped
                ));
            }
        }
        let written = out.messages() - self.messages_before;
        self.warnings.extend(left_out);
        if written == 0 && !self.warnings.is_empty() {
            return Err(LogError::Other(format!(
                "{}: no message could be converted: {}",
                self.input.display(),
                self.warnings.join("; ")
            )));
        }
        if self.orphans > 0 {
            self.warnings.push(format!(
                "{}: {} messages name a topic id that is not in the topics table; left out",
                self.input.display(),
                self.orphans
            ));
        }
        if self.damaged > 0 {
            self.warnings.push(format!(
                "{}: {} messages whose zstd frame does not unpack ({}); left out",
                self.input.display(),
                self.damaged,
                self.damage.as_deref().unwrap_or("")
            ));
        }
        if self.negative > 0 {
            self.warnings.push(format!(
                "{}: {} messages have a negative timestamp; left out",
                self.input.display(),
                self.negative
            ));
        }
        let channels = self
            .topics
            .iter()
            .filter(|t| matches!(t.state, State::Channel(_)))
            .count();
        Ok(Converted {
            warnings: self.warnings,
            messages: written,
            channels,
        })
    }
}
