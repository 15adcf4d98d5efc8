//! Model structures (METHOD.md §3), each linear in its parameters so that LS and IV apply:
//! how to form its regression rows from data, and how to simulate it from measured inputs.

use std::collections::BTreeMap;

use super::dataset::Signal;
use super::models::Param;

/// The data of one contiguous piece of a segment: raw (as measured, on the grid) and low-passed.
#[derive(Debug, Clone)]
pub struct Piece {
    pub segment: usize,
    pub start: usize,
    pub h: f64,
    pub raw: BTreeMap<Signal, Vec<f64>>,
    pub filt: BTreeMap<Signal, Vec<f64>>,
}

impl Piece {
    pub fn len(&self) -> usize {
        self.raw.values().next().map(|v| v.len()).unwrap_or(0)
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    fn r(&self, s: Signal) -> &[f64] {
        self.raw.get(&s).map(|v| v.as_slice()).unwrap_or(&[])
    }
    fn f(&self, s: Signal) -> &[f64] {
        self.filt.get(&s).map(|v| v.as_slice()).unwrap_or(&[])
    }
}

pub struct ParamSpec {
    pub name: &'static str,
    pub unit: &'static str,
    pub meaning: &'static str,
}

const fn spec(name: &'static str, unit: &'static str, meaning: &'static str) -> ParamSpec {
    ParamSpec {
        name,
        unit,
        meaning,
    }
}

/// A model structure.
pub trait Structure {
    fn name(&self) -> &'static str;
    fn family(&self) -> &'static str;
    fn equation(&self) -> &'static str;
    /// The output the Fit is computed on.
    fn output(&self) -> Signal;
    fn params(&self) -> Vec<ParamSpec>;
    /// The signals it needs.
    fn signals(&self) -> Vec<Signal>;
    /// Whether the regression uses the low-passed derivative (continuous time) or raw samples (ARX).
    fn continuous(&self) -> bool {
        true
    }
    /// Regression rows (φ, y) of a piece. With `sim` (the simulated output of an earlier model
    /// of this structure) the measured states in φ are replaced by it: the IV instruments.
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>);
    /// The simulated output from the measured initial state, driven by the measured inputs.
    fn simulate(&self, theta: &[f64], p: &Piece) -> Vec<f64>;
    /// The measured output the simulation is compared with (same samples as `simulate`).
    fn measured(&self, p: &Piece) -> Vec<f64> {
        p.r(self.output()).to_vec()
    }
    /// Sample period of the structure's rows and simulation, s.
    fn period(&self, h: f64) -> f64 {
        h
    }
    /// The simulated state that replaces the measured one in the instruments (the regression's
    /// own state; for most structures the output itself).
    fn instrument_state(&self, theta: &[f64], p: &Piece) -> Vec<f64> {
        self.simulate(theta, p)
    }
    /// Quantities derived from θ, with standard errors by first-order propagation of the
    /// parameter covariance `cov` (p×p, row-major).
    fn derived(&self, _theta: &[f64], _cov: &[f64], _h: f64) -> Vec<Param> {
        Vec::new()
    }
}

fn sq(x: f64) -> f64 {
    x.abs() * x
}

/// Rows k = 1..n−1 of a continuous-time structure: y = derivative of the filtered state.
fn continuous_rows(
    p: &Piece,
    state: Signal,
    sim: Option<&[f64]>,
    row: impl Fn(usize, f64) -> Vec<f64>,
) -> (Vec<Vec<f64>>, Vec<f64>) {
    let x = p.f(state);
    let n = x.len();
    let mut phi = Vec::with_capacity(n);
    let mut y = Vec::with_capacity(n);
    for k in 1..n.saturating_sub(1) {
        let s = match sim {
            Some(v) => v[k],
            None => x[k],
        };
        phi.push(row(k, s));
        y.push((x[k + 1] - x[k - 1]) / (2.0 * p.h));
    }
    (phi, y)
}

/// Integrates ẋ = f(k, x) by Heun's method with inputs held over each step, from x0.
fn integrate(n: usize, h: f64, x0: f64, f: impl Fn(usize, f64) -> f64) -> Vec<f64> {
    let mut out = Vec::with_capacity(n);
    let mut x = x0;
    for k in 0..n {
        out.push(x);
        let k1 = f(k, x);
        let k2 = f(k, x + h * k1);
        x += 0.5 * h * (k1 + k2);
        if !x.is_finite() || x.abs() > 1e6 {
            x = f64::NAN;
        }
    }
    out
}

/// Propellers: feedback if measured, else command.
fn thrust_inputs(p: &Piece, filtered: bool) -> (&[f64], &[f64]) {
    let pick = |s: Signal| if filtered { p.f(s) } else { p.r(s) };
    (pick(Signal::N1), pick(Signal::N2))
}

/// Surge (METHOD.md §3.2, seed 2.37a): u̇ = θ1·u + θ2·|u|u + θ3·(|n1|n1 + |n2|n2)/2.
pub struct Surge;

impl Structure for Surge {
    fn name(&self) -> &'static str {
        "surge"
    }
    fn family(&self) -> &'static str {
        "nonlinear"
    }
    fn equation(&self) -> &'static str {
        "u' = th1 u + th2 |u|u + th3 (|n1|n1 + |n2|n2)/2"
    }
    fn output(&self) -> Signal {
        Signal::U
    }
    fn params(&self) -> Vec<ParamSpec> {
        vec![
            spec(
                "th1",
                "1/s",
                "X_u/(m - X_udot), with the thrust's speed dependence",
            ),
            spec("th2", "1/m", "X_uu/(m - X_udot)"),
            spec("th3", "(m/s^2)/RPM^2", "2 X_prop/(m - X_udot) (seed 2.37a)"),
        ]
    }
    fn signals(&self) -> Vec<Signal> {
        vec![Signal::U, Signal::N1, Signal::N2]
    }
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let (n1, n2) = thrust_inputs(p, true);
        continuous_rows(p, Signal::U, sim, |k, u| {
            vec![u, sq(u), 0.5 * (sq(n1[k]) + sq(n2[k]))]
        })
    }
    fn simulate(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        let (n1, n2) = thrust_inputs(p, false);
        let u0 = p.f(Signal::U)[0];
        integrate(p.len(), p.h, u0, |k, u| {
            th[0] * u + th[1] * sq(u) + th[2] * 0.5 * (sq(n1[k]) + sq(n2[k]))
        })
    }
}

/// Pitch (METHOD.md §3.2, seed 2.37e): q̇ = θ1·q + θ2·|q|q + θ3·sin θ + θ4·u²δe + θ5, with
/// θ̇ = q cos φ − r sin φ known; the Fit is on θ.
pub struct Pitch;

impl Pitch {
    fn qdot(th: &[f64], q: f64, theta: f64, u: f64, de: f64) -> f64 {
        th[0] * q + th[1] * sq(q) + th[2] * theta.sin() + th[3] * u * u * de + th[4]
    }

    /// Simulates (q, θ).
    pub fn simulate_states(th: &[f64], p: &Piece) -> (Vec<f64>, Vec<f64>) {
        let (u, de, phi, r) = (
            p.r(Signal::U),
            p.r(Signal::Elevator),
            p.r(Signal::Phi),
            p.r(Signal::R),
        );
        let n = p.len();
        let (mut q, mut theta) = (p.f(Signal::Q)[0], p.f(Signal::Theta)[0]);
        let (mut qs, mut ts) = (Vec::with_capacity(n), Vec::with_capacity(n));
        let h = p.h;
        for k in 0..n {
            qs.push(q);
            ts.push(theta);
            let (c, s) = (phi[k].cos(), phi[k].sin());
            let f = |q: f64, t: f64| (Self::qdot(th, q, t, u[k], de[k]), q * c - r[k] * s);
            let (a1, b1) = f(q, theta);
            let (a2, b2) = f(q + h * a1, theta + h * b1);
            q += 0.5 * h * (a1 + a2);
            theta += 0.5 * h * (b1 + b2);
            if !(q.is_finite() && theta.is_finite()) || q.abs() > 1e3 {
                q = f64::NAN;
                theta = f64::NAN;
            }
        }
        (qs, ts)
    }
}

impl Structure for Pitch {
    fn name(&self) -> &'static str {
        "pitch"
    }
    fn family(&self) -> &'static str {
        "nonlinear"
    }
    fn equation(&self) -> &'static str {
        "q' = th1 q + th2 |q|q + th3 sin(theta) + th4 u^2 de + th5;  theta' = q cos(phi) - r sin(phi)"
    }
    fn output(&self) -> Signal {
        Signal::Theta
    }
    fn params(&self) -> Vec<ParamSpec> {
        vec![
            spec("th1", "1/s", "M_q/(I_y - M_qdot)"),
            spec("th2", "1/rad", "M_qq/(I_y - M_qdot)"),
            spec(
                "th3",
                "1/s^2",
                "-W z_G/(I_y - M_qdot) (restoring; seed 2.37e)",
            ),
            spec(
                "th4",
                "1/m^2",
                "M_de/(I_y - M_qdot) (fin authority, seed 2.28)",
            ),
            spec("th5", "rad/s^2", "trim moment/(I_y - M_qdot)"),
        ]
    }
    fn signals(&self) -> Vec<Signal> {
        vec![
            Signal::Q,
            Signal::Theta,
            Signal::U,
            Signal::Elevator,
            Signal::Phi,
            Signal::R,
        ]
    }
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let (u, de, theta) = (p.f(Signal::U), p.f(Signal::Elevator), p.f(Signal::Theta));
        // With instruments, θ is the simulated one too (sim holds q; θ follows from it).
        let sim_theta = sim.map(|q| {
            let mut t = Vec::with_capacity(q.len());
            let mut th = theta[0];
            for (k, qk) in q.iter().enumerate() {
                t.push(th);
                let (c, s) = (p.r(Signal::Phi)[k].cos(), p.r(Signal::Phi)[k].sin());
                th += p.h * (qk * c - p.r(Signal::R)[k] * s);
            }
            t
        });
        continuous_rows(p, Signal::Q, sim, |k, q| {
            let t = sim_theta.as_ref().map(|v| v[k]).unwrap_or(theta[k]);
            vec![q, sq(q), t.sin(), u[k] * u[k] * de[k], 1.0]
        })
    }
    fn simulate(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        Self::simulate_states(th, p).1
    }
    fn instrument_state(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        Self::simulate_states(th, p).0
    }
}

/// Yaw with differential drive (METHOD.md §3.2, seed 2.37f):
/// ṙ = θ1·r + θ2·|r|r + θ3·u²δr + θ4·(|n1|n1 − |n2|n2).
pub struct Yaw;

impl Structure for Yaw {
    fn name(&self) -> &'static str {
        "yaw"
    }
    fn family(&self) -> &'static str {
        "nonlinear"
    }
    fn equation(&self) -> &'static str {
        "r' = th1 r + th2 |r|r + th3 u^2 dr + th4 (|n1|n1 - |n2|n2)"
    }
    fn output(&self) -> Signal {
        Signal::R
    }
    fn params(&self) -> Vec<ParamSpec> {
        vec![
            spec("th1", "1/s", "N_r/(I_z - N_rdot)"),
            spec("th2", "1/rad", "N_rr/(I_z - N_rdot)"),
            spec(
                "th3",
                "1/m^2",
                "2 N_dr/(I_z - N_rdot) (rudder authority, seed 2.28)",
            ),
            spec(
                "th4",
                "(rad/s^2)/RPM^2",
                "N_prop/(I_z - N_rdot) (differential thrust)",
            ),
        ]
    }
    fn signals(&self) -> Vec<Signal> {
        vec![Signal::R, Signal::U, Signal::Rudder, Signal::N1, Signal::N2]
    }
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let (u, dr) = (p.f(Signal::U), p.f(Signal::Rudder));
        let (n1, n2) = thrust_inputs(p, true);
        continuous_rows(p, Signal::R, sim, |k, r| {
            vec![r, sq(r), u[k] * u[k] * dr[k], sq(n1[k]) - sq(n2[k])]
        })
    }
    fn simulate(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        let (u, dr) = (p.r(Signal::U), p.r(Signal::Rudder));
        let (n1, n2) = thrust_inputs(p, false);
        integrate(p.len(), p.h, p.f(Signal::R)[0], |k, r| {
            th[0] * r
                + th[1] * sq(r)
                + th[2] * u[k] * u[k] * dr[k]
                + th[3] * (sq(n1[k]) - sq(n2[k]))
        })
    }
}

/// Heave (METHOD.md §3.2, optional): ẇ = θ1·w + θ2·|w|w + θ3·u·q + θ4·u²δe.
pub struct Heave;

impl Structure for Heave {
    fn name(&self) -> &'static str {
        "heave"
    }
    fn family(&self) -> &'static str {
        "nonlinear"
    }
    fn equation(&self) -> &'static str {
        "w' = th1 w + th2 |w|w + th3 u q + th4 u^2 de"
    }
    fn output(&self) -> Signal {
        Signal::W
    }
    fn params(&self) -> Vec<ParamSpec> {
        vec![
            spec("th1", "1/s", "Z_w/(m - Z_wdot)"),
            spec("th2", "1/m", "Z_ww/(m - Z_wdot)"),
            spec("th3", "1", "(m - X_udot)/(m - Z_wdot) (seed 2.37c)"),
            spec("th4", "1/m", "Z_de/(m - Z_wdot)"),
        ]
    }
    fn signals(&self) -> Vec<Signal> {
        vec![Signal::W, Signal::U, Signal::Q, Signal::Elevator]
    }
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let (u, q, de) = (p.f(Signal::U), p.f(Signal::Q), p.f(Signal::Elevator));
        continuous_rows(p, Signal::W, sim, |k, w| {
            vec![w, sq(w), u[k] * q[k], u[k] * u[k] * de[k]]
        })
    }
    fn simulate(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        let (u, q, de) = (p.r(Signal::U), p.r(Signal::Q), p.r(Signal::Elevator));
        integrate(p.len(), p.h, p.f(Signal::W)[0], |k, w| {
            th[0] * w + th[1] * sq(w) + th[2] * u[k] * q[k] + th[3] * u[k] * u[k] * de[k]
        })
    }
}

/// Discrete ARX: y[k+1] = −Σ a_i y[k+1−i] + Σ b_j x[k+1−j] (+ c), on raw samples
/// (actuators, seed 2.32–2.33; and the linear loop models of METHOD.md §3.3).
pub struct Arx {
    pub name: &'static str,
    pub family: &'static str,
    pub equation: &'static str,
    pub input: Signal,
    pub output: Signal,
    pub na: usize,
    pub nb: usize,
    pub offset: bool,
    /// What the continuous-time parameters are: `first_order`, `servo` or `pitch`.
    pub continuous: &'static str,
    /// Rows whose output rate exceeds this (units/s) are left out (rate-limited samples).
    pub max_rate: Option<f64>,
    /// Work on the low-passed signals, every `decimate`-th sample (1 = raw samples). Slow loop
    /// dynamics are better resolved at a few Hz than at the log's 20 Hz, where the poles crowd
    /// towards z = 1 and equation-error noise biases them (Ljung 1999 §13.3).
    pub decimate: usize,
}

impl Arx {
    fn order(&self) -> usize {
        self.na.max(self.nb)
    }
    /// Input and output series the model works on.
    fn series(&self, p: &Piece) -> (Vec<f64>, Vec<f64>) {
        if self.decimate <= 1 {
            return (p.r(self.input).to_vec(), p.r(self.output).to_vec());
        }
        let d = self.decimate;
        (
            p.f(self.input).iter().step_by(d).copied().collect(),
            p.f(self.output).iter().step_by(d).copied().collect(),
        )
    }
}

impl Structure for Arx {
    fn name(&self) -> &'static str {
        self.name
    }
    fn family(&self) -> &'static str {
        self.family
    }
    fn equation(&self) -> &'static str {
        self.equation
    }
    fn output(&self) -> Signal {
        self.output
    }
    fn continuous(&self) -> bool {
        false
    }
    fn params(&self) -> Vec<ParamSpec> {
        // Discrete coefficients carry a `_z` so that they are not mistaken for the continuous a1, a2.
        const A: [&str; 3] = ["a1_z", "a2_z", "a3_z"];
        const B: [&str; 3] = ["b1_z", "b2_z", "b3_z"];
        let mut v: Vec<ParamSpec> = A[..self.na]
            .iter()
            .map(|n| spec(n, "1", "output coefficient (y[k+1] = -a1_z y[k] - ...)"))
            .collect();
        v.extend(
            B[..self.nb]
                .iter()
                .map(|n| spec(n, "", "input coefficient")),
        );
        if self.offset {
            v.push(spec("c_z", "", "offset (operating point)"));
        }
        v
    }
    fn signals(&self) -> Vec<Signal> {
        vec![self.input, self.output]
    }
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let (x, ymeas) = self.series(p);
        let yreg = sim.unwrap_or(&ymeas);
        let n = ymeas.len();
        let h = self.period(p.h);
        let mut phi = Vec::new();
        let mut y = Vec::new();
        for k in self.order().saturating_sub(1)..n.saturating_sub(1) {
            if let Some(limit) = self.max_rate {
                // Leave out every row that touches a rate-limited interval.
                let lo = k.saturating_sub(self.order());
                if (lo..=k).any(|i| ((ymeas[i + 1] - ymeas[i]) / h).abs() > limit) {
                    continue;
                }
            }
            let mut row = Vec::with_capacity(self.na + self.nb + 1);
            for i in 0..self.na {
                row.push(-yreg[k - i]);
            }
            for j in 0..self.nb {
                row.push(x[k - j]);
            }
            if self.offset {
                row.push(1.0);
            }
            phi.push(row);
            y.push(ymeas[k + 1]);
        }
        (phi, y)
    }
    fn measured(&self, p: &Piece) -> Vec<f64> {
        if self.decimate <= 1 {
            p.r(self.output).to_vec()
        } else {
            p.r(self.output)
                .iter()
                .step_by(self.decimate)
                .copied()
                .collect()
        }
    }
    fn period(&self, h: f64) -> f64 {
        h * self.decimate.max(1) as f64
    }
    fn simulate(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        let (x, ymeas) = self.series(p);
        let n = ymeas.len();
        let ord = self.order();
        let mut y = ymeas[..ord.min(n)].to_vec();
        for k in ord.saturating_sub(1)..n.saturating_sub(1) {
            if y.len() > k + 1 {
                continue;
            }
            let mut v = 0.0;
            for i in 0..self.na {
                v -= th[i] * y[k - i];
            }
            for j in 0..self.nb {
                v += th[self.na + j] * x[k - j];
            }
            if self.offset {
                v += th[self.na + self.nb];
            }
            y.push(if v.is_finite() { v } else { f64::NAN });
        }
        y
    }
    fn derived(&self, th: &[f64], cov: &[f64], h: f64) -> Vec<Param> {
        super::linear::arx_derived(self, th, cov, h)
    }
}
