//! The safeguards 1–4 of a redesign (module doc of `adaptive`): the checks before it, the
//! projection of the estimate into its bounds, the rate limit along the line to the new design,
//! and the margins the rate-limited set must keep.

use super::estimator::LoopAdapter;
use super::model::{changed, project, with_plant, Adapted, Changed, OperatingMap, Projected};
use super::Adapter;
use crate::base::Loop;
use crate::control::laws::Law;
use crate::control::{GainSet, PidGains};
use crate::sim::Decision;
use crate::tune::margins::Margins;
use crate::tune::plants::Plants;
use crate::tune::{design_at, loop_margins};

/// How much worse than the flown set's margins an excused set may be: gain margin, dB, and
/// phase margin, deg (the resolution of the margins on an estimated plant).
const EXCUSE_TOLERANCE: (f64, f64) = (0.5, 1.0);

/// The margins no excused set of a loop may go below: the flown set's when the excuse first
/// fired, less [`EXCUSE_TOLERANCE`]. Kept while the loop stays below the spec's margins, lifted
/// when a set that meets them is applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MarginFloor {
    pub gain_margin_db: f64,
    pub phase_margin_deg: f64,
}

/// The margin excuse for a set with margins `m` when the flown set's, `flown`, are already
/// below the spec's: it goes when it is at most [`EXCUSE_TOLERANCE`] worse than `flown` and not
/// below the loop's `floor` (the first excuse sets it from `flown`). Returns the floor to keep
/// when the set is excused, None when it is not. Without the floor each excuse could take the
/// margins another tolerance down, period after period.
pub(super) fn excuse(
    floor: Option<MarginFloor>,
    flown: &Margins,
    m: &Margins,
) -> Option<MarginFloor> {
    let (dgm, dpm) = EXCUSE_TOLERANCE;
    let floor = floor.unwrap_or(MarginFloor {
        gain_margin_db: flown.gain_margin_db - dgm,
        phase_margin_deg: flown.phase_margin_deg - dpm,
    });
    let kept = m.gain_margin_db >= (flown.gain_margin_db - dgm).max(floor.gain_margin_db)
        && m.phase_margin_deg >= (flown.phase_margin_deg - dpm).max(floor.phase_margin_deg);
    kept.then_some(floor)
}

/// A redesign that passed the safeguards: the gain set, and each checked loop's margin floor
/// once it flies (None: its margins meet the spec, the floor is lifted).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Candidate {
    pub set: GainSet,
    pub floors: Vec<(Loop, Option<MarginFloor>)>,
}

/// Gains after the rate limit, and whether it acted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RateLimited {
    pub gains: PidGains,
    pub limited: bool,
}

impl Adapter {
    /// The safeguards 1–4: the new gain set, or why there is none.
    pub(super) fn candidate(&self, i: usize, d: &mut Decision) -> Result<Candidate, String> {
        let l = &self.loops[i];
        let key = l.lp.key();
        self.may_redesign(l, d.relative_std_err)?;
        let DesignPlant {
            projected,
            map,
            at_u0,
            change,
        } = self.design_plant(l)?;
        d.parameters = [projected.values.as_slice(), &[l.operating.mean()], &at_u0].concat();
        let plants = with_plant(&self.tuned.plants, l.lp, &change.values);
        let designed = design_at(&plants, &self.tuned.spec, &self.current, key, l.omega)
            .map_err(|e| format!("the redesign failed: {e}"))?;
        let limited = rate_limited(
            self.current.loop_gains(key),
            designed.loop_gains(key),
            self.cfg.max_gain_change,
        );
        let mut set = self.current.clone();
        *set.loop_gains_mut(key) = limited.gains;
        let kept = self.margins_kept(l.lp, &plants, &designed, &set, d)?;
        let mut notes = vec![
            format!(
                "redesigned at ω = {:.3} rad/s (the offline design's)",
                l.omega
            ),
            map.note(l.lp),
        ];
        notes.extend(self.unchanged(&change));
        notes.extend(kept.iter().filter_map(|k| k.note.clone()));
        notes.extend(self.adjustments(&projected, limited.limited));
        d.reason = notes.join("; ");
        let floors = kept.iter().map(|k| (k.lp, k.floor)).collect();
        Ok(Candidate { set, floors })
    }

    /// What must hold before a redesign: the adapter runs, the loop flies the PID law, its
    /// signals were measured, and (safeguard 1, persistent excitation) the estimate is known
    /// to `max_relative_std_err`.
    fn may_redesign(&self, l: &LoopAdapter, relative_std_err: f64) -> Result<(), String> {
        if let Some(why) = &self.disabled {
            return Err(why.clone());
        }
        let name = l.lp.name();
        if self.current.loop_gains(l.lp.key()).law != Law::Pid {
            return Err(format!(
                "{name} runs the feedback-linearised law: not adapted"
            ));
        }
        if let Some(why) = l.missing_signals() {
            return Err(why);
        }
        if !(relative_std_err <= self.cfg.max_relative_std_err) {
            return Err(format!(
                "no excitation: the estimate is known to ±{:.1} % (> {:.0} %; persistent-excitation test)",
                100.0 * relative_std_err,
                100.0 * self.cfg.max_relative_std_err
            ));
        }
        Ok(())
    }

    /// Safeguard 2 and the plant the redesign is on: the estimate's stable continuous
    /// counterpart at the operating speed flown, projected into ±`bound_fraction` of the
    /// offline plant's prediction there (signs fixed), moved to the design point u0 by the
    /// offline nonlinear model (docs/method.md §6.1; unmapped where there is none), and put to
    /// the test for a change.
    fn design_plant(&self, l: &LoopAdapter) -> Result<DesignPlant, String> {
        let raw = l.continuous_estimate().ok_or_else(|| {
            format!(
                "the {} estimate has no stable continuous counterpart",
                l.lp.name()
            )
        })?;
        let map = OperatingMap::of(
            &self.tuned.plants.nonlinear,
            l.lp,
            l.operating.mean(),
            l.u0,
            &l.nominal,
        );
        let centre = map.to_operating(&l.nominal);
        let names = l.lp.parameter_names();
        let projected = project(&raw, &centre, self.cfg.bound_fraction, &names);
        let at_u0 = map.to_design(&projected.values);
        let change = changed(
            &at_u0,
            &l.nominal,
            &l.relative_std_errs(),
            self.cfg.min_change_sigma,
            &names,
        );
        Ok(DesignPlant {
            projected,
            map,
            at_u0,
            change,
        })
    }

    /// Safeguard 4: the rate-limited `set` keeps the spec's margins on the estimated `plants`,
    /// in the loop and, for pitch, the depth loop over it (the loop's margins go into `d`);
    /// how each checked loop kept them, or why the set is refused.
    fn margins_kept(
        &self,
        lp: Adapted,
        plants: &Plants,
        designed: &GainSet,
        set: &GainSet,
        d: &mut Decision,
    ) -> Result<Vec<Kept>, String> {
        let checked: &[Loop] = match lp {
            Adapted::Speed => &[Loop::Speed],
            Adapted::Pitch => &[Loop::Pitch, Loop::Depth],
            Adapted::Heading => &[Loop::Heading],
        };
        let mut kept = vec![];
        for &c in checked {
            let m = margins(plants, c, set)?;
            if c == lp.as_loop() {
                d.gain_margin_db = m.gain_margin_db;
                d.phase_margin_deg = m.phase_margin_deg;
            }
            kept.push(self.margins_excused(c, lp, plants, designed, &m)?);
        }
        Ok(kept)
    }

    /// One checked loop `c` whose margins under the new set are `m`: kept when they meet the
    /// spec, excused (with a note and the loop's floor) when they do not, else why the set is
    /// refused.
    fn margins_excused(
        &self,
        c: Loop,
        lp: Adapted,
        plants: &Plants,
        designed: &GainSet,
        m: &Margins,
    ) -> Result<Kept, String> {
        if self.meets_spec(m) {
            return Ok(Kept {
                lp: c,
                note: None,
                floor: None,
            });
        }
        // When the flown gains are already below the spec's margins on this plant, a set
        // that does not make them worse (nor goes below the loop's floor) may go: for the
        // depth loop (not adapted) under a pitch update, and for the loop itself when its
        // rate-limited step heads for a design that meets them (the vehicle changed; the full
        // step would be too large).
        let may_excuse =
            c != lp.as_loop() || margins(plants, c, designed).is_ok_and(|d| self.meets_spec(&d));
        let flown = may_excuse
            .then(|| margins(plants, c, &self.current).ok())
            .flatten();
        let floor = self.floors.get(&c).copied();
        if let Some(f) = flown.filter(|f| !self.meets_spec(f)) {
            if let Some(kept) = excuse(floor, &f, m) {
                return Ok(Kept {
                    lp: c,
                    note: Some(format!(
                        "the {c} loop was already below the margins (PM {:.0}°), not made worse (PM {:.0}°, floor {:.0}°)",
                        f.phase_margin_deg, m.phase_margin_deg, kept.phase_margin_deg
                    )),
                    floor: Some(kept),
                });
            }
        }
        let a = &self.tuned.spec.auto;
        let below_floor = floor
            .map(|f| {
                format!(
                    "; below the floor of its excused sets, {:.1} dB, {:.0}°",
                    f.gain_margin_db, f.phase_margin_deg
                )
            })
            .unwrap_or_default();
        Err(format!(
            "margins: the {c} loop would have GM {:.1} dB, PM {:.0}° (< {:.1} dB, {:.0}°{below_floor})",
            m.gain_margin_db, m.phase_margin_deg, a.min_gain_margin_db, a.min_phase_margin_deg
        ))
    }

    /// Whether margins `m` meet the spec's (gain and phase).
    fn meets_spec(&self, m: &Margins) -> bool {
        let a = &self.tuned.spec.auto;
        m.gain_margin_db >= a.min_gain_margin_db && m.phase_margin_deg >= a.min_phase_margin_deg
    }

    /// The note of the parameters kept at the offline plant's by the test for a change.
    fn unchanged(&self, change: &Changed) -> Option<String> {
        (!change.kept.is_empty()).then(|| {
            format!(
                "no change in {} (within {:.1} standard errors of the offline plant): kept",
                change.kept.join(", "),
                self.cfg.min_change_sigma
            )
        })
    }

    /// The notes of what the safeguards 2 and 3 changed: the parameters projected, the rate
    /// limit acting.
    fn adjustments(&self, projected: &Projected, limited: bool) -> Vec<String> {
        let mut notes = vec![];
        if !projected.moved.is_empty() {
            notes.push(format!(
                "projected into ±{:.0} %: {}",
                100.0 * self.cfg.bound_fraction,
                projected.moved.join(", ")
            ));
        }
        if limited {
            notes.push(format!(
                "rate-limited to {:.0} %",
                100.0 * self.cfg.max_gain_change
            ));
        }
        notes
    }
}

/// The plant a redesign is on: the estimate at the operating point projected into its bounds,
/// the map to the design point, the estimate moved there, and the plant after the test for a
/// change (the parameters in the order of [`Adapted::parameter_names`]).
#[derive(Debug, Clone, PartialEq)]
struct DesignPlant {
    projected: Projected,
    map: OperatingMap,
    at_u0: Vec<f64>,
    change: Changed,
}

/// How one checked loop kept its margins: the note when it was excused, and its floor then
/// (None: the margins meet the spec).
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Kept {
    pub lp: Loop,
    pub note: Option<String>,
    pub floor: Option<MarginFloor>,
}

/// A loop's margins under `gains` on `plants` (`tune::loop_margins`).
fn margins(plants: &Plants, c: Loop, gains: &GainSet) -> Result<Margins, String> {
    loop_margins(plants, c, gains)
}

/// Safeguard 3: moves K_p, K_i, K_d from `cur` along the straight line towards `target`, as far
/// as the first of them may go: each by at most `frac` (< 1) of its current value (a gain at 0
/// stays at 0; no sign change). Moving along the line keeps the gains' proportions between two
/// designs; clamping each gain alone would fly sets neither design is (and whose margins
/// neither has). The setpoint weight b moves towards the target's by at most `frac` ×
/// max(|b|, 1): a weight, 1 for the plain PID, that the designs put anywhere around [−0.1, 1],
/// through 0, and that changes the reference's path, not the margins. Returns the limited gains
/// and whether the limit acted.
pub(super) fn rate_limited(cur: &PidGains, target: &PidGains, frac: f64) -> RateLimited {
    let pairs = [
        (cur.kp, target.kp),
        (cur.ki, target.ki),
        (cur.kd, target.kd),
    ];
    let s = pairs
        .iter()
        .filter(|(c, t)| *c != 0.0 && t != c)
        .map(|(c, t)| frac * c.abs() / (t - c).abs())
        .fold(1.0f64, f64::min);
    let step = |c: f64, t: f64| if c == 0.0 { 0.0 } else { c + s * (t - c) };
    let b = cur.setpoint_weight;
    let room = frac * b.abs().max(1.0);
    let g = PidGains {
        kp: step(cur.kp, target.kp),
        ki: step(cur.ki, target.ki),
        kd: step(cur.kd, target.kd),
        setpoint_weight: b + (target.setpoint_weight - b).clamp(-room, room),
        ..*cur
    };
    let limited = g.kp != target.kp
        || g.ki != target.ki
        || g.kd != target.kd
        || g.setpoint_weight != target.setpoint_weight;
    RateLimited { gains: g, limited }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_limit_bounds_each_gain_and_keeps_zero_and_sign() {
        let cur = PidGains {
            kp: -2.0,
            ki: -0.4,
            kd: 0.0,
            ..GainSet::nominal().pitch
        };
        let target = PidGains {
            kp: -4.0,
            ki: 0.1,
            kd: -1.0,
            ..cur
        };
        // Along the line to the target, as far as ki may go (0.08 of 0.5: s = 0.16): kp moves
        // 0.32 of its 2 (16 %), ki 0.08 of its 0.4 (20 %), kd stays 0.
        let RateLimited { gains: g, limited } = rate_limited(&cur, &target, 0.2);
        assert!(limited);
        assert!((g.kp + 2.32).abs() < 1e-12, "{g:?}");
        assert!((g.ki + 0.32).abs() < 1e-12, "{g:?}");
        assert_eq!(g.kd, 0.0);
    }

    #[test]
    fn the_setpoint_weight_moves_by_at_most_the_rate_limit() {
        let cur = PidGains {
            setpoint_weight: 1.0,
            ..GainSet::nominal().speed
        };
        // The gains may go all the way; the weight, from 1 towards −0.07, only 0.2.
        let target = PidGains {
            kp: 1.1 * cur.kp,
            setpoint_weight: -0.07,
            ..cur
        };
        let RateLimited { gains: g, limited } = rate_limited(&cur, &target, 0.2);
        assert!(limited);
        assert_eq!(g.kp, target.kp);
        assert!((g.setpoint_weight - 0.8).abs() < 1e-12, "{g:?}");
        // Small weights move by 0.2 (of 1): through 0 in a few updates.
        let mut b = 0.1;
        for want in [-0.07, -0.07] {
            let from = PidGains {
                setpoint_weight: b,
                ..cur
            };
            b = rate_limited(
                &from,
                &PidGains {
                    setpoint_weight: want,
                    ..cur
                },
                0.2,
            )
            .gains
            .setpoint_weight;
        }
        assert_eq!(b, -0.07);
    }

    fn m(gain_margin_db: f64, phase_margin_deg: f64) -> Margins {
        Margins {
            gain_margin_db,
            phase_margin_deg,
            delay_margin_s: f64::NAN,
            crossover_rad_s: f64::NAN,
        }
    }

    /// The excuse over several periods, as `decide` keeps the floor: each period's set is 0.4 dB
    /// and 0.8° worse than the flown one (within the tolerance of 0.5 dB, 1°). The first goes
    /// and sets the floor at the flown margins less the tolerance (4.5 dB, 39°); the next would
    /// take the phase margin to 38.4°, below it: refused, and every later one with it. Without
    /// the floor all six would go, down to 2.6 dB and 35.2°.
    #[test]
    fn the_margin_excuse_cannot_ratchet_the_margins_down() {
        let mut flown = m(5.0, 40.0);
        let mut floor = None;
        let mut applied = 0;
        for _ in 0..6 {
            let next = m(flown.gain_margin_db - 0.4, flown.phase_margin_deg - 0.8);
            if let Some(f) = excuse(floor, &flown, &next) {
                floor = Some(f);
                flown = next;
                applied += 1;
            }
            assert!(flown.gain_margin_db >= 4.5 - 1e-12, "{flown:?}");
            assert!(flown.phase_margin_deg >= 39.0 - 1e-12, "{flown:?}");
        }
        assert_eq!(applied, 1);
        assert_eq!(
            floor,
            Some(MarginFloor {
                gain_margin_db: 4.5,
                phase_margin_deg: 39.0
            })
        );
        // A set that improves on the flown one goes, down to the floor and not below it.
        let f = floor.unwrap();
        assert_eq!(excuse(floor, &m(4.4, 38.5), &m(4.5, 39.0)), Some(f));
        assert_eq!(excuse(floor, &m(4.4, 38.5), &m(4.5, 38.9)), None);
        // Without a floor yet, the first excuse is the tolerance below the flown margins.
        assert!(excuse(None, &m(5.0, 40.0), &m(4.5, 39.0)).is_some());
        assert!(excuse(None, &m(5.0, 40.0), &m(4.4, 39.0)).is_none());
    }
}
