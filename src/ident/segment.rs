//! Segmentation: cutting a dataset into maneuvers, from the log's annotations or, where it has
//! none, from the data alone (which input is excited, which are held).

use serde::{Deserialize, Serialize};

use super::dataset::{Annotation, Dataset, Signal};
use super::error::IdentError;
use crate::base::{propellers, ManeuverKind};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segment {
    pub index: usize,
    pub kind: ManeuverKind,
    pub name: String,
    /// Start and end, s from the dataset's t0.
    pub start_s: f64,
    pub end_s: f64,
    /// Mean surge speed, m/s.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub operating_speed_m_s: f64,
    /// Standard deviation of the excited input, in its unit (RPM, or deg for fins).
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub excitation_level: f64,
    pub excitation_unit: String,
    /// `annotation` or `detected`.
    pub source: String,
}

impl Segment {
    pub fn duration_s(&self) -> f64 {
        self.end_s - self.start_s
    }
}

/// The segments file: what `segment` writes and `--segments` reads back.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Segments {
    pub source: String,
    pub segments: Vec<Segment>,
}

/// The excited input of a kind, as a series over the dataset (RPM or rad).
fn excited_input(ds: &Dataset, kind: ManeuverKind) -> Option<Vec<f64>> {
    let g = |s| ds.get(s);
    match kind {
        ManeuverKind::Speed => {
            let a = g(Signal::N1Cmd)?;
            // A single-propeller vehicle has no n2: its one propeller command is the input.
            let b = g(Signal::N2Cmd);
            Some(
                (0..a.len())
                    .map(|k| propellers::mean(a[k], b.map(|b| b[k])))
                    .collect(),
            )
        }
        ManeuverKind::Differential => {
            let (a, b) = (g(Signal::N1Cmd)?, g(Signal::N2Cmd)?);
            Some(a.iter().zip(b).map(|(a, b)| 0.5 * (a - b)).collect())
        }
        ManeuverKind::Pitch => g(Signal::ElevatorCmd).map(|v| v.to_vec()),
        ManeuverKind::Yaw => g(Signal::RudderCmd).map(|v| v.to_vec()),
        ManeuverKind::Hold => None,
    }
}

fn mean_std(v: &[f64]) -> (f64, f64) {
    let f: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if f.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let m = f.iter().sum::<f64>() / f.len() as f64;
    let s = (f.iter().map(|x| (x - m).powi(2)).sum::<f64>() / f.len() as f64).sqrt();
    (m, s)
}

fn describe(ds: &Dataset, kind: ManeuverKind, start_s: f64, end_s: f64) -> (f64, f64, String) {
    let (a, b) = (ds.index(start_s), ds.index(end_s));
    let speed = ds
        .get(Signal::U)
        .map(|u| mean_std(&u[a..b.max(a)]).0)
        .unwrap_or(f64::NAN);
    let (level, unit) = match excited_input(ds, kind) {
        Some(x) => {
            let s = mean_std(&x[a..b.max(a)]).1;
            match kind {
                ManeuverKind::Pitch | ManeuverKind::Yaw => (s.to_degrees(), "deg"),
                _ => (s, "RPM"),
            }
        }
        None => (0.0, ""),
    };
    (speed, level, unit.to_string())
}

fn parse_kind(s: &str) -> Option<ManeuverKind> {
    match s {
        "hold" => Some(ManeuverKind::Hold),
        "speed" => Some(ManeuverKind::Speed),
        "pitch" => Some(ManeuverKind::Pitch),
        "yaw" => Some(ManeuverKind::Yaw),
        "differential" => Some(ManeuverKind::Differential),
        _ => None,
    }
}

/// Segments from the /lolo_id/maneuver annotations (start/end pairs), split where a signal has
/// a gap. Hold maneuvers are kept (they hold trim information) but estimate does not fit to them.
pub fn from_annotations(ds: &Dataset) -> Vec<Segment> {
    let mut out = Vec::new();
    let mut open: Option<&Annotation> = None;
    for a in &ds.annotations {
        match a.event {
            0 => open = Some(a),
            1 => {
                if let Some(s) = open.take() {
                    if s.index == a.index {
                        if let Some(kind) = parse_kind(&s.kind) {
                            push_split(ds, &mut out, kind, &s.name, s.t_s, a.t_s, "annotation");
                        }
                    }
                }
            }
            _ => {}
        }
    }
    // A maneuver whose end the log does not hold (a recording cut short) runs to the data's end.
    if let Some(s) = open {
        if let Some(kind) = parse_kind(&s.kind) {
            let end = ds.t(ds.len.saturating_sub(1));
            if end > s.t_s {
                push_split(
                    ds,
                    &mut out,
                    kind,
                    &format!("{} (cut short)", s.name),
                    s.t_s,
                    end,
                    "annotation",
                );
            }
        }
    }
    out
}

/// Signals a model needs: a gap in any of them splits a segment.
const CORE: [Signal; 6] = [
    Signal::N1Cmd,
    Signal::N2Cmd,
    Signal::RudderCmd,
    Signal::ElevatorCmd,
    Signal::U,
    Signal::Theta,
];

fn push_split(
    ds: &Dataset,
    out: &mut Vec<Segment>,
    kind: ManeuverKind,
    name: &str,
    t0: f64,
    t1: f64,
    source: &str,
) {
    let (a, b) = (ds.index(t0), ds.index(t1));
    let valid = |k: usize| {
        CORE.iter()
            .all(|s| ds.get(*s).is_none_or(|v| v[k].is_finite()))
    };
    let mut k = a;
    let mut part = 0;
    while k < b {
        while k < b && !valid(k) {
            k += 1;
        }
        let s = k;
        while k < b && valid(k) {
            k += 1;
        }
        if k > s + 1 {
            let (start_s, end_s) = (ds.t(s), ds.t(k - 1));
            let (speed, level, unit) = describe(ds, kind, start_s, end_s);
            let name = if part == 0 && s == a && k == b {
                name.to_string()
            } else {
                format!("{name} (part {})", part + 1)
            };
            part += 1;
            out.push(Segment {
                index: out.len(),
                kind,
                name,
                start_s,
                end_s,
                operating_speed_m_s: speed,
                excitation_level: level,
                excitation_unit: unit,
                source: source.to_string(),
            });
        }
    }
}

/// Thresholds of the detector: an input is excited in a window when it jumps by more than
/// `jump` at least `min_jumps` times, or varies by more than `std`.
#[derive(Debug, Clone, Copy)]
struct Excitation {
    jump: f64,
    std: f64,
}

const WINDOW_S: f64 = 10.0;
const MIN_SEGMENT_S: f64 = 20.0;

/// The detector's thresholds: the propellers' speed (RPM) and the fins' angle (rad).
fn thresholds() -> [(ManeuverKind, Excitation); 4] {
    let propellers = Excitation {
        jump: 40.0,
        std: 60.0,
    };
    let fins = Excitation {
        jump: 1.5f64.to_radians(),
        std: 3f64.to_radians(),
    };
    [
        (ManeuverKind::Speed, propellers),
        (ManeuverKind::Differential, propellers),
        (ManeuverKind::Pitch, fins),
        (ManeuverKind::Yaw, fins),
    ]
}

/// An input the detector watches: the kind of maneuver that excites it, its thresholds, and
/// its series over the dataset.
struct Watched {
    kind: ManeuverKind,
    thresholds: Excitation,
    x: Vec<f64>,
}

/// Merge runs of one label across up to this many unlabelled windows (an RTS may hold a level
/// for a long time).
const MAX_GAP: usize = 3;

/// Detection from the data alone: in 10 s windows, which input jumps like an excitation
/// signal (random telegraph steps) while the others are held; consecutive windows of one kind
/// merge into a maneuver, trimmed to its first and last excitation step.
pub fn detect(ds: &Dataset) -> Result<Vec<Segment>, IdentError> {
    let inputs: Vec<Watched> = thresholds()
        .iter()
        .filter_map(|(k, e)| {
            excited_input(ds, *k).map(|x| Watched {
                kind: *k,
                thresholds: *e,
                x,
            })
        })
        .collect();
    if inputs.is_empty() {
        return Err(IdentError::MissingSignal {
            signal: "n1_cmd/n2_cmd/rudder_cmd/elevator_cmd".into(),
            why: "no actuator command is in the log: nothing tells which maneuver was flown".into(),
        });
    }
    let w = ((WINDOW_S * ds.rate_hz) as usize).max(2);
    let labels = label_windows(&inputs, ds.len / w, w);
    let mut out = Vec::new();
    let mut i = 0;
    while i < labels.len() {
        let Some(kind) = labels[i] else {
            i += 1;
            continue;
        };
        let (s, e) = run_of(&labels, i, kind);
        i = e + 1;
        // The step that ends a maneuver (its input back to the held value) is not the next
        // one's first: steps within one window after the previous maneuver are transitions.
        let prev_end = out
            .last()
            .map(|p: &Segment| ds.index(p.end_s) + 1 + w)
            .unwrap_or(0);
        let input = inputs.iter().find(|v| v.kind == kind);
        let (a, b) = trimmed_to_steps(ds, input, &labels, prev_end, (s, e), w);
        let (t0, t1) = (ds.t(a), ds.t(b));
        if t1 - t0 >= MIN_SEGMENT_S {
            push_split(
                ds,
                &mut out,
                kind,
                &format!("{} (detected)", kind.as_str()),
                t0,
                t1,
                "detected",
            );
        }
    }
    Ok(out)
}

/// Label per window of `w` samples: the kind whose input is most excited relative to its
/// threshold, if any is.
fn label_windows(inputs: &[Watched], n_windows: usize, w: usize) -> Vec<Option<ManeuverKind>> {
    let mut labels: Vec<Option<ManeuverKind>> = Vec::with_capacity(n_windows);
    for i in 0..n_windows {
        let (a, b) = (i * w, (i + 1) * w);
        let mut best: Option<(f64, ManeuverKind)> = None;
        for input in inputs {
            let e = &input.thresholds;
            let seg = &input.x[a..b];
            let jumps = seg
                .windows(2)
                .filter(|p| (p[1] - p[0]).abs() > e.jump)
                .count();
            let (_, sd) = mean_std(seg);
            let score = (sd / e.std).max(if jumps >= 1 { jumps as f64 / 2.0 } else { 0.0 });
            if score >= 1.0 && best.is_none_or(|(s, _)| score > s) {
                best = Some((score, input.kind));
            }
        }
        labels.push(best.map(|b| b.1));
    }
    labels
}

/// The first and last window of the run of `kind` that starts at window `i`: it continues
/// across up to `MAX_GAP` unlabelled windows, and a window of another kind ends it.
fn run_of(labels: &[Option<ManeuverKind>], i: usize, kind: ManeuverKind) -> (usize, usize) {
    let s = i;
    let mut e = i;
    let mut j = i + 1;
    while j < labels.len() && j <= e + MAX_GAP + 1 {
        match labels[j] {
            Some(k) if k == kind => e = j,
            Some(_) => break,
            None => {}
        }
        j += 1;
    }
    (s, e)
}

/// The samples [a, b] of a run of windows `(s, e)`, trimmed to the first and last excitation
/// step of its input, looking up to `MAX_GAP` windows beyond its ends (the first step may sit
/// in a quiet window) but not before `prev_end`.
fn trimmed_to_steps(
    ds: &Dataset,
    input: Option<&Watched>,
    labels: &[Option<ManeuverKind>],
    prev_end: usize,
    (s, e): (usize, usize),
    w: usize,
) -> (usize, usize) {
    let lo = (s.saturating_sub(MAX_GAP) * w).max(prev_end).max(1);
    let hi = ((e + 1 + MAX_GAP) * w).min(ds.len);
    let (mut a, mut b) = (s * w, ((e + 1) * w).min(ds.len));
    if let Some(input) = input {
        let (x, kind) = (&input.x, input.kind);
        let steps: Vec<usize> = (lo..hi)
            .filter(|&k| (x[k] - x[k - 1]).abs() > input.thresholds.jump)
            .collect();
        // Steps beyond the run belong to it only if no other input is excited there.
        let quiet = |k: usize| {
            labels
                .get(k / w)
                .is_none_or(|l| l.is_none() || *l == Some(kind))
        };
        let inside: Vec<usize> = steps.into_iter().filter(|&k| quiet(k)).collect();
        if let (Some(&f), Some(&l)) = (inside.first(), inside.last()) {
            a = f;
            b = l;
        }
    }
    (a, b)
}

/// Annotations when the log has them, detection otherwise.
pub fn segment(ds: &Dataset) -> Result<Segments, IdentError> {
    let from_log = from_annotations(ds);
    let segments = if from_log.is_empty() {
        detect(ds)?
    } else {
        from_log
    };
    Ok(Segments {
        source: ds.source.clone(),
        segments,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 200 s dataset at 20 Hz with the given commands.
    fn dataset(signals: Vec<(Signal, Vec<f64>)>) -> Dataset {
        Dataset {
            source: "synthetic".into(),
            rate_hz: 20.0,
            t0_ns: 0,
            len: 4000,
            signals: signals.into_iter().collect(),
            annotations: vec![],
            metadata: Default::default(),
            issues: vec![],
            warnings: vec![],
        }
    }

    #[test]
    fn a_pitch_maneuver_is_detected_and_trimmed_to_its_first_and_last_step() {
        // The elevator steps between ±0.1 rad every 2 s from 51 s and is back at 0 at 129 s;
        // the propellers and the rudder are held throughout.
        let elevator: Vec<f64> = (0..4000)
            .map(|k| {
                let t = k as f64 / 20.0;
                if (51.0..129.0).contains(&t) {
                    if ((t - 51.0) / 2.0).floor() as i64 % 2 == 0 {
                        0.1
                    } else {
                        -0.1
                    }
                } else {
                    0.0
                }
            })
            .collect();
        let ds = dataset(vec![
            (Signal::N1Cmd, vec![1000.0; 4000]),
            (Signal::N2Cmd, vec![1000.0; 4000]),
            (Signal::RudderCmd, vec![0.0; 4000]),
            (Signal::ElevatorCmd, elevator),
        ]);
        let segs = detect(&ds).unwrap();
        assert_eq!(segs.len(), 1, "{segs:#?}");
        let s = &segs[0];
        assert_eq!(
            (s.kind, s.name.as_str()),
            (ManeuverKind::Pitch, "pitch (detected)")
        );
        assert_eq!((s.start_s, s.end_s), (51.0, 128.95));
        // σ of the elevator over the maneuver, in degrees: 0.1 rad to within 0.03 % (it holds
        // 20 levels of +0.1 and 19 of −0.1, so its mean is not quite 0): 0.01°.
        assert!((s.excitation_level - 0.1f64.to_degrees()).abs() < 0.01);
    }

    #[test]
    fn detection_without_a_command_says_what_is_missing() {
        let ds = dataset(vec![(Signal::U, vec![1.0; 4000])]);
        let Err(IdentError::MissingSignal { signal, .. }) = detect(&ds) else {
            panic!("no command, no maneuver");
        };
        assert_eq!(signal, "n1_cmd/n2_cmd/rudder_cmd/elevator_cmd");
    }
}
