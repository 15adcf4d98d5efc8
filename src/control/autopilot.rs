//! The loops the vehicle runs (docs/method.md §5, Andersson (2019) §2.5): speed by the propellers, depth by a
//! cascade (depth → pitch reference → elevator), heading by the rudders.

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::laws::{
    differential_thrust, Allocated, Allocation, HeadingAllocation, HeadingLinearising, Law,
    Linearising, PitchLinearising, Schedule, SpeedLinearising, YawState,
};
use super::pid::{Pid, PidGains, Prefilter};
use super::ControlError;
use crate::base::Loop;
use crate::vehicle::dynamics::wrap_angle;
use crate::vehicle::Command;

/// The nominal gain set for the nominal vehicle.
pub const NOMINAL_GAINS_TOML: &str = include_str!("nominal_gains.toml");

/// A full gain set: what `tune` emits and what the simulated vehicle runs.
/// Conventions: speed in m/s → RPM; pitch θ in rad → δe in rad (+δe pitches the nose down,
/// so the pitch gains are negative); depth z in m (down) → θ_ref in rad; heading ψ in rad → δr in rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainSet {
    pub name: String,
    pub speed: PidGains,
    /// Feedforward RPM per m/s of speed reference.
    pub speed_feedforward_rpm_per_m_s: f64,
    pub pitch: PidGains,
    pub depth: PidGains,
    pub heading: PidGains,
    /// Gain scheduling of the fin loops over the measured speed; none: fixed gains.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub schedule: Option<Schedule>,
    /// Heading by rudders and/or the propeller difference; none: rudders only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub heading_allocation: Option<HeadingAllocation>,
    /// The parameters of the loops whose `law` is `feedback_linearised`.
    #[serde(default, skip_serializing_if = "Linearising::is_empty")]
    pub feedback_linearisation: Linearising,
}

/// Loop names as a person reads a list of them: `speed, pitch`.
pub fn loop_list(loops: &[Loop]) -> String {
    loops
        .iter()
        .map(|l| l.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

impl GainSet {
    /// The loops a gain set holds, in the order its file lists them.
    pub const LOOPS: [Loop; 4] = [Loop::Speed, Loop::Pitch, Loop::Depth, Loop::Heading];

    pub fn nominal() -> GainSet {
        GainSet::from_toml(NOMINAL_GAINS_TOML, "nominal_gains.toml")
            .expect("the embedded nominal gain set is valid")
    }

    /// A gain set from TOML. A file may hold only some loops (as `tune` writes when it refuses
    /// a loop): the others are taken from `base`, and their names are returned.
    pub fn from_toml_over(
        text: &str,
        origin: &str,
        base: &GainSet,
    ) -> Result<(GainSet, Vec<Loop>), ControlError> {
        let p: PartialGainSet = toml::from_str(text).map_err(|e| ControlError::Toml {
            origin: origin.into(),
            message: e.to_string().trim_end().into(),
        })?;
        let mut missing = Vec::new();
        let mut take = |lp: Loop, v: Option<PidGains>, b: PidGains| {
            v.unwrap_or_else(|| {
                missing.push(lp);
                b
            })
        };
        let g = GainSet {
            name: p.name.unwrap_or_else(|| base.name.clone()),
            speed: take(Loop::Speed, p.speed, base.speed),
            speed_feedforward_rpm_per_m_s: p
                .speed_feedforward_rpm_per_m_s
                .unwrap_or(base.speed_feedforward_rpm_per_m_s),
            pitch: take(Loop::Pitch, p.pitch, base.pitch),
            depth: take(Loop::Depth, p.depth, base.depth),
            heading: take(Loop::Heading, p.heading, base.heading),
            schedule: p.schedule.or(base.schedule),
            heading_allocation: p.heading_allocation.or(base.heading_allocation),
            feedback_linearisation: p
                .feedback_linearisation
                .unwrap_or(base.feedback_linearisation),
        };
        g.validate(origin)?;
        Ok((g, missing))
    }

    /// A complete gain set from TOML.
    pub fn from_toml(text: &str, origin: &str) -> Result<GainSet, ControlError> {
        let (g, missing) = GainSet::from_toml_over(text, origin, &GainSet::placeholder())?;
        if !missing.is_empty() {
            return Err(ControlError::Invalid {
                origin: origin.into(),
                key: loop_list(&missing),
                why: "missing: a complete gain set has speed, pitch, depth and heading".into(),
            });
        }
        Ok(g)
    }

    fn placeholder() -> GainSet {
        let z = PidGains {
            kp: 0.0,
            ki: 0.0,
            kd: 0.0,
            tf_s: 0.0,
            output_min: -1.0,
            output_max: 1.0,
            setpoint_weight: 1.0,
            law: Law::Pid,
        };
        GainSet {
            name: String::new(),
            speed: z,
            speed_feedforward_rpm_per_m_s: 0.0,
            pitch: z,
            depth: z,
            heading: z,
            schedule: None,
            heading_allocation: None,
            feedback_linearisation: Linearising::default(),
        }
    }

    fn validate(&self, origin: &str) -> Result<(), ControlError> {
        for lp in GainSet::LOOPS {
            let p = self.loop_gains(lp);
            let vals = [p.kp, p.ki, p.kd, p.tf_s, p.setpoint_weight];
            // A limit may be infinite: a vehicle without that saturation has no clamp either.
            let limits_ok =
                !p.output_min.is_nan() && !p.output_max.is_nan() && p.output_min < p.output_max;
            if !vals.iter().all(|v| v.is_finite()) || !limits_ok || p.tf_s < 0.0 {
                return Err(ControlError::Invalid {
                    origin: origin.into(),
                    key: lp.as_str().into(),
                    why: "gains must be finite, tf_s >= 0 and output_min < output_max".into(),
                });
            }
        }
        self.validate_laws(origin)?;
        if !self.speed_feedforward_rpm_per_m_s.is_finite() {
            return Err(ControlError::Invalid {
                origin: origin.into(),
                key: "speed_feedforward_rpm_per_m_s".into(),
                why: "must be finite".into(),
            });
        }
        Ok(())
    }

    fn validate_laws(&self, origin: &str) -> Result<(), ControlError> {
        let bad = |key: &str, why: String| ControlError::Invalid {
            origin: origin.into(),
            key: key.into(),
            why,
        };
        let fl = &self.feedback_linearisation;
        let needs = |name: Loop, law: Law, has: bool| {
            if law == Law::FeedbackLinearised && !has {
                Err(bad(
                    &format!("{name}.law"),
                    format!(
                        "is feedback_linearised but [feedback_linearisation.{name}] is missing"
                    ),
                ))
            } else {
                Ok(())
            }
        };
        needs(Loop::Speed, self.speed.law, fl.speed.is_some())?;
        needs(Loop::Pitch, self.pitch.law, fl.pitch.is_some())?;
        needs(Loop::Heading, self.heading.law, fl.heading.is_some())?;
        if !self.depth.law.is_pid() {
            return Err(bad(
                "depth.law",
                "feedback linearisation is available for the speed, pitch and heading loops only"
                    .into(),
            ));
        }
        if let Some(s) = &fl.speed {
            s.validate()
                .map_err(|w| bad("feedback_linearisation.speed", w))?;
        }
        if let Some(p) = &fl.pitch {
            p.validate()
                .map_err(|w| bad("feedback_linearisation.pitch", w))?;
        }
        if let Some(h) = &fl.heading {
            h.validate()
                .map_err(|w| bad("feedback_linearisation.heading", w))?;
        }
        if let Some(s) = &self.schedule {
            s.validate().map_err(|w| bad("schedule", w))?;
        }
        if let Some(a) = &self.heading_allocation {
            a.validate().map_err(|w| bad("heading_allocation", w))?;
        }
        Ok(())
    }

    /// The same gains with every output limit removed: the design's linear loops, for the
    /// reference response of a step that saturates.
    pub fn unclamped(&self) -> GainSet {
        let mut g = self.clone();
        for p in [&mut g.speed, &mut g.pitch, &mut g.depth, &mut g.heading] {
            p.output_min = f64::NEG_INFINITY;
            p.output_max = f64::INFINITY;
        }
        if let Some(a) = &mut g.heading_allocation {
            a.rudder_limit_rad = f64::INFINITY;
        }
        g
    }

    /// The gains of the loop `lp`.
    pub fn loop_gains(&self, lp: Loop) -> &PidGains {
        match lp {
            Loop::Speed => &self.speed,
            Loop::Pitch => &self.pitch,
            Loop::Depth => &self.depth,
            Loop::Heading => &self.heading,
        }
    }

    pub fn loop_gains_mut(&mut self, lp: Loop) -> &mut PidGains {
        match lp {
            Loop::Speed => &mut self.speed,
            Loop::Pitch => &mut self.pitch,
            Loop::Depth => &mut self.depth,
            Loop::Heading => &mut self.heading,
        }
    }

    /// A gain set file, the loops it lacks taken from the nominal set (their names returned).
    pub fn load(path: &Path) -> Result<(GainSet, Vec<Loop>), ControlError> {
        let text = crate::base::config::read_file(path)?;
        GainSet::from_toml_over(&text, &path.display().to_string(), &GainSet::nominal())
    }

    /// The TOML of the loops given (all when `loops` is None), as `from_toml_over` reads it.
    pub fn to_toml(&self, loops: Option<&[Loop]>) -> String {
        let has = |lp: Loop| loops.is_none_or(|l| l.contains(&lp));
        let p = PartialGainSet {
            name: Some(self.name.clone()),
            speed: has(Loop::Speed).then_some(self.speed),
            speed_feedforward_rpm_per_m_s: has(Loop::Speed)
                .then_some(self.speed_feedforward_rpm_per_m_s),
            pitch: has(Loop::Pitch).then_some(self.pitch),
            depth: has(Loop::Depth).then_some(self.depth),
            heading: has(Loop::Heading).then_some(self.heading),
            schedule: self.schedule,
            heading_allocation: self.heading_allocation.filter(|_| has(Loop::Heading)),
            feedback_linearisation: Some(Linearising {
                speed: self
                    .feedback_linearisation
                    .speed
                    .filter(|_| has(Loop::Speed)),
                pitch: self
                    .feedback_linearisation
                    .pitch
                    .filter(|_| has(Loop::Pitch)),
                heading: self
                    .feedback_linearisation
                    .heading
                    .filter(|_| has(Loop::Heading)),
            })
            .filter(|l| !l.is_empty()),
        };
        toml::to_string(&p).unwrap_or_default()
    }
}

/// A gain set in which any loop may be missing (what a gains file may hold).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialGainSet {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    speed_feedforward_rpm_per_m_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    speed: Option<PidGains>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pitch: Option<PidGains>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    depth: Option<PidGains>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heading: Option<PidGains>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    schedule: Option<Schedule>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    heading_allocation: Option<HeadingAllocation>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    feedback_linearisation: Option<Linearising>,
}

/// What the controller measures (NED/FRD; m, m/s, rad, rad/s): the navigation's body
/// velocities, depth, attitude and body rates.
#[derive(Debug, Clone, Copy, Default)]
pub struct Feedback {
    pub u: f64,
    /// Sway velocity, m/s (the linearised heading law's Munk term θ_uv·u·v).
    pub v: f64,
    pub z: f64,
    pub theta: f64,
    /// Roll rate, rad/s (the linearised heading law's θ_pq·p·q).
    pub p: f64,
    pub q: f64,
    pub psi: f64,
    pub r: f64,
}

/// Speed: PI with feedforward, or feedback linearisation of the surge model; RPM for both
/// propellers.
#[derive(Debug, Clone)]
pub struct SpeedLoop {
    pid: Pid,
    ff: f64,
    pre: Prefilter,
    linearising: Option<SpeedLinearising>,
    rpm_limits: (f64, f64),
}

impl SpeedLoop {
    pub fn new(g: &GainSet) -> SpeedLoop {
        let linearising = g
            .feedback_linearisation
            .speed
            .filter(|_| g.speed.law == Law::FeedbackLinearised);
        let pid = match linearising {
            Some(l) => Pid::new(PidGains {
                kp: l.kp,
                ki: l.ki,
                kd: 0.0,
                setpoint_weight: l.setpoint_weight,
                ..g.speed
            }),
            None => Pid::new(g.speed),
        };
        SpeedLoop {
            pid,
            ff: g.speed_feedforward_rpm_per_m_s,
            pre: Prefilter::default(),
            linearising,
            rpm_limits: (g.speed.output_min, g.speed.output_max),
        }
    }
    /// The feedforward acts on the reference itself, the PI on the prefiltered one: together
    /// the setpoint-weighted PI with feedforward, u = ff·r + K_p(b·r − u) + K_i∫(r − u).
    pub fn update(&mut self, u_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        if let Some(l) = self.linearising {
            return self.linearised(&l, u_ref, fb, dt);
        }
        let r_f = self.pre.apply(&self.pid.gains, u_ref, dt, |a, b| a - b);
        let ff = self.ff * u_ref;
        let mut g = self.pid.gains;
        // The PI output is the correction on top of the feedforward, so its limits shift.
        g.output_min -= ff;
        g.output_max -= ff;
        self.pid.gains = g;
        let out = ff + self.pid.update(r_f - fb.u, fb.u, dt);
        g.output_min += ff;
        g.output_max += ff;
        self.pid.gains = g;
        out
    }

    /// v = K_p·e + K_i·∫e on u̇ = v, then |n|n = (v − drag)/θ3; the PI's limits are the
    /// accelerations the RPM limits allow at this speed, so its integrator stops where they do.
    fn linearised(&mut self, l: &SpeedLinearising, u_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let (lo, hi) = self.rpm_limits;
        let r_f = self.pre.apply(&self.pid.gains, u_ref, dt, |a, b| a - b);
        let g = &mut self.pid.gains;
        g.output_min = l.acceleration(lo, fb.u);
        g.output_max = l.acceleration(hi, fb.u);
        let v = self.pid.update(r_f - fb.u, fb.u, dt);
        l.rpm(v, fb.u).clamp(lo, hi)
    }
}

/// Depth cascade (Andersson (2019) §2.5.3): outer PI z → θ_ref (limited by the depth loop's output limits),
/// inner PID θ → δe with the gyro's q as the derivative (or the feedback-linearised pitch law);
/// both scheduled over the measured speed when the gain set says so.
#[derive(Debug, Clone)]
pub struct DepthLoop {
    outer: Pid,
    inner: Pid,
    outer_pre: Prefilter,
    inner_pre: Prefilter,
    base_outer: PidGains,
    base_inner: PidGains,
    schedule: Option<Schedule>,
    linearising: Option<PitchLinearising>,
}

impl DepthLoop {
    pub fn new(g: &GainSet) -> DepthLoop {
        let linearising = g
            .feedback_linearisation
            .pitch
            .filter(|_| g.pitch.law == Law::FeedbackLinearised);
        let inner = match linearising {
            Some(l) => PidGains {
                kp: l.kp,
                ki: l.ki,
                kd: l.kd,
                setpoint_weight: l.setpoint_weight,
                ..g.pitch
            },
            None => g.pitch,
        };
        DepthLoop {
            outer: Pid::new(g.depth),
            inner: Pid::new(inner),
            outer_pre: Prefilter::default(),
            inner_pre: Prefilter::default(),
            base_outer: g.depth,
            base_inner: inner,
            schedule: g.schedule,
            linearising,
        }
    }

    /// Scales the gains for the measured speed: pitch × (u0/u)², depth × (u0/u) (none for
    /// the linearised pitch law, which divides by u² itself). Returns the pitch factor.
    fn schedule_for(&mut self, u: f64) -> f64 {
        let f = self.schedule.map(|s| s.fin_factor(u)).unwrap_or(1.0);
        self.outer.gains = scaled(&self.base_outer, f.sqrt());
        if self.linearising.is_none() {
            self.inner.gains = scaled(&self.base_inner, f);
        }
        f
    }

    /// θ_ref = −(K_z e_z + K_zi ∫e_z): deeper (e_z > 0) asks for nose down (θ < 0).
    pub fn pitch_reference(&mut self, z_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        self.schedule_for(fb.u);
        // The depth gains are stated for θ_ref = −PID(e_z): flip the sign through the limits.
        let g = self.outer.gains;
        let mut flipped = g;
        flipped.output_min = -g.output_max;
        flipped.output_max = -g.output_min;
        self.outer.gains = flipped;
        let z_f = self.outer_pre.apply(&g, z_ref, dt, |a, b| a - b);
        let out = -self.outer.update(z_f - fb.z, fb.z, dt);
        self.outer.gains = g;
        out
    }
    pub fn elevator(&mut self, theta_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        self.schedule_for(fb.u);
        let t_f = self
            .inner_pre
            .apply(&self.inner.gains, theta_ref, dt, |a, b| a - b);
        match self.linearising {
            Some(l) => self.linearised(&l, t_f, fb, dt),
            None => self.inner.update_with_rate(t_f - fb.theta, fb.q, dt),
        }
    }

    /// v = K_p·e + K_i·∫e − K_d·q on θ̈ = v, then δe = (v − cancelled)/(θ4·u²); the PID's
    /// limits are the accelerations the fin limits allow here.
    fn linearised(&mut self, l: &PitchLinearising, t_f: f64, fb: &Feedback, dt: f64) -> f64 {
        let (lo, hi) = (self.base_inner.output_min, self.base_inner.output_max);
        let c = l.cancelled(fb.q, fb.theta);
        let b = l.authority(fb.u);
        let (a1, a2) = (c + b * lo, c + b * hi);
        self.inner.gains.output_min = a1.min(a2);
        self.inner.gains.output_max = a1.max(a2);
        let v = self.inner.update_with_rate(t_f - fb.theta, fb.q, dt);
        ((v - c) / b).clamp(lo, hi)
    }

    pub fn update(&mut self, z_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let theta_ref = self.pitch_reference(z_ref, fb, dt);
        self.elevator(theta_ref, fb, dt)
    }
}

fn scaled(g: &PidGains, f: f64) -> PidGains {
    PidGains {
        kp: g.kp * f,
        ki: g.ki * f,
        kd: g.kd * f,
        ..*g
    }
}

/// Heading PID with the error wrapped to (−π, π] and the yaw rate r as the derivative; its
/// output goes to the rudders (scheduled over speed when the gain set says so) or through the
/// heading allocation to the rudders and the propeller difference. With the linearised law the
/// PID's output is the yaw acceleration v, turned into a rudder angle by the inverted yaw model
/// (the rudders alone; the law divides by u² itself, so no schedule).
#[derive(Debug, Clone)]
pub struct HeadingLoop {
    pid: Pid,
    pre: Prefilter,
    base: PidGains,
    schedule: Option<Schedule>,
    allocation: Option<HeadingAllocation>,
    linearising: Option<HeadingLinearising>,
}

impl HeadingLoop {
    pub fn new(g: &GainSet) -> HeadingLoop {
        let linearising = g
            .feedback_linearisation
            .heading
            .filter(|_| g.heading.law == Law::FeedbackLinearised);
        let base = match linearising {
            Some(l) => PidGains {
                kp: l.kp,
                ki: l.ki,
                kd: l.kd,
                setpoint_weight: l.setpoint_weight,
                ..g.heading
            },
            None => g.heading,
        };
        HeadingLoop {
            pid: Pid::new(base),
            pre: Prefilter::default(),
            base,
            schedule: g.schedule,
            allocation: g.heading_allocation,
            linearising,
        }
    }

    /// v = K_p·(b·ψ_ref − ψ) + K_i·∫e − K_d·r on ψ̈ = v, then δr = (v − cancelled)/(θ3·u²); the
    /// PID's limits are the accelerations the rudder limits allow here, so its integrator stops
    /// where the rudder does. `d` is the differential thrust |n1|n1 − |n2|n2, RPM².
    fn linearised(
        &mut self,
        l: &HeadingLinearising,
        psi_ref: f64,
        fb: &Feedback,
        d: f64,
        dt: f64,
    ) -> f64 {
        let (lo, hi) = (self.base.output_min, self.base.output_max);
        let x = YawState {
            r: fb.r,
            p: fb.p,
            q: fb.q,
            u: fb.u,
            v: fb.v,
            d,
        };
        let c = l.cancelled(&x);
        let b = l.authority(fb.u);
        let (a1, a2) = (c + b * lo, c + b * hi);
        self.pid.gains.output_min = a1.min(a2);
        self.pid.gains.output_max = a1.max(a2);
        let v = self.demand(psi_ref, fb, dt);
        l.rudder(v, &x).clamp(lo, hi)
    }

    /// The PID's output: a rudder angle (at the design speed, when allocated), rad.
    fn demand(&mut self, psi_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let psi_f = self
            .pre
            .apply(&self.pid.gains, psi_ref, dt, |a, b| wrap_angle(a - b));
        self.pid
            .update_with_rate(wrap_angle(psi_f - fb.psi), fb.r, dt)
    }

    /// The rudder command alone (no allocation; scheduled if the gain set says so).
    pub fn update(&mut self, psi_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let f = self.schedule.map(|s| s.fin_factor(fb.u)).unwrap_or(1.0);
        self.pid.gains = scaled(&self.base, f);
        self.demand(psi_ref, fb, dt)
    }

    /// Rudder angle and Δn with the propellers at `n` RPM within [min_rpm, max_rpm]; `d` is
    /// the differential thrust the propellers were last commanded, RPM² (for the linearised law).
    pub fn allocated(
        &mut self,
        psi_ref: f64,
        fb: &Feedback,
        (n, d): (f64, f64),
        rpm_limits: (f64, f64),
        dt: f64,
    ) -> Allocated {
        if let Some(l) = self.linearising {
            return Allocated {
                rudder_rad: self.linearised(&l, psi_ref, fb, d, dt),
                ..Allocated::default()
            };
        }
        match self.allocation {
            Some(a) if a.mode != Allocation::Rudder => {
                let dv = self.demand(psi_ref, fb, dt);
                let room = a.dn_room(n, rpm_limits.0, rpm_limits.1);
                a.allocate(dv, fb.u, n, room)
            }
            _ => Allocated {
                rudder_rad: self.update(psi_ref, fb, dt),
                ..Allocated::default()
            },
        }
    }
}

/// The references the autopilot follows (SI, NED; rad).
#[derive(Debug, Clone, Copy, Default)]
pub struct References {
    pub u: f64,
    pub z: f64,
    pub psi: f64,
    /// A pitch reference that replaces the depth loop's (the inner loop tested alone).
    pub theta: Option<f64>,
    /// Added to the depth loop's pitch reference, rad (a dither on the inner loop).
    pub theta_offset: f64,
}

/// One step of the autopilot: the command and how it came about.
#[derive(Debug, Clone, Copy, Default)]
pub struct AutopilotOutput {
    pub command: Command,
    /// The speed loop's common RPM (before Δn).
    pub common_rpm: f64,
    pub allocation: Allocated,
    pub theta_ref: f64,
    /// The factor the schedule applied to the pitch and heading gains (1 unscheduled).
    pub fin_gain_factor: f64,
}

/// Every loop of the vehicle together (docs/method.md §5): speed, the depth cascade (or a pitch
/// reference), heading with its allocation, at one control rate.
#[derive(Debug, Clone)]
pub struct Autopilot {
    pub speed: SpeedLoop,
    pub depth: DepthLoop,
    pub heading: HeadingLoop,
    rpm_limits: (f64, f64),
    schedule: Option<Schedule>,
    /// The speed of the last update, m/s (the schedule's factor at a retune).
    last_u: f64,
    /// The differential thrust of the last command, RPM² (the linearised heading law's θ4 term).
    last_d: f64,
}

impl Autopilot {
    pub fn new(g: &GainSet) -> Autopilot {
        Autopilot {
            speed: SpeedLoop::new(g),
            depth: DepthLoop::new(g),
            heading: HeadingLoop::new(g),
            rpm_limits: (g.speed.output_min, g.speed.output_max),
            schedule: g.schedule,
            last_u: f64::NAN,
            last_d: 0.0,
        }
    }

    /// Swaps the PID gains of the speed, pitch, depth and heading loops for `g`'s without a
    /// bump (each integrator preloaded so the output is unchanged at the switch; see
    /// [`Pid::retune`]). Loops running a feedback-linearised law, the feedforward, the
    /// schedule and the allocation are left as they are.
    pub fn retune(&mut self, g: &GainSet) {
        let f = match (self.schedule, self.last_u.is_finite()) {
            (Some(s), true) => s.fin_factor(self.last_u),
            _ => 1.0,
        };
        if self.speed.linearising.is_none() {
            self.speed.pid.retune(PidGains {
                output_min: self.speed.pid.gains.output_min,
                output_max: self.speed.pid.gains.output_max,
                ..g.speed
            });
        }
        let d = &mut self.depth;
        d.base_outer = g.depth;
        d.outer.retune(scaled(&g.depth, f.sqrt()));
        if d.linearising.is_none() {
            d.base_inner = g.pitch;
            d.inner.retune(scaled(&g.pitch, f));
        }
        let h = &mut self.heading;
        if h.linearising.is_none() {
            h.base = g.heading;
            h.pid.retune(scaled(&g.heading, f));
        }
    }

    /// The command for the references; `held_rpm` replaces the speed loop's (open-loop
    /// propellers, as the maneuvers fly them).
    pub fn update(
        &mut self,
        r: &References,
        fb: &Feedback,
        held_rpm: Option<f64>,
        dt: f64,
    ) -> AutopilotOutput {
        self.last_u = fb.u;
        let common = self.speed.update(r.u, fb, dt);
        let n = held_rpm.unwrap_or(common);
        let theta_ref = match r.theta {
            Some(t) => t,
            None => self.depth.pitch_reference(r.z, fb, dt) + r.theta_offset,
        };
        let elevator_rad = self.depth.elevator(theta_ref, fb, dt);
        let a = self
            .heading
            .allocated(r.psi, fb, (n, self.last_d), self.rpm_limits, dt);
        let (lo, hi) = self.rpm_limits;
        let (n1_rpm, n2_rpm) = ((n + a.dn_rpm).clamp(lo, hi), (n - a.dn_rpm).clamp(lo, hi));
        self.last_d = differential_thrust(0.5 * (n1_rpm + n2_rpm), 0.5 * (n1_rpm - n2_rpm));
        AutopilotOutput {
            command: Command {
                n1_rpm,
                n2_rpm,
                rudder_rad: a.rudder_rad,
                elevator_rad,
            },
            common_rpm: n,
            allocation: a,
            theta_ref,
            fin_gain_factor: self.schedule.map(|s| s.fin_factor(fb.u)).unwrap_or(1.0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nominal_gains_parse() {
        let g = GainSet::nominal();
        assert!(
            g.pitch.kp < 0.0,
            "+δe pitches the nose down: pitch gains are negative"
        );
        assert!(g.heading.kp > 0.0);
    }

    /// The feedback-linearised pitch law on a vehicle that is exactly its pitch model
    /// (q̇ = θ1q + θ2|q|q + θ3 sinθ + θ4u²δe + θ5, θ̇ = q, ideal elevator) makes the step the
    /// design's ω²/(s² + 2ζωs + ω²) at every speed: for ζ = 1, 1 − (1 + ωt)e^(−ωt).
    #[test]
    fn the_linearised_pitch_law_gives_the_design_response_at_every_speed() {
        let (w, z, a) = (0.6_f64, 1.0_f64, 1.0_f64);
        let l = PitchLinearising {
            th1: -0.6,
            th2: -1.4,
            th3: -0.18,
            th4: -0.12,
            th5: 0.002,
            min_speed_m_s: 0.5,
            kp: (1.0 + 2.0 * z * a) * w * w,
            ki: a * w.powi(3),
            kd: (a + 2.0 * z) * w,
            setpoint_weight: 1.0 / (1.0 + 2.0 * z * a),
        };
        let mut g = GainSet::nominal();
        g.pitch.law = Law::FeedbackLinearised;
        g.pitch.output_min = -10.0;
        g.pitch.output_max = 10.0;
        g.feedback_linearisation.pitch = Some(l);
        for u in [0.8, 1.5, 2.0] {
            let mut d = DepthLoop::new(&g);
            let (mut theta, mut q) = (0.0_f64, 0.0_f64);
            // The trim before the step: θ = 0, q = 0 needs δe = −θ5/(θ4u²).
            let dt = 0.001;
            let step = 0.05;
            let mut worst: f64 = 0.0;
            // Held at 0 before the step (the reference prefilter starts where it is).
            d.elevator(
                0.0,
                &Feedback {
                    u,
                    ..Feedback::default()
                },
                dt,
            );
            for k in 0..(30.0 / dt) as usize {
                let t = k as f64 * dt;
                let fb = Feedback {
                    u,
                    theta,
                    q,
                    ..Feedback::default()
                };
                let de = d.elevator(step, &fb, dt);
                let qd = l.th1 * q
                    + l.th2 * q.abs() * q
                    + l.th3 * theta.sin()
                    + l.th4 * u * u * de
                    + l.th5;
                q += qd * dt;
                theta += q * dt;
                let want = step * (1.0 - (1.0 + w * (t + dt)) * (-w * (t + dt)).exp());
                worst = worst.max((theta - want).abs());
            }
            assert!(worst < 0.01 * step, "u {u}: largest deviation {worst} rad");
        }
    }

    #[test]
    fn heading_error_is_wrapped() {
        let mut h = HeadingLoop::new(&GainSet::nominal());
        let fb = Feedback {
            psi: 3.0,
            ..Feedback::default()
        };
        // From ψ = 3.0 to ψ_ref = −3.0 the short way is +0.28 rad (turn to starboard).
        assert!(h.update(-3.0, &fb, 0.05) > 0.0);
    }
}
