//! What is in the files: per file its size, index and metadata; per topic its type, message
//! count, rate, time range, gaps and the messages stored out of log-time order.

use std::collections::BTreeMap;
use std::path::PathBuf;

use serde::Serialize;

use crate::ident::dataset::ResampleRules;
use crate::ident::load::MANEUVER_TOPIC;
use crate::log::reader::McapLog;
use crate::log::topicmap::TopicMap;

use super::signals::{check_sources, SignalStatus};

/// How many gaps and file-order regressions of a topic are kept as examples.
const EXAMPLES: usize = 3;

/// One file of the log.
#[derive(Debug, Clone, Serialize)]
pub struct FileReport {
    pub path: PathBuf,
    /// The file's format (`MCAP`, `ROS 1 bag`, `ROS 2 bag (sqlite3)`, `PX4 ULog`).
    pub format: String,
    pub bytes: u64,
    /// Read through the summary's index (else linearly: no or a damaged summary).
    pub indexed: bool,
    /// The reader's warnings: truncation, damaged chunks, no summary.
    pub warnings: Vec<String>,
    /// Names of the metadata records.
    pub metadata: Vec<String>,
    /// `source` of a `lolo_id` metadata record (simulator, csv import).
    pub source: Option<String>,
    /// Why the order of messages in the file could not be checked, if it could not.
    pub order_unchecked: Option<String>,
}

/// One topic, over all files.
#[derive(Debug, Clone, Default, Serialize)]
pub struct TopicReport {
    pub name: String,
    pub type_name: String,
    pub count: u64,
    /// Log times of its first and last message, ns.
    pub first_ns: Option<u64>,
    pub last_ns: Option<u64>,
    /// Messages per second between its first and last message, Hz.
    pub rate_hz: Option<f64>,
    /// Intervals longer than 5 median periods and 0.25 s (the dataset's rule).
    pub gaps: usize,
    pub largest_gap_s: f64,
    /// The first few gaps: (start s from the log's start, length s).
    pub gap_examples: Vec<(f64, f64)>,
    /// Messages whose log time is earlier than the one before them in the file (the reader
    /// sorts them; in a recording this means the clock jumped back or arrivals were reordered).
    pub backwards: usize,
    /// The largest such step back, s, and where (s from the log's start, in log time).
    pub largest_backward_s: f64,
    pub backward_at_s: Option<f64>,
    /// Signals of the method the map takes from it.
    pub signals: Vec<String>,
    /// Why its messages cannot be read (encoding, schema).
    pub error: Option<String>,
}

/// Per-topic log times, as read (sorted by log time) from one or more files.
#[derive(Default)]
struct Times {
    type_name: String,
    count: u64,
    times: Vec<u64>,
    error: Option<String>,
    backwards: usize,
    largest_backward_ns: u64,
    backward_at_ns: Option<u64>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    Some(v[v.len() / 2])
}

/// Counts, per topic, the messages whose log time is earlier than the previous message's
/// in file order, walking the reader's blocks in the order the file stores them (one chunk in
/// memory at a time); says why the order could not be checked everywhere, if it could not.
fn file_order(log: &McapLog, times: &mut BTreeMap<String, Times>) -> Option<String> {
    let mut last: BTreeMap<u16, u64> = BTreeMap::new();
    let skipped = log.walk_file_order(&mut |m| {
        let prev = last.insert(m.channel_id, m.log_time);
        if let Some(p) = prev.filter(|p| m.log_time < *p) {
            let t = times.entry(m.topic.to_string()).or_default();
            t.backwards += 1;
            if p - m.log_time > t.largest_backward_ns {
                t.largest_backward_ns = p - m.log_time;
                t.backward_at_ns = Some(m.log_time);
            }
        }
    });
    (skipped > 0).then(|| {
        format!("{skipped} damaged blocks were skipped (see the warnings): the order of their messages is unchecked")
    })
}

/// What the files hold, read per file in two walks: its topics, schemas, metadata and
/// message times in log-time order; then the order of its messages in the file.
pub(super) struct Inventory {
    pub(super) files: Vec<FileReport>,
    times: BTreeMap<String, Times>,
    /// The map entries that cannot be read from the files, and why.
    pub(super) statuses: BTreeMap<String, SignalStatus>,
    /// Problems that stopped part of the reading.
    pub(super) problems: Vec<String>,
}

impl Inventory {
    /// Reads the log `paths` (each file must open), with the map entries of `map` checked.
    pub(super) fn read(paths: &[PathBuf], map: &TopicMap) -> anyhow::Result<Inventory> {
        let mut inv = Inventory {
            files: Vec::new(),
            times: BTreeMap::new(),
            statuses: BTreeMap::new(),
            problems: Vec::new(),
        };
        let logs = paths
            .iter()
            .map(McapLog::open)
            .collect::<Result<Vec<_>, _>>()?;
        let mut unreadable: BTreeMap<String, String> = BTreeMap::new();
        for log in &logs {
            let readable = inv.add_topics(log, &mut unreadable);
            inv.add_times(log, &readable);
            let order_unchecked = file_order(log, &mut inv.times);
            inv.files.push(FileReport {
                order_unchecked,
                ..file_report(log)
            });
        }
        inv.statuses = check_sources(&logs, map, &unreadable);
        for t in inv.times.values_mut() {
            t.times.sort_unstable();
        }
        Ok(inv)
    }

    /// Counts the topics of `log` and returns those whose schema can be read; the others go
    /// into `unreadable`, with why.
    fn add_topics<'a>(
        &mut self,
        log: &'a McapLog,
        unreadable: &mut BTreeMap<String, String>,
    ) -> Vec<&'a str> {
        let mut readable: Vec<&str> = Vec::new();
        for t in log.topics() {
            let e = self.times.entry(t.name.clone()).or_default();
            e.type_name = t.type_name.clone();
            e.count += t.count;
            match log.schema(&t.name) {
                Ok(_) => readable.push(&t.name),
                Err(err) => {
                    let why = err.to_string();
                    unreadable.insert(t.name.clone(), why.clone());
                    e.error.get_or_insert(why);
                }
            }
        }
        readable
    }

    /// The log times of the messages of the `readable` topics of `log`; a damaged file stops
    /// the reading, said as a problem.
    fn add_times(&mut self, log: &McapLog, readable: &[&str]) {
        if readable.is_empty() {
            return;
        }
        for m in log.raw_messages(Some(readable)) {
            match m {
                Ok(m) => self
                    .times
                    .entry(m.topic.to_string())
                    .or_default()
                    .times
                    .push(m.log_time),
                Err(e) => {
                    self.problems
                        .push(format!("reading the messages stopped: {e}"));
                    break;
                }
            }
        }
    }

    /// Log times of the first and last message of the log.
    pub(super) fn time_range_ns(&self) -> Option<(u64, u64)> {
        let t0 = self
            .times
            .values()
            .filter_map(|t| t.times.first())
            .min()
            .copied();
        let t1 = self
            .times
            .values()
            .filter_map(|t| t.times.last())
            .max()
            .copied();
        t0.zip(t1)
    }

    /// One report per topic, times counted from `t0_ns` (the log's start), with the signals
    /// `map` takes from it.
    pub(super) fn topic_reports(&self, map: &TopicMap, t0_ns: Option<u64>) -> Vec<TopicReport> {
        let rel = |ns: u64| {
            t0_ns
                .map(|a| (ns as i128 - a as i128) as f64 * 1e-9)
                .unwrap_or(0.0)
        };
        let rules = ResampleRules::default();
        self.times
            .iter()
            .map(|(name, t)| topic_report(name, t, map, &rel, &rules))
            .collect()
    }
}

/// The bytes of the file at `path`, or of the files in the folder (a rosbag2 bag), 0 when
/// unreadable.
fn size_on_disk(path: &std::path::Path) -> u64 {
    match std::fs::read_dir(path) {
        Ok(entries) => entries
            .flatten()
            .filter_map(|e| e.metadata().ok())
            .filter(|m| m.is_file())
            .map(|m| m.len())
            .sum(),
        Err(_) => std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
    }
}

/// What `log` is: its size, whether it is indexed, its warnings and metadata records.
fn file_report(log: &McapLog) -> FileReport {
    let meta = log.metadata().unwrap_or_default();
    FileReport {
        path: log.path().to_path_buf(),
        format: log.format().name().to_string(),
        bytes: size_on_disk(log.path()),
        indexed: log.is_indexed(),
        warnings: log.warnings(),
        metadata: meta.iter().map(|(n, _)| n.clone()).collect(),
        source: meta
            .iter()
            .find(|(n, _)| n == "lolo_id")
            .and_then(|(_, m)| m.get("source").cloned()),
        order_unchecked: None,
    }
}

/// The report of topic `name`, whose messages are `t`; `rel` turns a log time into seconds
/// from the log's start.
fn topic_report(
    name: &str,
    t: &Times,
    map: &TopicMap,
    rel: &dyn Fn(u64) -> f64,
    rules: &ResampleRules,
) -> TopicReport {
    let events = name == MANEUVER_TOPIC;
    let mut r = TopicReport {
        name: name.to_string(),
        type_name: t.type_name.clone(),
        count: t.count,
        first_ns: t.times.first().copied(),
        last_ns: t.times.last().copied(),
        // Messages per second over the topic's span (real timing is irregular: the median
        // interval, which sets the gap rule, can be far from it). Annotations are events:
        // they have no rate, and the time between them is no gap.
        rate_hz: match (t.times.first(), t.times.last()) {
            (Some(a), Some(b)) if b > a && !events => {
                Some((t.times.len() - 1) as f64 / ((b - a) as f64 * 1e-9))
            }
            _ => None,
        },
        backwards: t.backwards,
        largest_backward_s: t.largest_backward_ns as f64 * 1e-9,
        backward_at_s: t.backward_at_ns.map(rel),
        signals: map
            .signals
            .iter()
            .filter(|(_, s)| s.topic == *name)
            .map(|(n, _)| n.clone())
            .collect(),
        error: t.error.clone(),
        ..TopicReport::default()
    };
    if !events {
        count_gaps(&mut r, &t.times, rel, rules);
    }
    r
}

/// The gaps between the messages at `times` (sorted): intervals longer than the dataset's gap
/// rule allows for the median interval.
fn count_gaps(r: &mut TopicReport, times: &[u64], rel: &dyn Fn(u64) -> f64, rules: &ResampleRules) {
    let dts: Vec<f64> = times
        .windows(2)
        .map(|w| (w[1] - w[0]) as f64 * 1e-9)
        .collect();
    let Some(med) = median(&mut dts.clone()) else {
        return;
    };
    let gap = (rules.gap_periods * med).max(rules.gap_min_s);
    for (i, d) in dts.iter().enumerate() {
        if *d > gap {
            r.gaps += 1;
            r.largest_gap_s = r.largest_gap_s.max(*d);
            if r.gap_examples.len() < EXAMPLES {
                r.gap_examples.push((rel(times[i]), *d));
            }
        }
    }
}
