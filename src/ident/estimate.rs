//! Estimation with cross-validation (METHOD.md §4): every model structure by LS and by IV, its
//! Fit on the estimation data and on held-out data, standard errors and condition numbers.

use std::collections::BTreeMap;

use nalgebra::{DMatrix, DVector};

use super::dataset::{Dataset, Signal};
use super::filter::zero_phase_lowpass;
use super::linear;
use super::models::{
    Estimator, EstimatorResult, FitScores, ModelEstimate, Models, Param, Trace,
    MODELS_FORMAT_VERSION,
};
use super::regression::{
    fit_percent, instrumental_variables, least_squares, Estimate, RegressionError,
};
use super::segment::{Segment, Segments};
use super::structures::{self, Arx, Heave, Piece, Structure, Surge};
use super::truth::Truth;
use crate::sim::ManeuverKind;

#[derive(Debug, Clone, Copy)]
pub struct EstimateOptions {
    /// Cut-off of the zero-phase low-pass applied before differentiating, Hz.
    pub cutoff_hz: f64,
    /// Pieces shorter than this are not used, s.
    pub min_piece_s: f64,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        EstimateOptions {
            cutoff_hz: 1.0,
            min_piece_s: 10.0,
        }
    }
}

/// Pieces of the given segments where every needed signal is finite (sub-ranges [a, b)).
fn pieces(
    ds: &Dataset,
    segs: &[&Segment],
    signals: &[Signal],
    opts: &EstimateOptions,
    split: Option<bool>,
) -> Vec<Piece> {
    let min_len = (opts.min_piece_s * ds.rate_hz) as usize;
    let mut out = Vec::new();
    for s in segs {
        let (a, b) = (ds.index(s.start_s), ds.index(s.end_s) + 1);
        let ok = |k: usize| {
            signals
                .iter()
                .all(|sig| ds.get(*sig).is_some_and(|v| v[k].is_finite()))
        };
        let mut k = a;
        while k < b {
            while k < b && !ok(k) {
                k += 1;
            }
            let start = k;
            while k < b && ok(k) {
                k += 1;
            }
            let (mut pa, mut pb) = (start, k);
            if let Some(second) = split {
                let mid = (pa + pb) / 2;
                if second {
                    pa = mid;
                } else {
                    pb = mid;
                }
            }
            if pb - pa < min_len {
                continue;
            }
            let mut raw = BTreeMap::new();
            let mut filt = BTreeMap::new();
            for sig in signals {
                let v = ds.get(*sig).map(|v| v[pa..pb].to_vec()).unwrap_or_default();
                filt.insert(*sig, zero_phase_lowpass(&v, ds.rate_hz, opts.cutoff_hz));
                raw.insert(*sig, v);
            }
            out.push(Piece {
                segment: s.index,
                start: pa,
                h: ds.h(),
                raw,
                filt,
            });
        }
    }
    out
}

fn stack(rows: Vec<(Vec<Vec<f64>>, Vec<f64>)>) -> (DMatrix<f64>, DVector<f64>) {
    let n: usize = rows.iter().map(|r| r.1.len()).sum();
    let p = rows
        .iter()
        .find_map(|r| r.0.first().map(|x| x.len()))
        .unwrap_or(0);
    let mut phi = DMatrix::zeros(n, p);
    let mut y = DVector::zeros(n);
    let mut i = 0;
    for (rs, ys) in rows {
        for (r, yv) in rs.into_iter().zip(ys) {
            for (j, v) in r.into_iter().enumerate() {
                phi[(i, j)] = v;
            }
            y[i] = yv;
            i += 1;
        }
    }
    (phi, y)
}

/// RMS of each regressor column.
fn column_rms(phi: &DMatrix<f64>) -> Vec<f64> {
    let n = phi.nrows().max(1) as f64;
    (0..phi.ncols())
        .map(|j| phi.column(j).norm() / n.sqrt())
        .collect()
}

/// A training set whose regressor varies less than this fraction of its RMS over all the data
/// does not excite it: column scaling would hide that from the condition number.
const RELATIVE_EXCITATION: f64 = 0.05;

/// LS and IV estimates of a structure on some pieces; `reference` is the regressors' RMS over
/// all the data, against which a training subset's excitation is judged.
fn fit_pieces(
    st: &dyn Structure,
    ps: &[Piece],
    reference: Option<&[f64]>,
) -> Result<(Estimate, Option<Estimate>), RegressionError> {
    let names: Vec<&str> = st.params().iter().map(|p| p.name).collect();
    let (phi, y) = stack(ps.iter().map(|p| st.rows(p, None)).collect());
    if let Some(reference) = reference {
        for (j, (rms, r)) in column_rms(&phi).iter().zip(reference).enumerate() {
            if *rms < RELATIVE_EXCITATION * r {
                return Err(RegressionError::DeadRegressor(format!(
                    "{} (at {:.1} % of its level over all maneuvers)",
                    names.get(j).copied().unwrap_or("?"),
                    100.0 * rms / r
                )));
            }
        }
    }
    let ls = least_squares(&phi, &y, &names)?;
    // Instruments: the regressors with the measured state replaced by the LS model's noise-free
    // simulated state, driven by the measured inputs (Ljung 1999 §7.6).
    let sims: Vec<Vec<f64>> = ps
        .iter()
        .map(|p| st.instrument_state(&ls.theta, p))
        .collect();
    if sims.iter().any(|s| s.iter().any(|v| !v.is_finite())) {
        return Ok((ls, None));
    }
    let (z, _) = stack(
        ps.iter()
            .zip(&sims)
            .map(|(p, s)| st.rows(p, Some(s)))
            .collect(),
    );
    let iv = instrumental_variables(&phi, &z, &y, &names).ok();
    Ok((ls, iv))
}

/// Fit of the simulated output over several pieces (concatenated).
fn fit_on(st: &dyn Structure, theta: &[f64], ps: &[Piece]) -> Option<f64> {
    let mut y = Vec::new();
    let mut yhat = Vec::new();
    for p in ps {
        let sim = st.simulate(theta, p);
        let meas = st.measured(p);
        let n = sim.len().min(meas.len());
        y.extend_from_slice(&meas[..n]);
        yhat.extend_from_slice(&sim[..n]);
    }
    fit_percent(&y, &yhat)
}

fn mean_std(v: &[f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
    (Some(m), Some(s))
}

fn params_of(st: &dyn Structure, e: &Estimate) -> Vec<Param> {
    st.params()
        .iter()
        .zip(e.theta.iter().zip(&e.std_err))
        .map(|(s, (v, se))| Param {
            name: s.name.into(),
            unit: s.unit.into(),
            meaning: s.meaning.into(),
            value: *v,
            std_err: *se,
            truth: None,
        })
        .collect()
}

/// The least excitation a maneuver must have to be used: σ of its excited input.
fn weak_excitation(s: &Segment) -> Option<String> {
    let (what, min, unit) = match s.kind {
        ManeuverKind::Speed => ("the propeller speed", 30.0, "RPM"),
        ManeuverKind::Differential => ("the differential propeller speed", 30.0, "RPM"),
        ManeuverKind::Pitch => ("the elevator", 1.0, "°"),
        ManeuverKind::Yaw => ("the rudder", 1.0, "°"),
        ManeuverKind::Hold => return None,
    };
    (!(s.excitation_level >= min)).then(|| {
        format!(
            "{} maneuver {} ({:.0}–{:.0} s): {what} barely varies (σ = {:.1} {unit}, at least {min} {unit} needed); \
             re-run it with a larger RTS amplitude",
            s.kind.as_str(),
            s.index,
            s.start_s,
            s.end_s,
            s.excitation_level,
        )
    })
}

/// Estimates one structure on its segments, with cross-validation.
fn estimate_structure(
    ds: &Dataset,
    st: &dyn Structure,
    segs: &[&Segment],
    opts: &EstimateOptions,
) -> ModelEstimate {
    let mut weak = Vec::new();
    let segs: Vec<&Segment> = segs
        .iter()
        .copied()
        .filter(|s| match weak_excitation(s) {
            Some(why) => {
                weak.push(why);
                false
            }
            None => true,
        })
        .collect();
    let segs = &segs[..];
    let mut me = ModelEstimate {
        model: st.name().into(),
        family: st.family().into(),
        equation: st.equation().into(),
        output: st.output().name().into(),
        segments: segs.iter().map(|s| s.index).collect(),
        operating_speed_m_s: {
            let v: Vec<f64> = segs
                .iter()
                .map(|s| s.operating_speed_m_s)
                .filter(|v| v.is_finite())
                .collect();
            mean_std(&v).0
        },
        results: vec![],
        chosen: None,
        error: None,
        notes: vec![],
        traces: vec![],
    };
    let signals = st.signals();
    me.notes
        .extend(weak.iter().map(|w| format!("left out: {w}")));
    if segs.is_empty() {
        me.error = Some(match weak.first() {
            Some(w) => w.clone(),
            None => "no maneuver in the log excites it; record the maneuvers of the autotune plan"
                .into(),
        });
        return me;
    }
    if let Some(missing) = signals.iter().find(|s| ds.get(**s).is_none()) {
        me.error = Some(format!("the log has no `{}` signal", missing.name()));
        return me;
    }
    let all = pieces(ds, segs, &signals, opts, None);
    if all.is_empty() {
        me.error = Some(format!(
            "no stretch of at least {:.0} s with every signal it needs ({}) in its maneuvers",
            opts.min_piece_s,
            signals
                .iter()
                .map(|s| s.name())
                .collect::<Vec<_>>()
                .join(", ")
        ));
        return me;
    }
    let reference = column_rms(&stack(all.iter().map(|p| st.rows(p, None)).collect()).0);
    let (ls, iv) = match fit_pieces(st, &all, None) {
        Ok(r) => r,
        Err(e) => {
            me.error = Some(e.to_string());
            return me;
        }
    };
    // Cross-validation folds: k-fold over maneuvers where there are several and every
    // training set is well-posed; otherwise the halves of each maneuver.
    let mut folds: Vec<(Vec<Piece>, Vec<Piece>)> = Vec::new();
    let mut scheme = String::new();
    if segs.len() >= 2 {
        let mut ok = true;
        for s in segs {
            let train: Vec<&Segment> = segs
                .iter()
                .filter(|o| o.index != s.index)
                .copied()
                .collect();
            let tp = pieces(ds, &train, &signals, opts, None);
            let vp = pieces(ds, &[s], &signals, opts, None);
            if vp.is_empty() || fit_pieces(st, &tp, Some(&reference)).is_err() {
                ok = false;
                break;
            }
            folds.push((tp, vp));
        }
        if ok {
            scheme = format!("k-fold over {} maneuvers", segs.len());
        } else {
            folds.clear();
        }
    }
    if folds.is_empty() {
        let a = pieces(ds, segs, &signals, opts, Some(false));
        let b = pieces(ds, segs, &signals, opts, Some(true));
        if !a.is_empty() && !b.is_empty() {
            folds.push((a.clone(), b.clone()));
            folds.push((b, a));
            scheme = "halves of each maneuver (2-fold)".into();
        } else {
            scheme = "none (too little data to hold any out)".into();
        }
    }
    let mut fold_fits: BTreeMap<&str, Vec<f64>> = BTreeMap::new();
    // Held-out simulations, kept for the report: (estimator, piece, simulated).
    let mut heldout_sims: Vec<(Estimator, &Piece, Vec<f64>)> = Vec::new();
    for (train, val) in &folds {
        if let Ok((l, i)) = fit_pieces(st, train, Some(&reference)) {
            if let Some(f) = fit_on(st, &l.theta, val) {
                fold_fits.entry("LS").or_default().push(f);
            }
            if let Some(i) = &i {
                if let Some(f) = fit_on(st, &i.theta, val) {
                    fold_fits.entry("IV").or_default().push(f);
                }
            }
            for p in val {
                heldout_sims.push((Estimator::LS, p, st.simulate(&l.theta, p)));
                if let Some(i) = &i {
                    heldout_sims.push((Estimator::IV, p, st.simulate(&i.theta, p)));
                }
            }
        }
    }
    for (est, e) in [(Estimator::LS, Some(&ls)), (Estimator::IV, iv.as_ref())] {
        let Some(e) = e else { continue };
        let folds = fold_fits.get(est.as_str()).cloned().unwrap_or_default();
        let (m, s) = mean_std(&folds);
        me.results.push(EstimatorResult {
            estimator: est,
            params: params_of(st, e),
            derived: st.derived(&e.theta, &e.cov, st.period(ds.h())),
            condition: e.condition,
            sigma2: e.sigma2,
            samples: e.n,
            fit: FitScores {
                estimation: fit_on(st, &e.theta, &all),
                heldout_mean: m,
                heldout_std: s,
                heldout_folds: folds,
                scheme: scheme.clone(),
            },
        });
    }
    if iv.is_none() {
        me.notes.push(
            "IV not available (instruments singular or the LS model's simulation diverged)".into(),
        );
    }
    me.chosen = choose(&me.results);
    // Traces for the report: the chosen model on all its data, and the fold models on the data
    // each did not see.
    if let Some(r) = me.chosen_result() {
        let theta: Vec<f64> = r.params.iter().map(|p| p.value).collect();
        let chosen = r.estimator;
        let trace = |p: &Piece, simulated: Vec<f64>, heldout: bool| Trace {
            segment: p.segment,
            t0_s: ds.t(p.start),
            dt_s: st.period(ds.h()),
            measured: st.measured(p),
            simulated,
            heldout,
        };
        for p in &all {
            me.traces.push(trace(p, st.simulate(&theta, p), false));
        }
        for (e, p, sim) in heldout_sims {
            if e == chosen {
                me.traces.push(trace(p, sim, true));
            }
        }
    }
    me
}

/// IV is the default where it exists and does not score clearly worse on held-out data
/// (2 points of Fit); otherwise LS.
fn choose(results: &[EstimatorResult]) -> Option<Estimator> {
    let score = |e: Estimator| {
        results.iter().find(|r| r.estimator == e).map(|r| {
            r.fit
                .heldout_mean
                .or(r.fit.estimation)
                .unwrap_or(f64::NEG_INFINITY)
        })
    };
    match (score(Estimator::LS), score(Estimator::IV)) {
        (Some(l), Some(i)) => Some(if i >= l - 2.0 {
            Estimator::IV
        } else {
            Estimator::LS
        }),
        (Some(_), None) => Some(Estimator::LS),
        (None, Some(_)) => Some(Estimator::IV),
        (None, None) => None,
    }
}

/// Estimated maximum rate of an actuator's feedback (units/s): a pile-up of the observed rates
/// near their maximum means a rate limit.
fn rate_limit(ds: &Dataset, s: Signal, segs: &[&Segment]) -> Option<f64> {
    let v = ds.get(s)?;
    let mut rates = Vec::new();
    for seg in segs {
        let (a, b) = (ds.index(seg.start_s), ds.index(seg.end_s));
        for k in a + 1..=b {
            let r = ((v[k] - v[k - 1]) / ds.h()).abs();
            if r.is_finite() {
                rates.push(r);
            }
        }
    }
    if rates.len() < 50 {
        return None;
    }
    rates.sort_by(|a, b| a.total_cmp(b));
    let max = rates[(rates.len() as f64 * 0.999) as usize - 1];
    let moving: Vec<f64> = rates.iter().copied().filter(|r| *r > 0.1 * max).collect();
    // A rate limit shows as a pile-up of rates just below the maximum; its level is the
    // median of that pile (sensor noise spreads it both ways).
    let pile: Vec<f64> = moving.iter().copied().filter(|r| *r > 0.85 * max).collect();
    if moving.len() > 20 && pile.len() as f64 > 0.1 * moving.len() as f64 {
        Some(pile[pile.len() / 2])
    } else {
        None
    }
}

fn of_kinds<'a>(segs: &'a Segments, kinds: &[ManeuverKind]) -> Vec<&'a Segment> {
    segs.segments
        .iter()
        .filter(|s| kinds.contains(&s.kind))
        .collect()
}

fn set_truth(me: &mut ModelEstimate, values: &[(&str, f64)]) {
    for r in me.results.iter_mut() {
        for p in r.params.iter_mut().chain(r.derived.iter_mut()) {
            if let Some((_, v)) = values.iter().find(|(n, _)| *n == p.name) {
                p.truth = Some(*v);
            }
        }
    }
}

/// Adds to a linear loop model the same model read off the chosen nonlinear estimate at the
/// loop's operating speed, as an extra result beside its ARX estimates.
fn add_linearised(
    lin: &mut ModelEstimate,
    nl: &ModelEstimate,
    read_off: impl Fn(&[f64], f64) -> Option<Vec<Param>>,
) {
    let (Some(r), Some(u0)) = (nl.chosen_result(), lin.operating_speed_m_s) else {
        return;
    };
    let th: Vec<f64> = r.params.iter().map(|p| p.value).collect();
    if let Some(derived) = read_off(&th, u0) {
        lin.results.push(EstimatorResult {
            estimator: Estimator::Linearised,
            params: vec![],
            derived,
            condition: f64::NAN,
            sigma2: f64::NAN,
            samples: 0,
            fit: FitScores::default(),
        });
    }
}

fn p(name: &str, unit: &str, meaning: &str, value: f64) -> Param {
    Param {
        name: name.into(),
        unit: unit.into(),
        meaning: meaning.into(),
        value,
        std_err: f64::NAN,
        truth: None,
    }
}

/// The linear loop models are fitted at 20 Hz / 4 = 5 Hz on the low-passed signals.
const LINEAR_DECIMATION: usize = 4;

/// All models of METHOD.md §3 from a dataset and its segments.
pub fn estimate(ds: &Dataset, segs: &Segments, log_sha256: &str, opts: &EstimateOptions) -> Models {
    use ManeuverKind::*;
    let mut models = Vec::new();
    let mut warnings = Vec::new();
    let truth = ds.truth_parameters().and_then(Truth::from_toml);

    // Actuators (seed 2.32–2.33).
    let prop_segs = of_kinds(segs, &[Speed, Differential]);
    for (name, cmd, fb) in [
        ("propeller1", Signal::N1Cmd, Signal::N1),
        ("propeller2", Signal::N2Cmd, Signal::N2),
    ] {
        let st = Arx {
            name,
            family: "actuator",
            equation: "n[k+1] = -a1_z n[k] + b1_z n_ref[k]  (n' = (n_ref - n)/tau_n)",
            input: cmd,
            output: fb,
            na: 1,
            nb: 1,
            offset: false,
            continuous: "first_order",
            max_rate: None,
            decimate: 1,
        };
        let mut me = estimate_structure(ds, &st, &prop_segs, opts);
        if let Some(t) = &truth {
            set_truth(&mut me, &[("tau", t.propeller_tau()), ("K", 1.0)]);
        }
        if let (Some(c), Some(f)) = (ds.get(cmd), ds.get(fb)) {
            let maxc = c
                .iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            let maxf = f
                .iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            if maxc > 1.05 * maxf && maxf > 0.0 {
                me.notes.push(format!(
                    "saturation: commands reach {maxc:.0} RPM, the propeller only {maxf:.0} RPM"
                ));
            }
        }
        models.push(me);
    }
    for (name, cmd, fb, kind) in [
        ("rudder", Signal::RudderCmd, Signal::Rudder, Yaw),
        ("elevator", Signal::ElevatorCmd, Signal::Elevator, Pitch),
    ] {
        let fin_segs = of_kinds(segs, &[kind]);
        let limit = rate_limit(ds, fb, &fin_segs);
        let st = Arx {
            name,
            family: "actuator",
            equation: "d[k+1] = -a1_z d[k] - a2_z d[k-1] + b1_z d_ref[k] + b2_z d_ref[k-1]  (d'' = (-d' + k (d_ref - d))/tau)",
            input: cmd,
            output: fb,
            na: 2,
            nb: 2,
            offset: false,
            continuous: "servo",
            max_rate: limit.map(|l| 0.7 * l),
            decimate: 1,
        };
        let mut me = estimate_structure(ds, &st, &fin_segs, opts);
        if let Some(l) = limit {
            me.notes.push(format!(
                "rate limit found: {:.1} deg/s (rows touching rates above 70 % of it left out of the fit)",
                l.to_degrees()
            ));
            for r in me.results.iter_mut() {
                r.derived.push(p(
                    "rate_limit",
                    "rad/s",
                    "largest rate observed, where the rates pile up",
                    l,
                ));
            }
        }
        if let (Some(c), Some(f)) = (ds.get(cmd), ds.get(fb)) {
            let maxc = c
                .iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            let maxf = f
                .iter()
                .filter(|v| v.is_finite())
                .fold(0.0f64, |m, v| m.max(v.abs()));
            if maxc > 1.05 * maxf && maxf > 0.0 {
                me.notes.push(format!(
                    "position saturation: commands reach {:.1} deg, the fin only {:.1} deg",
                    maxc.to_degrees(),
                    maxf.to_degrees()
                ));
            }
        }
        if let Some(t) = &truth {
            let (tau, k) = t.servo();
            let mut v = vec![("tau", tau), ("k", k), ("dc_gain", 1.0)];
            if limit.is_some() {
                v.push((
                    "rate_limit",
                    t.vehicle.params.servo.rate_limit_deg_s.to_radians(),
                ));
            }
            set_truth(&mut me, &v);
        }
        models.push(me);
    }

    // Nonlinear decoupled models (METHOD.md §3.2).
    let speed = of_kinds(segs, &[Speed]);
    let pitch = of_kinds(segs, &[Pitch]);
    let yaw = of_kinds(segs, &[Yaw, Differential]);
    let surge = estimate_structure(ds, &Surge, &speed, opts);
    let pitch_nl = estimate_structure(ds, &structures::Pitch, &pitch, opts);
    let yaw_nl = estimate_structure(ds, &structures::Yaw, &yaw, opts);
    let heave = estimate_structure(ds, &Heave, &pitch, opts);

    // Linear loop models (METHOD.md §3.3): ARX, and read off the nonlinear models.
    let arx1 = |name, input, output, eq| Arx {
        name,
        family: "linear",
        equation: eq,
        input,
        output,
        na: 1,
        nb: 1,
        offset: true,
        continuous: "first_order",
        max_rate: None,
        decimate: LINEAR_DECIMATION,
    };
    let mut speed_lin = estimate_structure(
        ds,
        &arx1("speed_linear", Signal::N1Cmd, Signal::U, "u[k+1] = -a1_z u[k] + b1_z n_ref[k] + c_z at 5 Hz  (K_u/(1 + s T_u), per RPM of both propellers)"),
        &speed,
        opts,
    );
    let pitch_arx = Arx {
        name: "pitch_linear",
        family: "linear",
        equation: "theta[k+1] = -a1_z theta[k] - a2_z theta[k-1] + b1_z de[k] + b2_z de[k-1] + c_z at 5 Hz  (K/(1 + a1 s + a2 s^2))",
        input: Signal::Elevator,
        output: Signal::Theta,
        na: 2,
        nb: 2,
        offset: true,
        continuous: "pitch",
        max_rate: None,
        decimate: LINEAR_DECIMATION,
    };
    let mut pitch_lin = estimate_structure(ds, &pitch_arx, &pitch, opts);
    let mut heading_lin = estimate_structure(
        ds,
        &arx1(
            "heading_linear",
            Signal::Rudder,
            Signal::R,
            "r[k+1] = -a1_z r[k] + b1_z dr[k] + c_z at 5 Hz  (psi/dr = K/(s (1 + s T)))",
        ),
        &of_kinds(segs, &[Yaw]),
        opts,
    );
    add_linearised(&mut speed_lin, &surge, |th, u0| {
        let (k, t, n0) = linear::speed_from_surge(th, u0)?;
        Some(vec![
            p("tau", "s", "-1/(th1 + 2 th2 u0) of the surge model", t),
            p("K", "(m/s)/RPM", "2 th3 n0 T_u of the surge model", k),
            p("n0", "RPM", "steady propeller speed at u0", n0),
        ])
    });
    add_linearised(&mut pitch_lin, &pitch_nl, |th, u0| {
        let (k, a1, a2) = linear::pitch_from_nonlinear(th, u0)?;
        Some(vec![
            p("K", "rad/rad", "-th4 u0^2/th3 of the pitch model", k),
            p("a1", "s", "th1/th3 of the pitch model", a1),
            p("a2", "s^2", "-1/th3 of the pitch model", a2),
        ])
    });
    add_linearised(&mut heading_lin, &yaw_nl, |th, u0| {
        let (k, t) = linear::heading_from_yaw(th, u0)?;
        Some(vec![
            p("tau", "s", "-1/th1 of the yaw model", t),
            p("K", "(rad/s)/rad", "th3 u0^2 T of the yaw model", k),
        ])
    });
    if let Some(t) = &truth {
        if let Some((k, tau)) = speed_lin.operating_speed_m_s.and_then(|u0| t.speed(u0)) {
            set_truth(&mut speed_lin, &[("K", k), ("tau", tau)]);
        }
        if let Some((k, a1, a2)) = pitch_lin.operating_speed_m_s.and_then(|u0| t.pitch(u0)) {
            set_truth(&mut pitch_lin, &[("K", k), ("a1", a1), ("a2", a2)]);
        }
        if let Some((k, tau)) = heading_lin.operating_speed_m_s.and_then(|u0| t.heading(u0)) {
            set_truth(&mut heading_lin, &[("K", k), ("tau", tau)]);
        }
    }
    models.extend([
        surge,
        pitch_nl,
        yaw_nl,
        heave,
        speed_lin,
        pitch_lin,
        heading_lin,
    ]);
    for m in &models {
        if let Some(e) = &m.error {
            warnings.push(format!("{}: {e}", m.model));
        }
    }
    warnings.extend(ds.warnings.iter().cloned());
    Models {
        format: "lolo-id models".into(),
        version: MODELS_FORMAT_VERSION,
        tool_version: env!("CARGO_PKG_VERSION").into(),
        source: ds.source.clone(),
        log_sha256: log_sha256.into(),
        rate_hz: ds.rate_hz,
        models,
        warnings,
        truth_parameters: ds.truth_parameters().map(|s| s.to_string()),
    }
}
