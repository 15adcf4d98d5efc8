//! Reading ROS 2 MCAP logs: the file is read into memory, each channel is checked to carry
//! CDR messages with a `ros2msg` schema, each schema is parsed once, and messages come out in
//! file order (rosbag2 writes them in log-time order).

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::read::{RawMessageStream, Summary};

use super::cdr::{decode, Value};
use super::msgdef::Schema;
use super::LogError;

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
    /// Number of messages (from the summary's statistics, else counted).
    pub count: u64,
    schema_data: Option<Arc<[u8]>>,
}

/// An MCAP log held in memory.
#[derive(Debug)]
pub struct McapLog {
    path: PathBuf,
    /// The path as shown in errors.
    label: String,
    data: Vec<u8>,
    topics: Vec<TopicInfo>,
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
    /// Reads the file and lists its topics.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, LogError> {
        let path = path.as_ref().to_path_buf();
        let data = std::fs::read(&path).map_err(|source| LogError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(path, data)
    }

    /// A log from bytes already in memory; `path` is only used in error messages.
    pub fn from_bytes(path: impl Into<PathBuf>, data: Vec<u8>) -> Result<Self, LogError> {
        let path = path.into();
        let label = path.display().to_string();
        let topics = list_topics(&label, &data)?;
        Ok(Self {
            path,
            label,
            data,
            topics,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Topics by first appearance of their channel id.
    pub fn topics(&self) -> &[TopicInfo] {
        &self.topics
    }

    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.name == name)
    }

    /// The file's metadata records as `(name, key → value)`, in file order (e.g. the
    /// simulator's scenario written by lolo-id record).
    pub fn metadata(&self) -> Result<Vec<(String, Metadata)>, LogError> {
        let mcap_err = |source| LogError::Mcap {
            path: self.label.clone(),
            source,
        };
        let mut out = Vec::new();
        // From the summary's metadata index where there is one…
        if let Ok(Some(summary)) = Summary::read(&self.data) {
            if !summary.metadata_indexes.is_empty() {
                for idx in &summary.metadata_indexes {
                    let m = mcap::read::metadata(&self.data, idx).map_err(mcap_err)?;
                    out.push((m.name, m.metadata));
                }
                return Ok(out);
            }
        }
        // …else by walking the record headers (decompressing nothing); a damaged tail (a
        // recording cut short) ends the walk with what was found before it.
        for record in mcap::read::LinearReader::new(&self.data).map_err(mcap_err)? {
            match record {
                Ok(mcap::records::Record::Metadata(m)) => out.push((m.name, m.metadata)),
                Ok(_) => {}
                Err(_) => break,
            }
        }
        Ok(out)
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

    /// Decoded messages of the given topics (all if `None`), in file order. The first
    /// error ends the iteration; a topic with an unsupported encoding is an error only when
    /// it is not filtered out.
    pub fn messages<'a>(&'a self, topics: Option<&[&str]>) -> Messages<'a> {
        Messages {
            raw: self.raw_messages(topics),
        }
    }

    /// Like [`Self::messages`], without decoding.
    pub fn raw_messages<'a>(&'a self, topics: Option<&[&str]>) -> RawMessages<'a> {
        let mut pending = None;
        if let Some(missing) = topics
            .into_iter()
            .flatten()
            .find(|t| self.topic(t).is_none())
        {
            pending = Some(self.unknown_topic(missing));
        }
        let stream = match RawMessageStream::new(&self.data) {
            Ok(s) => Some(s),
            Err(source) => {
                pending = pending.or(Some(LogError::Mcap {
                    path: self.label.clone(),
                    source,
                }));
                None
            }
        };
        RawMessages {
            file: &self.label,
            stream,
            pending,
            filter: topics.map(|t| t.iter().map(|s| s.to_string()).collect()),
            channels: HashMap::new(),
            schemas: HashMap::new(),
            done: false,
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

/// Topics from the summary section, or by scanning the messages when it is missing or has
/// no per-channel counts (e.g. a recording cut short).
fn list_topics(file: &str, data: &[u8]) -> Result<Vec<TopicInfo>, LogError> {
    let mcap_err = |source| LogError::Mcap {
        path: file.to_string(),
        source,
    };
    let summary = Summary::read(data).ok().flatten();
    let stats = summary.as_ref().and_then(|s| s.stats.as_ref());
    let mut channels: BTreeMap<u16, (Arc<mcap::Channel>, u64)> = BTreeMap::new();
    match (summary.as_ref(), stats) {
        (Some(s), Some(st)) if st.message_count == 0 || !st.channel_message_counts.is_empty() => {
            for (id, ch) in &s.channels {
                let n = st.channel_message_counts.get(id).copied().unwrap_or(0);
                channels.insert(*id, (ch.clone(), n));
            }
        }
        _ => {
            let mut counts: BTreeMap<u16, u64> = BTreeMap::new();
            let mut stream = RawMessageStream::new(data).map_err(mcap_err)?;
            for m in stream.by_ref() {
                *counts
                    .entry(m.map_err(mcap_err)?.header.channel_id)
                    .or_default() += 1;
            }
            for (id, n) in counts {
                let ch = stream.get_channel(id).ok_or_else(|| {
                    LogError::Other(format!("{file}: message on undefined channel {id}"))
                })?;
                let owned = mcap::Channel {
                    id: ch.id,
                    topic: ch.topic.clone(),
                    schema: ch.schema.as_ref().map(|s| {
                        Arc::new(mcap::Schema {
                            id: s.id,
                            name: s.name.clone(),
                            encoding: s.encoding.clone(),
                            data: Cow::Owned(s.data.to_vec()),
                        })
                    }),
                    message_encoding: ch.message_encoding.clone(),
                    metadata: ch.metadata.clone(),
                };
                channels.insert(id, (Arc::new(owned), n));
            }
        }
    }
    let mut topics: Vec<TopicInfo> = Vec::new();
    for (ch, n) in channels.into_values() {
        // A topic recorded on several channels (merged files) is listed once.
        if let Some(t) = topics.iter_mut().find(|t| t.name == ch.topic) {
            t.count += n;
            continue;
        }
        topics.push(TopicInfo {
            name: ch.topic.clone(),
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
            schema_data: ch.schema.as_ref().map(|s| Arc::from(&s.data[..])),
        });
    }
    Ok(topics)
}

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

/// A channel's topic and parsed schema.
type TopicSchema = (Arc<str>, Arc<Schema>);

/// Iterator over [`RawMessage`]s; see [`McapLog::raw_messages`].
pub struct RawMessages<'a> {
    file: &'a str,
    stream: Option<RawMessageStream<'a>>,
    pending: Option<LogError>,
    filter: Option<HashSet<String>>,
    /// Per channel id: its topic and schema, or `None` if filtered out.
    channels: HashMap<u16, Option<TopicSchema>>,
    /// Parsed schemas by schema id, shared by the channels that use them.
    schemas: HashMap<u16, Arc<Schema>>,
    done: bool,
}

impl<'a> RawMessages<'a> {
    fn next_inner(&mut self) -> Option<Result<RawMessage<'a>, LogError>> {
        if let Some(e) = self.pending.take() {
            return Some(Err(e));
        }
        let file = self.file;
        let stream = self.stream.as_mut()?;
        loop {
            let msg = match stream.next()? {
                Ok(m) => m,
                Err(source) => {
                    return Some(Err(LogError::Mcap {
                        path: file.to_string(),
                        source,
                    }))
                }
            };
            let id = msg.header.channel_id;
            if !self.channels.contains_key(&id) {
                let Some(ch) = stream.get_channel(id) else {
                    return Some(Err(LogError::Other(format!(
                        "{file}: message on undefined channel {id}"
                    ))));
                };
                let state = match self.filter.as_ref().is_some_and(|f| !f.contains(&ch.topic)) {
                    true => None,
                    false => match channel_schema(file, &mut self.schemas, &ch) {
                        Ok(schema) => Some((Arc::from(ch.topic.as_str()), schema)),
                        Err(e) => return Some(Err(e)),
                    },
                };
                self.channels.insert(id, state);
            }
            if let Some(Some((topic, schema))) = self.channels.get(&id) {
                return Some(Ok(RawMessage {
                    topic: topic.clone(),
                    log_time: msg.header.log_time,
                    publish_time: msg.header.publish_time,
                    data: msg.data,
                    schema: schema.clone(),
                }));
            }
        }
    }
}

/// The parsed schema of a channel, parsed once per schema id.
fn channel_schema(
    file: &str,
    schemas: &mut HashMap<u16, Arc<Schema>>,
    ch: &mcap::Channel,
) -> Result<Arc<Schema>, LogError> {
    let schema_id = ch.schema.as_ref().map(|s| s.id);
    if let Some(s) = schema_id.and_then(|id| schemas.get(&id)) {
        if ch.message_encoding == "cdr" {
            return Ok(s.clone());
        }
    }
    let desc = ch
        .schema
        .as_ref()
        .map(|s| (s.name.as_str(), s.encoding.as_str(), &s.data[..]));
    let schema = Arc::new(load_schema(file, &ch.topic, &ch.message_encoding, desc)?);
    if let Some(id) = schema_id {
        schemas.insert(id, schema.clone());
    }
    Ok(schema)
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
                    path: self.raw.file.to_string(),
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
    fn sample(indexed: bool) -> Vec<u8> {
        let mut buf = std::io::Cursor::new(Vec::new());
        let opts = mcap::WriteOptions::new().profile("ros2").compression(None);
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
    fn topics_filters_and_encoding_errors() {
        for indexed in [true, false] {
            let log = McapLog::from_bytes("mem.mcap", sample(indexed)).unwrap();
            let topics: Vec<_> = log
                .topics()
                .iter()
                .map(|t| (t.name.as_str(), t.type_name.as_str(), t.count))
                .collect();
            assert_eq!(
                topics,
                [("/rpm", "smarc_msgs/msg/ThrusterRPM", 3), ("/json", "", 1)],
                "indexed {indexed}"
            );

            let rpm: Vec<_> = log
                .messages(Some(&["/rpm"]))
                .map(|m| m.map(|m| (m.log_time, m.value.get("rpm").and_then(Value::as_i64))))
                .collect::<Result<_, _>>()
                .unwrap();
            assert_eq!(rpm, [(10, Some(0)), (11, Some(100)), (12, Some(200))]);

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
        assert!(e.starts_with("junk.mcap: MCAP: "), "{e}");
        // A payload that does not match its schema: the error has file, topic, time, field.
        let mut data = sample(true);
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
}
