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

/// Detection from the data alone, by three rules (docs/guide/vehicle-logs.md, "Maneuvers
/// without annotations"): zig-zags ([`zigzags`]), excitation signals (in 10 s windows, which
/// input jumps like a random telegraph signal while the others are held; consecutive windows of
/// one kind merge into a maneuver, trimmed to its first and last excitation step; a window
/// maneuver overlapping a zig-zag gives way to it) and steps ([`steps`], where neither found
/// a maneuver). The maneuvers in time order.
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
    let zz = zigzags(ds, &inputs);
    let windows = excitation_windows(ds, &inputs);
    let overlaps = |a: &Found, b: &Found| a.1 < b.2 && b.1 < a.2;
    let mut found: Vec<Found> = zz.clone();
    found.extend(
        windows
            .into_iter()
            .filter(|w| !zz.iter().any(|z| overlaps(w, z))),
    );
    let taken = found.clone();
    found.extend(
        steps(ds, &inputs)
            .into_iter()
            .filter(|s| !taken.iter().any(|f| overlaps(s, f))),
    );
    found.sort_by(|a, b| a.1.total_cmp(&b.1));
    let mut out = Vec::new();
    for (kind, t0, t1, name) in found {
        push_split(ds, &mut out, kind, &name, t0, t1, "detected");
    }
    Ok(out)
}

/// A maneuver found by a rule: its kind, start and end (s) and name.
type Found = (ManeuverKind, f64, f64, String);

/// The excitation-signal rule: windows labelled by their most excited input, merged into runs
/// and trimmed to their first and last step (maneuvers of at least `MIN_SEGMENT_S`).
fn excitation_windows(ds: &Dataset, inputs: &[Watched]) -> Vec<Found> {
    let w = ((WINDOW_S * ds.rate_hz) as usize).max(2);
    let labels = label_windows(inputs, ds.len / w, w);
    let mut out: Vec<Found> = Vec::new();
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
            .map(|p: &Found| ds.index(p.2) + 1 + w)
            .unwrap_or(0);
        let input = inputs.iter().find(|v| v.kind == kind);
        let (a, b) = trimmed_to_steps(ds, input, &labels, prev_end, (s, e), w);
        let (t0, t1) = (ds.t(a), ds.t(b));
        if t1 - t0 >= MIN_SEGMENT_S {
            out.push((kind, t0, t1, format!("{} (detected)", kind.as_str())));
        }
    }
    out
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

/// The samples where a command jumps: it changes by more than its jump threshold from the
/// sample before.
fn jumps(input: &Watched) -> Vec<usize> {
    let x = &input.x;
    (1..x.len())
        .filter(|&k| (x[k] - x[k - 1]).abs() > input.thresholds.jump)
        .collect()
}

/// A zig-zag's rudder holds each side at most this long (a longer hold ends it), s.
const ZIGZAG_MAX_HOLD_S: f64 = 60.0;
/// A zig-zag switches the rudder at least this many times between its two sides.
const ZIGZAG_MIN_SWITCHES: usize = 3;
/// Its sides are one angle: each within this fraction of their median |δr|.
const ZIGZAG_AMPLITUDE_SPREAD: f64 = 0.25;
/// Its switches come at one heading change: each |ψ − ψ0| at a switch within this factor of
/// their median.
const ZIGZAG_HEADING_FACTOR: f64 = 2.0;

/// The zig-zag rule: the rudder command steps from its held value to one side, then switches
/// between ±δ (the same |δ| within `ZIGZAG_AMPLITUDE_SPREAD`, alternating in sign, at least
/// `ZIGZAG_MIN_SWITCHES` times, no side held longer than `ZIGZAG_MAX_HOLD_S`) and, where the
/// heading is logged, each switch comes when the heading has moved from where it was at the
/// first step by about the same angle (within a factor `ZIGZAG_HEADING_FACTOR` of the median),
/// to alternating sides. A random telegraph signal's levels are not one angle, so it is not a
/// zig-zag. The maneuver runs from the first step to the rudder's return (or its last switch).
fn zigzags(ds: &Dataset, inputs: &[Watched]) -> Vec<Found> {
    let Some(rudder) = inputs.iter().find(|i| i.kind == ManeuverKind::Yaw) else {
        return Vec::new();
    };
    let max_hold = (ZIGZAG_MAX_HOLD_S * ds.rate_hz) as usize;
    let mut out = Vec::new();
    for run in runs_of_jumps(&jumps(rudder), max_hold) {
        if let Some((a, b)) = zigzag_in(ds, &rudder.x, &run) {
            out.push((
                ManeuverKind::Yaw,
                ds.t(a),
                ds.t(b),
                "zig-zag (detected)".to_string(),
            ));
        }
    }
    out
}

/// Jumps split where the command holds longer than `max_hold` samples.
fn runs_of_jumps(jumps: &[usize], max_hold: usize) -> Vec<Vec<usize>> {
    let mut runs: Vec<Vec<usize>> = Vec::new();
    for &k in jumps {
        match runs.last_mut() {
            Some(r) if k - r[r.len() - 1] <= max_hold => r.push(k),
            _ => runs.push(vec![k]),
        }
    }
    runs
}

/// The zig-zag in a run of rudder jumps, if it is one: its first and last sample.
fn zigzag_in(ds: &Dataset, x: &[f64], run: &[usize]) -> Option<(usize, usize)> {
    let held = x[run[0] - 1];
    // The sides: the levels between jumps, relative to the held value; the last jump is the
    // return unless the rudder stays on a side.
    let level = |k: usize| x[k] - held;
    let returns = level(run[run.len() - 1]).abs() < 0.5 * level(run[0]).abs();
    let sides: Vec<f64> = run[..run.len() - usize::from(returns)]
        .iter()
        .map(|&k| level(k))
        .collect();
    if sides.len() < ZIGZAG_MIN_SWITCHES + 1 {
        return None;
    }
    let alternating = sides.windows(2).all(|p| p[0] * p[1] < 0.0);
    let median = median(sides.iter().map(|v| v.abs()).collect())?;
    let one_angle = sides
        .iter()
        .all(|v| (v.abs() - median).abs() <= ZIGZAG_AMPLITUDE_SPREAD * median);
    if !(alternating && one_angle && at_one_heading_change(ds, &run[..sides.len()])) {
        return None;
    }
    Some((run[0], run[run.len() - 1]))
}

/// Whether the heading, from where it was at the first jump, has moved by about one angle to
/// alternating sides at each later jump (true where the heading is not logged).
fn at_one_heading_change(ds: &Dataset, run: &[usize]) -> bool {
    let Some(psi) = ds.get(Signal::Psi) else {
        return true;
    };
    let dev: Vec<f64> = run[1..].iter().map(|&k| psi[k] - psi[run[0]]).collect();
    if dev.iter().any(|d| !d.is_finite()) {
        return true;
    }
    let Some(m) = median(dev.iter().map(|d| d.abs()).collect()) else {
        return false;
    };
    m > 0.0
        && dev.windows(2).all(|p| p[0] * p[1] < 0.0)
        && dev
            .iter()
            .all(|d| d.abs() <= ZIGZAG_HEADING_FACTOR * m && d.abs() >= m / ZIGZAG_HEADING_FACTOR)
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// A step is held at least this long after it, s.
const STEP_HOLD_S: f64 = 20.0;
/// A step's maneuver starts this long before the step (or at the last jump before it, if
/// later) and lasts at most `STEP_MAX_S` after it, s.
const STEP_BEFORE_S: f64 = 10.0;
const STEP_MAX_S: f64 = 120.0;

/// The step rule: a command jumps by more than twice its jump threshold and then no command
/// jumps for at least `STEP_HOLD_S`. The maneuver (the kind of the input that stepped) runs
/// from `STEP_BEFORE_S` before the step, or the last jump of any command if later, to the next
/// jump of any command, the end of the data, or `STEP_MAX_S` after the step.
fn steps(ds: &Dataset, inputs: &[Watched]) -> Vec<Found> {
    let mut all: Vec<usize> = inputs.iter().flat_map(jumps).collect();
    all.sort_unstable();
    all.dedup();
    let hold = (STEP_HOLD_S * ds.rate_hz) as usize;
    let before = (STEP_BEFORE_S * ds.rate_hz) as usize;
    let most = (STEP_MAX_S * ds.rate_hz) as usize;
    let mut out = Vec::new();
    for input in inputs {
        for k in jumps(input) {
            if (input.x[k] - input.x[k - 1]).abs() <= 2.0 * input.thresholds.jump {
                continue;
            }
            let next = all.iter().find(|&&j| j > k).copied().unwrap_or(ds.len);
            let prev = all.iter().rev().find(|&&j| j < k).copied().unwrap_or(0);
            if next - k < hold {
                continue;
            }
            let a = k.saturating_sub(before).max(prev);
            let b = next.min(k + most).min(ds.len) - 1;
            // One step seen on two inputs (one propeller stepping moves both the mean and the
            // difference) is one maneuver: the first input's.
            if out.iter().any(|f: &Found| f.1 <= ds.t(k) && ds.t(k) <= f.2) {
                continue;
            }
            out.push((
                input.kind,
                ds.t(a),
                ds.t(b),
                format!("{} step (detected)", input.kind.as_str()),
            ));
        }
    }
    out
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
