//! The discrete ARX structure (actuators, Andersson (2019) eqs. 2.32–2.33; the linear loop models of docs/method.md
//! §3.3) and its continuous-time reading: τ, K, the servo's k, a1, a2 through its poles and DC
//! gain, with standard errors propagated from the parameter covariance.

use std::sync::Arc;

use super::piece::Piece;
use super::structure::{diverged, spec, ParamSpec, Structure, Visit};
use crate::ident::dataset::Signal;
use crate::ident::linear::{poles2, t63_second_order};
use crate::ident::param::Param;

/// What the continuous-time parameters of an ARX model are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ContinuousForm {
    /// ARX(1, 1) as K/(1 + sτ): an actuator's first-order lag, the speed and heading loops.
    FirstOrder,
    /// ARX(2, 2) as the servo δ̈ = (−δ̇ + k(δ_ref − δ))/τ (Andersson (2019) eq. 2.33).
    Servo,
    /// ARX(2, 2) as K/(1 + a1 s + a2 s²): the pitch loop.
    Pitch,
    /// ARX(2, 2) as K(1 + T3 s)/((1 + T1 s)(1 + T2 s)), two real poles (T1 ≥ T2): Nomoto's
    /// second-order model of the yaw rate (Fossen 2011 eq. 7.35), or a first-order plant behind
    /// a first-order lag (speed from the propeller command). Read off exactly, for an input held
    /// over each sample: [`nomoto_from_arx`].
    SecondOrder,
}

/// Discrete ARX: y[k+1] = −Σ a_i y[k+1−i] + Σ b_j x[k+1−j] (+ c), on raw samples
/// (actuators, Andersson (2019) eqs. 2.32–2.33; and the linear loop models of docs/method.md §3.3).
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
    /// What the continuous-time parameters are.
    pub continuous: ContinuousForm,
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
    /// An actuator candidate (Andersson (2019) eqs. 2.32–2.33): first order (`first_order`, ARX(1,1)) or the second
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
            (2, 2, ContinuousForm::Servo, "y[k+1] = -a1_z y[k] - a2_z y[k-1] + b1_z x[k-d] + b2_z x[k-1-d]  (y'' = (-y' + k (x(t - T_d) - y))/tau, Andersson (2019) eq. 2.33)")
        } else {
            (
                1,
                1,
                ContinuousForm::FirstOrder,
                "y[k+1] = -a1_z y[k] + b1_z x[k-d]  (y' = (x(t - T_d) - y)/tau, Andersson (2019) eq. 2.32)",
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
        if self.continuous == ContinuousForm::SecondOrder {
            return "second order, K(1 + T3 s)/((1 + T1 s)(1 + T2 s))".into();
        }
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
        arx_derived(self, th, cov, h)
    }
}

fn param(name: &str, unit: &str, meaning: &str, value: f64, std_err: f64) -> Param {
    Param {
        name: name.into(),
        unit: unit.into(),
        meaning: meaning.into(),
        value,
        std_err,
        truth: None,
    }
}

/// Continuous quantities of an ARX model, as a function of θ (for error propagation, and the
/// adapter's plants): `first_order` [τ, K, τ], `pitch` [K, a1, a2]; None without a stable
/// continuous counterpart.
pub fn continuous_values(arx: &Arx, th: &[f64], h: f64) -> Option<Vec<f64>> {
    match (arx.continuous, arx.na, arx.nb) {
        (ContinuousForm::FirstOrder, 1, 1) => {
            let z = -th[0];
            if !(z > 0.0 && z < 1.0) {
                return None;
            }
            let tau = -h / z.ln();
            Some(vec![tau, th[1] / (1.0 - z), tau])
        }
        (ContinuousForm::Servo, 2, _) | (ContinuousForm::Pitch, 2, _) => {
            let [p1, p2] = poles2(th[0], th[1], h)?;
            // Products/sums of a conjugate or real pair are real.
            let sum = p1.0 + p2.0;
            let prod = p1.0 * p2.0 - p1.1 * p2.1;
            let b: f64 = th[2..2 + arx.nb].iter().sum();
            let dc = b / (1.0 + th[0] + th[1]);
            if arx.continuous == ContinuousForm::Servo {
                // δ̈ = (−δ̇ + k(δ_ref − δ))/τ: s² + s/τ + k/τ → τ = −1/Σs, k = τ·Πs.
                let tau = -1.0 / sum;
                Some(vec![tau, tau * prod, dc, t63_second_order(sum, prod)?])
            } else {
                // K/(1 + a1 s + a2 s²): a2 = 1/Πs, a1 = −Σs/Πs.
                Some(vec![dc, -sum / prod, 1.0 / prod])
            }
        }
        (ContinuousForm::SecondOrder, 2, 2) => {
            let [k, t1, t2, t3] = nomoto_from_arx(th[0], th[1], th[2], th[3], h)?;
            Some(vec![k, t1, t2, t3, t1 + t2 - t3])
        }
        _ => None,
    }
}

/// K, T1, T2, T3 (s) of K(1 + T3 s)/((1 + T1 s)(1 + T2 s)) from the ARX(2, 2)
/// y[k+1] = −a1 y[k] − a2 y[k−1] + b1 x[k] + b2 x[k−1] at the period `h` (s). The model is the
/// zero-order-hold discretisation of K·A/(1 + T1 s) + K·B/(1 + T2 s), A = (T1 − T3)/(T1 − T2),
/// B = (T3 − T2)/(T1 − T2): the poles z_i = e^{−h/T_i} of z² + a1 z + a2, and the residues of
/// (b1 z + b2)/((z − z1)(z − z2)) at z_i, R_i = K·A_i·(1 − z_i), give K·A and K·B; then
/// K = K·A + K·B and T3 = (K·A·T2 + K·B·T1)/K. None without two distinct real poles in (0, 1)
/// or with no static gain.
pub fn nomoto_from_arx(a1: f64, a2: f64, b1: f64, b2: f64, h: f64) -> Option<[f64; 4]> {
    let disc = a1 * a1 - 4.0 * a2;
    if !(disc > 0.0) {
        return None;
    }
    let (z1, z2) = ((-a1 + disc.sqrt()) / 2.0, (-a1 - disc.sqrt()) / 2.0);
    if !(z2 > 0.0 && z1 < 1.0 && z1 - z2 > 1e-9) {
        return None;
    }
    let (t1, t2) = (-h / z1.ln(), -h / z2.ln());
    let ka = (b1 * z1 + b2) / ((z1 - z2) * (1.0 - z1));
    let kb = (b1 * z2 + b2) / ((z2 - z1) * (1.0 - z2));
    let k = ka + kb;
    if !(k.is_finite() && k != 0.0) {
        return None;
    }
    Some([k, t1, t2, (ka * t2 + kb * t1) / k])
}

/// The derived parameters of the second-order form: K (`gain_unit`), T1, T2, T3 and Nomoto's
/// first-order equivalent `tau` = T1 + T2 − T3, from `continuous_values` `v` and their σ `se`.
fn second_order_params(v: &[f64], se: &[f64], gain_unit: &str) -> Vec<Param> {
    let t = |n: &str, meaning: &str, i: usize| param(n, "s", meaning, v[i], se[i]);
    vec![
        param(
            "K",
            gain_unit,
            "static gain of K(1 + T3 s)/((1 + T1 s)(1 + T2 s))",
            v[0],
            se[0],
        ),
        t("T1", "the slower pole's time constant", 1),
        t("T2", "the faster pole's time constant", 2),
        t("T3", "the zero's time constant", 3),
        t(
            "tau",
            "first-order equivalent T1 + T2 - T3 (Nomoto), for the design formulas",
            4,
        ),
    ]
}

/// The ARX(2, 2) coefficients [a1, a2, b1, b2] of K(1 + T3 s)/((1 + T1 s)(1 + T2 s)) at the
/// period `h` (s), the inverse of [`nomoto_from_arx`] (T1 ≠ T2).
pub fn arx_from_nomoto(k: f64, t1: f64, t2: f64, t3: f64, h: f64) -> [f64; 4] {
    let (z1, z2) = ((-h / t1).exp(), (-h / t2).exp());
    let (ka, kb) = (k * (t1 - t3) / (t1 - t2), k * (t3 - t2) / (t1 - t2));
    let (r1, r2) = (ka * (1.0 - z1), kb * (1.0 - z2));
    [-(z1 + z2), z1 * z2, r1 + r2, -(r1 * z2 + r2 * z1)]
}

/// The continuous parameters of `continuous_values` and their gradients with respect to the
/// ARX θ (one row per continuous parameter), by central differences; None where θ has no
/// continuous counterpart.
pub fn continuous_gradient(arx: &Arx, th: &[f64], h: f64) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let v = continuous_values(arx, th, h)?;
    let p = th.len();
    let mut grad = vec![vec![0.0; p]; v.len()];
    for j in 0..p {
        let d = (th[j].abs() * 1e-6).max(1e-12);
        let (mut tp, mut tm) = (th.to_vec(), th.to_vec());
        tp[j] += d;
        tm[j] -= d;
        if let (Some(a), Some(b)) = (
            continuous_values(arx, &tp, h),
            continuous_values(arx, &tm, h),
        ) {
            for i in 0..v.len() {
                grad[i][j] = (a[i] - b[i]) / (2.0 * d);
            }
        }
    }
    Some((v, grad))
}

/// Derived continuous parameters with standard errors by first-order propagation of the
/// parameter covariance Σ: var(g) = ∇gᵀ Σ ∇g, the gradient by central differences.
pub fn arx_derived(arx: &Arx, th: &[f64], cov: &[f64], h: f64) -> Vec<Param> {
    let Some((v, grad)) = continuous_gradient(arx, th, h) else {
        return vec![];
    };
    let p = th.len();
    let se: Vec<f64> = grad
        .iter()
        .map(|g| {
            let mut var = 0.0;
            for a in 0..p {
                for b in 0..p {
                    var += g[a] * cov.get(a * p + b).copied().unwrap_or(0.0) * g[b];
                }
            }
            var.max(0.0).sqrt()
        })
        .collect();
    let (iu, ou) = (arx.input.unit(), arx.output.unit());
    let t63 = |i: usize| {
        param(
            "time_constant_s",
            "s",
            "time to 63 % of a unit step, after the dead time",
            v[i],
            se[i],
        )
    };
    let delay = param(
        "delay_s",
        "s",
        "dead time (whole samples)",
        arx.delay as f64 * h,
        0.0,
    );
    let mut out = match arx.continuous {
        ContinuousForm::FirstOrder => vec![
            param("tau", "s", "time constant, -h/ln(-a1_z)", v[0], se[0]),
            param(
                "K",
                &format!("{ou}/{iu}"),
                "static gain, b1_z/(1 + a1_z)",
                v[1],
                se[1],
            ),
        ],
        ContinuousForm::Servo => vec![
            param(
                "tau",
                "s",
                "servo tau of d'' = (-d' + k (d_ref - d))/tau (Andersson (2019) eq. 2.33)",
                v[0],
                se[0],
            ),
            param(
                "k",
                "1/s",
                "servo k of Andersson (2019) eq. 2.33",
                v[1],
                se[1],
            ),
            param("dc_gain", "1", "static gain", v[2], se[2]),
            t63(3),
        ],
        ContinuousForm::Pitch => vec![
            param(
                "K",
                &format!("{ou}/{iu}"),
                "static gain of K/(1 + a1 s + a2 s^2)",
                v[0],
                se[0],
            ),
            param(
                "a1",
                "s",
                "a1 of K/(1 + a1 s + a2 s^2) (= T1 + T2)",
                v[1],
                se[1],
            ),
            param(
                "a2",
                "s^2",
                "a2 of K/(1 + a1 s + a2 s^2) (= T1 T2)",
                v[2],
                se[2],
            ),
        ],
        ContinuousForm::SecondOrder => second_order_params(&v, &se, &format!("{ou}/{iu}")),
    };
    if arx.family == "actuator" {
        if arx.continuous == ContinuousForm::FirstOrder {
            out.push(t63(2));
        }
        out.push(delay);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn arx(kind: ContinuousForm, na: usize, nb: usize) -> Arx {
        Arx {
            name: "t",
            family: "actuator",
            equation: "",
            input: Signal::ElevatorCmd,
            output: Signal::Elevator,
            na,
            nb,
            offset: false,
            continuous: kind,
            max_rate: None,
            decimate: 1,
            delay: 0,
            rate_limit: None,
        }
    }

    #[test]
    fn first_order_maps_back_to_tau_and_gain() {
        // ZOH discretisation of K/(1 + sτ): a = e^{−h/τ}, b = K(1 − a).
        let (tau, k, h) = (0.5f64, 2.0, 0.05);
        let a = (-h / tau).exp();
        let v = continuous_values(
            &arx(ContinuousForm::FirstOrder, 1, 1),
            &[-a, k * (1.0 - a)],
            h,
        )
        .unwrap();
        assert!((v[0] - tau).abs() < 1e-12 && (v[1] - k).abs() < 1e-12);
    }

    #[test]
    fn servo_maps_back_through_its_poles() {
        // Poles of s² + s/τ + k/τ for τ = 0.0625, k = 6.25 (ω_n = 10, ζ = 0.8): −8 ± 6j.
        let h = 0.05;
        let (re, im) = (-8.0f64, 6.0f64);
        let r = (re * h).exp();
        let a1 = -2.0 * r * (im * h).cos();
        let a2 = r * r;
        let v =
            continuous_values(&arx(ContinuousForm::Servo, 2, 2), &[a1, a2, 0.1, 0.1], h).unwrap();
        assert!((v[0] - 0.0625).abs() < 1e-9, "tau {}", v[0]);
        assert!((v[1] - 6.25).abs() < 1e-9, "k {}", v[1]);
    }

    #[test]
    fn first_order_time_to_63_percent_is_its_tau() {
        // First order reported as τ.
        let (tau, h) = (0.1f64, 0.05);
        let a = (-h / tau).exp();
        let v =
            continuous_values(&arx(ContinuousForm::FirstOrder, 1, 1), &[-a, 1.0 - a], h).unwrap();
        assert!((v[2] - tau).abs() < 1e-12);
    }

    #[test]
    fn nomoto_second_order_reads_back_from_its_step_response() {
        // The ARX(2, 2) of K(1 + T3 s)/((1 + T1 s)(1 + T2 s)) at 5 Hz, driven by a unit step,
        // against the continuous step response y(t) = K(1 − A e^{−t/T1} − B e^{−t/T2}),
        // A = (T1 − T3)/(T1 − T2), B = (T3 − T2)/(T1 − T2) (partial fractions): a held input
        // makes the discretisation exact, so they agree to rounding (1e-12). Then the ARX
        // coefficients read back to K, T1, T2, T3 and Nomoto's T1 + T2 − T3.
        let (k, t1, t2, t3, h) = (0.5, 3.0, 0.8, 0.3, 0.2);
        let [a1, a2, b1, b2] = arx_from_nomoto(k, t1, t2, t3, h);
        let (ca, cb) = ((t1 - t3) / (t1 - t2), (t3 - t2) / (t1 - t2));
        let mut y = [0.0f64; 60];
        for j in 1..60 {
            let y1 = if j >= 2 { y[j - 2] } else { 0.0 };
            let x1 = if j >= 2 { 1.0 } else { 0.0 };
            y[j] = -a1 * y[j - 1] - a2 * y1 + b1 + b2 * x1;
            let t = j as f64 * h;
            let want = k * (1.0 - ca * (-t / t1).exp() - cb * (-t / t2).exp());
            assert!((y[j] - want).abs() < 1e-12, "t = {t}: {} vs {want}", y[j]);
        }
        let got = nomoto_from_arx(a1, a2, b1, b2, h).unwrap();
        for (g, w) in got.iter().zip([k, t1, t2, t3]) {
            assert!((g - w).abs() < 1e-9 * w, "{got:?}");
        }
        let v = continuous_values(
            &arx(ContinuousForm::SecondOrder, 2, 2),
            &[a1, a2, b1, b2],
            h,
        )
        .unwrap();
        assert!((v[4] - (t1 + t2 - t3)).abs() < 1e-9, "{v:?}");
        // A complex pair is no Nomoto model.
        assert!(nomoto_from_arx(-1.0, 0.5, 0.1, 0.1, h).is_none());
    }
}
