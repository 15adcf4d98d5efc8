//! The CSV's header row, and where the map's time, annotation and signal columns are in it.

use std::fs::File;
use std::io::BufReader;
use std::path::Path;

use crate::log::topicmap::{Frame, SIGNAL_NAMES};
use crate::log::LogError;

use super::map::{one_ascii, CsvMap, CsvSignal};
use super::slot;
use super::summary::ImportSummary;
use super::writer::ODOM_SIGNALS;

/// The CSV being read: its reader past the header, and the header's names and line.
pub(super) struct CsvInput {
    pub(super) reader: csv::Reader<BufReader<File>>,
    /// The CSV's path, as errors name it.
    label: String,
    /// The header's column names, trimmed (and the first without a byte-order mark).
    names: Vec<String>,
    /// The 1-based line the header is on.
    line: u64,
}

impl CsvInput {
    /// Opens `csv` with the map's delimiter and comment character and reads its header.
    pub(super) fn open(csv: &Path, m: &CsvMap) -> Result<CsvInput, LogError> {
        let label = csv.display().to_string();
        let file = File::open(csv).map_err(|e| LogError::Io {
            path: label.clone(),
            source: e,
        })?;
        let mut reader = csv::ReaderBuilder::new()
            .has_headers(true)
            .flexible(true)
            .trim(csv::Trim::All)
            .delimiter(one_ascii("", "delimiter", &m.delimiter, b',')?.unwrap_or(b','))
            .comment(one_ascii("", "comment", &m.comment, b'#')?)
            .from_reader(BufReader::with_capacity(1 << 20, file));
        let header_row = reader
            .byte_headers()
            .map_err(|e| csv_error(&label, e))?
            .clone();
        let names = column_names(&header_row);
        // Comment lines may come before the header: errors name the line it is on.
        let comment = one_ascii("", "comment", &m.comment, b'#')?;
        if names.iter().all(|n| n.is_empty()) {
            return Err(LogError::Other(format!(
                "{label}: line {}: no header row (the first line that is not a comment must name the columns)",
                header_line(csv, comment)
            )));
        }
        let line = header_line(csv, comment);
        Ok(CsvInput {
            reader,
            label,
            names,
            line,
        })
    }

    /// A CSV error, with the file and the line.
    pub(super) fn csv_error(&self, e: csv::Error) -> LogError {
        csv_error(&self.label, e)
    }

    /// What the header names twice (the first of them is read).
    pub(super) fn duplicate_warnings(&self) -> Vec<String> {
        let names = &self.names;
        let mut warnings = Vec::new();
        for (i, n) in names.iter().enumerate() {
            if !n.is_empty() && names[..i].contains(n) {
                warnings.push(format!(
                    "the header names column `{n}` twice: the first one (column {}) is read",
                    names.iter().position(|x| x == n).unwrap_or(0) + 1
                ));
            }
        }
        warnings
    }

    /// The index of column `col` (`what` of the map `map`), or an error that names the header
    /// and suggests a name that differs only in case.
    fn find(&self, col: &str, what: &str, map: &Path) -> Result<usize, LogError> {
        let names = &self.names;
        if let Some(i) = names.iter().position(|n| n == col) {
            return Ok(i);
        }
        let hint = names
            .iter()
            .find(|n| n.eq_ignore_ascii_case(col))
            .map(|n| format!(" (did you mean `{n}`? column names are case-sensitive)"))
            .unwrap_or_default();
        Err(LogError::Other(format!(
            "{}: line {}: the header has no column `{col}` ({what} in {}){hint}; the header has: {}",
            self.label,
            self.line,
            map.display(),
            names.join(", ")
        )))
    }
}

fn csv_error(label: &str, e: csv::Error) -> LogError {
    let at = e
        .position()
        .map(|p| format!(", line {}", p.line()))
        .unwrap_or_default();
    LogError::Other(format!("{label}{at}: {e}"))
}

/// The header's names as text, trimmed; a byte-order mark before the first is dropped.
fn column_names(header_row: &csv::ByteRecord) -> Vec<String> {
    header_row
        .iter()
        .enumerate()
        .map(|(i, b)| {
            let s = String::from_utf8_lossy(b);
            let s = if i == 0 {
                s.trim_start_matches('\u{feff}')
            } else {
                &s
            };
            s.trim().to_string()
        })
        .collect()
}

/// The 1-based line of the header: the first line that is neither empty nor a comment (the
/// csv reader skips those without saying where the header was).
fn header_line(path: &Path, comment: Option<u8>) -> u64 {
    use std::io::BufRead;
    let Ok(f) = File::open(path) else { return 1 };
    let mut line = Vec::new();
    let mut r = BufReader::new(f);
    for n in 1..=100_000u64 {
        line.clear();
        match r.read_until(b'\n', &mut line) {
            Ok(0) | Err(_) => return n,
            Ok(_) => {}
        }
        let l = line.trim_ascii();
        if !l.is_empty() && comment.is_none_or(|c| l.first() != Some(&c)) {
            return n;
        }
    }
    1
}

/// One mapped column: where it is in the record and where its converted value goes.
pub(super) struct Column {
    pub(super) signal: &'static str,
    /// The NED/FRD signal it feeds (x and y swap from ENU).
    pub(super) target: usize,
    pub(super) index: usize,
    pub(super) header: String,
    pub(super) unit: String,
    pub(super) frame: Frame,
    pub(super) scale: f64,
    /// Values written from it.
    pub(super) written: usize,
}

impl Column {
    /// Signal `name`, mapped by `s` at `index`, in the map's `frame_convention` unless `s`
    /// says otherwise.
    fn new(name: &'static str, s: &CsvSignal, index: usize, frame_convention: Frame) -> Column {
        let frame = s.frame.unwrap_or(frame_convention);
        // ENU positions: east is NED's y, north its x.
        let target = match (name, frame) {
            ("x", Frame::EnuFlu) => slot("y"),
            ("y", Frame::EnuFlu) => slot("x"),
            _ => slot(name),
        };
        Column {
            signal: name,
            target,
            index,
            header: s.column.clone(),
            unit: s.unit.clone(),
            frame,
            scale: s.scale.unwrap_or(1.0),
            written: 0,
        }
    }
}

/// Where the map's columns are in the header.
pub(super) struct Layout {
    pub(super) time: usize,
    pub(super) maneuvers: Option<usize>,
    /// The mapped signals, in the order of [`SIGNAL_NAMES`].
    pub(super) columns: Vec<Column>,
}

impl Layout {
    /// Finds each column the map `m` (read from `map`) names in the header of `input`.
    pub(super) fn find(input: &CsvInput, m: &CsvMap, map: &Path) -> Result<Layout, LogError> {
        let time = input.find(&m.time.column, "the time column", map)?;
        let maneuvers = match &m.maneuvers {
            Some(c) => Some(input.find(&c.column, "the maneuver column", map)?),
            None => None,
        };
        let mut columns = Vec::new();
        for name in SIGNAL_NAMES {
            let Some(s) = m.signals.get(name) else {
                continue;
            };
            let index = input.find(&s.column, &format!("signal {name}"), map)?;
            columns.push(Column::new(name, s, index, m.frame_convention));
        }
        if let (Some(x), Some(y)) = (m.signals.get("x"), m.signals.get("y")) {
            if x.frame.unwrap_or(m.frame_convention) != y.frame.unwrap_or(m.frame_convention) {
                return Err(LogError::Other(format!(
                    "{}: signals x and y must have the same frame convention",
                    map.display()
                )));
            }
        }
        Ok(Layout {
            time,
            maneuvers,
            columns,
        })
    }

    /// Whether a row may get an odometry message: a signal it carries is mapped.
    pub(super) fn writes_odom(&self) -> bool {
        let has = |s: &str| self.columns.iter().any(|c| c.target == slot(s));
        ODOM_SIGNALS.iter().any(|s| has(s))
    }

    /// The signals written and the columns that gave nothing, into the summary; the signals
    /// missing, in the log's (NED/FRD) names: an ENU map's x column is the log's y.
    pub(super) fn summarise(&self, sum: &mut ImportSummary) {
        for c in &self.columns {
            if c.written > 0 {
                sum.signals
                    .insert(SIGNAL_NAMES[c.target].to_string(), c.header.clone());
            } else {
                sum.warnings.push(format!(
                    "column `{}` (signal {}) has no usable value in any row: nothing written for it",
                    c.header, c.signal
                ));
            }
        }
        for (cmd, fb) in [
            ("n1_cmd", "n1"),
            ("n2_cmd", "n2"),
            ("rudder_cmd", "rudder"),
            ("elevator_cmd", "elevator"),
        ] {
            let header = |s: &str| {
                self.columns
                    .iter()
                    .find(|c| c.target == slot(s))
                    .map(|c| &c.header)
            };
            if let (Some(c), Some(f)) = (header(cmd), header(fb)) {
                if c == f {
                    sum.warnings.push(format!(
                        "signals {cmd} and {fb} are one column (`{c}`): no separate feedback, so \
                         the actuator model of {fb} will be skipped"
                    ));
                }
            }
        }
        sum.missing = SIGNAL_NAMES
            .iter()
            .enumerate()
            .filter(|(i, _)| !self.columns.iter().any(|c| c.target == *i))
            .map(|(_, s)| s.to_string())
            .collect();
    }
}
