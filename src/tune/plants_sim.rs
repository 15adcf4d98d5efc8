//! The identified models and the design models as plants for closed-loop simulation
//! (docs/method.md §7 step 4: the reference steps on the identified model before gains are emitted).

use std::collections::VecDeque;

use super::plants::{ActuatorModel, Plants, VehicleLimits};
use crate::control::Feedback;
use crate::ident::dataset::Signal;
use crate::ident::models::Named;
use crate::ident::structures::Nonlinear;
use crate::sim::steps::Plant;
use crate::vehicle::Command;

/// An actuator in closed loop: its identified dynamics with the dead time (a delay line at the
/// command rate), and, when `limits` is given, its position and rate limits.
#[derive(Debug, Clone)]
pub struct Actuator {
    model: ActuatorModel,
    limits: Option<(f64, f64)>,
    rate: f64,
    x: f64,
    v: f64,
    queue: VecDeque<f64>,
}

impl Actuator {
    pub fn new(
        model: &ActuatorModel,
        x0: f64,
        limits: Option<(f64, f64)>,
        rate: Option<f64>,
    ) -> Actuator {
        Actuator {
            model: model.clone(),
            rate: if limits.is_some() {
                rate.or(model.rate_limit).unwrap_or(f64::INFINITY)
            } else {
                f64::INFINITY
            },
            limits,
            x: x0,
            v: 0.0,
            queue: VecDeque::new(),
        }
    }

    /// Takes the command held over the next `dt` s; returns the (delayed) command to follow.
    fn delayed(&mut self, cmd: f64, dt: f64) -> f64 {
        let n = (self.model.delay_s / dt).round() as usize;
        self.queue.push_back(cmd);
        if self.queue.len() > n {
            self.queue.pop_front().unwrap_or(cmd)
        } else {
            // Before the line fills, the actuator holds its initial reference.
            self.x
        }
    }

    /// One semi-implicit Euler step of `h` towards `reference`.
    fn step(&mut self, reference: f64, h: f64) {
        let (lo, hi) = self.limits.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
        let r = reference.clamp(lo, hi);
        let m = &self.model;
        if m.order == 2 {
            self.v += h * (-self.v + m.k * (r - self.x)) / m.tau_s;
        } else {
            self.v = (r - self.x) / m.tau_s.max(h);
        }
        self.v = self.v.clamp(-self.rate, self.rate);
        self.x = (self.x + h * self.v).clamp(lo, hi);
    }
}

/// Advances the actuators and a model's equations over `dt` at 200 Hz.
fn substeps(dt: f64) -> (usize, f64) {
    let steps = (dt / 0.005).round().max(1.0) as usize;
    (steps, dt / steps as f64)
}

/// A nonlinear model with the terms the data chose, driven by the plant's own state.
struct Model {
    structure: Nonlinear,
    theta: Vec<f64>,
}

impl Model {
    fn new(name: &str, params: &Option<Named>) -> Option<Model> {
        let params = params.as_ref()?;
        let names: Vec<&str> = params.keys().map(|k| k.as_str()).collect();
        let structure = Nonlinear::named(name)?.with_terms(&names);
        let theta = structure.terms.iter().map(|t| params[t.name]).collect();
        Some(Model { structure, theta })
    }
}

/// The identified nonlinear models (surge, pitch, heave, yaw, with the terms the data chose)
/// with the identified actuator dynamics and limits; kinematics ż = −u sin θ + w cos θ, ψ̇ = r.
/// A missing model holds its states still.
pub struct NonlinearPlant {
    surge: Option<Model>,
    pitch: Option<Model>,
    heave: Option<Model>,
    yaw: Option<Model>,
    prop: Option<[Actuator; 2]>,
    elevator: Option<Actuator>,
    rudder: Option<Actuator>,
    /// The propeller command, followed at once where no propeller model exists.
    n_cmd: [f64; 2],
    // States.
    u: f64,
    w: f64,
    q: f64,
    theta: f64,
    r: f64,
    psi: f64,
    z: f64,
}

fn fin(a: &Result<ActuatorModel, String>, l: &VehicleLimits, limited: bool) -> Option<Actuator> {
    a.as_ref().ok().map(|m| {
        Actuator::new(
            m,
            0.0,
            limited.then_some((-l.fin_limit_rad, l.fin_limit_rad)),
            l.fin_rate_rad_s,
        )
    })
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
            .map(|th| {
                let g = |n: &str| th.get(n).copied().unwrap_or(0.0);
                (-g("th5") / g("th3")).clamp(-0.5, 0.5).asin()
            })
            .unwrap_or(0.0);
        let l = &p.limits;
        NonlinearPlant {
            surge: Model::new("surge", &p.nonlinear.surge),
            pitch: Model::new("pitch", &p.nonlinear.pitch),
            heave: Model::new("heave", &p.nonlinear.heave),
            yaw: Model::new("yaw", &p.nonlinear.yaw),
            prop: p.propeller.as_ref().ok().map(|m| {
                let a = Actuator::new(m, n0, Some((l.min_rpm, l.max_rpm)), None);
                [a.clone(), a]
            }),
            elevator: fin(&p.elevator, l, true),
            rudder: fin(&p.rudder, l, true),
            n_cmd: [n0, n0],
            u: u0,
            w: 0.0,
            q: 0.0,
            theta: if theta0.is_finite() { theta0 } else { 0.0 },
            r: 0.0,
            psi: 0.0,
            z: depth_m,
        }
    }

    fn signal(&self, s: Signal) -> f64 {
        let act = |a: &Option<Actuator>| a.as_ref().map(|a| a.x).unwrap_or(0.0);
        let prop = |i: usize| self.prop.as_ref().map(|p| p[i].x).unwrap_or(self.n_cmd[i]);
        match s {
            Signal::U => self.u,
            Signal::W => self.w,
            Signal::Q => self.q,
            Signal::R => self.r,
            Signal::Theta => self.theta,
            Signal::Psi => self.psi,
            Signal::Z => self.z,
            Signal::N1 => prop(0),
            Signal::N2 => prop(1),
            Signal::Elevator => act(&self.elevator),
            Signal::Rudder => act(&self.rudder),
            _ => 0.0,
        }
    }
}

impl Plant for NonlinearPlant {
    fn feedback(&self) -> Feedback {
        // No sway or roll model: v = p = 0 (the yaw model's u·v and p·q terms rest).
        Feedback {
            u: self.u,
            v: 0.0,
            p: 0.0,
            z: self.z,
            theta: self.theta,
            q: self.q,
            psi: self.psi,
            r: self.r,
        }
    }

    fn advance(&mut self, cmd: &Command, dt: f64) {
        // Semi-implicit Euler at 200 Hz: the fastest dynamics (fin servos) need it.
        let (steps, h) = substeps(dt);
        self.n_cmd = [cmd.n1_rpm, cmd.n2_rpm];
        let n_ref = self
            .prop
            .as_mut()
            .map(|p| [p[0].delayed(cmd.n1_rpm, dt), p[1].delayed(cmd.n2_rpm, dt)]);
        let de_ref = self
            .elevator
            .as_mut()
            .map(|a| a.delayed(cmd.elevator_rad, dt));
        let dr_ref = self.rudder.as_mut().map(|a| a.delayed(cmd.rudder_rad, dt));
        for _ in 0..steps {
            if let (Some(p), Some(r)) = (self.prop.as_mut(), n_ref) {
                p[0].step(r[0], h);
                p[1].step(r[1], h);
            }
            if let (Some(a), Some(r)) = (self.elevator.as_mut(), de_ref) {
                a.step(r, h);
            }
            if let (Some(a), Some(r)) = (self.rudder.as_mut(), dr_ref) {
                a.step(r, h);
            }
            let get = |s: Signal| self.signal(s);
            let rate = |m: &Option<Model>| {
                m.as_ref()
                    .map(|m| m.structure.rate(&m.theta, &get))
                    .unwrap_or(0.0)
            };
            let (du, dq, dw, dr) = (
                rate(&self.surge),
                rate(&self.pitch),
                rate(&self.heave),
                rate(&self.yaw),
            );
            self.u += h * du;
            self.q += h * dq;
            self.w += h * dw;
            self.r += h * dr;
            self.theta += h * self.q;
            self.psi += h * self.r;
            self.z += h * (-self.u * self.theta.sin() + self.w * self.theta.cos());
        }
    }
}

/// The identified linear models with the identified actuator dynamics, unsaturated: the
/// response the design predicts for the vehicle it was designed on (its reference). Deviations
/// from the operating point: u̇ = (K(n − n0) − (u − u0))/T (n the propeller speed, or its
/// command where the speed model already holds the propeller lag); a2θ̈ + a1θ̇ + θ = Kδe;
/// ż = −u0θ + w with the linearised heave model ẇ = θ1w + θ3u0q + θ4u0²δe where it exists;
/// Tṙ + r = Kδr, ψ̇ = r. Without a linear heading model, the yaw model the linearised heading
/// law inverts, at u0 with v = p = D = 0 (ṙ = θ1r + θ2|r|r + θ3u0²δr): with that law the
/// design's ψ̈ = v behind the rudder servo. Without a linear pitch model, likewise the pitch
/// model the linearised pitch law inverts, at u0 (q̇ = θ1q + θ2|q|q + θ3 sin θ + θ4u0²δe + θ5,
/// from its trim θ0 = asin(−θ5/θ3)). Without a linear speed model, likewise the surge
/// model the linearised speed law inverts (u̇ = θ1u + θ2|u|u + θ3|n|n, θ3 as the law takes it)
/// behind the propeller's lag: with that law the design's u̇ = v.
pub struct LinearPlant {
    speed: Option<(f64, f64, f64)>,
    /// θ1, θ2, θ3 of the surge model (used only without `speed`).
    surge: Option<(f64, f64, f64)>,
    pitch: Option<(f64, f64, f64)>,
    /// θ1, θ2, θ3, θ4·u0² and θ5 of the pitch model (used only without `pitch`).
    pitch_law: Option<[f64; 5]>,
    heading: Option<(f64, f64)>,
    /// θ1, θ2 and θ3·u0² of the yaw model (used only without `heading`).
    yaw: Option<(f64, f64, f64)>,
    heave: Option<Named>,
    prop: Option<Actuator>,
    elevator: Option<Actuator>,
    rudder: Option<Actuator>,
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
}

impl LinearPlant {
    pub fn new(p: &Plants, u_start: f64, depth_m: f64) -> LinearPlant {
        let sp = p.speed.as_ref().ok();
        let (u_op, n_op) = sp.map(|s| (s.u0, s.n0_rpm)).unwrap_or((u_start, 0.0));
        let surge = surge_terms(p);
        let n_start = match (sp, surge) {
            (Some(s), _) => n_op + (u_start - u_op) / s.k,
            (None, Some((t1, t2, t3))) => (-(t1 * u_start + t2 * u_start.abs() * u_start) / t3)
                .max(0.0)
                .sqrt(),
            (None, None) => 0.0,
        };
        let with_prop = sp.map_or(surge.is_some(), |s| !s.includes_propeller);
        let pitch_law = pitch_terms(p, u_start);
        let theta0 = pitch_law
            .map(|[_, _, t3, _, t5]| (-t5 / t3).clamp(-0.5, 0.5).asin())
            .unwrap_or(0.0);
        LinearPlant {
            speed: sp.map(|s| (s.k, s.t_s, s.u0)),
            surge,
            pitch: p.pitch.as_ref().ok().map(|s| (s.k, s.a1, s.a2)),
            pitch_law,
            heading: p.heading.as_ref().ok().map(|s| (s.k, s.t_s)),
            yaw: p
                .nonlinear
                .yaw
                .as_ref()
                .filter(|_| p.heading.is_err())
                .map(|y| {
                    let th = |n: &str| y.get(n).copied().filter(|v| v.is_finite()).unwrap_or(0.0);
                    (th("th1"), th("th2"), th("th3") * u_start * u_start)
                }),
            heave: p.nonlinear.heave.clone(),
            prop: p
                .propeller
                .as_ref()
                .ok()
                .filter(|_| with_prop)
                .map(|m| Actuator::new(m, n_start, None, None)),
            elevator: fin(&p.elevator, &p.limits, false),
            rudder: fin(&p.rudder, &p.limits, false),
            u_op,
            n_op,
            u0: u_start,
            u: u_start,
            w: 0.0,
            q: 0.0,
            theta: theta0,
            z: depth_m,
            r: 0.0,
            psi: 0.0,
            n: n_start,
        }
    }
}

/// The surge model's θ1, θ2, θ3 as the linearised speed law takes them, where there is no
/// linear speed model and the surge model has a thrust term.
fn surge_terms(p: &Plants) -> Option<(f64, f64, f64)> {
    let s = p.nonlinear.surge.as_ref().filter(|_| p.speed.is_err())?;
    let th = |n: &str| s.get(n).copied().filter(|v| v.is_finite()).unwrap_or(0.0);
    let t3 = th("th3");
    (t3 > 0.0).then_some((th("th1"), th("th2"), t3))
}

/// The pitch model's θ1, θ2, θ3, θ4·u0², θ5 as the linearised pitch law takes them, where there
/// is no linear pitch model and the pitch model has a restoring and an elevator term.
fn pitch_terms(p: &Plants, u0: f64) -> Option<[f64; 5]> {
    let m = p.nonlinear.pitch.as_ref().filter(|_| p.pitch.is_err())?;
    let th = |n: &str| m.get(n).copied().filter(|v| v.is_finite()).unwrap_or(0.0);
    let (t3, t4) = (th("th3"), th("th4"));
    (t3 < 0.0 && t4 != 0.0).then_some([th("th1"), th("th2"), t3, t4 * u0 * u0, th("th5")])
}

impl Plant for LinearPlant {
    fn feedback(&self) -> Feedback {
        // No sway or roll model: v = p = 0 (the yaw model's u·v and p·q terms rest).
        Feedback {
            u: self.u,
            v: 0.0,
            p: 0.0,
            z: self.z,
            theta: self.theta,
            q: self.q,
            psi: self.psi,
            r: self.r,
        }
    }

    fn advance(&mut self, cmd: &Command, dt: f64) {
        let (steps, h) = substeps(dt);
        let n_cmd = 0.5 * (cmd.n1_rpm + cmd.n2_rpm);
        let n_ref = self.prop.as_mut().map(|a| a.delayed(n_cmd, dt));
        let de_ref = self
            .elevator
            .as_mut()
            .map(|a| a.delayed(cmd.elevator_rad, dt));
        let dr_ref = self.rudder.as_mut().map(|a| a.delayed(cmd.rudder_rad, dt));
        let th = |p: &Named, n: &str| p.get(n).copied().unwrap_or(0.0);
        for _ in 0..steps {
            self.n = match (self.prop.as_mut(), n_ref) {
                (Some(a), Some(r)) => {
                    a.step(r, h);
                    a.x
                }
                _ => n_cmd,
            };
            let mut de = 0.0;
            if let (Some(a), Some(r)) = (self.elevator.as_mut(), de_ref) {
                a.step(r, h);
                de = a.x;
            }
            let mut dr = 0.0;
            if let (Some(a), Some(r)) = (self.rudder.as_mut(), dr_ref) {
                a.step(r, h);
                dr = a.x;
            }
            if let Some((k, t, _)) = self.speed {
                self.u += h * (k * (self.n - self.n_op) - (self.u - self.u_op)) / t;
            } else if let Some((t1, t2, t3)) = self.surge {
                self.u +=
                    h * (t1 * self.u + t2 * self.u.abs() * self.u + t3 * self.n.abs() * self.n);
            }
            let qd = match (self.pitch, self.pitch_law) {
                (Some((k, a1, a2)), _) => Some((k * de - a1 * self.q - self.theta) / a2),
                (None, Some([t1, t2, t3, b, t5])) => {
                    let q = self.q;
                    Some(t1 * q + t2 * q.abs() * q + t3 * self.theta.sin() + b * de + t5)
                }
                (None, None) => None,
            };
            if let Some(qd) = qd {
                if let Some(p) = &self.heave {
                    self.w += h
                        * (th(p, "th1") * self.w
                            + th(p, "th3") * self.u0 * self.q
                            + th(p, "th4") * self.u0 * self.u0 * de);
                }
                self.q += h * qd;
                self.theta += h * self.q;
            }
            if let Some((k, t)) = self.heading {
                self.r += h * (k * dr - self.r) / t;
                self.psi += h * self.r;
            } else if let Some((th1, th2, b)) = self.yaw {
                self.r += h * (th1 * self.r + th2 * self.r.abs() * self.r + b * dr);
                self.psi += h * self.r;
            }
            self.z += h * (-self.u0 * self.theta + self.w);
        }
    }
}
