//! Model structures (METHOD.md §3), each linear in its parameters so that LS and IV apply:
//! how to form its regression rows from data, and how to simulate it from measured inputs.

use std::collections::BTreeMap;
use std::sync::Arc;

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
    pub fn r(&self, s: Signal) -> &[f64] {
        self.raw.get(&s).map(|v| v.as_slice()).unwrap_or(&[])
    }
    pub fn f(&self, s: Signal) -> &[f64] {
        self.filt.get(&s).map(|v| v.as_slice()).unwrap_or(&[])
    }
    /// Every signal's raw (or low-passed) series, indexed by `Signal as usize` (empty when
    /// absent): the inner loops read them without a map look-up.
    fn table(&self, filtered: bool) -> [&[f64]; Signal::ALL.len()] {
        let mut t: [&[f64]; Signal::ALL.len()] = [&[]; Signal::ALL.len()];
        for s in Signal::ALL {
            t[s as usize] = if filtered { self.f(s) } else { self.r(s) };
        }
        t
    }
}

/// Sample k of a signal from a table (NaN where absent).
fn at(t: &[&[f64]], s: Signal, k: usize) -> f64 {
    t[s as usize].get(k).copied().unwrap_or(f64::NAN)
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
    fn equation(&self) -> String;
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
    /// The regression rows of a piece in time order (the same rows as `rows(p, None)`), each
    /// with its instrument row built causally: the measured state in φ replaced by the state of
    /// an auxiliary model run one sample at a time from the piece's measured initial state,
    /// driven by the measured inputs (the recursive IV's instruments, seed Algorithm 1; Ljung
    /// 1999 §7.6 made causal). `visit` is called once a row and leaves in its `aux` argument
    /// the parameters the auxiliary model advances with to the next sample. An auxiliary state
    /// that diverges (not finite, or 10 times the largest measured one so far) restarts from the
    /// measured state.
    fn walk_instrumented(&self, p: &Piece, visit: &mut Visit);
    /// This structure, shared: kept with the estimate it was fitted to.
    fn shared(&self) -> Arc<dyn Structure + Send + Sync>;
}

/// What `Structure::walk_instrumented` calls once a regression row: `(t_s, φ, ζ, y, aux)`,
/// `t_s` the time of the row's target from the piece's start, s.
pub type Visit<'a> = dyn FnMut(f64, &[f64], &[f64], f64, &mut [f64]) + 'a;

/// The structure a model was finally fitted with and the pieces it was fitted on: what a
/// recursive estimator replays (kept in memory beside the estimate, not written to
/// models.json).
#[derive(Clone)]
pub struct Fitted {
    pub structure: Arc<dyn Structure + Send + Sync>,
    pub pieces: Arc<Vec<Piece>>,
}

impl std::fmt::Debug for Fitted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Fitted {{ structure: {}, pieces: {} }}",
            self.structure.name(),
            self.pieces.len()
        )
    }
}

/// Two estimates compare by their values; the data they were fitted on is the same when the
/// structure and the number of pieces are.
impl PartialEq for Fitted {
    fn eq(&self, other: &Fitted) -> bool {
        self.structure.name() == other.structure.name()
            && self.structure.equation() == other.structure.equation()
            && self.pieces.len() == other.pieces.len()
    }
}

/// Whether an auxiliary model's state has diverged: not finite, or beyond 10 times the largest
/// measured magnitude so far (`largest`).
/// Whether an auxiliary model's state has run away: not finite, or 10 times the largest
/// measured one.
pub(crate) fn diverged(x: f64, largest: f64) -> bool {
    !x.is_finite() || x.abs() > 10.0 * largest + 1e-9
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
        y.push(derivative(x, k, p.h));
    }
    (phi, y)
}

/// The regression target of a continuous-time structure at sample k (1 ≤ k ≤ n − 2): the
/// central difference of the low-passed state.
fn derivative(x: &[f64], k: usize, h: f64) -> f64 {
    (x[k + 1] - x[k - 1]) / (2.0 * h)
}

/// One term of a nonlinear model's right-hand side ẋ = Σ θ_i·f_i (seed 2.37): the regressor, its
/// parameter's name, unit and physical meaning. The same definition forms the regression rows,
/// simulates the model from measured inputs, and drives the identified model in closed loop.
#[derive(Clone, Copy)]
pub struct Term {
    /// The parameter's name (`th1` …, and `th_uw`, `th_pr`, … for the coupling candidates).
    pub name: &'static str,
    /// The regressor as written in the equation, e.g. `u^2 de`.
    pub expr: &'static str,
    pub unit: &'static str,
    pub meaning: &'static str,
    /// The signals it reads besides the model's state.
    pub needs: &'static [Signal],
    /// The regressor's value; `x` reads a signal (the model's state and, for pitch, θ, may be
    /// simulated ones).
    pub f: fn(&dyn Fn(Signal) -> f64) -> f64,
    /// A coupling candidate (seed 2.37): kept only when it raises the held-out Fit.
    pub candidate: bool,
    /// The input whose variation excites the term, with the least σ that counts as excited
    /// (e.g. the propeller difference for differential thrust).
    pub excitation: Option<Excitation>,
}

#[derive(Clone, Copy)]
pub struct Excitation {
    pub what: &'static str,
    pub unit: &'static str,
    pub min_std: f64,
    pub input: fn(&dyn Fn(Signal) -> f64) -> f64,
}

/// A nonlinear decoupled model (METHOD.md §3.2): ẋ = Σ θ_i·f_i over its active terms, with the
/// pitch kinematics θ̇ = q cos φ − r sin φ where the output is θ.
#[derive(Clone)]
pub struct Nonlinear {
    pub name: &'static str,
    /// The state the equation integrates (u, q, r or w).
    pub state: Signal,
    /// The output whose Fit is scored.
    pub output: Signal,
    pub terms: Vec<Term>,
}

use Signal as S;

fn n1n1(x: &dyn Fn(Signal) -> f64) -> f64 {
    sq(x(S::N1))
}
fn n2n2(x: &dyn Fn(Signal) -> f64) -> f64 {
    sq(x(S::N2))
}

/// Surge (seed 2.37a): u̇ = θ1·u + θ2·|u|u + θ3·(|n1|n1 + |n2|n2)/2.
pub fn surge() -> Nonlinear {
    Nonlinear {
        name: "surge",
        state: S::U,
        output: S::U,
        terms: vec![
            term(
                "th1",
                "u",
                "1/s",
                "X_u/(m - X_udot), with the thrust's speed dependence",
                &[],
                |x| x(S::U),
            ),
            term("th2", "|u|u", "1/m", "X_uu/(m - X_udot)", &[], |x| {
                sq(x(S::U))
            }),
            term(
                "th3",
                "(|n1|n1 + |n2|n2)/2",
                "(m/s^2)/RPM^2",
                "2 X_prop/(m - X_udot) (seed 2.37a)",
                &[S::N1, S::N2],
                |x| 0.5 * (n1n1(x) + n2n2(x)),
            ),
        ],
    }
}

/// Pitch (seed 2.37e): q̇ = θ1·q + θ2·|q|q + θ3·sin θ + θ4·u²δe + θ5, with the Munk moment
/// (u·w) and the p·r coupling as candidates; θ̇ = q cos φ − r sin φ; the Fit is on θ.
pub fn pitch() -> Nonlinear {
    Nonlinear {
        name: "pitch",
        state: S::Q,
        output: S::Theta,
        terms: vec![
            term("th1", "q", "1/s", "M_q/(I_y - M_qdot)", &[], |x| x(S::Q)),
            term("th2", "|q|q", "1/rad", "M_qq/(I_y - M_qdot)", &[], |x| sq(x(S::Q))),
            term(
                "th3",
                "sin(theta)",
                "1/s^2",
                "-W z_G/(I_y - M_qdot) (restoring; seed 2.37e)",
                &[S::Theta],
                |x| x(S::Theta).sin(),
            ),
            term(
                "th4",
                "u^2 de",
                "1/m^2",
                "M_de/(I_y - M_qdot) (fin authority, seed 2.28)",
                &[S::U, S::Elevator],
                |x| x(S::U) * x(S::U) * x(S::Elevator),
            ),
            term("th5", "1", "rad/s^2", "trim moment/(I_y - M_qdot)", &[], |_| 1.0),
            Term {
                candidate: true,
                ..term(
                    "th_uw",
                    "u w",
                    "1/m^2",
                    "(Z_wdot - X_udot + M_uw)/(I_y - M_qdot) (Munk moment and hull lift, seed 2.37e)",
                    &[S::U, S::W],
                    |x| x(S::U) * x(S::W),
                )
            },
            Term {
                candidate: true,
                ..term(
                    "th_pr",
                    "p r",
                    "1",
                    "(I_z - I_x)/(I_y - M_qdot) (seed 2.37e)",
                    &[S::P, S::R],
                    |x| x(S::P) * x(S::R),
                )
            },
        ],
    }
}

/// Yaw (seed 2.37f): ṙ = θ1·r + θ2·|r|r + θ3·u²δr + θ4·(|n1|n1 − |n2|n2), with the Munk moment
/// (u·v) and the p·q coupling as candidates.
pub fn yaw() -> Nonlinear {
    Nonlinear {
        name: "yaw",
        state: S::R,
        output: S::R,
        terms: vec![
            term("th1", "r", "1/s", "N_r/(I_z - N_rdot)", &[], |x| x(S::R)),
            term("th2", "|r|r", "1/rad", "N_rr/(I_z - N_rdot)", &[], |x| sq(x(S::R))),
            term(
                "th3",
                "u^2 dr",
                "1/m^2",
                "2 N_dr/(I_z - N_rdot) (rudder authority, seed 2.28)",
                &[S::U, S::Rudder],
                |x| x(S::U) * x(S::U) * x(S::Rudder),
            ),
            Term {
                excitation: Some(Excitation {
                    what: "the propeller difference n1 - n2",
                    unit: "RPM",
                    min_std: 30.0,
                    input: |x| x(S::N1) - x(S::N2),
                }),
                ..term(
                    "th4",
                    "|n1|n1 - |n2|n2",
                    "(rad/s^2)/RPM^2",
                    "N_prop/(I_z - N_rdot) (differential thrust)",
                    &[S::N1, S::N2],
                    |x| n1n1(x) - n2n2(x),
                )
            },
            Term {
                candidate: true,
                ..term(
                    "th_uv",
                    "u v",
                    "1/m^2",
                    "(X_udot - Y_vdot + N_uv)/(I_z - N_rdot) (Munk moment and hull lift, seed 2.37f)",
                    &[S::U, S::V],
                    |x| x(S::U) * x(S::V),
                )
            },
            Term {
                candidate: true,
                ..term(
                    "th_pq",
                    "p q",
                    "1",
                    "(I_x - I_y)/(I_z - N_rdot) (seed 2.37f)",
                    &[S::P, S::Q],
                    |x| x(S::P) * x(S::Q),
                )
            },
        ],
    }
}

/// Heave (METHOD.md §3.2, optional): ẇ = θ1·w + θ2·|w|w + θ3·u·q + θ4·u²δe.
pub fn heave() -> Nonlinear {
    Nonlinear {
        name: "heave",
        state: S::W,
        output: S::W,
        terms: vec![
            term("th1", "w", "1/s", "Z_w/(m - Z_wdot)", &[], |x| x(S::W)),
            term("th2", "|w|w", "1/m", "Z_ww/(m - Z_wdot)", &[], |x| {
                sq(x(S::W))
            }),
            term(
                "th3",
                "u q",
                "1",
                "(m - X_udot)/(m - Z_wdot) (seed 2.37c)",
                &[S::U, S::Q],
                |x| x(S::U) * x(S::Q),
            ),
            term(
                "th4",
                "u^2 de",
                "1/m",
                "Z_de/(m - Z_wdot)",
                &[S::U, S::Elevator],
                |x| x(S::U) * x(S::U) * x(S::Elevator),
            ),
        ],
    }
}

fn term(
    name: &'static str,
    expr: &'static str,
    unit: &'static str,
    meaning: &'static str,
    needs: &'static [Signal],
    f: fn(&dyn Fn(Signal) -> f64) -> f64,
) -> Term {
    Term {
        name,
        expr,
        unit,
        meaning,
        needs,
        f,
        candidate: false,
        excitation: None,
    }
}

impl Nonlinear {
    /// The nonlinear model of this name with every term it can have (core and candidates).
    pub fn named(name: &str) -> Option<Nonlinear> {
        match name {
            "surge" => Some(surge()),
            "pitch" => Some(pitch()),
            "yaw" => Some(yaw()),
            "heave" => Some(heave()),
            _ => None,
        }
    }

    /// The model with the core terms only (what every log must support).
    pub fn core(mut self) -> Nonlinear {
        self.terms.retain(|t| !t.candidate);
        self
    }

    /// The model restricted to the named terms, in its own order.
    pub fn with_terms(mut self, names: &[&str]) -> Nonlinear {
        self.terms.retain(|t| names.contains(&t.name));
        self
    }

    pub fn term_names(&self) -> Vec<&'static str> {
        self.terms.iter().map(|t| t.name).collect()
    }

    fn pitch_kinematics(&self) -> bool {
        self.output == S::Theta
    }

    /// ẋ = Σ θ_i·f_i(x).
    pub fn rate(&self, theta: &[f64], x: &dyn Fn(Signal) -> f64) -> f64 {
        self.terms
            .iter()
            .zip(theta)
            .map(|(t, th)| th * (t.f)(x))
            .sum()
    }

    /// The regression vector φ = [f_1, …, f_p] of one sample, `x` reading each signal: the one
    /// definition the batch rows, the recursive estimators and an online user share.
    pub fn regressors(&self, x: &dyn Fn(Signal) -> f64) -> Vec<f64> {
        self.terms.iter().map(|t| (t.f)(x)).collect()
    }

    /// φ at sample k of a signal table, with the model's state (and, for pitch, θ) given.
    fn regressors_at(&self, t: &[&[f64]], k: usize, state: f64, theta: Option<f64>) -> Vec<f64> {
        let get = |s: Signal| {
            if s == self.state {
                state
            } else if let (true, Some(th)) = (s == S::Theta, theta) {
                th
            } else {
                at(t, s, k)
            }
        };
        self.regressors(&get)
    }

    /// One step of Heun's method from sample k (inputs held over the step): (state, θ) at k + 1;
    /// NaN once it diverges (|state| > 1000).
    fn heun_step(
        &self,
        th: &[f64],
        p: &Piece,
        raw: &[&[f64]],
        k: usize,
        x: f64,
        theta: f64,
    ) -> (f64, f64) {
        let kin = self.pitch_kinematics();
        let h = p.h;
        let f = |x: f64, t: f64| {
            let get = |s: Signal| {
                if s == self.state {
                    x
                } else if kin && s == S::Theta {
                    t
                } else {
                    at(raw, s, k)
                }
            };
            let td = if kin { pitch_rate(raw, k, x) } else { 0.0 };
            (self.rate(th, &get), td)
        };
        let (a1, b1) = f(x, theta);
        let (a2, b2) = f(x + h * a1, theta + h * b1);
        let (x, theta) = (x + 0.5 * h * (a1 + a2), theta + 0.5 * h * (b1 + b2));
        if !(x.is_finite() && theta.is_finite()) || x.abs() > 1e3 {
            (f64::NAN, f64::NAN)
        } else {
            (x, theta)
        }
    }

    /// Simulates (state, θ) from the measured initial state, driven by the measured inputs
    /// (Heun's method, inputs held over each step); a diverging simulation turns NaN.
    pub fn simulate_states(&self, th: &[f64], p: &Piece) -> (Vec<f64>, Vec<f64>) {
        let n = p.len();
        let kin = self.pitch_kinematics();
        let raw = p.table(false);
        let mut x = p.f(self.state)[0];
        let mut theta = if kin { p.f(S::Theta)[0] } else { 0.0 };
        let (mut xs, mut ts) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for k in 0..n {
            xs.push(x);
            ts.push(theta);
            (x, theta) = self.heun_step(th, p, &raw, k, x, theta);
        }
        (xs, ts)
    }
}

/// θ̇ = q cos φ − r sin φ at sample k with the pitch rate q (seed 2.4), φ and r from the raw
/// signal table.
fn pitch_rate(raw: &[&[f64]], k: usize, q: f64) -> f64 {
    let (phi, r) = (at(raw, S::Phi, k), at(raw, S::R, k));
    q * phi.cos() - r * phi.sin()
}

impl Structure for Nonlinear {
    fn name(&self) -> &'static str {
        self.name
    }
    fn family(&self) -> &'static str {
        "nonlinear"
    }
    fn equation(&self) -> String {
        let var = self.state.name();
        let rhs: Vec<String> = self
            .terms
            .iter()
            .map(|t| format!("{} {}", t.name, t.expr))
            .collect();
        let mut eq = format!("{var}' = {}", rhs.join(" + "));
        if self.pitch_kinematics() {
            eq.push_str(";  theta' = q cos(phi) - r sin(phi)");
        }
        eq
    }
    fn output(&self) -> Signal {
        self.output
    }
    fn params(&self) -> Vec<ParamSpec> {
        self.terms
            .iter()
            .map(|t| spec(t.name, t.unit, t.meaning))
            .collect()
    }
    fn signals(&self) -> Vec<Signal> {
        let mut v = vec![self.state, self.output];
        if self.pitch_kinematics() {
            v.extend([S::Phi, S::R]);
        }
        for t in &self.terms {
            v.extend_from_slice(t.needs);
        }
        let mut seen = Vec::new();
        v.retain(|s| {
            let new = !seen.contains(s);
            seen.push(*s);
            new
        });
        v
    }
    fn rows(&self, p: &Piece, sim: Option<&[f64]>) -> (Vec<Vec<f64>>, Vec<f64>) {
        let kin = self.pitch_kinematics();
        // With instruments, θ is the simulated one too (sim holds q; θ follows from it by
        // forward Euler).
        let sim_theta = sim.filter(|_| kin).map(|q| {
            let raw = p.table(false);
            let mut t = Vec::with_capacity(q.len());
            let mut th = p.f(S::Theta)[0];
            for (k, qk) in q.iter().enumerate() {
                t.push(th);
                th += p.h * pitch_rate(&raw, k, *qk);
            }
            t
        });
        let filt = p.table(true);
        continuous_rows(p, self.state, sim, |k, x| {
            self.regressors_at(&filt, k, x, sim_theta.as_ref().map(|t| t[k]))
        })
    }
    fn walk_instrumented(&self, p: &Piece, visit: &mut Visit) {
        let kin = self.pitch_kinematics();
        let (filt, raw) = (p.table(true), p.table(false));
        let x = p.f(self.state);
        let theta_meas = p.f(S::Theta);
        let n = x.len();
        let mut aux = vec![0.0; self.terms.len()];
        // The auxiliary model's (state, θ) by Heun's method as in `simulate_states`, and θ by
        // forward Euler of its state as in `rows`; restarted from the measured ones on divergence.
        let theta0 = if kin {
            theta_meas.first().copied().unwrap_or(0.0)
        } else {
            0.0
        };
        let (mut xa, mut ta, mut te) = (x.first().copied().unwrap_or(0.0), theta0, theta0);
        let mut largest = xa.abs();
        for k in 0..n.saturating_sub(1) {
            largest = largest.max(x[k].abs());
            if k >= 1 && k + 1 < n {
                let theta = kin.then_some(te);
                let phi = self.regressors_at(&filt, k, x[k], None);
                let zeta = self.regressors_at(&filt, k, xa, theta);
                visit(k as f64 * p.h, &phi, &zeta, derivative(x, k, p.h), &mut aux);
            }
            if kin {
                te += p.h * pitch_rate(&raw, k, xa);
            }
            (xa, ta) = self.heun_step(&aux, p, &raw, k, xa, ta);
            if diverged(xa, largest.max(x[k + 1].abs())) || !ta.is_finite() {
                xa = x[k + 1];
                if kin {
                    (ta, te) = (theta_meas[k + 1], theta_meas[k + 1]);
                }
            }
        }
    }
    fn shared(&self) -> Arc<dyn Structure + Send + Sync> {
        Arc::new(self.clone())
    }
    fn simulate(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        let (x, t) = self.simulate_states(th, p);
        if self.pitch_kinematics() {
            t
        } else {
            x
        }
    }
    fn instrument_state(&self, th: &[f64], p: &Piece) -> Vec<f64> {
        self.simulate_states(th, p).0
    }
}

/// Discrete ARX: y[k+1] = −Σ a_i y[k+1−i] + Σ b_j x[k+1−j] (+ c), on raw samples
/// (actuators, seed 2.32–2.33; and the linear loop models of METHOD.md §3.3).
#[derive(Debug, Clone)]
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
    /// Dead time of the input, whole samples: y[k+1] depends on x[k − delay], x[k − 1 − delay], ….
    pub delay: usize,
    /// The simulation moves the output by at most this rate (units/s): a rate-limited actuator.
    pub rate_limit: Option<f64>,
}

impl Arx {
    fn order(&self) -> usize {
        self.na.max(self.nb + self.delay)
    }
    /// An actuator candidate (seed 2.32–2.33): first order (`first_order`, ARX(1,1)) or the second
    /// order servo (`servo`, ARX(2,2)), with a dead time of `delay` samples and an optional rate limit.
    pub fn actuator(
        name: &'static str,
        input: Signal,
        output: Signal,
        second_order: bool,
        delay: usize,
        rate_limit: Option<f64>,
    ) -> Arx {
        let (na, nb, continuous, equation) = if second_order {
            (2, 2, "servo", "y[k+1] = -a1_z y[k] - a2_z y[k-1] + b1_z x[k-d] + b2_z x[k-1-d]  (y'' = (-y' + k (x(t - T_d) - y))/tau, seed 2.33)")
        } else {
            (
                1,
                1,
                "first_order",
                "y[k+1] = -a1_z y[k] + b1_z x[k-d]  (y' = (x(t - T_d) - y)/tau, seed 2.32)",
            )
        };
        Arx {
            name,
            family: "actuator",
            equation,
            input,
            output,
            na,
            nb,
            offset: false,
            continuous,
            // Rows touching rate-limited samples are left out of the fit.
            max_rate: rate_limit.map(|l| 0.7 * l),
            decimate: 1,
            delay,
            rate_limit,
        }
    }
    /// What distinguishes this candidate, e.g. `second order, dead time 1 sample, rate limit 30.0 deg/s`.
    pub fn candidate_label(&self, h: f64) -> String {
        let mut s = String::from(if self.na == 2 {
            "second order"
        } else {
            "first order"
        });
        if self.delay > 0 {
            s.push_str(&format!(
                ", dead time {:.0} ms",
                1e3 * self.delay as f64 * h
            ));
        }
        if let Some(l) = self.rate_limit {
            s.push_str(&format!(", rate limit {:.3} {}/s", l, self.output.unit()));
        }
        s
    }
    /// How many structural choices it makes beyond the first-order lag (for the parsimony rule).
    pub fn complexity(&self) -> usize {
        (self.na - 1) * 2 + usize::from(self.delay > 0) + usize::from(self.rate_limit.is_some())
    }
    /// The regression vector of row k: [−y[k], …, −y[k+1−na], x[k−d], …, x[k+1−nb−d] (, 1)],
    /// the outputs from `y` (measured, or simulated for the instruments): the one definition
    /// the batch rows, the recursive estimators and the simulation share.
    pub fn regressors(&self, x: &[f64], y: &[f64], k: usize) -> Vec<f64> {
        self.regressor_iter(x, y, k).collect()
    }
    /// The regression vector of row k, element by element (the simulation's inner loop
    /// allocates nothing).
    fn regressor_iter<'a>(
        &self,
        x: &'a [f64],
        y: &'a [f64],
        k: usize,
    ) -> impl Iterator<Item = f64> + 'a {
        let (na, nb, d) = (self.na, self.nb, self.delay);
        (0..na)
            .map(move |i| -y[k - i])
            .chain((0..nb).map(move |j| x[k - j - d]))
            .chain(self.offset.then_some(1.0))
    }
    /// Whether row k touches a rate-limited interval of the measured output (left out).
    fn rate_limited(&self, ymeas: &[f64], k: usize, h: f64) -> bool {
        let Some(limit) = self.max_rate else {
            return false;
        };
        let lo = k.saturating_sub(self.order());
        (lo..=k).any(|i| ((ymeas[i + 1] - ymeas[i]) / h).abs() > limit)
    }
    /// The simulated output at k + 1 from the outputs `y` up to k (rate-limited where the model
    /// has a rate limit), NaN where not finite.
    pub fn next_output(&self, th: &[f64], x: &[f64], y: &[f64], k: usize, h: f64) -> f64 {
        let mut v: f64 = self
            .regressor_iter(x, y, k)
            .zip(th)
            .map(|(r, t)| r * t)
            .sum();
        if let Some(l) = self.rate_limit {
            let step = l * h;
            v = v.clamp(y[k] - step, y[k] + step);
        }
        if v.is_finite() {
            v
        } else {
            f64::NAN
        }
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
    fn equation(&self) -> String {
        self.equation.into()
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
            if self.rate_limited(&ymeas, k, h) {
                continue;
            }
            phi.push(self.regressors(&x, yreg, k));
            y.push(ymeas[k + 1]);
        }
        (phi, y)
    }
    fn walk_instrumented(&self, p: &Piece, visit: &mut Visit) {
        let (x, ymeas) = self.series(p);
        let n = ymeas.len();
        let h = self.period(p.h);
        let ord = self.order();
        let mut aux = vec![0.0; self.params().len()];
        let mut ya = ymeas[..ord.min(n)].to_vec();
        let mut largest = ya.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for k in ord.saturating_sub(1)..n.saturating_sub(1) {
            if !self.rate_limited(&ymeas, k, h) {
                let phi = self.regressors(&x, &ymeas, k);
                let zeta = self.regressors(&x, &ya, k);
                visit((k + 1) as f64 * h, &phi, &zeta, ymeas[k + 1], &mut aux);
            }
            largest = largest.max(ymeas[k + 1].abs());
            let next = self.next_output(&aux, &x, &ya, k, h);
            ya.push(if diverged(next, largest) {
                ymeas[k + 1]
            } else {
                next
            });
        }
    }
    fn shared(&self) -> Arc<dyn Structure + Send + Sync> {
        Arc::new(self.clone())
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
        let h = self.period(p.h);
        for k in ord.saturating_sub(1)..n.saturating_sub(1) {
            if y.len() > k + 1 {
                continue;
            }
            let v = self.next_output(th, &x, &y, k, h);
            y.push(v);
        }
        y
    }
    fn derived(&self, th: &[f64], cov: &[f64], h: f64) -> Vec<Param> {
        super::linear::arx_derived(self, th, cov, h)
    }
}
