//! Evaluation case 5 (docs/method.md §6, §8): the vehicle changes during the mission. The scenario
//! flies the one-hour transect with the dither on, adaptively, from the gains fitted offline
//! before the change; then, on the vehicle after the change, three gain sets fly the reference
//! steps: the fixed nominal gains, the offline gains from before the change, and the adaptive
//! gains as they stood a stated time after the change. Each is scored against the offline
//! design's reference response (the response the design promises, which the adapter redesigns
//! for at the same ω). The verdicts compare the adaptive gains with the offline ones (the
//! nominal ones are far from the design's response even on an unchanged vehicle, so beating
//! them says nothing of the adapter): near them in every loop, closer where the change acts
//! (after applied updates), and not drifting where it does not.

use std::fmt;
use std::path::Path;
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use serde::{Serialize, Serializer};

use super::laws::Finding;
use crate::base::format::{num as f, MarkdownTable};
use crate::base::Loop;
use crate::control::{GainSet, PidGains};
use crate::pipeline::FitRun;
use crate::record::{record, RecordOptions};
use crate::scenario::Scenario;
use crate::sim::steps::{run_step, TruthPlant};
use crate::sim::tuner::Outcome;
use crate::vehicle::Vehicle;

/// How long after the change the adaptive gains are taken, s.
pub const AFTER_CHANGE_S: f64 = 1200.0;

/// The gains that fly the steps on the vehicle after the change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Strategy {
    /// The nominal gain set, fixed.
    FixedNominal,
    /// The gains fitted offline before the change.
    OfflineBefore,
    /// The adaptive gains as they stood [`AFTER_CHANGE_S`] after the change.
    Adaptive,
}

impl Strategy {
    pub fn as_str(&self) -> &'static str {
        match self {
            Strategy::FixedNominal => "fixed nominal",
            Strategy::OfflineBefore => "offline, before the change",
            Strategy::Adaptive => "adaptive",
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for Strategy {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

/// How much worse than the offline gains the adaptive ones may be in any loop: 10 % of the
/// offline nISE, or 0.0005 nISE, whichever is larger (the adapter redesigns for the same
/// reference, from a noisier estimate).
pub const WORSE_SHARE: f64 = 0.10;
pub const WORSE_NISE: f64 = 0.0005;

/// A loop the change does not touch shows no gain drift: each of its gains (kp, ki, kd and
/// the setpoint weight) within this share of the offline one (the transect without the
/// change and without dither holds them within 5 % over an hour).
pub const DRIFT_SHARE: f64 = 0.05;

/// One step of one strategy on the vehicle after the change.
#[derive(Debug, Clone, Serialize)]
pub struct Case5Row {
    pub scenario: String,
    pub change: String,
    pub lp: Loop,
    pub strategy: Strategy,
    pub nise: f64,
    pub overshoot_pct: f64,
    pub rise_s: f64,
    pub settling_s: f64,
    /// Whether the change acts on the loop (declared by the case, [`crate::evaluate::CASE5`]).
    pub changed: bool,
    /// Adaptive rows: the updates applied to the loop's gains between the change and the time
    /// the gains were taken (0 for the other strategies).
    pub updates_applied: usize,
    /// Adaptive rows: the largest relative change of the loop's gains from the offline ones,
    /// % (0 for the other strategies).
    pub gain_drift_pct: f64,
}

/// The mid-mission changes: scenario, the loops the change acts on, and the fit of the vehicle
/// before the change.
pub struct Case5<'a> {
    pub scenario: &'a str,
    pub acts_on: &'a [Loop],
    pub before: &'a FitRun,
    /// The folder `before` was fitted into (its models.json and gains.toml).
    pub before_dir: &'a Path,
}

/// What the adaptive mission gave: the gains flown at the time they are taken, and the
/// updates applied per adapted loop after the change.
struct Adapted {
    gains: GainSet,
    applied: Vec<(Loop, usize)>,
}

impl Adapted {
    fn applied_to(&self, lp: Loop) -> usize {
        let adapted = adapted_loop(lp);
        self.applied
            .iter()
            .filter(|(l, _)| *l == adapted)
            .map(|(_, n)| n)
            .sum()
    }
}

/// The loop whose gains the adapter changes for a step of loop `lp`: the depth step's are
/// its inner pitch loop's.
fn adapted_loop(lp: Loop) -> Loop {
    match lp {
        Loop::Depth | Loop::Pitch => Loop::Pitch,
        other => other,
    }
}

/// The gains a step of loop `lp` flies (the depth cascade: both of its loops).
fn loop_gains(g: &GainSet, lp: Loop) -> Vec<PidGains> {
    match lp {
        Loop::Speed => vec![g.speed],
        Loop::Depth => vec![g.depth, g.pitch],
        Loop::Pitch => vec![g.pitch],
        Loop::Heading => vec![g.heading],
    }
}

/// The largest relative change of the gains of loop `lp` from `offline` to `adaptive`
/// (|a − o|/|o| per gain; a gain that leaves 0 counts as infinite), %.
fn gain_drift_pct(offline: &GainSet, adaptive: &GainSet, lp: Loop) -> f64 {
    let rel = |o: f64, a: f64| {
        if o == a {
            0.0
        } else if o == 0.0 {
            f64::INFINITY
        } else {
            (a - o).abs() / o.abs()
        }
    };
    loop_gains(offline, lp)
        .iter()
        .zip(loop_gains(adaptive, lp))
        .flat_map(|(o, a)| {
            [
                rel(o.kp, a.kp),
                rel(o.ki, a.ki),
                rel(o.kd, a.kd),
                rel(o.setpoint_weight, a.setpoint_weight),
            ]
        })
        .fold(0.0, f64::max)
        * 100.0
}

/// Runs one mid-mission change: the adaptive mission, then the steps after the change, then
/// the verdicts against the offline gains.
pub fn run_case5(
    c: &Case5,
    dir: &Path,
    seed: u64,
    rows: &mut Vec<Case5Row>,
    findings: &mut Vec<Finding>,
) -> anyhow::Result<()> {
    let (scenario, params) = Scenario::resolve(c.scenario)?;
    let (at_s, after, what) = scenario
        .changes_over(&params)?
        .into_iter()
        .next_back()
        .with_context(|| format!("{}: no mid-mission change", c.scenario))?;
    let adapted = adaptive_gains(c, dir, seed, at_s)?;
    let change = format!("{what} at {at_s:.0} s");
    let mine = steps_after(c, &Vehicle::new(after), &adapted, &change);
    findings.extend(verdicts(c, &what, &mine));
    rows.extend(mine);
    Ok(())
}

/// The reference steps of each loop the offline fit designed, flown by the three strategies
/// on the vehicle after the change.
fn steps_after(c: &Case5, vehicle: &Vehicle, adapted: &Adapted, change: &str) -> Vec<Case5Row> {
    let offline = &c.before.tuned.gains;
    let strategies = [
        (Strategy::FixedNominal, GainSet::nominal()),
        (Strategy::OfflineBefore, offline.clone()),
        (Strategy::Adaptive, adapted.gains.clone()),
    ];
    let lim = c.before.tuned.step_limits();
    let mut rows = Vec::new();
    for lp in Loop::ALL {
        let Some(l) = c.before.tuned.get(lp).filter(|l| l.refused.is_none()) else {
            continue;
        };
        let (Some(test), Some(reference)) = (l.step, l.reference.as_ref()) else {
            continue;
        };
        for (strategy, g) in &strategies {
            let mut plant = TruthPlant::trimmed(vehicle.clone(), test.start_speed(), 20.0);
            let r = run_step(&mut plant, g, &test, &lim);
            let m = r.metrics();
            let adaptive = *strategy == Strategy::Adaptive;
            rows.push(Case5Row {
                scenario: c.scenario.into(),
                change: change.into(),
                lp,
                strategy: *strategy,
                nise: r.normalised_ise(reference),
                overshoot_pct: m.overshoot_pct,
                rise_s: m.rise_time_s,
                settling_s: m.settling_time_s,
                changed: c.acts_on.contains(&lp),
                updates_applied: if adaptive { adapted.applied_to(lp) } else { 0 },
                gain_drift_pct: if adaptive {
                    gain_drift_pct(offline, g, lp)
                } else {
                    0.0
                },
            });
        }
    }
    rows
}

/// The adaptive and offline rows of each loop of `rows`.
fn pairs(rows: &[Case5Row]) -> Vec<(&Case5Row, &Case5Row)> {
    let of = |lp: Loop, s: Strategy| rows.iter().find(|r| r.lp == lp && r.strategy == s);
    Loop::ALL
        .iter()
        .filter_map(|&lp| of(lp, Strategy::Adaptive).zip(of(lp, Strategy::OfflineBefore)))
        .collect()
}

/// Whether the adaptive row `a` is no more than [`WORSE_SHARE`] or [`WORSE_NISE`] worse than
/// the offline row `o`.
pub fn near_offline(a: f64, o: f64) -> bool {
    a <= o + (WORSE_SHARE * o).max(WORSE_NISE)
}

/// Case 5's verdicts against the offline gains from before the change: in every loop the
/// adaptive gains are near them ([`near_offline`]); in the loops the change acts on they are
/// closer, with at least one update applied after the change; in the others the gains did
/// not drift ([`DRIFT_SHARE`]).
fn verdicts(c: &Case5, what: &str, rows: &[Case5Row]) -> Vec<Finding> {
    let pairs = pairs(rows);
    let study = format!("case 5, {} ({what})", c.scenario);
    let figure = |(a, o): &(&Case5Row, &Case5Row)| {
        format!(
            "{}: nISE offline {:.4}, adaptive {:.4}, {} updates applied, gains {:.1} % from the offline ones",
            a.lp, o.nise, a.nise, a.updates_applied, a.gain_drift_pct
        )
    };
    let (changed, untouched): (Vec<_>, Vec<_>) = pairs.iter().partition(|(a, _)| a.changed);
    let names = |ps: &[&(&Case5Row, &Case5Row)]| {
        ps.iter()
            .map(|(a, _)| a.lp.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out = vec![Finding {
        study: study.clone(),
        claim: format!(
            "{:.0} s after the change the adaptive gains are within {:.0} % or {} nISE of the offline gains from before it in every loop",
            AFTER_CHANGE_S,
            WORSE_SHARE * 100.0,
            WORSE_NISE
        ),
        holds: !pairs.is_empty() && pairs.iter().all(|(a, o)| near_offline(a.nise, o.nise)),
        figures: pairs.iter().map(figure).collect::<Vec<_>>().join("; "),
    }];
    out.push(Finding {
        study: study.clone(),
        claim: format!(
            "in the loops the change acts on ({}) the adaptive gains are closer to the design's response than the offline ones, with at least one update applied after the change in each",
            names(&changed)
        ),
        holds: !changed.is_empty()
            && changed
                .iter()
                .all(|(a, o)| a.nise < o.nise && a.updates_applied >= 1),
        figures: changed.iter().map(|p| figure(p)).collect::<Vec<_>>().join("; "),
    });
    if !untouched.is_empty() {
        out.push(Finding {
            study,
            claim: format!(
                "in the loops the change does not touch ({}) the gains do not drift: each within {:.0} % of the offline one",
                names(&untouched),
                DRIFT_SHARE * 100.0
            ),
            holds: untouched
                .iter()
                .all(|(a, _)| a.gain_drift_pct <= DRIFT_SHARE * 100.0),
            figures: untouched.iter().map(|p| figure(p)).collect::<Vec<_>>().join("; "),
        });
    }
    out
}

/// Flies the transect adaptively (dither on) from the offline gains: the gains the adapter
/// flew [`AFTER_CHANGE_S`] after the change at `change_s`, and the updates it applied in
/// between. The adapter redesigns to the spec that designed the offline gains (evaluate's),
/// written beside the log as `<scenario>.spec.toml`.
fn adaptive_gains(c: &Case5, dir: &Path, seed: u64, change_s: f64) -> anyhow::Result<Adapted> {
    let spec = dir.join(format!("{}.spec.toml", c.scenario));
    let text = toml::to_string(&c.before.tuned.spec).context("writing the design spec")?;
    crate::base::write_atomic(&spec, text.as_bytes())?;
    let opts = RecordOptions {
        spec: Some(spec),
        output: dir.join(format!("{}.adaptive.mcap", c.scenario)),
        scenario: c.scenario.into(),
        plan: "transect".into(),
        seed,
        gains: Some(c.before_dir.join("gains.toml")),
        adaptive: Some(c.before_dir.join("models.json")),
        dither: true,
        force: true,
        ..RecordOptions::default()
    };
    let s = record(&opts, &AtomicBool::new(false), |_| {})
        .with_context(|| format!("flying {} adaptively", c.scenario))?;
    let taken_s = change_s + AFTER_CHANGE_S;
    let mut g = c.before.tuned.gains.clone();
    let mut applied: Vec<(Loop, usize)> = Vec::new();
    for d in s.run.decisions.iter().filter(|d| d.t_s <= taken_s + 1e-9) {
        match d.loop_name {
            Loop::Speed => g.speed = d.gains,
            Loop::Pitch => g.pitch = d.gains,
            Loop::Heading => g.heading = d.gains,
            Loop::Depth => {}
        }
        if d.outcome == Outcome::Applied && d.t_s >= change_s {
            match applied.iter_mut().find(|(l, _)| *l == d.loop_name) {
                Some((_, n)) => *n += 1,
                None => applied.push((d.loop_name, 1)),
            }
        }
    }
    Ok(Adapted { gains: g, applied })
}

/// The rows as Markdown.
pub fn table(rows: &[Case5Row]) -> String {
    let mut t = MarkdownTable::new([
        "scenario",
        "change",
        "loop",
        "strategy",
        "nISE",
        "overshoot %",
        "rise s",
        "settling s",
        "updates applied",
        "gains from offline %",
    ]);
    for r in rows {
        t.row([
            r.scenario.clone(),
            r.change.clone(),
            r.lp.to_string(),
            r.strategy.to_string(),
            f(r.nise, 4),
            f(r.overshoot_pct, 1),
            f(r.rise_s, 1),
            f(r.settling_s, 0),
            if r.strategy == Strategy::Adaptive {
                r.updates_applied.to_string()
            } else {
                "-".into()
            },
            if r.strategy == Strategy::Adaptive {
                f(r.gain_drift_pct, 1)
            } else {
                "-".into()
            },
        ]);
    }
    t.render()
}

/// Case 5's part of the results: the rows' table and the findings, each finding on its own
/// line after it; empty when case 5 did not run.
pub fn section(rows: &[Case5Row], findings: &[Finding]) -> String {
    if rows.is_empty() && findings.is_empty() {
        return String::new();
    }
    let mut t = table(rows);
    for x in findings {
        t.push_str(&format!(
            "\n- **{}** — {}: {} ({})",
            x.verdict(),
            x.study,
            x.claim,
            x.figures
        ));
    }
    t.push('\n');
    t
}

pub fn csv(rows: &[Case5Row]) -> anyhow::Result<Vec<u8>> {
    super::csv_of(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn near_offline_allows_ten_percent_or_half_a_thousandth() {
        // 10 % of a large nISE; 0.0005 where 10 % of it is less.
        assert!(near_offline(0.0219, 0.02) && !near_offline(0.0221, 0.02));
        assert!(near_offline(0.00079, 0.0003) && !near_offline(0.00081, 0.0003));
        assert!(near_offline(0.0, 0.02));
    }

    #[test]
    fn gain_drift_is_the_largest_relative_change_of_the_loops_gains() {
        let offline = GainSet::nominal();
        let mut g = offline.clone();
        assert_eq!(gain_drift_pct(&offline, &g, Loop::Speed), 0.0);
        g.speed.kp = offline.speed.kp * 1.1;
        g.speed.setpoint_weight = offline.speed.setpoint_weight * 0.97;
        let d = gain_drift_pct(&offline, &g, Loop::Speed);
        assert!((d - 10.0).abs() < 1e-9, "{d}");
        // The depth step flies both loops of the cascade: a change of the pitch loop counts.
        g.pitch.kd = offline.pitch.kd * 1.25;
        let d = gain_drift_pct(&offline, &g, Loop::Depth);
        assert!((d - 25.0).abs() < 1e-9, "{d}");
        assert_eq!(gain_drift_pct(&offline, &g, Loop::Heading), 0.0);
        // A gain that leaves zero has drifted without bound.
        let mut z = offline.clone();
        z.heading.ki = 0.0;
        let mut h = z.clone();
        h.heading.ki = 1e-3;
        assert_eq!(gain_drift_pct(&z, &h, Loop::Heading), f64::INFINITY);
    }
}
