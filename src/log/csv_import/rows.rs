//! The rows: each row's time and values, converted to what the LoLo topics carry and written,
//! its annotation followed; a cell or row that cannot be read is skipped and counted.

use crate::log::topicmap::{self, SIGNAL_NAMES};
use crate::log::LogError;

use super::annotations::Annotations;
use super::columns::{Column, Layout};
use super::map::CsvMap;
use super::summary::ImportSummary;
use super::time::{parse_time, Clock};
use super::writer::{write_row, Out};
use super::Values;

/// What stops the rows: the CSV cannot be read on, or the log cannot be written.
pub(super) enum ConvertError {
    Csv(csv::Error),
    Log(LogError),
}

impl From<LogError> for ConvertError {
    fn from(e: LogError) -> Self {
        ConvertError::Log(e)
    }
}

/// One cell of a row, trimmed.
#[derive(Debug, Clone, Copy)]
pub(super) enum Cell<'a> {
    /// Empty, or beyond the end of a short row.
    Empty,
    NotUtf8,
    Text(&'a str),
}

/// Cell `i` of `record`.
fn cell(record: &csv::ByteRecord, i: usize) -> Cell<'_> {
    match record.get(i).map(std::str::from_utf8) {
        None => Cell::Empty,
        Some(Err(_)) => Cell::NotUtf8,
        Some(Ok(s)) if s.trim().is_empty() => Cell::Empty,
        Some(Ok(s)) => Cell::Text(s.trim()),
    }
}

/// Reads the rows and writes their messages.
pub(super) fn convert<R: std::io::Read>(
    reader: &mut csv::Reader<R>,
    m: &CsvMap,
    layout: &mut Layout,
    o: &mut Out,
    sum: &mut ImportSummary,
) -> Result<(), ConvertError> {
    let writes_odom = layout.writes_odom();
    let mut record = csv::ByteRecord::new();
    let mut clock = Clock::default();
    let mut annotations = Annotations::new(m.maneuvers.as_ref());
    let mut last_line = 0u64;
    while let Some(line) = next_record(reader, &mut record, &mut last_line, sum)? {
        let Some(t_ns) = row_time(cell(&record, layout.time), line, m, sum) else {
            continue;
        };
        clock.advance(t_ns, line, sum);
        let v = row_values(&record, line, &mut layout.columns, sum);
        write_row(o, t_ns, &v, writes_odom)?;
        if let Some(mi) = layout.maneuvers {
            annotations.row(cell(&record, mi), line, t_ns, o, sum)?;
        }
    }
    annotations.finish(clock.last_ns, o)?;
    Ok(())
}

/// Reads the next record into `record` and returns its line; `None` at the end. A broken
/// record (e.g. invalid quoting) is skipped like a row without time; an I/O error ends the
/// import.
fn next_record<R: std::io::Read>(
    reader: &mut csv::Reader<R>,
    record: &mut csv::ByteRecord,
    last_line: &mut u64,
    sum: &mut ImportSummary,
) -> Result<Option<u64>, ConvertError> {
    loop {
        match reader.read_byte_record(record) {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) => {
                if matches!(e.kind(), csv::ErrorKind::Io(_)) {
                    return Err(ConvertError::Csv(e));
                }
                let line = e.position().map(|p| p.line()).unwrap_or(*last_line + 1);
                sum.rows += 1;
                sum.bad_time.add(|| format!("line {line}: {e}"));
                continue;
            }
        }
        sum.rows += 1;
        let line = record
            .position()
            .map(|p| p.line())
            .unwrap_or(*last_line + 1);
        *last_line = line;
        return Ok(Some(line));
    }
}

/// The log time of the row on `line`, from its time cell; `None` (counted) when it has none.
fn row_time(time: Cell, line: u64, m: &CsvMap, sum: &mut ImportSummary) -> Option<u64> {
    match time {
        Cell::Empty => {
            sum.bad_time
                .add(|| format!("line {line}: the time cell is empty"));
            None
        }
        Cell::NotUtf8 => {
            sum.bad_time
                .add(|| format!("line {line}: the time cell is not UTF-8"));
            None
        }
        Cell::Text(s) => match parse_time(s, &m.time) {
            Ok(t) => Some(t),
            Err(why) => {
                sum.bad_time.add(|| format!("line {line}: time {why}"));
                None
            }
        },
    }
}

/// The row's values of the mapped columns, converted.
fn row_values(
    record: &csv::ByteRecord,
    line: u64,
    columns: &mut [Column],
    sum: &mut ImportSummary,
) -> Values {
    let mut v: Values = [None; SIGNAL_NAMES.len()];
    for c in columns.iter_mut() {
        if let Some(value) = column_value(c, cell(record, c.index), line, sum) {
            c.written += 1;
            v[c.target] = Some(value);
        }
    }
    v
}

/// The value of column `c`'s cell in NED/FRD and SI units, scaled; `None` (counted, with
/// its line) when the cell is empty or not a finite number.
fn column_value(c: &Column, cell: Cell, line: u64, sum: &mut ImportSummary) -> Option<f64> {
    let text = match cell {
        Cell::Empty => {
            sum.empty_cells
                .add(|| format!("line {line} column `{}`", c.header));
            return None;
        }
        Cell::NotUtf8 => {
            sum.bad_cells
                .add(|| format!("line {line} column `{}`: not UTF-8", c.header));
            return None;
        }
        Cell::Text(s) => s,
    };
    let raw: f64 = match text.parse() {
        Ok(x) if f64::is_finite(x) => x,
        Ok(_) if text.eq_ignore_ascii_case("nan") => {
            // NaN is how many loggers write "no value": an empty cell.
            sum.empty_cells
                .add(|| format!("line {line} column `{}` (NaN)", c.header));
            return None;
        }
        _ => {
            sum.bad_cells
                .add(|| format!("line {line} column `{}`: `{text}`", c.header));
            return None;
        }
    };
    let si = topicmap::to_si(raw, &c.unit);
    let ned = if c.signal == "x" || c.signal == "y" {
        si
    } else {
        topicmap::to_ned_frd(c.signal, c.frame, si)
    };
    let value = ned * c.scale;
    if !value.is_finite() {
        sum.bad_cells
            .add(|| format!("line {line} column `{}`: `{text}` overflows", c.header));
        return None;
    }
    Some(value)
}
