//! Closed-loop reference steps: the vehicle's own controllers (src/control) run at the command
//! rate on a plant (the truth simulator, an identified model, or the design's linear model),
//! and the response is scored (docs/method.md §7 step 4, §8).

use serde::{Deserialize, Serialize};

use crate::control::{Autopilot, Feedback, GainSet, References};
use crate::vehicle::dynamics::{ix, trim_rpm, FinDelay, State};
use crate::vehicle::{Command, Vehicle};

/// A plant the controllers can fly.
pub trait Plant {
    fn feedback(&self) -> Feedback;
    /// Advances by `dt` s with the command held.
    fn advance(&mut self, cmd: &Command, dt: f64);
}

use crate::base::Loop;

/// One reference step: the loop, its amplitude (m/s, m or rad), the cruise speed it starts
/// from (for speed: the middle of the step), and how long it is watched.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepTest {
    pub lp: Loop,
    pub amplitude: f64,
    pub u0: f64,
    pub horizon_s: f64,
}

impl StepTest {
    /// The speed the vehicle cruises at before the step.
    pub fn start_speed(&self) -> f64 {
        match self.lp {
            Loop::Speed => self.u0 - 0.5 * self.amplitude,
            Loop::Depth | Loop::Heading | Loop::Pitch => self.u0,
        }
    }
}

/// A response: time (s from the step), the controlled output, its reference, and the loop's
/// actuator command with its limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Response {
    pub t_s: Vec<f64>,
    pub y: Vec<f64>,
    pub y0: f64,
    pub reference: f64,
    pub command: Vec<f64>,
    pub command_limit: f64,
    /// The command's operating value before the step (the actuator's trim).
    pub command0: f64,
    /// How the autopilot got there, per sample: the rudder angle (rad), the propeller
    /// difference Δn (RPM) and the schedule's factor on the fin gains.
    #[serde(default)]
    pub rudder_rad: Vec<f64>,
    #[serde(default)]
    pub dn_rpm: Vec<f64>,
    #[serde(default)]
    pub fin_gain_factor: Vec<f64>,
}

/// Step-response figures.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub overshoot_pct: f64,
    /// 10–90 % rise time, s.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub rise_time_s: f64,
    /// Time after which the output stays within 2 % of the step, s.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub settling_time_s: f64,
    /// Largest |command|, in % of its limit.
    pub actuator_peak_pct: f64,
    /// Time with |command| at its limit, s.
    pub saturated_s: f64,
}

impl Response {
    pub fn metrics(&self) -> StepMetrics {
        let d = self.reference - self.y0;
        let n: Vec<f64> = self.y.iter().map(|y| (y - self.y0) / d).collect();
        let first = |level: f64| {
            self.t_s
                .iter()
                .zip(&n)
                .find(|(_, v)| **v >= level)
                .map(|(t, _)| *t)
        };
        let rise = match (first(0.1), first(0.9)) {
            (Some(a), Some(b)) => b - a,
            _ => f64::NAN,
        };
        let peak = n.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let settle = self
            .t_s
            .iter()
            .zip(&n)
            .rev()
            .find(|(_, v)| (*v - 1.0).abs() > 0.02)
            .map(|(t, _)| *t)
            .unwrap_or(0.0);
        let settled = n.last().is_some_and(|v| (v - 1.0).abs() <= 0.02);
        let dt = if self.t_s.len() > 1 {
            self.t_s[1] - self.t_s[0]
        } else {
            0.0
        };
        let peak_cmd = self.command.iter().map(|c| c.abs()).fold(0.0, f64::max);
        let saturated = self
            .command
            .iter()
            .filter(|c| c.abs() >= self.command_limit * 0.999)
            .count() as f64
            * dt;
        StepMetrics {
            overshoot_pct: 100.0 * (peak - 1.0).max(0.0),
            rise_time_s: rise,
            settling_time_s: if settled { settle } else { f64::NAN },
            actuator_peak_pct: 100.0 * peak_cmd / self.command_limit,
            saturated_s: saturated,
        }
    }

    /// Normalised ISE against a reference response on the same time grid:
    /// ∫(y − y_ref)² dt / ∫(y_ref − r)² dt, the squared deviation from the reference response as
    /// a fraction of the reference's own squared tracking error (its transient). 0 is a perfect
    /// match; 1 means the deviation is as large as the whole reference transient.
    pub fn normalised_ise(&self, reference: &Response) -> f64 {
        let n = self.y.len().min(reference.y.len());
        if n == 0 {
            return f64::NAN;
        }
        // Both measured from their own starting point, towards the same step.
        let step = reference.reference - reference.y0;
        let e: f64 = (0..n)
            .map(|k| ((self.y[k] - self.y0) - (reference.y[k] - reference.y0)).powi(2))
            .sum();
        let r: f64 = (0..n)
            .map(|k| ((reference.y[k] - reference.y0) - step).powi(2))
            .sum();
        if r > 0.0 {
            e / r
        } else {
            f64::NAN
        }
    }
}

/// The actuator limits a step's command is judged against.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepLimits {
    pub fin_rad: f64,
    pub min_rpm: f64,
    pub max_rpm: f64,
}

impl Response {
    /// The largest fraction of the actuator's room (between its trim before the step and the
    /// limit in the direction it moved) that the step used; above 1 the command hit the limit.
    pub fn room_used(&self, lo: f64, hi: f64) -> f64 {
        let c0 = self.command0;
        let up = self.command.iter().fold(c0, |m, c| m.max(*c)) - c0;
        let down = c0 - self.command.iter().fold(c0, |m, c| m.min(*c));
        let room_up = (hi - c0).max(1e-12);
        let room_down = (c0 - lo).max(1e-12);
        (up / room_up).max(down / room_down)
    }
    /// The command at the end of the step (its new trim).
    pub fn final_command(&self) -> f64 {
        self.command.last().copied().unwrap_or(self.command0)
    }
}

/// Runs one reference step on `plant` with `gains`: the loops hold their references for
/// `settle_s` first (integrators settle), then the step is applied and watched.
pub fn run_step(
    plant: &mut dyn Plant,
    gains: &GainSet,
    test: &StepTest,
    limits: &StepLimits,
) -> Response {
    let (fin_limit, max_rpm) = (limits.fin_rad, limits.max_rpm);
    let rate = 20.0;
    let dt = 1.0 / rate;
    let settle_s = 40.0;
    let mut autopilot = Autopilot::new(gains);
    let fb0 = plant.feedback();
    let (u_ref0, z_ref0, psi_ref0) = (test.start_speed(), fb0.z, fb0.psi);
    let theta_ref0 = fb0.theta;
    let mut out = Response {
        t_s: vec![],
        y: vec![],
        y0: 0.0,
        reference: 0.0,
        command: vec![],
        command_limit: match test.lp {
            Loop::Speed => max_rpm,
            Loop::Depth | Loop::Heading | Loop::Pitch => fin_limit,
        },
        command0: 0.0,
        rudder_rad: vec![],
        dn_rpm: vec![],
        fin_gain_factor: vec![],
    };
    let steps_settle = (settle_s * rate) as usize;
    let steps = (test.horizon_s * rate) as usize;
    for k in 0..steps_settle + steps {
        let stepped = k >= steps_settle;
        let fb = plant.feedback();
        let (mut u_ref, mut z_ref, mut psi_ref, mut theta_ref) =
            (u_ref0, z_ref0, psi_ref0, theta_ref0);
        if stepped {
            match test.lp {
                Loop::Speed => u_ref += test.amplitude,
                Loop::Depth => z_ref += test.amplitude,
                Loop::Heading => psi_ref += test.amplitude,
                Loop::Pitch => theta_ref += test.amplitude,
            }
        }
        let refs = References {
            u: u_ref,
            z: z_ref,
            psi: psi_ref,
            theta: (test.lp == Loop::Pitch).then_some(theta_ref),
            theta_offset: 0.0,
        };
        let a = autopilot.update(&refs, &fb, None, dt);
        let cmd = a.command;
        let (y, c) = match test.lp {
            Loop::Speed => (fb.u, a.common_rpm),
            Loop::Depth => (fb.z, cmd.elevator_rad),
            Loop::Heading => (fb.psi, cmd.rudder_rad),
            Loop::Pitch => (fb.theta, cmd.elevator_rad),
        };
        if k + 1 == steps_settle {
            out.y0 = y;
            out.command0 = c;
        }
        if stepped {
            out.t_s.push((k - steps_settle) as f64 * dt);
            out.y.push(y);
            out.command.push(c);
            out.rudder_rad.push(a.allocation.rudder_rad);
            out.dn_rpm.push(a.allocation.dn_rpm);
            out.fin_gain_factor.push(a.fin_gain_factor);
        }
        plant.advance(&cmd, dt);
    }
    // The reference is where the step asked to go, from where the output stood.
    out.reference = match test.lp {
        Loop::Speed => u_ref0 + test.amplitude,
        Loop::Depth => z_ref0 + test.amplitude,
        Loop::Heading => psi_ref0 + test.amplitude,
        Loop::Pitch => theta_ref0 + test.amplitude,
    };
    out
}

/// The truth simulator as a plant, trimmed for straight and level flight at `u0`. Its fin
/// commands pass through the vehicle's dead time, as in a recording.
pub struct TruthPlant {
    pub vehicle: Vehicle,
    pub x: State,
    fin_delay: FinDelay,
}

impl TruthPlant {
    pub fn trimmed(vehicle: Vehicle, u0: f64, depth_m: f64) -> TruthPlant {
        let n0 = trim_rpm(&vehicle, u0).unwrap_or(0.0);
        let mut x = vehicle.cruise_state(u0, n0);
        x[ix::Z] = depth_m;
        let fin_delay = vehicle.fin_delay(&Command::default());
        TruthPlant {
            vehicle,
            x,
            fin_delay,
        }
    }
}

impl Plant for TruthPlant {
    fn feedback(&self) -> Feedback {
        let x = &self.x;
        Feedback {
            u: x[ix::U],
            v: x[ix::V],
            z: x[ix::Z],
            theta: x[ix::THETA],
            p: x[ix::P],
            q: x[ix::Q],
            psi: x[ix::PSI],
            r: x[ix::R],
        }
    }
    fn advance(&mut self, cmd: &Command, dt: f64) {
        let n = (dt / self.vehicle.h).round().max(1.0) as usize;
        for _ in 0..n {
            let applied = self.fin_delay.apply(cmd);
            self.vehicle.step(&mut self.x, &applied);
        }
    }
}
