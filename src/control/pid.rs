//! A discrete PID: parallel form u = K_p·e + K_i·∫e + K_d·ė, derivative on the measurement
//! (no kick on reference steps) through a first-order filter, output limits, and anti-windup by
//! conditional integration (the integrator holds while the output is saturated and the error
//! would drive it further into saturation; Åström & Hägglund 2006 §3.5).

use serde::{Deserialize, Serialize};

use super::laws::Law;

/// Gains and limits of one PID loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PidGains {
    pub kp: f64,
    #[serde(default)]
    pub ki: f64,
    #[serde(default)]
    pub kd: f64,
    /// Time constant of the derivative filter, s (0 = unfiltered).
    #[serde(default)]
    pub tf_s: f64,
    /// Output limits [min, max].
    pub output_min: f64,
    pub output_max: f64,
    /// Setpoint weight b of the two-degree-of-freedom form: the proportional term acts on
    /// b·r − y (1 = plain PID). Run as the reference prefilter (b·T s + 1)/(T s + 1) with
    /// T = K_p/K_i, which is the same closed loop and lets angles wrap.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub setpoint_weight: f64,
    /// The law the loop runs: this PID, or feedback linearisation (speed and pitch loops).
    #[serde(default, skip_serializing_if = "Law::is_pid")]
    pub law: Law,
}

fn one() -> f64 {
    1.0
}

fn is_one(v: &f64) -> bool {
    *v == 1.0
}

/// The reference prefilter of setpoint weighting: r_f = x + b·(r − x), ẋ = (r − x)/T with
/// T = K_p/K_i; differences pass through `diff` (wrapped for angles).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Prefilter {
    state: Option<f64>,
}

impl Prefilter {
    /// The filtered reference for `r`; starts at `r` (bumpless).
    pub fn apply(&mut self, g: &PidGains, r: f64, dt: f64, diff: impl Fn(f64, f64) -> f64) -> f64 {
        let b = g.setpoint_weight;
        if b == 1.0 || g.ki == 0.0 || g.kp == 0.0 {
            return r;
        }
        let t = (g.kp / g.ki).abs();
        let x = self.state.get_or_insert(r);
        // Exact discretisation of the first-order lag over dt (stable for any T).
        *x += (1.0 - (-dt / t).exp()) * diff(r, *x);
        *x + b * diff(r, *x)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pid {
    pub gains: PidGains,
    integral: f64,
    last_measurement: Option<f64>,
    filtered_rate: f64,
    /// The last update's error, rate and output before the limits (for a bumpless retune).
    last: Option<(f64, f64, f64)>,
}

impl Pid {
    pub fn new(gains: PidGains) -> Pid {
        Pid {
            gains,
            integral: 0.0,
            last_measurement: None,
            filtered_rate: 0.0,
            last: None,
        }
    }

    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.last_measurement = None;
        self.filtered_rate = 0.0;
        self.last = None;
    }

    /// Swaps the gains without a bump: the integrator is set so that the new gains give, for
    /// the last update's error and rate, the output the old ones gave (bumpless transfer). With
    /// no update yet, or K_i = 0, the integrator keeps its value.
    pub fn retune(&mut self, gains: PidGains) {
        if let (Some((e, rate, out)), true) = (self.last, gains.ki != 0.0) {
            let integral = (out - gains.kp * e + gains.kd * rate) / gains.ki;
            if integral.is_finite() {
                self.integral = integral;
            }
        }
        self.gains = gains;
    }

    /// Preloads the integrator so that the output equals `output` for zero error (bumpless start).
    pub fn preload(&mut self, output: f64) {
        if self.gains.ki != 0.0 {
            self.integral = output / self.gains.ki;
        }
    }

    /// One update with the error `e` (computed by the caller, wrapped for angles) and the
    /// measurement `y`, whose filtered difference quotient is the derivative term.
    pub fn update(&mut self, e: f64, y: f64, dt: f64) -> f64 {
        let raw = match self.last_measurement {
            Some(prev) => (y - prev) / dt,
            None => 0.0,
        };
        self.last_measurement = Some(y);
        let a = if self.gains.tf_s > 0.0 {
            dt / (self.gains.tf_s + dt)
        } else {
            1.0
        };
        self.filtered_rate += a * (raw - self.filtered_rate);
        let rate = self.filtered_rate;
        self.update_with_rate(e, rate, dt)
    }

    /// One update where the measurement's rate `y_dot` comes from a sensor (a gyro), so
    /// the derivative term is −K_d·ẏ.
    pub fn update_with_rate(&mut self, e: f64, y_dot: f64, dt: f64) -> f64 {
        let g = &self.gains;
        let unsat_wo_i = g.kp * e - g.kd * y_dot;
        let candidate = self.integral + e * dt;
        let u_candidate = unsat_wo_i + g.ki * candidate;
        let saturating_high = u_candidate > g.output_max && g.ki * e > 0.0;
        let saturating_low = u_candidate < g.output_min && g.ki * e < 0.0;
        if !(saturating_high || saturating_low) {
            self.integral = candidate;
        }
        let u = unsat_wo_i + g.ki * self.integral;
        self.last = Some((e, y_dot, u));
        if u.is_finite() {
            u.clamp(g.output_min, g.output_max)
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> PidGains {
        PidGains {
            kp: 2.0,
            ki: 0.5,
            kd: 0.0,
            tf_s: 0.0,
            output_min: -1.0,
            output_max: 1.0,
            setpoint_weight: 1.0,
            law: Law::Pid,
        }
    }

    #[test]
    fn pi_on_first_order_plant_removes_steady_error() {
        // ẏ = −y + u, reference 0.5: a PI drives the error to zero.
        let mut pid = Pid::new(gains());
        let (mut y, dt) = (0.0, 0.01);
        for _ in 0..5000 {
            let u = pid.update(0.5 - y, y, dt);
            y += dt * (-y + u);
        }
        assert!((y - 0.5).abs() < 1e-3, "y = {y}");
    }

    #[test]
    fn integrator_does_not_wind_up_in_saturation() {
        let mut pid = Pid::new(gains());
        // A large error held for a long time with the output saturated.
        for _ in 0..10_000 {
            pid.update(10.0, 0.0, 0.01);
        }
        // Without anti-windup the integral would be 1000; conditional integration stops it
        // where the output first reached the limit, so the output leaves saturation at once.
        let u = pid.update(-0.6, 0.0, 0.01);
        assert!(u < 1.0, "output stayed saturated: {u}");
    }

    #[test]
    fn prefilter_is_setpoint_weighting() {
        // PI on ẏ = −y + u with weight b: the prefiltered 1-DOF loop and the textbook
        // u = K_p(b·r − y) + K_i∫(r − y) give the same response to a step.
        let mut g = gains();
        g.output_min = -100.0;
        g.output_max = 100.0;
        g.setpoint_weight = 0.3;
        let dt = 5e-4;
        let (mut y1, mut y2, mut integral) = (0.0, 0.0, 0.0);
        let mut pid = Pid::new(g);
        let mut pre = Prefilter::default();
        pre.apply(&g, 0.0, dt, |a, b| a - b);
        let mut worst: f64 = 0.0;
        for _ in 0..200_000 {
            let rf = pre.apply(&g, 1.0, dt, |a, b| a - b);
            let u1 = pid.update_with_rate(rf - y1, 0.0, dt);
            integral += (1.0 - y2) * dt;
            let u2 = g.kp * (g.setpoint_weight - y2) + g.ki * integral;
            y1 += dt * (-y1 + u1);
            y2 += dt * (-y2 + u2);
            worst = worst.max((y1 - y2).abs());
        }
        assert!(
            worst < 2e-3,
            "prefilter and setpoint weighting differ by {worst}"
        );
        assert!((y1 - 1.0).abs() < 1e-3);
    }

    #[test]
    fn derivative_acts_on_measurement_not_reference() {
        let mut g = gains();
        g.kd = 1.0;
        g.ki = 0.0;
        g.output_min = -100.0;
        g.output_max = 100.0;
        let mut pid = Pid::new(g);
        pid.update(0.0, 0.0, 0.1);
        // A reference step: error jumps, measurement does not: no derivative kick.
        let u = pid.update(1.0, 0.0, 0.1);
        assert!((u - 2.0).abs() < 1e-12, "u = {u}");
    }

    #[test]
    fn retune_keeps_the_output_at_the_switch() {
        let mut p = Pid::new(gains());
        let mut out = 0.0;
        for k in 0..50 {
            out = p.update_with_rate(0.3 - 0.002 * k as f64, 0.01, 0.05);
        }
        let (e, r) = (0.3 - 0.002 * 49.0, 0.01);
        let mut q = p;
        q.retune(PidGains {
            kp: 1.5,
            ki: 0.7,
            kd: 0.2,
            ..gains()
        });
        // The next update at the same error and rate gives the same output (the integrator
        // moves by e·dt only).
        let before = p.update_with_rate(e, r, 0.05);
        let after = q.update_with_rate(e, r, 0.05);
        assert!((before - out).abs() < 0.05, "{before} {out}");
        assert!((after - before).abs() < 0.01, "{after} vs {before}");
    }
}
