//! Recursive estimation (Andersson (2019) §2.4.4, Algorithm 1; docs/method.md §4 and §6): recursive least squares
//! (RLS) and recursive instrumental variables (RIV) with a forgetting factor, one sample at a
//! time, and the offline driver that replays a model's own regression rows, the ones the batch
//! estimator fitted, through them.
//!
//! The estimator ([`RecursiveEstimator`]) is plain data updated by `update(φ, y)` (RLS) or
//! `update_iv(φ, ζ, y)` (RIV); it knows nothing of models or logs, so an autopilot can feed it
//! live. Its forgetting comes in two kinds ([`Forgetting`]):
//! - exponential: P⁻¹ ← λP⁻¹ + ζφᵀ, the classic; when the excitation stops, P grows as λ^{−t}
//!   (covariance wind-up) and the next sample of data throws the estimate about;
//! - regularised: P⁻¹ ← λP⁻¹ + (1 − λ)P0⁻¹ + ζφᵀ, forgetting towards the prior information
//!   instead of towards nothing (the regularised forgetting of Ljung & Gunnarsson 1990): with no
//!   excitation P relaxes to P0 and stays there, and (for RLS) P ≤ P0 always. The estimate is
//!   forgotten towards the prior's θ0 alike (the information vector P⁻¹θ ← λP⁻¹θ + (1 − λ)P0⁻¹θ0,
//!   stabilised forgetting, Kulhavý & Zarrop 1993): in a direction the data stop exciting it
//!   returns to θ0 instead of wandering with the noise.
//!
//! With λ = 1 both are Algorithm 1 of Andersson (2019) and, with a vague prior, end where the batch
//! estimate is.

use nalgebra::{DMatrix, SymmetricEigen};
use serde::Serialize;

use super::dataset::Dataset;
use super::models::{Estimator, Models};
use super::structures::{Piece, Structure};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RecursiveError {
    #[error("{what} has {got} values for {params} parameters")]
    Length {
        what: &'static str,
        got: usize,
        params: usize,
    },
    #[error("the forgetting factor must be in (0, 1], not {0}")]
    Lambda(f64),
    #[error("the prior covariance P0 must be positive and finite (parameter {0})")]
    Prior(usize),
    #[error("no regression rows to run over")]
    NoRows,
    #[error("the recursive estimators make 1 or 2 passes over the data, not {0}")]
    Passes(usize),
}

/// How the estimator forgets old data (see the module's documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Forgetting {
    /// P⁻¹ ← λP⁻¹ + ζφᵀ (Ljung 1999 §11.2): winds up without excitation.
    Exponential,
    /// P⁻¹ ← λP⁻¹ + (1 − λ)P0⁻¹ + ζφᵀ: bounded by the prior without excitation.
    Regularised,
}

impl Forgetting {
    pub fn as_str(&self) -> &'static str {
        match self {
            Forgetting::Exponential => "exponential",
            Forgetting::Regularised => "regularised",
        }
    }
}

/// A recursive LS / IV estimator of y = φᵀθ + e (Andersson (2019) Algorithm 1), updated one sample at a time.
#[derive(Debug, Clone)]
pub struct RecursiveEstimator {
    theta: Vec<f64>,
    /// P, p×p row-major: for RLS (Σλ^{t−k}φφᵀ + prior)⁻¹, for RIV (Σλ^{t−k}ζφᵀ + prior)⁻¹.
    p: Vec<f64>,
    /// The prior covariance's diagonal (P0) and mean (θ0), what regularised forgetting forgets
    /// towards.
    p0: Vec<f64>,
    theta0: Vec<f64>,
    lambda: f64,
    forgetting: Forgetting,
    /// Forgetting-weighted sums Σλ^{t−k}(·) of y², φy, φφᵀ and ζζᵀ: the residual variance at the
    /// current θ, the information and the IV covariance come from them exactly.
    syy: f64,
    sphiy: Vec<f64>,
    rphi: Vec<f64>,
    rzeta: Vec<f64>,
    /// Σλ^{t−k}: the effective number of samples.
    n_eff: f64,
    updates: usize,
    /// Scratch: Pζ and φᵀP.
    pz: Vec<f64>,
    phip: Vec<f64>,
}

impl RecursiveEstimator {
    /// An estimator starting from θ0 with the prior covariance diag(`p0_diag`) (the P0 of Andersson (2019) Algorithm 1: a
    /// large P0 lets the estimate leave θ0 quickly), forgetting factor λ ∈ (0, 1] (1: no
    /// forgetting; the memory is about 1/(1 − λ) samples).
    pub fn new(
        theta0: &[f64],
        p0_diag: &[f64],
        lambda: f64,
        forgetting: Forgetting,
    ) -> Result<RecursiveEstimator, RecursiveError> {
        let n = theta0.len();
        if p0_diag.len() != n {
            return Err(RecursiveError::Length {
                what: "P0",
                got: p0_diag.len(),
                params: n,
            });
        }
        if !(lambda > 0.0 && lambda <= 1.0) {
            return Err(RecursiveError::Lambda(lambda));
        }
        if let Some(i) = p0_diag.iter().position(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(RecursiveError::Prior(i));
        }
        let mut p = vec![0.0; n * n];
        for i in 0..n {
            p[i * n + i] = p0_diag[i];
        }
        Ok(RecursiveEstimator {
            theta: theta0.to_vec(),
            p,
            p0: p0_diag.to_vec(),
            theta0: theta0.to_vec(),
            lambda,
            forgetting,
            syy: 0.0,
            sphiy: vec![0.0; n],
            rphi: vec![0.0; n * n],
            rzeta: vec![0.0; n * n],
            n_eff: 0.0,
            updates: 0,
            pz: vec![0.0; n],
            phip: vec![0.0; n],
        })
    }

    /// Number of parameters.
    pub fn len(&self) -> usize {
        self.theta.len()
    }
    pub fn is_empty(&self) -> bool {
        self.theta.is_empty()
    }

    /// One RLS step (ζ = φ). Returns whether the sample was used: one with a value that is not
    /// finite, or of the wrong length, is skipped and leaves the estimator as it was.
    pub fn update(&mut self, phi: &[f64], y: f64) -> bool {
        self.step(phi, phi, y, true)
    }

    /// One RIV step with the instruments ζ (Andersson (2019) Algorithm 1):
    /// L = Pζ/(λ + φᵀPζ), θ ← θ + L(y − φᵀθ), P ← (P − Pζφᵀ P/(λ + φᵀPζ))/λ.
    /// Returns whether the sample was used (see `update`).
    pub fn update_iv(&mut self, phi: &[f64], zeta: &[f64], y: f64) -> bool {
        self.step(phi, zeta, y, false)
    }

    fn step(&mut self, phi: &[f64], zeta: &[f64], y: f64, symmetric: bool) -> bool {
        let n = self.len();
        let finite = |v: &[f64]| v.len() == n && v.iter().all(|x| x.is_finite());
        if !(finite(phi) && finite(zeta) && y.is_finite()) {
            return false;
        }
        self.forget();
        self.accumulate(phi, zeta, y);
        self.measurement_update(phi, zeta, y, symmetric)
    }

    /// The time update: P ← P/λ (exponential), or P ← (λP⁻¹ + (1 − λ)P0⁻¹)⁻¹ (regularised), the
    /// latter as p Sherman–Morrison steps of the diagonal prior information, and then
    /// θ ← θ + (1 − λ)·P·P0⁻¹(θ0 − θ) (the information vector forgotten alike).
    fn forget(&mut self) {
        let (n, l) = (self.len(), self.lambda);
        if l >= 1.0 {
            return;
        }
        for v in self.p.iter_mut() {
            *v /= l;
        }
        if self.forgetting == Forgetting::Regularised {
            for i in 0..n {
                let c = (1.0 - l) / self.p0[i];
                let d = 1.0 + c * self.p[i * n + i];
                let col: Vec<f64> = (0..n).map(|a| self.p[a * n + i]).collect();
                let row: Vec<f64> = self.p[i * n..(i + 1) * n].to_vec();
                for a in 0..n {
                    for b in 0..n {
                        self.p[a * n + b] -= c * col[a] * row[b] / d;
                    }
                }
            }
            let pull: Vec<f64> = (0..n)
                .map(|j| (1.0 - l) * (self.theta0[j] - self.theta[j]) / self.p0[j])
                .collect();
            for a in 0..n {
                self.theta[a] += (0..n).map(|b| self.p[a * n + b] * pull[b]).sum::<f64>();
            }
        }
    }

    /// The forgetting-weighted data sums.
    fn accumulate(&mut self, phi: &[f64], zeta: &[f64], y: f64) {
        let (n, l) = (self.len(), self.lambda);
        self.syy = l * self.syy + y * y;
        self.n_eff = l * self.n_eff + 1.0;
        for a in 0..n {
            self.sphiy[a] = l * self.sphiy[a] + phi[a] * y;
            for b in 0..n {
                self.rphi[a * n + b] = l * self.rphi[a * n + b] + phi[a] * phi[b];
                self.rzeta[a * n + b] = l * self.rzeta[a * n + b] + zeta[a] * zeta[b];
            }
        }
    }

    /// Algorithm 1 with λ = 1 on the time-updated P.
    fn measurement_update(&mut self, phi: &[f64], zeta: &[f64], y: f64, symmetric: bool) -> bool {
        let n = self.len();
        for a in 0..n {
            self.pz[a] = (0..n).map(|b| self.p[a * n + b] * zeta[b]).sum();
            self.phip[a] = (0..n).map(|b| phi[b] * self.p[b * n + a]).sum();
        }
        let denom = 1.0 + dot(phi, &self.pz);
        if !(denom.is_finite() && denom.abs() > 1e-12) {
            return false;
        }
        let e = y - dot(phi, &self.theta);
        for a in 0..n {
            self.theta[a] += self.pz[a] * e / denom;
            for b in 0..n {
                self.p[a * n + b] -= self.pz[a] * self.phip[b] / denom;
            }
        }
        if symmetric {
            // RLS: P is symmetric; keep it so against rounding.
            for a in 0..n {
                for b in a + 1..n {
                    let m = 0.5 * (self.p[a * n + b] + self.p[b * n + a]);
                    self.p[a * n + b] = m;
                    self.p[b * n + a] = m;
                }
            }
        }
        self.updates += 1;
        true
    }

    /// The current estimate θ̂.
    pub fn theta(&self) -> &[f64] {
        &self.theta
    }
    /// P, p×p row-major.
    pub fn p(&self) -> &[f64] {
        &self.p
    }
    /// tr P: grows without bound when exponential forgetting runs without excitation.
    pub fn trace_p(&self) -> f64 {
        (0..self.len()).map(|i| self.p[i * self.len() + i]).sum()
    }
    /// Samples used so far.
    pub fn updates(&self) -> usize {
        self.updates
    }
    /// Σλ^{t−k}, the effective number of samples the estimate remembers.
    pub fn effective_samples(&self) -> f64 {
        self.n_eff
    }

    /// σ̂² = Σλ^{t−k}(y_k − φ_kᵀθ̂)²/(N_eff − p) at the current θ̂ (the batch residual variance
    /// when λ = 1); NaN until N_eff > p.
    pub fn residual_variance(&self) -> f64 {
        let n = self.len();
        if !(self.n_eff > n as f64) {
            return f64::NAN;
        }
        let th = &self.theta;
        let mut quad = 0.0;
        for a in 0..n {
            for b in 0..n {
                quad += th[a] * self.rphi[a * n + b] * th[b];
            }
        }
        let v = self.syy - 2.0 * dot(th, &self.sphiy) + quad;
        v.max(0.0) / (self.n_eff - n as f64)
    }

    /// The parameter covariance σ̂²·P R_ζζ Pᵀ (p×p row-major), R_ζζ = Σλ^{t−k}ζζᵀ: the batch IV
    /// covariance σ²(ZᵀΦ)⁻¹ZᵀZ(ΦᵀZ)⁻¹ when λ = 1 (and σ²(ΦᵀΦ)⁻¹ for RLS), up to the prior.
    pub fn covariance(&self) -> Vec<f64> {
        let n = self.len();
        let s2 = self.residual_variance();
        let mut pr = vec![0.0; n * n];
        for a in 0..n {
            for b in 0..n {
                pr[a * n + b] = (0..n)
                    .map(|c| self.p[a * n + c] * self.rzeta[c * n + b])
                    .sum();
            }
        }
        let mut cov = vec![0.0; n * n];
        for a in 0..n {
            for b in 0..n {
                cov[a * n + b] = s2
                    * (0..n)
                        .map(|c| pr[a * n + c] * self.p[b * n + c])
                        .sum::<f64>();
            }
        }
        cov
    }

    /// Standard error of each parameter: sqrt of the covariance's diagonal (NaN until the
    /// residual variance exists).
    pub fn sigma(&self) -> Vec<f64> {
        let n = self.len();
        let s2 = self.residual_variance();
        (0..n)
            .map(|j| {
                let mut v = 0.0;
                for a in 0..n {
                    let pja = self.p[j * n + a];
                    for b in 0..n {
                        v += pja * self.rzeta[a * n + b] * self.p[j * n + b];
                    }
                }
                let c = s2 * v;
                if c.is_nan() {
                    f64::NAN
                } else {
                    c.max(0.0).sqrt()
                }
            })
            .collect()
    }

    /// The forgetting-weighted information of the regressors, Σλ^{t−k}φφᵀ (p×p row-major): what
    /// RLS weighs against the prior, whichever estimator runs.
    pub fn information_matrix(&self) -> &[f64] {
        &self.rphi
    }

    /// The forgetting-weighted information of the instruments, Σλ^{t−k}ζζᵀ (p×p row-major; the
    /// regressors' for RLS).
    pub fn instrument_information(&self) -> &[f64] {
        &self.rzeta
    }

    /// Persistent-excitation measure: the smallest eigenvalue of the forgetting-weighted
    /// information Σλ^{t−k}φφᵀ in the units of the prior, λ_min(P0^½ R P0^½) (unitless). Above 1,
    /// the data outweigh the prior in every direction of the parameter space; it decays as λ^t
    /// once the excitation stops.
    pub fn information_min_eigenvalue(&self) -> f64 {
        let n = self.len();
        if n == 0 {
            return f64::NAN;
        }
        let m = DMatrix::from_fn(n, n, |a, b| {
            self.rphi[a * n + b] * (self.p0[a] * self.p0[b]).sqrt()
        });
        SymmetricEigen::new(m)
            .eigenvalues
            .iter()
            .copied()
            .fold(f64::INFINITY, f64::min)
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Which recursive estimator the offline driver reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Recursive least squares, compared with the batch LS.
    Rls,
    /// Recursive IV (Andersson (2019) Algorithm 1), compared with the batch IV.
    Iv,
}

impl Method {
    pub fn as_str(&self) -> &'static str {
        match self {
            Method::Rls => "RLS",
            Method::Iv => "RIV",
        }
    }
    /// The batch estimator the recursive one converges to.
    pub fn batch(&self) -> Estimator {
        match self {
            Method::Rls => Estimator::LS,
            Method::Iv => Estimator::IV,
        }
    }
}

/// Options of the offline driver.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct RecursiveOptions {
    pub method: Method,
    /// Forgetting factor λ ∈ (0, 1]; 1 (the default) weighs all the data alike, so that the
    /// final estimate is comparable with the batch one.
    pub lambda: f64,
    pub forgetting: Forgetting,
    /// P0 = `prior_scale`·diag(1/mean(φ_j²)) over the model's rows, in the regressors' own
    /// units: a prior worth 1/`prior_scale` of one sample. It has to be vaguer than the weakest
    /// direction of the data (an ARX servo's y[k] and y[k−1] are nearly collinear: λ_min of the
    /// normalised information is ~1e-5 of its trace) for λ = 1 to end at the batch estimate:
    /// 1e8 (the default) leaves 1e-7 of it, 1e4 would leave 0.1 σ. With λ < 1 and regularised
    /// forgetting P0 is also the bound P relaxes to without excitation.
    pub prior_scale: f64,
    /// The RIV's first rows, this many per parameter, are RLS steps (ζ = φ) while the RLS that
    /// drives the auxiliary model settles (Söderström & Stoica 1989 §9: start RIV from RLS).
    pub warmup_rows_per_param: usize,
    /// Passes over the data (RIV; 1 or 2). The first is causal, as online: the auxiliary
    /// model runs on the RLS estimate of the moment, so early instruments come from a model
    /// that has not yet seen the later maneuvers; it is the recursive estimate reported (its
    /// trajectory, its end and its distance from the batch IV). Offline a second pass replays
    /// the data with the instruments of the first pass's final RLS model (Ljung & Söderström
    /// 1983 §7: off-line use of recursive algorithms, several passes); its end is reported as
    /// an extra beside the causal one. It is no check of the recursion: with λ = 1 the first
    /// pass's final RLS estimate is the batch LS, whose simulation the batch IV takes as its
    /// instruments, so the second pass ends at the batch IV by construction.
    pub passes: usize,
}

impl RecursiveOptions {
    /// Refuses options the estimator cannot run with.
    pub fn check(&self) -> Result<(), RecursiveError> {
        if !(self.lambda > 0.0 && self.lambda <= 1.0) {
            return Err(RecursiveError::Lambda(self.lambda));
        }
        if !(self.prior_scale.is_finite() && self.prior_scale > 0.0) {
            return Err(RecursiveError::Prior(0));
        }
        if !(1..=2).contains(&self.passes) {
            return Err(RecursiveError::Passes(self.passes));
        }
        Ok(())
    }
}

impl Default for RecursiveOptions {
    fn default() -> Self {
        RecursiveOptions {
            method: Method::Iv,
            lambda: 1.0,
            forgetting: Forgetting::Regularised,
            prior_scale: 1e8,
            warmup_rows_per_param: 10,
            passes: 2,
        }
    }
}

/// One row of a parameter trajectory.
#[derive(Debug, Clone, PartialEq)]
pub struct TrajectoryRow {
    /// Time of the row's target sample, s from the dataset's start.
    pub t_s: f64,
    /// The maneuver (segment index) it comes from.
    pub segment: usize,
    pub theta: Vec<f64>,
    pub sigma: Vec<f64>,
    pub trace_p: f64,
}

/// A parameter of a trajectory, with its batch estimate and the recursive one's end.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrajectoryParam {
    pub name: String,
    pub unit: String,
    pub batch: Option<f64>,
    pub batch_std_err: Option<f64>,
    #[serde(rename = "final")]
    pub last: f64,
    pub final_std_err: f64,
    /// |final − batch|/σ_batch.
    pub off_by_batch_sigmas: Option<f64>,
    /// With two passes (RIV): where the second pass, the first's final model as the
    /// instruments' (the batch IV's own), ended, and |that − batch|/σ_batch. An extra, not
    /// the recursive figure: it ends at the batch IV by construction
    /// ([`RecursiveOptions::passes`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub second_pass: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub second_pass_off_by_batch_sigmas: Option<f64>,
}

/// A model's recursive estimate over its data, row by row.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Trajectory {
    pub model: String,
    pub family: String,
    pub method: Method,
    /// The batch estimator it is compared with.
    pub batch_estimator: Estimator,
    pub params: Vec<TrajectoryParam>,
    /// Rows used (of those the batch estimator fitted).
    pub samples: usize,
    /// tr P and the excitation measure at the end.
    pub final_trace_p: f64,
    pub final_information_min_eigenvalue: f64,
    #[serde(skip)]
    pub rows: Vec<TrajectoryRow>,
}

/// The RLS and RIV estimators of one model, updated together: the RLS estimate drives the
/// auxiliary model whose simulated state forms the RIV's instruments (the batch IV's choice,
/// the LS model's noise-free simulation, made causal).
struct Pair {
    rls: RecursiveEstimator,
    riv: RecursiveEstimator,
    warmup: usize,
}

impl Pair {
    fn update(&mut self, phi: &[f64], zeta: &[f64], y: f64) {
        self.rls.update(phi, y);
        if self.riv.updates() < self.warmup {
            self.riv.update(phi, y);
        } else {
            self.riv.update_iv(phi, zeta, y);
        }
    }
}

/// The prior P0 = scale·diag(1/mean(φ_j²)) over the rows of the pieces (1/scale where a
/// regressor is zero throughout).
fn prior(st: &dyn Structure, pieces: &[Piece], scale: f64) -> Vec<f64> {
    let np = st.params().len();
    let (mut sum, mut n) = (vec![0.0; np], 0usize);
    for p in pieces {
        let (rows, _) = st.rows(p, None);
        for r in rows {
            for (s, v) in sum.iter_mut().zip(&r) {
                *s += v * v;
            }
            n += 1;
        }
    }
    sum.iter()
        .map(|s| {
            let ms = s / n.max(1) as f64;
            if ms.is_finite() && ms > 0.0 {
                scale / ms
            } else {
                scale
            }
        })
        .collect()
}

/// Runs the recursive estimators over a structure's regression rows, piece after piece (the
/// estimate carries over from one maneuver to the next; the auxiliary model restarts from each
/// piece's measured initial state), in `opts.passes` passes (RIV: see
/// [`RecursiveOptions::passes`]). `t0_s` gives the time of a piece's first sample. Returns the
/// first, causal pass's rows and estimator, and the second pass's estimator when there were
/// two.
pub fn run_structure(
    st: &dyn Structure,
    pieces: &[Piece],
    t0_s: &dyn Fn(&Piece) -> f64,
    opts: &RecursiveOptions,
) -> Result<
    (
        Vec<TrajectoryRow>,
        RecursiveEstimator,
        Option<RecursiveEstimator>,
    ),
    RecursiveError,
> {
    let (rows, first) = one_pass(st, pieces, t0_s, opts, None)?;
    let pick = |p: Pair| match opts.method {
        Method::Rls => p.rls,
        Method::Iv => p.riv,
    };
    if opts.method == Method::Rls || opts.passes < 2 {
        return Ok((rows, pick(first), None));
    }
    let aux = first.rls.theta().to_vec();
    let (_, second) = one_pass(st, pieces, t0_s, opts, Some(&aux))?;
    Ok((rows, pick(first), Some(pick(second))))
}

/// One pass of the RLS and RIV over the rows; the auxiliary model runs on `aux`, or on the
/// RLS estimate of the moment.
fn one_pass(
    st: &dyn Structure,
    pieces: &[Piece],
    t0_s: &dyn Fn(&Piece) -> f64,
    opts: &RecursiveOptions,
    aux_theta: Option<&[f64]>,
) -> Result<(Vec<TrajectoryRow>, Pair), RecursiveError> {
    let np = st.params().len();
    let p0 = prior(st, pieces, opts.prior_scale);
    let theta0 = vec![0.0; np];
    let new = || RecursiveEstimator::new(&theta0, &p0, opts.lambda, opts.forgetting);
    let mut pair = Pair {
        rls: new()?,
        riv: new()?,
        warmup: opts.warmup_rows_per_param * np,
    };
    let mut rows = Vec::new();
    for p in pieces {
        let t0 = t0_s(p);
        st.walk_instrumented(p, &mut |t, phi, zeta, y, aux| {
            pair.update(phi, zeta, y);
            aux.copy_from_slice(aux_theta.unwrap_or(pair.rls.theta()));
            let e = match opts.method {
                Method::Rls => &pair.rls,
                Method::Iv => &pair.riv,
            };
            rows.push(TrajectoryRow {
                t_s: t0 + t,
                segment: p.segment,
                theta: e.theta().to_vec(),
                sigma: e.sigma(),
                trace_p: e.trace_p(),
            });
        });
    }
    if rows.is_empty() {
        return Err(RecursiveError::NoRows);
    }
    Ok((rows, pair))
}

/// The recursive estimate of every model `estimate` fitted, over the same rows (in parallel
/// over the models). Models that could not be estimated are left out.
pub fn recursive_estimates(
    ds: &Dataset,
    models: &Models,
    opts: &RecursiveOptions,
) -> Result<Vec<Trajectory>, RecursiveError> {
    use rayon::prelude::*;
    opts.check()?;
    Ok(models
        .models
        .par_iter()
        .filter(|me| me.error.is_none())
        .filter_map(|me| {
            let fitted = me.fitted.as_ref()?;
            let st = fitted.structure.as_ref();
            let (rows, last, second) =
                run_structure(st, &fitted.pieces, &|p| ds.t(p.start), opts).ok()?;
            let batch = me.result(opts.method.batch());
            let sigma = last.sigma();
            let params = st
                .params()
                .iter()
                .enumerate()
                .map(|(j, s)| {
                    let b = batch.and_then(|r| r.params.get(j));
                    let (bv, bs) = (b.map(|p| p.value), b.map(|p| p.std_err));
                    TrajectoryParam {
                        name: s.name.into(),
                        unit: s.unit.into(),
                        batch: bv,
                        batch_std_err: bs,
                        last: last.theta()[j],
                        final_std_err: sigma[j],
                        off_by_batch_sigmas: bv
                            .zip(bs)
                            .map(|(v, s)| (last.theta()[j] - v).abs() / s),
                        second_pass: second.as_ref().map(|f| f.theta()[j]),
                        second_pass_off_by_batch_sigmas: second
                            .as_ref()
                            .and_then(|f| bv.zip(bs).map(|(v, s)| (f.theta()[j] - v).abs() / s)),
                    }
                })
                .collect();
            Some(Trajectory {
                model: me.model.clone(),
                family: me.family.clone(),
                method: opts.method,
                batch_estimator: opts.method.batch(),
                params,
                samples: rows.len(),
                final_trace_p: last.trace_p(),
                final_information_min_eigenvalue: last.information_min_eigenvalue(),
                rows,
            })
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    use crate::ident::regression::least_squares;

    fn random_regression(n: usize, theta: &[f64], seed: u64) -> (Vec<Vec<f64>>, Vec<f64>) {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(seed);
        let g = Normal::new(0.0, 1.0).unwrap();
        // Regressors of very different scales, as |n|n and u are.
        let scales = [1.0, 50.0, 1e-3, 1e4];
        let phi: Vec<Vec<f64>> = (0..n)
            .map(|_| {
                (0..theta.len())
                    .map(|j| scales[j % 4] * g.sample(&mut rng))
                    .collect()
            })
            .collect();
        let y = phi
            .iter()
            .map(|r| dot(r, theta) + 0.1 * g.sample(&mut rng))
            .collect();
        (phi, y)
    }

    fn vague(phi: &[Vec<f64>]) -> Vec<f64> {
        (0..phi[0].len())
            .map(|j| 1e6 / (phi.iter().map(|r| r[j] * r[j]).sum::<f64>() / phi.len() as f64))
            .collect()
    }

    #[test]
    fn rls_without_forgetting_ends_at_the_batch_least_squares() {
        // An independent computation: the batch LS by QR (regression.rs). With λ = 1 and a
        // prior worth 1e-6 of one sample, RLS minimises the same cost up to that prior: the two
        // agree to 1e-6 of a standard error, and so do their standard errors (to 0.1 %).
        let truth = [0.5, -0.02, 300.0, 1e-4];
        let (phi, y) = random_regression(3000, &truth, 7);
        let mut e =
            RecursiveEstimator::new(&[0.0; 4], &vague(&phi), 1.0, Forgetting::Exponential).unwrap();
        for (r, v) in phi.iter().zip(&y) {
            assert!(e.update(r, *v));
        }
        let m = DMatrix::from_fn(phi.len(), 4, |i, j| phi[i][j]);
        let ls = least_squares(&m, &DVector::from_vec(y), &["a", "b", "c", "d"]).unwrap();
        let sigma = e.sigma();
        for j in 0..4 {
            let off = (e.theta()[j] - ls.theta[j]).abs() / ls.std_err[j];
            assert!(
                off < 1e-6,
                "θ{j}: RLS {} LS {} ({off} σ)",
                e.theta()[j],
                ls.theta[j]
            );
            assert!(
                (sigma[j] / ls.std_err[j] - 1.0).abs() < 1e-3,
                "σ{j}: RLS {} LS {}",
                sigma[j],
                ls.std_err[j]
            );
        }
        assert!((e.residual_variance() / ls.sigma2 - 1.0).abs() < 1e-6);
    }

    #[test]
    fn riv_with_the_regressors_as_instruments_is_rls() {
        let (phi, y) = random_regression(500, &[1.0, 2.0, 3.0], 3);
        let p0 = vague(&phi);
        let mut a = RecursiveEstimator::new(&[0.0; 3], &p0, 0.99, Forgetting::Regularised).unwrap();
        let mut b = a.clone();
        for (r, v) in phi.iter().zip(&y) {
            a.update(r, *v);
            b.update_iv(r, r, *v);
        }
        for j in 0..3 {
            assert!((a.theta()[j] - b.theta()[j]).abs() < 1e-9 * a.theta()[j].abs().max(1.0));
        }
    }

    #[test]
    fn forgetting_tracks_a_parameter_jump_and_no_forgetting_does_not() {
        // y = θφ + e with θ jumping from 1 to 2 halfway. With λ = 0.98 (memory ≈ 50 samples)
        // the estimate is within 0.05 of the new value 500 samples after the jump; without
        // forgetting it sits near the average of the two, 1.5.
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
        let g = Normal::new(0.0, 1.0).unwrap();
        let mut forget =
            RecursiveEstimator::new(&[0.0], &[1e3], 0.98, Forgetting::Exponential).unwrap();
        let mut regularised =
            RecursiveEstimator::new(&[0.0], &[1e3], 0.98, Forgetting::Regularised).unwrap();
        let mut keep =
            RecursiveEstimator::new(&[0.0], &[1e3], 1.0, Forgetting::Exponential).unwrap();
        for k in 0..2000 {
            let th = if k < 1000 { 1.0 } else { 2.0 };
            let phi = [g.sample(&mut rng)];
            let y = th * phi[0] + 0.05 * g.sample(&mut rng);
            forget.update(&phi, y);
            regularised.update(&phi, y);
            keep.update(&phi, y);
        }
        assert!(
            (forget.theta()[0] - 2.0).abs() < 0.05,
            "{}",
            forget.theta()[0]
        );
        assert!(
            (regularised.theta()[0] - 2.0).abs() < 0.05,
            "{}",
            regularised.theta()[0]
        );
        assert!((keep.theta()[0] - 1.5).abs() < 0.1, "{}", keep.theta()[0]);
    }

    #[test]
    fn regularised_forgetting_keeps_p_bounded_when_the_excitation_stops() {
        // 500 well-excited samples, then 5000 with a constant regressor (excited in one
        // direction only, as a vehicle holding a steady speed) and 5000 with none. Exponential
        // forgetting (λ = 0.99) winds P up by λ^{-5000} ≈ 1e21 in the unexcited directions;
        // the regularised one keeps tr P at most tr P0. Its estimate is held by the data where
        // they excite (θ0 = 0.7 through the constant phase, to the prior's weight 1e-3 of the
        // data's) and returns to the prior's θ0 = (0, 0) where they do not, as (1 − λ)^t
        // (θ1 through the constant phase, both once the data stop), instead of wandering.
        let truth = [0.7, -1.3];
        let (phi, y) = random_regression(500, &truth, 5);
        let p0 = [10.0, 10.0];
        let mut exp =
            RecursiveEstimator::new(&[0.0; 2], &p0, 0.99, Forgetting::Exponential).unwrap();
        let mut reg =
            RecursiveEstimator::new(&[0.0; 2], &p0, 0.99, Forgetting::Regularised).unwrap();
        let bound: f64 = p0.iter().sum();
        let mut worst = 0.0f64;
        let feed = |exp: &mut RecursiveEstimator,
                    reg: &mut RecursiveEstimator,
                    worst: &mut f64,
                    phi: &[f64],
                    y: f64| {
            exp.update(phi, y);
            reg.update(phi, y);
            *worst = worst.max(reg.trace_p());
        };
        for (r, v) in phi.iter().zip(&y) {
            feed(&mut exp, &mut reg, &mut worst, r, *v);
        }
        let constant = [1.0, 0.0];
        for _ in 0..5000 {
            feed(
                &mut exp,
                &mut reg,
                &mut worst,
                &constant,
                dot(&constant, &truth),
            );
        }
        let held = reg.theta().to_vec();
        for _ in 0..5000 {
            feed(&mut exp, &mut reg, &mut worst, &[0.0, 0.0], 0.0);
        }
        assert!(
            worst <= bound * (1.0 + 1e-9),
            "regularised tr P reached {worst}"
        );
        assert!(
            exp.trace_p() > 1e15 * bound,
            "exponential tr P only {}",
            exp.trace_p()
        );
        assert!((held[0] - truth[0]).abs() < 2e-3, "{held:?}");
        assert!(held[1].abs() < 1e-9, "{held:?}");
        assert!(
            reg.theta().iter().all(|v| v.abs() < 1e-9),
            "{:?}",
            reg.theta()
        );
        // The excitation measure says so: the information has decayed away.
        assert!(reg.information_min_eigenvalue() < 1e-3);
    }

    #[test]
    fn bad_samples_and_options_are_refused_not_panicked_on() {
        assert_eq!(
            RecursiveEstimator::new(&[0.0], &[1.0], 0.0, Forgetting::Exponential).unwrap_err(),
            RecursiveError::Lambda(0.0)
        );
        assert!(RecursiveEstimator::new(&[0.0], &[-1.0], 1.0, Forgetting::Exponential).is_err());
        assert!(RecursiveEstimator::new(&[0.0; 2], &[1.0], 1.0, Forgetting::Exponential).is_err());
        let mut e =
            RecursiveEstimator::new(&[0.0; 2], &[1.0; 2], 1.0, Forgetting::Exponential).unwrap();
        assert!(!e.update(&[f64::NAN, 1.0], 1.0));
        assert!(!e.update(&[1.0], 1.0));
        assert!(!e.update_iv(&[1.0, 1.0], &[1.0, f64::INFINITY], 1.0));
        assert_eq!(e.updates(), 0);
        assert_eq!(e.theta(), &[0.0, 0.0]);
        assert!(e.sigma().iter().all(|s| s.is_nan()));
    }
}
