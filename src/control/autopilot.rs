//! The loops the vehicle runs (METHOD.md §5, seed 2.5): speed by the propellers, depth by a
//! cascade (depth → pitch reference → elevator), heading by the rudders.

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::pid::{Pid, PidGains, Prefilter};
use super::ControlError;
use crate::vehicle::dynamics::wrap_angle;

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
}

impl GainSet {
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
    ) -> Result<(GainSet, Vec<&'static str>), ControlError> {
        let p: PartialGainSet = toml::from_str(text).map_err(|e| ControlError::Toml {
            origin: origin.into(),
            message: e.to_string().trim_end().into(),
        })?;
        let mut missing = Vec::new();
        let mut take = |name: &'static str, v: Option<PidGains>, b: PidGains| {
            v.unwrap_or_else(|| {
                missing.push(name);
                b
            })
        };
        let g = GainSet {
            name: p.name.unwrap_or_else(|| base.name.clone()),
            speed: take("speed", p.speed, base.speed),
            speed_feedforward_rpm_per_m_s: p
                .speed_feedforward_rpm_per_m_s
                .unwrap_or(base.speed_feedforward_rpm_per_m_s),
            pitch: take("pitch", p.pitch, base.pitch),
            depth: take("depth", p.depth, base.depth),
            heading: take("heading", p.heading, base.heading),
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
                key: missing.join(", "),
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
        };
        GainSet {
            name: String::new(),
            speed: z,
            speed_feedforward_rpm_per_m_s: 0.0,
            pitch: z,
            depth: z,
            heading: z,
        }
    }

    fn validate(&self, origin: &str) -> Result<(), ControlError> {
        for (name, p) in [
            ("speed", &self.speed),
            ("pitch", &self.pitch),
            ("depth", &self.depth),
            ("heading", &self.heading),
        ] {
            let vals = [
                p.kp,
                p.ki,
                p.kd,
                p.tf_s,
                p.output_min,
                p.output_max,
                p.setpoint_weight,
            ];
            if !vals.iter().all(|v| v.is_finite()) || p.output_min >= p.output_max || p.tf_s < 0.0 {
                return Err(ControlError::Invalid {
                    origin: origin.into(),
                    key: name.into(),
                    why: "gains must be finite, tf_s >= 0 and output_min < output_max".into(),
                });
            }
        }
        if !self.speed_feedforward_rpm_per_m_s.is_finite() {
            return Err(ControlError::Invalid {
                origin: origin.into(),
                key: "speed_feedforward_rpm_per_m_s".into(),
                why: "must be finite".into(),
            });
        }
        Ok(())
    }

    /// A gain set file, the loops it lacks taken from the nominal set (their names returned).
    pub fn load(path: &Path) -> Result<(GainSet, Vec<&'static str>), ControlError> {
        let text = std::fs::read_to_string(path).map_err(|e| ControlError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        GainSet::from_toml_over(&text, &path.display().to_string(), &GainSet::nominal())
    }

    /// The TOML of the loops given (all when `loops` is None), as `from_toml_over` reads it.
    pub fn to_toml(&self, loops: Option<&[&str]>) -> String {
        let has = |n: &str| loops.is_none_or(|l| l.contains(&n));
        let p = PartialGainSet {
            name: Some(self.name.clone()),
            speed: has("speed").then_some(self.speed),
            speed_feedforward_rpm_per_m_s: has("speed")
                .then_some(self.speed_feedforward_rpm_per_m_s),
            pitch: has("pitch").then_some(self.pitch),
            depth: has("depth").then_some(self.depth),
            heading: has("heading").then_some(self.heading),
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
}

/// What the controller measures (NED/FRD, rad).
#[derive(Debug, Clone, Copy, Default)]
pub struct Feedback {
    pub u: f64,
    pub z: f64,
    pub theta: f64,
    pub q: f64,
    pub psi: f64,
    pub r: f64,
}

/// Speed PI with feedforward: RPM command for both propellers.
#[derive(Debug, Clone)]
pub struct SpeedLoop {
    pid: Pid,
    ff: f64,
    pre: Prefilter,
}

impl SpeedLoop {
    pub fn new(g: &GainSet) -> SpeedLoop {
        SpeedLoop {
            pid: Pid::new(g.speed),
            ff: g.speed_feedforward_rpm_per_m_s,
            pre: Prefilter::default(),
        }
    }
    /// The feedforward acts on the reference itself, the PI on the prefiltered one: together
    /// the setpoint-weighted PI with feedforward, u = ff·r + K_p(b·r − u) + K_i∫(r − u).
    pub fn update(&mut self, u_ref: f64, fb: &Feedback, dt: f64) -> f64 {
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
}

/// Depth cascade (seed 2.5.3): outer PI z → θ_ref (limited by the depth loop's output limits),
/// inner PID θ → δe with the gyro's q as the derivative.
#[derive(Debug, Clone)]
pub struct DepthLoop {
    outer: Pid,
    inner: Pid,
    outer_pre: Prefilter,
    inner_pre: Prefilter,
}

impl DepthLoop {
    pub fn new(g: &GainSet) -> DepthLoop {
        DepthLoop {
            outer: Pid::new(g.depth),
            inner: Pid::new(g.pitch),
            outer_pre: Prefilter::default(),
            inner_pre: Prefilter::default(),
        }
    }
    /// θ_ref = −(K_z e_z + K_zi ∫e_z): deeper (e_z > 0) asks for nose down (θ < 0).
    pub fn pitch_reference(&mut self, z_ref: f64, fb: &Feedback, dt: f64) -> f64 {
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
        let t_f = self
            .inner_pre
            .apply(&self.inner.gains, theta_ref, dt, |a, b| a - b);
        self.inner.update_with_rate(t_f - fb.theta, fb.q, dt)
    }
    pub fn update(&mut self, z_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let theta_ref = self.pitch_reference(z_ref, fb, dt);
        self.elevator(theta_ref, fb, dt)
    }
}

/// Heading PID with the error wrapped to (−π, π] and the yaw rate r as the derivative.
#[derive(Debug, Clone)]
pub struct HeadingLoop {
    pid: Pid,
    pre: Prefilter,
}

impl HeadingLoop {
    pub fn new(g: &GainSet) -> HeadingLoop {
        HeadingLoop {
            pid: Pid::new(g.heading),
            pre: Prefilter::default(),
        }
    }
    pub fn update(&mut self, psi_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let psi_f = self
            .pre
            .apply(&self.pid.gains, psi_ref, dt, |a, b| wrap_angle(a - b));
        self.pid
            .update_with_rate(wrap_angle(psi_f - fb.psi), fb.r, dt)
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
