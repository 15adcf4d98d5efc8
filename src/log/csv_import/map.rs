//! The CSV map (TOML): which column holds the time and, for each signal of the method, which
//! column carries it, in which unit and frame convention; checked as it is read, so that a
//! wrong map fails with its place before any row is read.

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::base::ManeuverKind;
use crate::log::topicmap::{Frame, SIGNAL_NAMES};
use crate::log::LogError;

/// Unit of the time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeUnit {
    S,
    Ms,
    Ns,
}

/// Whether the time column counts from the Unix epoch or from an arbitrary start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeReference {
    /// Since the Unix epoch (1970-01-01T00:00:00Z).
    Absolute,
    /// From any start (e.g. the vehicle's boot); `start_ns` is added.
    Relative,
}

/// The `[time]` table of a CSV map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeColumn {
    pub column: String,
    pub unit: TimeUnit,
    pub reference: TimeReference,
    /// Relative times only: the log time of t = 0, ns since the Unix epoch (default 0).
    #[serde(default)]
    pub start_ns: Option<u64>,
}

/// Where one signal is in the CSV.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvSignal {
    pub column: String,
    /// rad, deg, rpm, rps, m, m/s, rad/s, deg/s (which ones depends on the signal).
    pub unit: String,
    /// Overrides the map's frame convention for this signal; `depth` (z only): positive down.
    #[serde(default)]
    pub frame: Option<Frame>,
    /// Multiplies the value after the unit and frame conversion (e.g. -1 for a reversed fin).
    #[serde(default)]
    pub scale: Option<f64>,
}

/// The optional `[maneuvers]` table: a column of maneuver annotations, and the kind of each
/// maneuver name the vehicle writes there.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManeuverColumn {
    pub column: String,
    /// The kind of a maneuver by its name or the name's beginning (`{ zigzag = "yaw", step =
    /// "speed" }`: a cell `zigzag 20/20` is a yaw maneuver of that name, `step_rpm_1200` a speed
    /// one); the longest matching key wins, case aside. A cell that names a kind itself (`yaw`,
    /// `yaw: turn`) needs none.
    #[serde(default)]
    pub kinds: BTreeMap<String, ManeuverKind>,
}

impl ManeuverColumn {
    /// The kinds by name, lower case, longest name first (the order a cell is matched in).
    pub(super) fn kinds_by_prefix(&self) -> Vec<(String, ManeuverKind)> {
        let mut v: Vec<(String, ManeuverKind)> = self
            .kinds
            .iter()
            .map(|(k, v)| (k.trim().to_lowercase(), *v))
            .collect();
        v.sort_by(|a, b| b.0.len().cmp(&a.0.len()).then(a.0.cmp(&b.0)));
        v
    }
}

/// A CSV map (TOML).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvMap {
    #[serde(default)]
    pub name: String,
    /// Frame convention of the body velocities, rates, attitude and positions.
    pub frame_convention: Frame,
    /// Field delimiter, one ASCII character (default `,`).
    #[serde(default)]
    pub delimiter: Option<String>,
    /// Lines starting with this ASCII character are comments (default `#`; `""`: none).
    #[serde(default)]
    pub comment: Option<String>,
    pub time: TimeColumn,
    #[serde(default)]
    pub maneuvers: Option<ManeuverColumn>,
    pub signals: BTreeMap<String, CsvSignal>,
    /// The vehicle's actuator limits (max_rpm, min_rpm, fin_limit_deg, fin_rate_deg_s), written
    /// into the log's `limits` metadata.
    #[serde(default)]
    pub limits: Option<crate::base::LimitsTable>,
}

/// The units a signal may be given in.
fn units_of(signal: &str) -> &'static [&'static str] {
    match signal {
        "n1_cmd" | "n2_cmd" | "n1" | "n2" => &["rpm", "rps"],
        "rudder_cmd" | "elevator_cmd" | "rudder" | "elevator" | "phi" | "theta" | "psi" => {
            &["rad", "deg"]
        }
        "u" | "v" | "w" => &["m/s"],
        "p" | "q" | "r" => &["rad/s", "deg/s"],
        _ => &["m"],
    }
}

/// A one-character option (`delimiter`, `comment`) as its byte: `default` when not given,
/// `None` when given empty.
pub(super) fn one_ascii(
    origin: &str,
    key: &str,
    s: &Option<String>,
    default: u8,
) -> Result<Option<u8>, LogError> {
    match s.as_deref() {
        None => Ok(Some(default)),
        Some("") => Ok(None),
        Some(c) if c.len() == 1 && c.is_ascii() => Ok(Some(c.as_bytes()[0])),
        Some(c) => Err(LogError::Other(format!(
            "{origin}: `{key}` must be one ASCII character, not `{c}`"
        ))),
    }
}

/// The name of a frame convention as a map writes it.
pub(super) fn frame_name(f: Frame) -> &'static str {
    match f {
        Frame::NedFrd => "NED/FRD",
        Frame::EnuFlu => "ENU/FLU",
        Frame::Depth => "depth",
    }
}

impl CsvMap {
    pub fn from_toml(text: &str, origin: &str) -> Result<CsvMap, LogError> {
        let map: CsvMap = toml::from_str(text)
            .map_err(|e| LogError::Other(format!("{origin}: {}", e.to_string().trim_end())))?;
        map.check_tables(origin)?;
        for (name, s) in &map.signals {
            check_signal(origin, name, s)?;
        }
        Ok(map)
    }

    pub fn load(path: &Path) -> Result<CsvMap, LogError> {
        let text = std::fs::read_to_string(path).map_err(|e| LogError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        CsvMap::from_toml(&text, &path.display().to_string())
    }

    /// The frame convention, `[time]`, the one-character options and that `[signals]` is not
    /// empty.
    fn check_tables(&self, origin: &str) -> Result<(), LogError> {
        if self.frame_convention == Frame::Depth {
            return Err(LogError::Other(format!(
                "{origin}: frame_convention must be \"NED/FRD\" or \"ENU/FLU\" (\"depth\" is only for the z signal)"
            )));
        }
        if self.time.column.trim().is_empty() {
            return Err(LogError::Other(format!("{origin}: [time] column is empty")));
        }
        if self.time.reference == TimeReference::Absolute && self.time.start_ns.is_some() {
            return Err(LogError::Other(format!(
                "{origin}: [time] start_ns is only for reference = \"relative\""
            )));
        }
        if let Some(m) = &self.maneuvers {
            if m.kinds.keys().any(|k| k.trim().is_empty()) {
                return Err(LogError::Other(format!(
                    "{origin}: [maneuvers] kinds: a maneuver name is empty"
                )));
            }
        }
        one_ascii(origin, "delimiter", &self.delimiter, b',')?;
        one_ascii(origin, "comment", &self.comment, b'#')?;
        if self.signals.is_empty() {
            return Err(LogError::Other(format!(
                "{origin}: [signals] is empty: map at least one of {}",
                SIGNAL_NAMES.join(", ")
            )));
        }
        Ok(())
    }
}

/// One `[signals]` entry: a signal of the method, in a unit it can have, with a frame, scale
/// and column that make sense.
fn check_signal(origin: &str, name: &str, s: &CsvSignal) -> Result<(), LogError> {
    if !SIGNAL_NAMES.contains(&name) {
        return Err(LogError::Other(format!(
            "{origin}: unknown signal `{name}` (the method's signals are {})",
            SIGNAL_NAMES.join(", ")
        )));
    }
    let units = units_of(name);
    if !units.contains(&s.unit.as_str()) {
        return Err(LogError::Other(format!(
            "{origin}: signal `{name}`: unit `{}` is not one of {}",
            s.unit,
            units.join(", ")
        )));
    }
    if s.frame == Some(Frame::Depth) && name != "z" {
        return Err(LogError::Other(format!(
            "{origin}: signal `{name}`: frame \"depth\" is only for z"
        )));
    }
    if s.scale.is_some_and(|k| !k.is_finite()) {
        return Err(LogError::Other(format!(
            "{origin}: signal `{name}`: scale must be finite"
        )));
    }
    if s.column.trim().is_empty() {
        return Err(LogError::Other(format!(
            "{origin}: signal `{name}`: column is empty"
        )));
    }
    Ok(())
}
