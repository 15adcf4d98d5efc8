//! The identified models and the design models as plants for closed-loop simulation
//! (METHOD.md §7 step 4: the reference steps on the identified model before gains are emitted).

use super::plants::{Actuators, Plants};
use crate::control::Feedback;
use crate::sim::steps::Plant;
use crate::vehicle::Command;

fn sq(x: f64) -> f64 {
    x.abs() * x
}

/// One semi-implicit Euler step of the seed 2.33 servo, δ̈ = (−δ̇ + k(δ_ref − δ))/τ; `limited`
/// applies the position and rate limits (the identified model), without them the ideal servo
/// of the design's reference.
fn servo(a: &Actuators, s: &mut [f64; 2], reference: f64, h: f64, limited: bool) {
    let (lim, rate) = if limited {
        (
            a.fin_limit_rad,
            a.fin_rate_limit_rad_s.unwrap_or(f64::INFINITY),
        )
    } else {
        (f64::INFINITY, f64::INFINITY)
    };
    s[1] += h * (-s[1] + a.fin_k * (reference.clamp(-lim, lim) - s[0])) / a.fin_tau_s;
    s[1] = s[1].clamp(-rate, rate);
    s[0] = (s[0] + h * s[1]).clamp(-lim, lim);
}

/// The identified nonlinear models (surge, pitch, heave, yaw) with the identified actuator
/// dynamics and limits; kinematics ż = −u sin θ + w cos θ, ψ̇ = r. A missing model holds its
/// states still.
pub struct NonlinearPlant {
    surge: Option<Vec<f64>>,
    pitch: Option<Vec<f64>>,
    heave: Option<Vec<f64>>,
    yaw: Option<Vec<f64>>,
    act: Actuators,
    // States.
    u: f64,
    w: f64,
    q: f64,
    theta: f64,
    r: f64,
    psi: f64,
    z: f64,
    n: [f64; 2],
    de: [f64; 2],
    dr: [f64; 2],
}

impl NonlinearPlant {
    /// Trimmed at u0: the propeller speed from the surge model, θ from the pitch model's trim term.
    pub fn trimmed(p: &Plants, u0: f64, depth_m: f64) -> NonlinearPlant {
        let n0 = p
            .nonlinear
            .surge
            .as_ref()
            .and_then(|th| crate::ident::linear::speed_from_surge(th, u0).map(|v| v.2))
            .unwrap_or(0.0);
        let theta0 = p
            .nonlinear
            .pitch
            .as_ref()
            .map(|th| (-th[4] / th[2]).clamp(-0.5, 0.5).asin())
            .unwrap_or(0.0);
        NonlinearPlant {
            surge: p.nonlinear.surge.clone(),
            pitch: p.nonlinear.pitch.clone(),
            heave: p.nonlinear.heave.clone(),
            yaw: p.nonlinear.yaw.clone(),
            act: p.actuators.clone(),
            u: u0,
            w: 0.0,
            q: 0.0,
            theta: if theta0.is_finite() { theta0 } else { 0.0 },
            r: 0.0,
            psi: 0.0,
            z: depth_m,
            n: [n0, n0],
            de: [0.0; 2],
            dr: [0.0; 2],
        }
    }
}

impl Plant for NonlinearPlant {
    fn feedback(&self) -> Feedback {
        Feedback {
            u: self.u,
            z: self.z,
            theta: self.theta,
            q: self.q,
            psi: self.psi,
            r: self.r,
        }
    }

    fn advance(&mut self, cmd: &Command, dt: f64) {
        // Semi-implicit Euler at 200 Hz: the fastest dynamics (fin servo, τ ≈ 0.06 s) need it.
        let steps = (dt / 0.005).round().max(1.0) as usize;
        let h = dt / steps as f64;
        let a = self.act.clone();
        for _ in 0..steps {
            for (n, c) in self.n.iter_mut().zip([cmd.n1_rpm, cmd.n2_rpm]) {
                *n += h * (c.clamp(-a.max_rpm, a.max_rpm) - *n) / a.propeller_tau_s;
            }
            servo(&a, &mut self.de, cmd.elevator_rad, h, true);
            servo(&a, &mut self.dr, cmd.rudder_rad, h, true);
            let (u, de, dr) = (self.u, self.de[0], self.dr[0]);
            if let Some(th) = &self.surge {
                self.u +=
                    h * (th[0] * u + th[1] * sq(u) + th[2] * 0.5 * (sq(self.n[0]) + sq(self.n[1])));
            }
            if let Some(th) = &self.pitch {
                let q = self.q;
                self.q += h
                    * (th[0] * q
                        + th[1] * sq(q)
                        + th[2] * self.theta.sin()
                        + th[3] * u * u * de
                        + th[4]);
            }
            if let Some(th) = &self.heave {
                let w = self.w;
                self.w += h * (th[0] * w + th[1] * sq(w) + th[2] * u * self.q + th[3] * u * u * de);
            }
            if let Some(th) = &self.yaw {
                let r = self.r;
                self.r += h
                    * (th[0] * r
                        + th[1] * sq(r)
                        + th[2] * u * u * dr
                        + th[3] * (sq(self.n[0]) - sq(self.n[1])));
            }
            self.theta += h * self.q;
            self.psi += h * self.r;
            self.z += h * (-self.u * self.theta.sin() + self.w * self.theta.cos());
        }
    }
}

/// The identified linear models with the identified actuator dynamics, unsaturated: the
/// response the design predicts for the vehicle it was designed on (its reference). Deviations
/// from the operating point: u̇ = (K(n − n0) − (u − u0))/T; a2θ̈ + a1θ̇ + θ = Kδe;
/// ż = −u0θ + w with the linearised heave model ẇ = θ1w + θ3u0q + θ4u0²δe where it exists;
/// Tṙ + r = Kδr, ψ̇ = r; propellers ṅ = (n_ref − n)/τ_n, fins seed 2.33.
pub struct LinearPlant {
    speed: Option<(f64, f64, f64)>,
    pitch: Option<(f64, f64, f64)>,
    heading: Option<(f64, f64)>,
    heave: Option<Vec<f64>>,
    act: Actuators,
    u_op: f64,
    n_op: f64,
    u0: f64,
    u: f64,
    w: f64,
    q: f64,
    theta: f64,
    z: f64,
    r: f64,
    psi: f64,
    n: f64,
    de: [f64; 2],
    dr: [f64; 2],
}

impl LinearPlant {
    pub fn new(p: &Plants, u_start: f64, depth_m: f64) -> LinearPlant {
        let sp = p.speed.as_ref().ok();
        let (u_op, n_op) = sp.map(|s| (s.u0, s.n0_rpm)).unwrap_or((u_start, 0.0));
        let n_start = sp.map(|s| n_op + (u_start - u_op) / s.k).unwrap_or(0.0);
        LinearPlant {
            speed: sp.map(|s| (s.k, s.t_s, s.u0)),
            pitch: p.pitch.as_ref().ok().map(|s| (s.k, s.a1, s.a2)),
            heading: p.heading.as_ref().ok().map(|s| (s.k, s.t_s)),
            heave: p.nonlinear.heave.clone(),
            act: p.actuators.clone(),
            u_op,
            n_op,
            u0: u_start,
            u: u_start,
            w: 0.0,
            q: 0.0,
            theta: 0.0,
            z: depth_m,
            r: 0.0,
            psi: 0.0,
            n: n_start,
            de: [0.0; 2],
            dr: [0.0; 2],
        }
    }
}

impl Plant for LinearPlant {
    fn feedback(&self) -> Feedback {
        Feedback {
            u: self.u,
            z: self.z,
            theta: self.theta,
            q: self.q,
            psi: self.psi,
            r: self.r,
        }
    }

    fn advance(&mut self, cmd: &Command, dt: f64) {
        let steps = (dt / 0.005).round().max(1.0) as usize;
        let h = dt / steps as f64;
        let a = self.act.clone();
        for _ in 0..steps {
            self.n += h * (0.5 * (cmd.n1_rpm + cmd.n2_rpm) - self.n) / a.propeller_tau_s;
            servo(&a, &mut self.de, cmd.elevator_rad, h, false);
            servo(&a, &mut self.dr, cmd.rudder_rad, h, false);
            if let Some((k, t, _)) = self.speed {
                self.u += h * (k * (self.n - self.n_op) - (self.u - self.u_op)) / t;
            }
            if let Some((k, a1, a2)) = self.pitch {
                let qd = (k * self.de[0] - a1 * self.q - self.theta) / a2;
                if let Some(th) = &self.heave {
                    self.w += h
                        * (th[0] * self.w
                            + th[2] * self.u0 * self.q
                            + th[3] * self.u0 * self.u0 * self.de[0]);
                }
                self.q += h * qd;
                self.theta += h * self.q;
            }
            if let Some((k, t)) = self.heading {
                self.r += h * (k * self.dr[0] - self.r) / t;
                self.psi += h * self.r;
            }
            self.z += h * (-self.u0 * self.theta + self.w);
        }
    }
}
