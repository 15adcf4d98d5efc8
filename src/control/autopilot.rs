//! The loops the vehicle runs (METHOD.md §5, seed 2.5): speed by the propellers, depth by a
//! cascade (depth → pitch reference → elevator), heading by the rudders.

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::pid::{Pid, PidGains};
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

    pub fn from_toml(text: &str, origin: &str) -> Result<GainSet, ControlError> {
        let g: GainSet = toml::from_str(text).map_err(|e| ControlError::Toml {
            origin: origin.into(),
            message: e.to_string().trim_end().into(),
        })?;
        for (name, p) in [
            ("speed", &g.speed),
            ("pitch", &g.pitch),
            ("depth", &g.depth),
            ("heading", &g.heading),
        ] {
            let vals = [p.kp, p.ki, p.kd, p.tf_s, p.output_min, p.output_max];
            if !vals.iter().all(|v| v.is_finite()) || p.output_min >= p.output_max || p.tf_s < 0.0 {
                return Err(ControlError::Invalid {
                    origin: origin.into(),
                    key: name.into(),
                    why: "gains must be finite, tf_s >= 0 and output_min < output_max".into(),
                });
            }
        }
        Ok(g)
    }

    pub fn load(path: &Path) -> Result<GainSet, ControlError> {
        let text = std::fs::read_to_string(path).map_err(|e| ControlError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        GainSet::from_toml(&text, &path.display().to_string())
    }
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
}

impl SpeedLoop {
    pub fn new(g: &GainSet) -> SpeedLoop {
        SpeedLoop {
            pid: Pid::new(g.speed),
            ff: g.speed_feedforward_rpm_per_m_s,
        }
    }
    pub fn update(&mut self, u_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        let ff = self.ff * u_ref;
        let mut g = self.pid.gains;
        // The PI output is the correction on top of the feedforward, so its limits shift.
        g.output_min -= ff;
        g.output_max -= ff;
        self.pid.gains = g;
        let out = ff + self.pid.update(u_ref - fb.u, fb.u, dt);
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
}

impl DepthLoop {
    pub fn new(g: &GainSet) -> DepthLoop {
        DepthLoop {
            outer: Pid::new(g.depth),
            inner: Pid::new(g.pitch),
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
        let out = -self.outer.update(z_ref - fb.z, fb.z, dt);
        self.outer.gains = g;
        out
    }
    pub fn elevator(&mut self, theta_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        self.inner.update_with_rate(theta_ref - fb.theta, fb.q, dt)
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
}

impl HeadingLoop {
    pub fn new(g: &GainSet) -> HeadingLoop {
        HeadingLoop {
            pid: Pid::new(g.heading),
        }
    }
    pub fn update(&mut self, psi_ref: f64, fb: &Feedback, dt: f64) -> f64 {
        self.pid
            .update_with_rate(wrap_angle(psi_ref - fb.psi), fb.r, dt)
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
