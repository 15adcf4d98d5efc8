//! One loop's online estimator: the control-rate samples decimated to 5 Hz rows, the recursive
//! IV (or RLS) update, the auxiliary model's instruments (for the IV and, whichever estimator
//! runs, for the persistent-excitation measure), the period's prediction errors, and the
//! probation of the last update.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

use super::config::{AdaptiveConfig, OnlineEstimator};
use super::model::{arx_prior, offline, Adapted, RowRate};
use crate::base::Loop;
use crate::control::GainSet;
use crate::ident::recursive::{Forgetting, RecursiveEstimator};
use crate::ident::structures::{continuous_gradient, continuous_values, diverged, Arx};
use crate::sim::Sample;
use crate::tune::TuneResult;

/// A loop model's input and output at one sample, and the vehicle's speed then (m/s; NaN when
/// not measured), the operating point the estimate is of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Signals {
    pub input: f64,
    pub output: f64,
    pub speed: f64,
}

/// What a loop model's input and output are, said for a person.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) struct SignalNames {
    pub input: &'static str,
    pub output: &'static str,
}

/// The control-rate samples of the row being made: their sums and count, of `size` (the speed's
/// over the samples that measured it).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Block {
    input: f64,
    output: f64,
    speed: f64,
    n: usize,
    speed_n: usize,
    size: usize,
}

impl Block {
    /// An empty block of `size` samples.
    fn of(size: usize) -> Block {
        Block {
            input: 0.0,
            output: 0.0,
            speed: 0.0,
            n: 0,
            speed_n: 0,
            size,
        }
    }

    /// Adds a sample; every `size`-th one gives the block's mean (its speed NaN when no sample
    /// measured it) and starts a new block.
    fn add(&mut self, s: Signals) -> Option<Signals> {
        self.input += s.input;
        self.output += s.output;
        self.n += 1;
        if s.speed.is_finite() {
            self.speed += s.speed;
            self.speed_n += 1;
        }
        if self.n < self.size {
            return None;
        }
        let n = self.n as f64;
        let mean = Signals {
            input: self.input / n,
            output: self.output / n,
            speed: self.speed / self.speed_n as f64,
        };
        *self = Block::of(self.size);
        Some(mean)
    }
}

/// The operating speed the estimate is of: the mean speed of the rows, weighted as the
/// estimator forgets them (λ per row), m/s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct OperatingSpeed {
    weight: f64,
    mean: f64,
}

impl OperatingSpeed {
    /// One row's speed `u` (m/s; NaN: not measured, left out) with the forgetting `lambda`.
    fn add(&mut self, u: f64, lambda: f64) {
        if !u.is_finite() {
            return;
        }
        self.weight = lambda * self.weight + 1.0;
        self.mean += (u - self.mean) / self.weight;
    }

    /// The weighted mean speed, m/s (NaN before any row measured it).
    pub(super) fn mean(&self) -> f64 {
        if self.weight > 0.0 {
            self.mean
        } else {
            f64::NAN
        }
    }
}

/// The probation's verdict on an update: the prediction-error ratio (NaN: no rows), and why
/// the set fails it, if it does.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Probation {
    pub ratio: f64,
    pub failed: Option<String>,
}

/// Control samples of the period without the input / the output measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(super) struct Missing {
    pub input: usize,
    pub output: usize,
}

/// One 5 Hz regression row: the regressors φ and the target y.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Row {
    pub phi: Vec<f64>,
    pub y: f64,
}

/// One loop's estimator, its history and its probation.
#[derive(Debug, Clone)]
pub(super) struct LoopAdapter {
    pub lp: Adapted,
    pub arx: Arx,
    /// The instruments' structure: `arx` with the input one sample later (x[k−1] for x[k]).
    pub instruments: Arx,
    /// Which estimator updates θ (the instruments are made for the excitation measure
    /// whichever it is).
    pub estimator: OnlineEstimator,
    /// The rows: the control samples in each, and their period.
    pub rate: RowRate,
    /// The forgetting factor per row.
    pub lambda: f64,
    /// The forgetting-weighted information of the instruments, Σλ^{t−k}ζζᵀ (p×p row-major).
    pub excitation: Vec<f64>,
    /// Whether the input is the command (the offline plant has the actuator's lag inside).
    pub from_command: bool,
    pub est: RecursiveEstimator,
    /// The prior covariance's diagonal, in the equation noise's units, and that noise's
    /// variance (1 when the models file does not give it).
    pub p0: Vec<f64>,
    pub noise_var: f64,
    /// The prior's θ (the offline plant discretised).
    pub theta0: Vec<f64>,
    pub omega: f64,
    /// The offline plant's continuous parameters, at its design point `u0` (m/s).
    pub nominal: Vec<f64>,
    pub u0: f64,
    /// The operating speed of the rows the estimate is made of.
    pub operating: OperatingSpeed,
    xs: Vec<f64>,
    ys: Vec<f64>,
    /// The auxiliary model's outputs (the instruments' outputs), aligned with `ys`.
    ya: Vec<f64>,
    /// The largest |output| measured so far (the auxiliary model's divergence bound).
    largest: f64,
    /// The newest row's block-mean input, before it is centred (`push`).
    last_input: f64,
    block: Block,
    pub missing: Missing,
    /// The period's regression rows, for the prediction errors.
    pub rows: Vec<Row>,
    /// The model the flown gains were designed on (ARX θ).
    pub applied_theta: Option<Vec<f64>>,
    /// Prediction-error variance of the applied model at its update.
    pub baseline: f64,
    /// The last good gain set (restored on a revert) while a new one is on probation.
    pub probation: Option<GainSet>,
}

impl LoopAdapter {
    /// The estimator of loop `lp` over the offline design `tuned`: its prior from the offline
    /// plant, in the units of the loop's equation noise (`noise`, 1 when not given); the
    /// reason when the loop has no offline plant or design.
    pub(super) fn new(
        lp: Adapted,
        cfg: &AdaptiveConfig,
        tuned: &TuneResult,
        noise: &BTreeMap<Loop, f64>,
        rate: RowRate,
    ) -> Result<LoopAdapter, String> {
        let name = lp.name();
        let omega = tuned
            .get(lp.key())
            .filter(|l| l.refused.is_none())
            .map(|l| l.omega);
        let plant = offline(&tuned.plants, lp)?;
        let omega = omega.ok_or_else(|| format!("{name}: no offline design"))?;
        let prior = arx_prior(lp, &plant.nominal, plant.output_scale, rate.h);
        let var = noise
            .get(&lp.as_loop())
            .copied()
            .filter(|v| *v > 0.0 && v.is_finite());
        let noise_var = var.unwrap_or(1.0);
        let p0: Vec<f64> = prior.variance.iter().map(|p| p / noise_var).collect();
        let lambda = rate.forgetting(cfg.lambda);
        let est = RecursiveEstimator::new(&prior.theta, &p0, lambda, Forgetting::Regularised)
            .map_err(|e| format!("{name}: {e}"))?;
        let arx = lp.arx();
        let n = prior.theta.len();
        Ok(LoopAdapter {
            lp,
            instruments: Arx {
                delay: arx.delay + 1,
                ..arx.clone()
            },
            estimator: cfg.estimator,
            rate,
            lambda,
            excitation: vec![0.0; n * n],
            arx,
            from_command: plant.from_command,
            est,
            p0,
            noise_var,
            theta0: prior.theta,
            omega,
            nominal: plant.nominal,
            u0: plant.u0,
            operating: OperatingSpeed::default(),
            xs: vec![],
            ys: vec![],
            ya: vec![],
            largest: 0.0,
            last_input: f64::NAN,
            block: Block::of(rate.decimate),
            missing: Missing::default(),
            rows: vec![],
            applied_theta: None,
            baseline: f64::NAN,
            probation: None,
        })
    }

    /// The persistent-excitation measure, a covariance test in the parameters the redesign
    /// uses: the largest relative standard error σ_c/|c_offline| over the continuous
    /// parameters c (K, T; pitch K, a1, a2), σ_c² = σ²·gᵀ(P0⁻¹ + R)⁻¹g with g = ∂c/∂θ at the
    /// offline plant (the centre of the bounds; an estimate gone astray would judge itself),
    /// σ² the equation noise, P0 the prior in its units and R = Σλ^{t−k}ζζᵀ the
    /// forgetting-weighted information of the instruments over the dynamic coefficients,
    /// the offset left free (its Schur complement: a steady trim tells nothing). The
    /// instruments, not the regressors: measurement noise makes Σφφᵀ grow without telling
    /// anything of the plant (a vehicle holding depth "excites" θ[k] with its sensor noise),
    /// and the IV's own covariance is unreliable where the instruments hardly correlate
    /// with the regressors; the auxiliary outputs hold no measurement noise. The same
    /// instruments whichever estimator runs: with RLS, too, sensor noise is no excitation. Without
    /// excitation it returns to the prior's (±50 % on T, more on pitch's
    /// K = Σb/(1 + a1 + a2)). Collinear regressors (θ[k], θ[k−1] at 5 Hz) leave single ARX
    /// coefficients undetermined while the continuous parameters are known: the test asks
    /// for what the design needs.
    pub(super) fn relative_std_err(&self) -> f64 {
        self.relative_std_errs().into_iter().fold(0.0, f64::max)
    }

    /// Each continuous parameter's relative standard error σ_c/|c_offline|, in the order of
    /// the parameter names (see [`LoopAdapter::relative_std_err`]; infinite when unknown).
    pub(super) fn relative_std_errs(&self) -> Vec<f64> {
        let unknown = vec![f64::INFINITY; self.nominal.len()];
        let Some((_, grad)) = continuous_gradient(&self.arx, &self.theta0, self.rate.h) else {
            return unknown;
        };
        let n = self.est.len();
        let nd = n - usize::from(self.arx.offset);
        let r = &self.excitation;
        let last = n * n - 1;
        let rd = |a: usize, b: usize| {
            let v = r[a * n + b];
            if self.arx.offset && r[last] > 0.0 {
                v - r[a * n + n - 1] * r[b * n + n - 1] / r[last]
            } else {
                v
            }
        };
        // (P0⁻¹ + R)⁻¹ = D (I + D R D)⁻¹ D with D = P0^½ (well scaled whatever the units).
        let d: Vec<f64> = self.p0[..nd].iter().map(|v| v.sqrt()).collect();
        let m = DMatrix::from_fn(nd, nd, |a, b| {
            let identity = if a == b { 1.0 } else { 0.0 };
            identity + d[a] * rd(a, b) * d[b]
        });
        let Some(chol) = m.cholesky() else {
            return unknown;
        };
        // `nominal` is in the order of the parameter names: [K, T] or [K, a1, a2].
        self.lp
            .continuous_order()
            .iter()
            .zip(&self.nominal)
            .map(|(&i, c0)| {
                let gd = DVector::from_fn(nd, |a, _| grad[i][a] * d[a]);
                let var = self.noise_var * gd.dot(&chol.solve(&gd));
                if var.is_finite() {
                    var.max(0.0).sqrt() / c0.abs()
                } else {
                    f64::INFINITY
                }
            })
            .collect()
    }

    /// The current estimate's continuous parameters in the order of the parameter names
    /// (unprojected); None without a stable continuous counterpart.
    pub(super) fn continuous_estimate(&self) -> Option<Vec<f64>> {
        let raw = continuous_values(&self.arx, self.est.theta(), self.rate.h)?;
        Some(self.lp.continuous_order().iter().map(|&i| raw[i]).collect())
    }

    /// The loop model's input and output: the signals the offline plant was fitted on (the
    /// measured fin angles; the commanded propeller speed when the offline speed plant has the
    /// propeller's lag inside, else the measured one).
    fn signals(&self, s: &Sample) -> Signals {
        let (input, output) = match self.lp {
            Adapted::Speed if self.from_command => (s.rpm_cmd, s.u),
            Adapted::Speed => (s.rpm, s.u),
            Adapted::Pitch => (s.elevator, s.theta),
            Adapted::Heading => (s.rudder, s.r),
        };
        Signals {
            input,
            output,
            speed: s.u,
        }
    }

    /// What `signals` reads, for the decisions.
    fn signal_names(&self) -> SignalNames {
        let (input, output) = match self.lp {
            Adapted::Speed if self.from_command => ("propeller command", "body velocity (DVL)"),
            Adapted::Speed => ("propeller speed feedback", "body velocity (DVL)"),
            Adapted::Pitch => ("elevator angle feedback", "pitch angle"),
            Adapted::Heading => ("rudder angle feedback", "yaw rate (gyro)"),
        };
        SignalNames { input, output }
    }

    /// Why the loop made no row in this period, if a signal was missing: which, and how often.
    pub(super) fn missing_signals(&self) -> Option<String> {
        if self.missing == Missing::default() || !self.rows.is_empty() {
            return None;
        }
        let names = self.signal_names();
        let what: Vec<String> = [
            (self.missing.input, names.input),
            (self.missing.output, names.output),
        ]
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, s)| format!("{s} ({n} samples)"))
        .collect();
        Some(format!(
            "signals missing: the {} loop has no {} in this period: its fixed gains are flown",
            self.lp.name(),
            what.join(" and no ")
        ))
    }

    /// Accumulates a control-rate sample; every block of them makes a row.
    pub(super) fn observe(&mut self, s: &Sample) {
        let sig = self.signals(s);
        let (x, y) = (sig.input, sig.output);
        if !(x.is_finite() && y.is_finite()) {
            self.missing.input += usize::from(!x.is_finite());
            self.missing.output += usize::from(!y.is_finite());
            return;
        }
        let Some(mean) = self.block.add(sig) else {
            return;
        };
        let (x, y) = (mean.input, mean.output);
        self.push(x, y);
        self.operating.add(mean.speed, self.lambda);
        // Row k: y[k+1] from the outputs up to k and the centred inputs up to k (x'[k] holds
        // the block means x[k] and x[k+1]: `push`); the instruments are the auxiliary
        // regressors of row k − na with the inputs one sample later: the auxiliary outputs up
        // to k − na come from the centred inputs up to k − na − 1 (block means up to k − na),
        // the inputs from x'[k − na − 1] back, none of them touched by the noise of
        // y[k+1−na] … y[k+1].
        let lag = self.arx.na;
        if self.xs.len() < self.window() {
            return;
        }
        let k = self.xs.len() - 2;
        let phi = self.arx.regressors(&self.xs, &self.ys, k);
        let zeta = self.instruments.regressors(&self.xs, &self.ya, k - lag);
        self.learn(&phi, &zeta, y);
        self.rows.push(Row { phi, y });
    }

    /// One row into the estimator (IV with the instruments `zeta`, or RLS), and the
    /// instruments' information when the row was used.
    fn learn(&mut self, phi: &[f64], zeta: &[f64], y: f64) {
        let used = match self.estimator {
            OnlineEstimator::Iv => self.est.update_iv(phi, zeta, y),
            OnlineEstimator::Rls => self.est.update(phi, y),
        };
        if !used {
            return;
        }
        let n = zeta.len();
        for a in 0..n {
            for b in 0..n {
                let r = &mut self.excitation[a * n + b];
                *r = self.lambda * *r + zeta[a] * zeta[b];
            }
        }
    }

    /// The samples a row and its instruments need: the model's order, one for the target,
    /// one for the instruments' later input, `na` for their lag.
    fn window(&self) -> usize {
        let a = &self.arx;
        a.na.max(a.nb + a.delay) + 2 + a.na
    }

    /// Appends a 5 Hz sample, and the auxiliary model's output for it (the running estimate
    /// one step on from its own past outputs and the measured inputs; restarted from the
    /// measured output when it is not finite or 10 times the largest measured one), keeping
    /// the windows the regressors need.
    ///
    /// The input of the interval from row k to k + 1 is centred on it: x'[k] = (x[k] +
    /// x[k+1])/2 of the block means, set when x[k+1] comes (the newest input is held as it
    /// came until then, and no row reads it before). The ARX model (6.1) holds its input over
    /// that interval; the block mean x[k] is centred h/2 before its start, and a first-order
    /// fit on an input that lags the output by δ finds T − δ (K/(1 + sT)·e^{sδ} ≈ K/(1 + s(T −
    /// δ))): 0.1 s of the speed plant's 1.97 s at 5 Hz (docs/method.md §6.1).
    fn push(&mut self, x: f64, y: f64) {
        self.largest = self.largest.max(y.abs());
        if let Some(last) = self.xs.last_mut() {
            *last = 0.5 * (self.last_input + x);
        }
        self.last_input = x;
        let ord = self.arx.na.max(self.arx.nb + self.arx.delay);
        let aux = if self.ys.len() >= ord.max(1) {
            let k = self.ys.len() - 1;
            let v = self
                .arx
                .next_output(self.est.theta(), &self.xs, &self.ya, k, self.rate.h);
            if diverged(v, self.largest) {
                y
            } else {
                v
            }
        } else {
            y
        };
        self.xs.push(x);
        self.ys.push(y);
        self.ya.push(aux);
        while self.xs.len() > self.window() {
            self.xs.remove(0);
            self.ys.remove(0);
            self.ya.remove(0);
        }
    }

    /// The prediction-error variance of ARX θ over the period's rows (NaN: no rows).
    pub(super) fn prediction_error(&self, theta: &[f64]) -> f64 {
        if self.rows.is_empty() {
            return f64::NAN;
        }
        let ss: f64 = self
            .rows
            .iter()
            .map(|r| {
                let p: f64 = r.phi.iter().zip(theta).map(|(a, b)| a * b).sum();
                (r.y - p).powi(2)
            })
            .sum();
        ss / self.rows.len() as f64
    }

    /// The probation of the update whose model is ARX `theta`: this period's prediction error
    /// over the one at the update; failed beyond `revert_ratio`, and failed when the period
    /// made no row (its signals missing): an update that cannot be checked does not stay.
    pub(super) fn probation(&self, theta: &[f64], revert_ratio: f64) -> Probation {
        let ratio = self.prediction_error(theta) / self.baseline;
        let failed = if self.rows.is_empty() {
            Some(format!(
                "probation: the {} loop made no row in this period to check the update on (signals missing): the last good gains restored",
                self.lp.name()
            ))
        } else if ratio > revert_ratio {
            Some(format!(
                "prediction error {ratio:.1}× the one at the update (> {revert_ratio:.1}×): the last good gains restored"
            ))
        } else {
            None
        };
        Probation { ratio, failed }
    }

    /// Puts the current estimate on probation with `good`, the set flown before it: its
    /// prediction error now is the baseline the next period is held to.
    pub(super) fn start_probation(&mut self, good: GainSet) {
        let th = self.est.theta().to_vec();
        self.baseline = self
            .prediction_error(&th)
            .max(self.est.residual_variance())
            .max(1e-300);
        self.applied_theta = Some(th);
        self.probation = Some(good);
    }

    /// Forgets the period's rows and missing samples (a new period starts).
    pub(super) fn end_period(&mut self) {
        self.rows.clear();
        self.missing = Missing::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::adaptive::model::Prior;

    /// The excitation measure against an independent computation: the full posterior
    /// covariance σ²(P0⁻¹ + Σζζᵀ)⁻¹ by matrix inverse with the offset's prior made vague
    /// (1e12 × its own: the offset left free), and the gradients of T = −h/ln(−a1_z),
    /// K = b1_z/(1 + a1_z) written out by hand.
    /// A heading loop's estimator over the plant K/(s(1 + sT)) with `k0`, `t0`, its equation
    /// noise `noise_var`, λ = 1, at 20 Hz.
    fn heading(k0: f64, t0: f64, noise_var: f64, estimator: OnlineEstimator) -> LoopAdapter {
        let rate = RowRate::of(0.05);
        let Prior {
            theta: theta0,
            variance: p0,
        } = arx_prior(Adapted::Heading, &[k0, t0], 0.05, rate.h);
        let p0: Vec<f64> = p0.iter().map(|v| v / noise_var).collect();
        let est = RecursiveEstimator::new(&theta0, &p0, 1.0, Forgetting::Regularised).unwrap();
        let arx = Adapted::Heading.arx();
        let n = theta0.len();
        LoopAdapter {
            lp: Adapted::Heading,
            instruments: Arx {
                delay: arx.delay + 1,
                ..arx.clone()
            },
            estimator,
            rate,
            lambda: 1.0,
            excitation: vec![0.0; n * n],
            from_command: false,
            arx,
            est,
            p0,
            noise_var,
            theta0,
            omega: 0.3,
            nominal: vec![k0, t0],
            u0: 1.5,
            operating: OperatingSpeed::default(),
            xs: vec![],
            ys: vec![],
            ya: vec![],
            largest: 0.0,
            last_input: f64::NAN,
            block: Block::of(rate.decimate),
            missing: Missing::default(),
            rows: vec![],
            applied_theta: None,
            baseline: f64::NAN,
            probation: None,
        }
    }

    /// The excitation measure against an independent computation: the full posterior
    /// covariance σ²(P0⁻¹ + Σζζᵀ)⁻¹ by matrix inverse with the offset's prior made vague
    /// (1e12 × its own: the offset left free), and the gradients of T = −h/ln(−a1_z),
    /// K = b1_z/(1 + a1_z) written out by hand.
    #[test]
    fn the_excitation_measure_is_the_relative_standard_error_of_k_and_t() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let (k0, t0) = (0.5, 3.0);
        let noise_var = 2e-7;
        let mut l = heading(k0, t0, noise_var, OnlineEstimator::Iv);
        let (theta0, p0) = (l.theta0.clone(), l.p0.clone());
        let before = l.relative_std_err();
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
        let g = Normal::new(0.0, 1.0).unwrap();
        let mut r = DMatrix::<f64>::zeros(3, 3);
        for _ in 0..400 {
            // r[k] around a trim of 0.02 rad/s, δr[k] around 0.01 rad, and the offset.
            let z = [
                -(0.02 + 0.003 * g.sample(&mut rng)),
                0.01 + 0.004 * g.sample(&mut rng),
                1.0,
            ];
            l.learn(&z, &z, 0.0);
            let v = DVector::from_row_slice(&z);
            r += &v * v.transpose();
        }
        let mut prior = DMatrix::<f64>::zeros(3, 3);
        for j in 0..3 {
            prior[(j, j)] = 1.0 / p0[j];
        }
        prior[(2, 2)] /= 1e12;
        let cov = (prior + r).try_inverse().unwrap() * noise_var;
        let (a, b, h) = (theta0[0], theta0[1], l.rate.h);
        let ln = (-a).ln();
        let t = -h / ln;
        let k = b / (1.0 + a);
        let grad_t = DVector::from_row_slice(&[h / (a * ln * ln), 0.0, 0.0]);
        let grad_k = DVector::from_row_slice(&[-b / (1.0 + a).powi(2), 1.0 / (1.0 + a), 0.0]);
        assert!((t - t0).abs() < 1e-9 && (k - k0).abs() < 1e-9);
        let rel = |g: &DVector<f64>, c: f64| (g.dot(&(&cov * g))).sqrt() / c;
        let expected = rel(&grad_t, t0).max(rel(&grad_k, k0));
        let got = l.relative_std_err();
        assert!(
            (got / expected - 1.0).abs() < 1e-4,
            "measure {got} vs {expected}"
        );
        // The data narrowed it from the prior's ±50 % or so.
        assert!(before > 0.4 && got < 0.5 * before, "{before} → {got}");
    }

    /// Sensor noise is no excitation, whichever estimator runs: a heading loop held at a trim
    /// (rudder 0.01 rad, yaw rate 0.005 rad/s) with only the gyro's noise (1.2e-3 rad/s) on
    /// its output for 20 minutes. Its regressors' Σφφᵀ grows with that noise: taken as the
    /// information, it brings the measure from the prior's ±71 % to ±57 %; the instruments,
    /// from the auxiliary model, hold no noise, so the measure stays at the prior's (±70.6 %
    /// against ±70.7 %; held to within 3 %) for RLS as for IV.
    #[test]
    fn sensor_noise_alone_is_no_excitation_for_rls_either() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        for estimator in [OnlineEstimator::Rls, OnlineEstimator::Iv] {
            let mut l = heading(0.5, 3.0, 1e-6, estimator);
            let prior = l.relative_std_err();
            let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
            let gyro = Normal::new(0.0, 1.2e-3).unwrap();
            for _ in 0..20 * 60 * 20 {
                let s = Sample {
                    u: 1.5,
                    theta: 0.0,
                    r: 0.005 + gyro.sample(&mut rng),
                    rpm_cmd: 750.0,
                    rpm: 750.0,
                    elevator: 0.0,
                    rudder: 0.01,
                };
                l.observe(&s);
            }
            let after = l.relative_std_err();
            println!("{estimator:?}: prior ±{prior:.3}, after the noise ±{after:.3}");
            assert!(l.est.updates() > 5000, "{estimator:?}");
            assert!(prior > 0.4, "{estimator:?}: prior {prior}");
            assert!(
                after > 0.97 * prior,
                "{estimator:?}: the noise counted as excitation: ±{:.1} % (prior ±{:.1} %)",
                100.0 * after,
                100.0 * prior
            );
        }
    }

    /// The probation of an update against an independent judgement: a period whose rows the
    /// model predicts as at the update passes; one with twice the error passes under a ratio of
    /// 4 and fails under 1.5; a period with no row at all (every signal missing) fails, saying
    /// so, where a NaN ratio would never exceed the threshold.
    #[test]
    fn an_update_no_row_can_check_does_not_pass_its_probation() {
        let mut l = heading(0.5, 3.0, 1e-6, OnlineEstimator::Iv);
        let th = l.theta0.clone();
        l.baseline = 1e-6;
        let empty = l.probation(&th, 4.0);
        assert!(empty.ratio.is_nan());
        let why = empty.failed.expect("no rows: failed");
        assert!(
            why.starts_with("probation: the heading loop made no row in this period"),
            "{why}"
        );
        // Rows with residuals ±√2e-6: twice the baseline variance.
        for sign in [1.0, -1.0] {
            let phi = vec![-0.01, 0.01, 1.0];
            let p: f64 = phi.iter().zip(&th).map(|(a, b)| a * b).sum();
            l.rows.push(Row {
                phi,
                y: p + sign * 2e-6f64.sqrt(),
            });
        }
        let twice = l.probation(&th, 4.0);
        assert!((twice.ratio - 2.0).abs() < 1e-9, "{}", twice.ratio);
        assert_eq!(twice.failed, None);
        assert!(l
            .probation(&th, 1.5)
            .failed
            .unwrap()
            .starts_with("prediction error 2.0×"));
    }

    /// The centred input against an exactly integrated plant: K/(1 + sT), K = 0.4, T = 2 s,
    /// driven at 20 Hz through a 0.5 s lag by a square wave (period 30 s) and sampled without
    /// noise; after 20 minutes the estimate's T is within 1 % of 2 s and K within 0.5 %. With the
    /// block means as they come (the input h/2 late) T came out 1.932 s, K 0.394.
    #[test]
    fn the_centred_input_recovers_the_time_constant_of_a_smooth_input() {
        let (k, t, lag, dt) = (0.4, 2.0, 0.5, 0.05);
        let mut l = heading(0.5, 3.0, 1e-6, OnlineEstimator::Iv);
        let (mut x, mut y) = (0.0f64, 0.0f64);
        // Exact discretisation over each control step (the input's lag, then the plant, each
        // first order; x held over the 1 ms sub-steps).
        let sub = 50;
        let h = dt / sub as f64;
        for i in 0..(20 * 60 * 20) {
            let cmd = if (i as f64 * dt / 15.0) as u64 % 2 == 0 {
                0.02
            } else {
                -0.02
            };
            for _ in 0..sub {
                x += (cmd - x) * (1.0 - (-h / lag).exp());
                y += (k * x - y) * (1.0 - (-h / t).exp());
            }
            l.observe(&Sample {
                u: 1.5,
                theta: 0.0,
                r: y,
                rpm_cmd: 0.0,
                rpm: 0.0,
                elevator: 0.0,
                rudder: x,
            });
        }
        let c = l.continuous_estimate().expect("an estimate");
        println!("K {:.4}, T {:.3} s", c[0], c[1]);
        assert!((c[1] / t - 1.0).abs() < 0.01, "T {:.3} s", c[1]);
        assert!((c[0] / k - 1.0).abs() < 0.005, "K {:.4}", c[0]);
    }

    #[test]
    fn a_block_of_four_samples_makes_one_row_of_their_means() {
        let mut b = Block::of(4);
        let s = |v: f64, speed: f64| Signals {
            input: v,
            output: 10.0 * v,
            speed,
        };
        assert_eq!(b.add(s(1.0, 1.0)), None);
        assert_eq!(b.add(s(2.0, f64::NAN)), None);
        assert_eq!(b.add(s(3.0, 1.5)), None);
        // The speed's mean is over the samples that measured it: (1 + 1.5 + 2)/3.
        assert_eq!(b.add(s(6.0, 2.0)), Some(s(3.0, 1.5)));
        assert_eq!(b, Block::of(4));
    }

    /// The operating speed against the weighted mean written out: rows 1, 2, 4 m/s with
    /// λ = 0.5 weigh 0.25, 0.5, 1; a row without a speed changes nothing.
    #[test]
    fn the_operating_speed_is_the_mean_weighted_as_the_estimator_forgets() {
        let mut op = OperatingSpeed::default();
        assert!(op.mean().is_nan());
        for u in [1.0, 2.0, f64::NAN, 4.0] {
            op.add(u, 0.5);
        }
        let expected = (0.25 * 1.0 + 0.5 * 2.0 + 4.0) / 1.75;
        assert!((op.mean() - expected).abs() < 1e-12, "{}", op.mean());
    }
}
