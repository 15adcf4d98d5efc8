//! The laws beyond one PID per loop, designed from the identified models (docs/method.md §5.5–5.7):
//! the gain schedule over speed, the heading allocation between the rudders and the propeller
//! difference (θ3 and θ4 of the yaw model), and the feedback-linearising speed and pitch laws
//! (the surge and pitch models, with the loops' own ω, ζ, α). Each is written into the gain set
//! whenever the models allow it; the spec's `[laws]` chooses which of them the autopilot runs.

use serde::{Deserialize, Serialize};

use super::spec::Spec;
use super::{LoopDesign, Plants};
use crate::base::Loop;
use crate::control::laws::{
    Allocation, HeadingAllocation, Law, PitchLinearising, Schedule, SpeedLinearising,
};
use crate::control::GainSet;
use crate::ident::models::Named;

/// What the design of the laws decided, for the report and gains.json.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LawsDesign {
    /// One line per law: what was written, what runs, and why (or why not).
    pub notes: Vec<String>,
}

/// Writes the schedule and the heading allocation into `gains`: they depend on the plants
/// only, and the loops' designs (their ω choice) are checked with them in place. `law_u0` is
/// the design speed of the pitch or yaw model a linearising law would use (m/s), the fin loops'
/// design speed where neither has a linear plant.
pub fn design_schedule_and_allocation(
    plants: &Plants,
    spec: &Spec,
    law_u0: Option<f64>,
    gains: &mut GainSet,
) -> LawsDesign {
    let mut notes = Vec::new();
    gains.schedule = schedule(plants, spec, law_u0, &mut notes);
    gains.heading_allocation = allocation(plants, spec, &mut notes);
    LawsDesign { notes }
}

/// Writes the linearising laws (they take the loops' ω, ζ, α) and chooses the laws that run;
/// a refused heading loop drops the allocation (it was made for the designed heading PID).
pub fn design_linearising(
    plants: &Plants,
    spec: &Spec,
    loops: &[LoopDesign],
    gains: &mut GainSet,
    laws: &mut LawsDesign,
) {
    let notes = &mut laws.notes;
    let accepted = |lp: Loop| loops.iter().find(|l| l.name == lp && l.refused.is_none());
    if accepted(Loop::Heading).is_none() && gains.heading_allocation.take().is_some() {
        notes.push("heading allocation: dropped with the heading loop".into());
    }
    // A speed loop designed by the law keeps the law it was designed and checked with.
    let by_law = |lp: Loop| {
        accepted(lp).is_some_and(|l| l.method == Some(super::design::Method::FeedbackLinearisation))
    };
    let (speed_by_law, pitch_by_law) = (by_law(Loop::Speed), by_law(Loop::Pitch));
    let fl = &mut gains.feedback_linearisation;
    if !speed_by_law {
        fl.speed = accepted(Loop::Speed).and_then(|l| speed_law(plants, l, notes));
    }
    if !pitch_by_law {
        fl.pitch = accepted(Loop::Pitch).and_then(|l| pitch_law(plants, spec, l, notes));
    }
    if let (Some(h), Some(_)) = (fl.heading.as_ref(), accepted(Loop::Heading)) {
        notes.push(format!(
            "heading feedback linearisation: δr = (v − θ1r − θ2|r|r − θ4D − θ_uv·uv − θ_pq·pq)/(θ3u²), θ3 = {:.4}, u ≥ {:.2} m/s; v gains {:.3}, {:.4}, {:.3}; runs (the linear heading model is unusable), rudders only",
            h.th3, h.min_speed_m_s, h.kp, h.ki, h.kd
        ));
    }
    let (has_speed, has_pitch) = (fl.speed.is_some(), fl.pitch.is_some());
    gains.speed.law = match (speed_by_law, fl.speed.as_ref()) {
        (true, Some(s)) => {
            notes.push(format!(
                "speed feedback linearisation: |n|n = (v − ({:.4})u − ({:.4})|u|u)/{:.3e}, v = {:.3}·e + {:.4}·∫e; runs (the linear speed model is unusable)",
                s.th1, s.th2, s.th3, s.kp, s.ki
            ));
            Law::FeedbackLinearised
        }
        _ => chosen(spec.laws.speed, has_speed, Loop::Speed, notes),
    };
    gains.pitch.law = match (pitch_by_law, fl.pitch.as_ref()) {
        (true, Some(p)) => {
            notes.push(format!(
                "pitch feedback linearisation: δe = (v − θ1q − θ2|q|q − θ3 sinθ − θ5)/(θ4 u²), θ4 = {:.4}, u ≥ {:.2} m/s; v gains {:.3}, {:.4}, {:.3}; runs (the linear pitch model is unusable)",
                p.th4, p.min_speed_m_s, p.kp, p.ki, p.kd
            ));
            Law::FeedbackLinearised
        }
        _ => chosen(spec.laws.pitch, has_pitch, Loop::Pitch, notes),
    };
}

fn param(m: &Option<Named>, name: &str) -> Option<f64> {
    m.as_ref()
        .and_then(|m| m.get(name))
        .copied()
        .filter(|v| v.is_finite())
}

/// The fin loops' design speed and the range the schedule follows (the log's speed range).
fn schedule(
    plants: &Plants,
    spec: &Spec,
    law_u0: Option<f64>,
    notes: &mut Vec<String>,
) -> Option<Schedule> {
    let u0 = plants
        .pitch
        .as_ref()
        .map(|p| p.u0)
        .or_else(|_| plants.heading.as_ref().map(|h| h.u0))
        .ok()
        .or(law_u0)?;
    let Some([lo, hi]) = plants
        .speed_range_m_s
        .filter(|[lo, hi]| *lo > 0.05 && hi > lo)
    else {
        notes.push("schedule: none (the log's speed range is unknown)".into());
        return None;
    };
    let s = Schedule {
        enabled: spec.laws.schedule,
        design_speed_m_s: u0,
        min_speed_m_s: lo.min(u0),
        max_speed_m_s: hi.max(u0),
    };
    notes.push(format!(
        "schedule: fin gains × (u0/u)² (depth × u0/u) over {:.2}–{:.2} m/s around u0 = {:.2} m/s, {}",
        s.min_speed_m_s,
        s.max_speed_m_s,
        u0,
        if s.enabled { "on" } else { "written, off ([laws] schedule = false)" }
    ));
    Some(s)
}

/// The heading allocation from the yaw model's rudder (θ3) and differential-thrust (θ4) terms.
fn allocation(plants: &Plants, spec: &Spec, notes: &mut Vec<String>) -> Option<HeadingAllocation> {
    let yaw = &plants.nonlinear.yaw;
    let h = plants.heading.as_ref().ok()?;
    let th3 = param(yaw, "th3")?;
    let th4 = param(yaw, "th4").filter(|v| *v != 0.0);
    let two = plants.propellers.is_none_or(|n| n >= 2);
    let l = &plants.limits;
    let max_dn = match spec.laws.max_dn_rpm.value() {
        Some(v) => v,
        None if (l.max_rpm - l.min_rpm).is_finite() => 0.25 * (l.max_rpm - l.min_rpm),
        None => plants
            .rpm_command_range
            .map(|[a, b]| 0.5 * (b - a))
            .filter(|v| *v > 0.0)
            .unwrap_or(0.0),
    };
    let mut mode = spec.laws.heading_allocation;
    if mode != Allocation::Rudder && (th4.is_none() || !two || max_dn <= 0.0) {
        notes.push(format!(
            "heading allocation `{}` asked for, rudders only: {}",
            mode.as_str(),
            if !two {
                "the vehicle has one propeller"
            } else if th4.is_none() {
                "the yaw model has no differential-thrust term θ4 (fly the differential maneuver)"
            } else {
                "no Δn room (give [laws] max_dn_rpm)"
            }
        ));
        mode = Allocation::Rudder;
    }
    let a = HeadingAllocation {
        mode,
        rudder_authority: th3,
        differential_authority: th4.unwrap_or(0.0),
        design_speed_m_s: h.u0,
        rudder_limit_rad: l.fin_limit_rad,
        max_dn_rpm: max_dn,
        min_speed_m_s: 0.2,
    };
    a.validate().ok()?;
    notes.push(format!(
        "heading allocation: {} (rudder θ3 = {:.4} 1/m², differential θ4 = {:.3e} (rad/s²)/RPM², Δn ≤ {:.0} RPM)",
        mode.as_str(),
        th3,
        a.differential_authority,
        max_dn
    ));
    Some(a)
}

/// The speed law: the surge model's drag cancelled, a PI on u̇ = v at the speed loop's ω, ζ.
fn speed_law(plants: &Plants, l: &LoopDesign, notes: &mut Vec<String>) -> Option<SpeedLinearising> {
    let m = &plants.nonlinear.surge;
    // θ3 as the model has it, also for one propeller (it stands for both: base::propellers).
    let s = SpeedLinearising {
        th1: param(m, "th1").unwrap_or(0.0),
        th2: param(m, "th2").unwrap_or(0.0),
        th3: param(m, "th3")?,
        kp: 2.0 * l.zeta * l.omega,
        ki: l.omega * l.omega,
        setpoint_weight: 0.0,
    };
    match s.validate() {
        Ok(()) => {
            notes.push(format!(
                "speed feedback linearisation: |n|n = (v − ({:.4})u − ({:.4})|u|u)/{:.3e}, v = {:.3}·e + {:.4}·∫e",
                s.th1, s.th2, s.th3, s.kp, s.ki
            ));
            Some(s)
        }
        Err(e) => {
            notes.push(format!("speed feedback linearisation: not written ({e})"));
            None
        }
    }
}

/// The pitch law: restoring and damping cancelled, divided by θ4·u², a PID on θ̈ = v at the
/// pitch loop's ω, ζ, α.
fn pitch_law(
    plants: &Plants,
    spec: &Spec,
    l: &LoopDesign,
    notes: &mut Vec<String>,
) -> Option<PitchLinearising> {
    let m = &plants.nonlinear.pitch;
    let (w, z, a) = (
        l.omega,
        l.zeta,
        if l.alpha.is_finite() { l.alpha } else { 1.0 },
    );
    let min_speed = spec
        .laws
        .min_speed_m_s
        .value()
        .or(plants.speed_range_m_s.map(|r| r[0]).filter(|v| *v > 0.05))
        .unwrap_or(0.5);
    let p = PitchLinearising {
        th1: param(m, "th1").unwrap_or(0.0),
        th2: param(m, "th2").unwrap_or(0.0),
        th3: param(m, "th3").unwrap_or(0.0),
        th4: param(m, "th4")?,
        th5: param(m, "th5").unwrap_or(0.0),
        min_speed_m_s: min_speed,
        kp: (1.0 + 2.0 * z * a) * w * w,
        ki: a * w.powi(3),
        kd: (a + 2.0 * z) * w,
        setpoint_weight: 1.0 / (1.0 + 2.0 * z * a),
    };
    match p.validate() {
        Ok(()) => {
            notes.push(format!(
                "pitch feedback linearisation: δe = (v − θ1q − θ2|q|q − θ3 sinθ − θ5)/(θ4 u²), θ4 = {:.4}, u ≥ {:.2} m/s; v gains {:.3}, {:.4}, {:.3}",
                p.th4, p.min_speed_m_s, p.kp, p.ki, p.kd
            ));
            Some(p)
        }
        Err(e) => {
            notes.push(format!("pitch feedback linearisation: not written ({e})"));
            None
        }
    }
}

fn chosen(asked: Law, available: bool, name: Loop, notes: &mut Vec<String>) -> Law {
    match (asked, available) {
        (Law::FeedbackLinearised, false) => {
            notes.push(format!(
                "{name}: feedback linearisation asked for but not available; the PID runs"
            ));
            Law::Pid
        }
        (law, _) => {
            notes.push(format!("{name}: runs {}", law.as_str()));
            law
        }
    }
}
