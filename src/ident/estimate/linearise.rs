//! The linear loop models (docs/method.md §3.3): speed, pitch and heading as ARX estimates at 5 Hz,
//! and the same models read off the linearised nonlinear ones at the loop's operating speed,
//! scored on the same data.

use super::data::{mean_std, of_kinds, EstimateOptions, ModelData};
use super::fit::{estimate_structure, fit_model, fit_on, param, score, set_truth, Mode};
use super::selection::{actuator_verdict, simplest_near_best};
use crate::base::ManeuverKind;
use crate::ident::dataset::{Dataset, Signal};
use crate::ident::linear;
use crate::ident::models::{Candidate, Estimator, EstimatorResult, FitScores, ModelEstimate};
use crate::ident::param::{Named, Param};
use crate::ident::segment::{Segment, Segments};
use crate::ident::structures::{Arx, ContinuousForm, Piece, Structure};
use crate::ident::truth::Truth;

/// The linear loop models are fitted at 20 Hz / 4 = 5 Hz on the low-passed signals.
const LINEAR_DECIMATION: usize = 4;

/// The ARX structures of the linear loop models (docs/method.md §3.3), speed, pitch and heading, at
/// 5 Hz: the batch fit's and the adapter's (docs/method.md §6) one definition.
pub fn loop_structures() -> [Arx; 3] {
    let arx1 = |name, input, output, eq| Arx {
        name,
        family: "linear",
        equation: eq,
        input,
        output,
        na: 1,
        nb: 1,
        offset: true,
        continuous: ContinuousForm::FirstOrder,
        max_rate: None,
        decimate: LINEAR_DECIMATION,
        delay: 0,
        rate_limit: None,
    };
    let speed_arx = arx1("speed_linear", Signal::N1Cmd, Signal::U, "u[k+1] = -a1_z u[k] + b1_z n_ref[k] + c_z at 5 Hz  (K_u/(1 + s T_u), per RPM of both propellers)");
    let pitch_arx = Arx {
        name: "pitch_linear",
        family: "linear",
        equation: "theta[k+1] = -a1_z theta[k] - a2_z theta[k-1] + b1_z de[k] + b2_z de[k-1] + c_z at 5 Hz  (K/(1 + a1 s + a2 s^2))",
        input: Signal::Elevator,
        output: Signal::Theta,
        na: 2,
        nb: 2,
        offset: true,
        continuous: ContinuousForm::Pitch,
        max_rate: None,
        decimate: LINEAR_DECIMATION,
        delay: 0,
        rate_limit: None,
    };
    let heading_arx = arx1(
        "heading_linear",
        Signal::Rudder,
        Signal::R,
        "r[k+1] = -a1_z r[k] + b1_z dr[k] + c_z at 5 Hz  (psi/dr = K/(s (1 + s T)))",
    );
    [speed_arx, pitch_arx, heading_arx]
}

/// The linear loop models, speed, pitch and heading: each its ARX estimate and the same model
/// read off the chosen estimate of the nonlinear model beside it (surge, pitch, yaw), with the
/// simulator's truth where the log carries it.
pub(super) fn linear_models(
    ds: &Dataset,
    segs: &Segments,
    opts: &EstimateOptions,
    [surge, pitch, yaw]: [&ModelEstimate; 3],
    truth: Option<&Truth>,
) -> [ModelEstimate; 3] {
    use ManeuverKind::*;
    let [speed_arx, pitch_arx, heading_arx] = loop_structures();
    // The speed loop read off the surge model takes the propeller speed, not its command.
    let speed_score = Arx {
        name: "speed_linear",
        equation: "",
        input: Signal::N1,
        output: Signal::U,
        ..speed_arx.clone()
    };
    let speed_segs = of_kinds(segs, &[Speed]);
    let speed_lin = linear_model(
        ds,
        &speed_arx,
        &speed_score,
        &speed_segs,
        opts,
        surge,
        speed_read_off,
    );
    let pitch_segs = of_kinds(segs, &[Pitch]);
    let pitch_lin = linear_model(
        ds,
        &pitch_arx,
        &pitch_arx,
        &pitch_segs,
        opts,
        pitch,
        pitch_read_off,
    );
    let heading_lin = linear_model(
        ds,
        &heading_arx,
        &heading_arx,
        &of_kinds(segs, &[Yaw]),
        opts,
        yaw,
        heading_read_off,
    );
    let mut lin = [speed_lin, pitch_lin, heading_lin];
    if let Some(t) = truth {
        set_loop_truth(&mut lin, t);
    }
    lin
}

/// The simulator's loop models at each loop's operating speed, as the truth of speed, pitch and
/// heading.
fn set_loop_truth([speed, pitch, heading]: &mut [ModelEstimate; 3], t: &Truth) {
    if let Some((k, tau)) = speed.operating_speed_m_s.and_then(|u0| t.speed(u0)) {
        set_truth(speed, &[("K", k), ("tau", tau)]);
    }
    if let Some((k, a1, a2)) = pitch.operating_speed_m_s.and_then(|u0| t.pitch(u0)) {
        set_truth(pitch, &[("K", k), ("a1", a1), ("a2", a2)]);
    }
    if let Some((k, tau)) = heading.operating_speed_m_s.and_then(|u0| t.heading(u0)) {
        set_truth(heading, &[("K", k), ("tau", tau)]);
    }
}

/// A loop model's continuous parameters read off a nonlinear model's parameters at the
/// operating speed u0 (m/s); None where the model has no stable linearisation there.
type ReadOff = fn(&Named, f64) -> Option<Vec<Param>>;

/// The speed loop from the surge model (`linear::speed_from_surge`).
fn speed_read_off(th: &Named, u0: f64) -> Option<Vec<Param>> {
    let (k, t, n0) = linear::speed_from_surge(th, u0)?;
    Some(vec![
        param("tau", "s", "-1/(th1 + 2 th2 u0) of the surge model", t),
        param("K", "(m/s)/RPM", "2 th3 n0 T_u of the surge model", k),
        param("n0", "RPM", "steady propeller speed at u0", n0),
    ])
}

/// The pitch loop from the pitch model (`linear::pitch_from_nonlinear`).
fn pitch_read_off(th: &Named, u0: f64) -> Option<Vec<Param>> {
    let (k, a1, a2) = linear::pitch_from_nonlinear(th, u0)?;
    Some(vec![
        param("K", "rad/rad", "-th4 u0^2/th3 of the pitch model", k),
        param("a1", "s", "th1/th3 of the pitch model", a1),
        param("a2", "s^2", "-1/th3 of the pitch model", a2),
    ])
}

/// The heading loop from the yaw model (`linear::heading_from_yaw`).
fn heading_read_off(th: &Named, u0: f64) -> Option<Vec<Param>> {
    let (k, t) = linear::heading_from_yaw(th, u0)?;
    Some(vec![
        param("tau", "s", "-1/th1 of the yaw model", t),
        param("K", "(rad/s)/rad", "th3 u0^2 T of the yaw model", k),
    ])
}

/// The second-order candidate beside a first-order loop model (speed and heading; pitch is
/// second order already): the same ARX with two poles and a zero, read off as
/// K(1 + T3 s)/((1 + T1 s)(1 + T2 s)) — for heading Nomoto's second-order model of the yaw rate,
/// for speed the surge behind the propeller's lag.
pub fn second_order(first: &Arx) -> Option<Arx> {
    let equation = match first.name {
        "speed_linear" => "u[k+1] = -a1_z u[k] - a2_z u[k-1] + b1_z n_ref[k] + b2_z n_ref[k-1] + c_z at 5 Hz  (K_u (1 + s T3)/((1 + s T1)(1 + s T2)): surge and the propeller's lag)",
        "heading_linear" => "r[k+1] = -a1_z r[k] - a2_z r[k-1] + b1_z dr[k] + b2_z dr[k-1] + c_z at 5 Hz  (psi/dr = K (1 + s T3)/(s (1 + s T1)(1 + s T2)), Nomoto's second order)",
        _ => return None,
    };
    (first.na == 1).then(|| Arx {
        equation,
        na: 2,
        nb: 2,
        continuous: ContinuousForm::SecondOrder,
        ..first.clone()
    })
}

/// A linear loop model (docs/method.md §3.3): the ARX estimate of the order the data chooses,
/// and the same model read off the nonlinear one, scored on the same data by `score` (the
/// first-order ARX structure on the input the linearised model takes).
fn linear_model(
    ds: &Dataset,
    arx: &Arx,
    score: &Arx,
    segs: &[&Segment],
    opts: &EstimateOptions,
    nl: &ModelEstimate,
    read_off: ReadOff,
) -> ModelEstimate {
    let mut signals = arx.signals();
    for s in score.signals() {
        if !signals.contains(&s) {
            signals.push(s);
        }
    }
    let data = ModelData::new(ds, segs, &signals, opts).ok();
    let mut me = match &data {
        Some(d) => fit_order(ds, arx, d),
        None => estimate_structure(ds, arx, segs, opts),
    };
    add_linearised(&mut me, nl, score, data.as_ref(), read_off);
    me
}

/// The loop model's order from the data, as an actuator's is (docs/method.md §3.1): the
/// first-order ARX and its second-order candidate, each scored by held-out Fit; the simplest
/// within `PARSIMONY_POINTS` of the best is kept, re-estimated on all the data, and the
/// candidates with their Fits and verdicts are reported.
fn fit_order(ds: &Dataset, first: &Arx, data: &ModelData) -> ModelEstimate {
    let Some(second) = second_order(first) else {
        return fit_model(ds, first, data, Mode::Full);
    };
    let fitted: Vec<(Arx, ModelEstimate)> = [first.clone(), second]
        .into_iter()
        .map(|c| {
            let me = fit_model(ds, &c, data, Mode::Selection);
            (c, me)
        })
        .collect();
    let (best, pick) = simplest_near_best(&fitted);
    let h = first.period(ds.h());
    let candidates: Vec<Candidate> = fitted
        .iter()
        .enumerate()
        .map(|(i, (c, me))| Candidate {
            label: c.candidate_label(h),
            heldout_fit: score(me),
            chosen: Some(i) == pick,
            verdict: actuator_verdict(me, Some(i) == pick, best),
        })
        .collect();
    let chosen = pick.map_or(first, |i| &fitted[i].0);
    let mut me = fit_model(ds, chosen, data, Mode::Full);
    me.notes.push(format!(
        "order from the data: {} (held-out Fit {})",
        chosen.candidate_label(h),
        candidates
            .iter()
            .map(|c| format!("{} {:.1} %", c.label, c.heldout_fit.unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    me.candidates = candidates;
    me
}

/// Adds to a linear loop model the same model read off the chosen nonlinear estimate at the
/// loop's operating speed, as an extra result beside its ARX estimates: its standard errors
/// propagated from the nonlinear estimate's covariance (first order), its held-out Fit on the
/// loop's own data (`score`, the ARX structure of the linear model, with the offset fitted on
/// each training split).
fn add_linearised(
    lin: &mut ModelEstimate,
    nl: &ModelEstimate,
    score: &Arx,
    data: Option<&ModelData>,
    read_off: ReadOff,
) {
    let (Some(r), Some(u0)) = (nl.chosen_result(), lin.operating_speed_m_s) else {
        return;
    };
    let Some(mut derived) = read_off(&r.named(), u0) else {
        return;
    };
    propagate_std_err(&mut derived, r, read_off, u0);
    let fit = data
        .map(|d| {
            linearised_fit(
                score,
                &derived,
                d,
                lin.chosen_result().map(|r| r.fit.scheme.as_str()),
            )
        })
        .unwrap_or_default();
    lin.results.push(EstimatorResult {
        estimator: Estimator::Linearised,
        params: vec![],
        derived,
        cov: vec![],
        condition: f64::NAN,
        sigma2: f64::NAN,
        samples: 0,
        fit,
    });
}

/// The standard errors of what `read_off` derives from the estimate `r`, where it has its
/// covariance Σ: var(g) = ∇gᵀ Σ ∇g, the gradient by central differences.
fn propagate_std_err(derived: &mut [Param], r: &EstimatorResult, read_off: ReadOff, u0: f64) {
    let named = r.named();
    let np = r.params.len();
    if r.cov.len() != np * np {
        return;
    }
    let mut grad = vec![vec![0.0; np]; derived.len()];
    for (j, pj) in r.params.iter().enumerate() {
        let d = (pj.value.abs() * 1e-6).max(1e-12);
        let at = |delta: f64| {
            let mut t = named.clone();
            t.insert(pj.name.clone(), pj.value + delta);
            read_off(&t, u0)
        };
        if let (Some(a), Some(b)) = (at(d), at(-d)) {
            for i in 0..derived.len() {
                grad[i][j] = (a[i].value - b[i].value) / (2.0 * d);
            }
        }
    }
    for (i, p) in derived.iter_mut().enumerate() {
        let mut var = 0.0;
        for a in 0..np {
            for b in 0..np {
                var += grad[i][a] * r.cov[a * np + b] * grad[i][b];
            }
        }
        p.std_err = var.max(0.0).sqrt();
    }
}

/// The discrete coefficients (a…, b…) of a continuous loop model at the ARX's period: poles
/// mapped by z = e^{sh}, the static gain kept.
fn discretised(arx: &Arx, derived: &[Param], h: f64) -> Option<Vec<f64>> {
    let v = |n: &str| derived.iter().find(|p| p.name == n).map(|p| p.value);
    match arx.continuous {
        ContinuousForm::FirstOrder => {
            let (k, t) = (v("K")?, v("tau")?);
            let a = (-h / t).exp();
            Some(vec![-a, k * (1.0 - a)])
        }
        ContinuousForm::Pitch => {
            let (k, a1, a2) = (v("K")?, v("a1")?, v("a2")?);
            // Poles of a2 s² + a1 s + 1.
            let disc = a1 * a1 - 4.0 * a2;
            let (c1, c2) = if disc >= 0.0 {
                let (s1, s2) = (
                    (-a1 + disc.sqrt()) / (2.0 * a2),
                    (-a1 - disc.sqrt()) / (2.0 * a2),
                );
                let (z1, z2) = ((s1 * h).exp(), (s2 * h).exp());
                (-(z1 + z2), z1 * z2)
            } else {
                let (re, im) = (-a1 / (2.0 * a2), (-disc).sqrt() / (2.0 * a2));
                let r = (re * h).exp();
                (-2.0 * r * (im * h).cos(), r * r)
            };
            let b = k * (1.0 + c1 + c2) / 2.0;
            Some(vec![c1, c2, b, b])
        }
        ContinuousForm::SecondOrder => {
            let [k, t1, t2, t3] = [v("K")?, v("T1")?, v("T2")?, v("T3")?];
            Some(crate::ident::structures::arx_from_nomoto(k, t1, t2, t3, h).to_vec())
        }
        ContinuousForm::Servo => None,
    }
}

/// Held-out Fit of a linearised model on the linear model's data: the offset c is fitted on
/// each training split, the simulation scored on the held-out one.
fn linearised_fit(
    arx: &Arx,
    derived: &[Param],
    data: &ModelData,
    scheme: Option<&str>,
) -> FitScores {
    let h = arx.period(data.all.first().map(|p| p.h).unwrap_or(0.05));
    let Some(ab) = discretised(arx, derived, h) else {
        return FitScores::default();
    };
    let offset = |ps: &[Piece]| {
        let mut sum = 0.0;
        let mut n = 0usize;
        for p in ps {
            let (rows, y) = arx.rows(p, None);
            for (r, yv) in rows.iter().zip(&y) {
                let pred: f64 = r.iter().zip(&ab).map(|(a, b)| a * b).sum();
                sum += yv - pred;
                n += 1;
            }
        }
        (n > 0).then(|| sum / n as f64)
    };
    let with_c = |c: f64| ab.iter().copied().chain([c]).collect::<Vec<f64>>();
    let kfold = scheme.is_some_and(|s| s.starts_with("k-fold")) && !data.kfold.is_empty();
    let folds = if kfold { &data.kfold } else { &data.halves };
    let fits: Vec<f64> = folds
        .iter()
        .map(|(train, val)| {
            offset(train)
                .and_then(|c| fit_on(arx, &with_c(c), val))
                .unwrap_or(f64::NAN)
        })
        .collect();
    let (m, s) = if fits.iter().all(|f| f.is_finite()) {
        mean_std(&fits)
    } else {
        (None, None)
    };
    FitScores {
        estimation: offset(&data.all).and_then(|c| fit_on(arx, &with_c(c), &data.all)),
        heldout_mean: m,
        heldout_std: s,
        heldout_folds: fits,
        scheme: format!(
            "{} (the linearised model on the loop's data, offset fitted on each training split)",
            if kfold {
                "k-fold over maneuvers"
            } else {
                "halves of each maneuver"
            }
        ),
        diverged_s: None,
    }
}

#[cfg(test)]
mod tests {
    use super::super::fit::empty_estimate;
    use super::*;
    use crate::ident::structures::{self, Nonlinear};

    fn named(values: &[(&str, f64)]) -> Named {
        values.iter().map(|(n, v)| (n.to_string(), *v)).collect()
    }

    fn value(ps: &[Param], name: &str) -> f64 {
        ps.iter().find(|p| p.name == name).unwrap().value
    }

    /// The model's rate ẋ at the signal values `at` (every other signal zero).
    fn rate(model: &Nonlinear, th: &Named, at: &[(Signal, f64)]) -> f64 {
        let theta: Vec<f64> = model.term_names().iter().map(|n| th[*n]).collect();
        let x = |s: Signal| at.iter().find(|(a, _)| *a == s).map_or(0.0, |v| v.1);
        model.rate(&theta, &x)
    }

    /// ∂ẋ/∂s at `at`, by a central difference of step `d`.
    fn partial(model: &Nonlinear, th: &Named, at: &[(Signal, f64)], s: Signal, d: f64) -> f64 {
        let moved = |delta: f64| -> Vec<(Signal, f64)> {
            at.iter()
                .map(|(a, v)| (*a, if *a == s { v + delta } else { *v }))
                .collect()
        };
        (rate(model, th, &moved(d)) - rate(model, th, &moved(-d))) / (2.0 * d)
    }

    fn close(got: f64, want: f64, rel: f64) -> bool {
        (got - want).abs() <= rel * want.abs()
    }

    #[test]
    fn the_speed_loop_is_the_surge_model_linearised_at_its_equilibrium() {
        // The surge model is quadratic in u and n, so central differences are exact but for
        // rounding (≈ 1e-16·|u̇|/δ): 1e-8 relative.
        let th = named(&[("th1", -0.03), ("th2", -0.18), ("th3", 1e-6)]);
        let u0 = 1.4;
        let lin = speed_read_off(&th, u0).unwrap();
        let n0 = value(&lin, "n0");
        let model = structures::surge();
        let at = [(Signal::U, u0), (Signal::N1, n0), (Signal::N2, n0)];
        assert!(rate(&model, &th, &at).abs() < 1e-12, "n0 holds u0");
        let du = partial(&model, &th, &at, Signal::U, 1e-4);
        // Both propellers at once: K is per RPM of both.
        let dn = {
            let at_n = |n: f64| [(Signal::U, u0), (Signal::N1, n), (Signal::N2, n)];
            (rate(&model, &th, &at_n(n0 + 1.0)) - rate(&model, &th, &at_n(n0 - 1.0))) / 2.0
        };
        assert!(close(value(&lin, "tau"), -1.0 / du, 1e-8));
        assert!(close(value(&lin, "K"), -dn / du, 1e-8));
    }

    #[test]
    fn the_pitch_loop_is_the_pitch_model_linearised_at_level_trim() {
        // At q = θ = δe = 0: θ̈ = M_q θ̇ + M_θ θ + M_δ δe, so K/(1 + a1 s + a2 s²) has
        // a2 = −1/M_θ, a1 = M_q/M_θ, K = −M_δ/M_θ. The |q|q term makes the central difference
        // in q off by θ2·δ (δ = 1e-7): 1e-6 relative.
        let th = named(&[
            ("th1", -0.6),
            ("th2", -1.4),
            ("th3", -0.18),
            ("th4", -0.12),
            ("th5", -2e-5),
        ]);
        let u0 = 1.5;
        let lin = pitch_read_off(&th, u0).unwrap();
        let model = structures::pitch().core();
        let at = [
            (Signal::Q, 0.0),
            (Signal::Theta, 0.0),
            (Signal::U, u0),
            (Signal::Elevator, 0.0),
        ];
        let d = 1e-7;
        let mq = partial(&model, &th, &at, Signal::Q, d);
        let mt = partial(&model, &th, &at, Signal::Theta, d);
        let md = partial(&model, &th, &at, Signal::Elevator, d);
        assert!(close(value(&lin, "a2"), -1.0 / mt, 1e-6));
        assert!(close(value(&lin, "a1"), mq / mt, 1e-6));
        assert!(close(value(&lin, "K"), -md / mt, 1e-6));
    }

    #[test]
    fn the_heading_loop_is_the_yaw_model_linearised_at_straight_ahead() {
        // At r = δr = 0: ṙ = N_r r + N_δ δr, so T = −1/N_r, K = N_δ T (same tolerance as pitch).
        let th = named(&[("th1", -0.5), ("th2", -1.3), ("th3", 0.07), ("th4", 0.0)]);
        let u0 = 0.7;
        let lin = heading_read_off(&th, u0).unwrap();
        let model = structures::yaw().core();
        let at = [(Signal::R, 0.0), (Signal::U, u0), (Signal::Rudder, 0.0)];
        let nr = partial(&model, &th, &at, Signal::R, 1e-7);
        let nd = partial(&model, &th, &at, Signal::Rudder, 1e-7);
        assert!(close(value(&lin, "tau"), -1.0 / nr, 1e-6));
        assert!(close(value(&lin, "K"), -nd / nr, 1e-6));
    }

    #[test]
    fn unstable_linearisations_are_not_read_off() {
        let th = named(&[("th1", 0.5), ("th3", 0.07)]);
        assert!(heading_read_off(&th, 1.0).is_none());
        let th = named(&[("th3", 0.18), ("th4", -0.1)]);
        assert!(pitch_read_off(&th, 1.0).is_none());
    }

    #[test]
    fn discretised_loop_models_read_back_to_their_continuous_parameters() {
        // z = e^{sh} and the static gain one way (`discretised`), the ARX's own continuous
        // reading (poles by ln z/h, DC gain) the other: the same (K, τ) and (K, a1, a2) to
        // 1e-9 relative (rounding in exp/ln and the pole formulas).
        let [speed, pitch, _] = loop_structures();
        let h = speed.period(0.05);
        let first = [param("K", "", "", 0.0022), param("tau", "", "", 2.9)];
        let mut ab = discretised(&speed, &first, h).unwrap();
        ab.push(0.01); // the offset c
        let v = crate::ident::structures::continuous_values(&speed, &ab, h).unwrap();
        assert!(close(v[0], 2.9, 1e-9) && close(v[1], 0.0022, 1e-9), "{v:?}");
        // Complex poles (a1² < 4 a2) and real ones.
        for (k, a1, a2) in [(-1.42, 3.74, 5.35), (-1.0, 5.0, 4.0)] {
            let second = [
                param("K", "", "", k),
                param("a1", "", "", a1),
                param("a2", "", "", a2),
            ];
            let mut ab = discretised(&pitch, &second, h).unwrap();
            ab.push(0.0);
            let v = crate::ident::structures::continuous_values(&pitch, &ab, h).unwrap();
            assert!(close(v[0], k, 1e-9), "K {v:?}");
            assert!(close(v[1], a1, 1e-9), "a1 {v:?}");
            assert!(close(v[2], a2, 1e-9), "a2 {v:?}");
        }
    }

    #[test]
    fn linearised_standard_errors_are_the_first_order_propagation_of_the_covariance() {
        // The heading read-off T = −1/θ1, K = −θ3 u0²/θ1 has the gradients
        // ∇T = (1/θ1², 0), ∇K = (θ3 u0²/θ1², −u0²/θ1); σ² = ∇ᵀ Σ ∇. Central differences of a
        // relative step of 1e-6 on these rational functions: 1e-6 relative.
        let (t1, t3, u0) = (-0.5f64, 0.07f64, 1.2f64);
        let cov = [4e-4, 1e-5, 1e-5, 9e-6];
        let model = structures::yaw().core().with_terms(&["th1", "th3"]);
        let mut nl = empty_estimate(&model, &[]);
        nl.results.push(EstimatorResult {
            estimator: Estimator::IV,
            params: vec![param("th1", "1/s", "", t1), param("th3", "1/m^2", "", t3)],
            derived: vec![],
            cov: cov.to_vec(),
            condition: 1.0,
            sigma2: 1.0,
            samples: 100,
            fit: FitScores::default(),
        });
        nl.chosen = Some(Estimator::IV);
        let [_, _, heading] = loop_structures();
        let mut lin = empty_estimate(&heading, &[]);
        lin.operating_speed_m_s = Some(u0);
        add_linearised(&mut lin, &nl, &heading, None, heading_read_off);
        let r = lin.result(Estimator::Linearised).expect("read off");
        let sigma = |g: [f64; 2]| {
            (g[0] * g[0] * cov[0] + 2.0 * g[0] * g[1] * cov[1] + g[1] * g[1] * cov[3]).sqrt()
        };
        let se = |n: &str| r.param(n).unwrap().std_err;
        assert!(close(se("tau"), sigma([1.0 / (t1 * t1), 0.0]), 1e-6));
        assert!(close(
            se("K"),
            sigma([t3 * u0 * u0 / (t1 * t1), -u0 * u0 / t1]),
            1e-6
        ));
        assert_eq!(r.fit, FitScores::default(), "no data to score it on");
    }

    /// K(1 + T3 s)/((1 + T1 s)(1 + T2 s)) (T2 = 0: K/(1 + T1 s)) driven by `x` at the
    /// synthetic rate, integrated by RK4 in 20 steps per sample with the input held over each
    /// sample, as K·A/(1 + T1 s) + K·B/(1 + T2 s) (partial fractions): independent of the ARX and
    /// its reading-off.
    fn simulate_plant(x: &[f64], k: f64, t1: f64, t2: f64, t3: f64) -> Vec<f64> {
        use super::super::testdata::H;
        let (ca, cb) = if t2 > 0.0 {
            ((t1 - t3) / (t1 - t2), (t3 - t2) / (t1 - t2))
        } else {
            (1.0, 0.0)
        };
        let dt = H / 20.0;
        let (mut s1, mut s2) = (0.0f64, 0.0f64);
        let f = |s: f64, u: f64, t: f64| if t > 0.0 { (u - s) / t } else { 0.0 };
        let rk4 = |s: &mut f64, u: f64, t: f64| {
            let k1 = f(*s, u, t);
            let k2 = f(*s + 0.5 * dt * k1, u, t);
            let k3 = f(*s + 0.5 * dt * k2, u, t);
            let k4 = f(*s + dt * k3, u, t);
            *s += dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        };
        x.iter()
            .map(|&u| {
                let y = k * (ca * s1 + cb * s2);
                for _ in 0..20 {
                    rk4(&mut s1, u, t1);
                    rk4(&mut s2, u, t2);
                }
                y
            })
            .collect()
    }

    /// The heading loop model fitted, its order chosen from data simulated by a plant of the
    /// given (K, T1, T2, T3) from a smooth rudder signal (±0.2 rad, four 120 s maneuvers).
    fn heading_order_on(k: f64, t1: f64, t2: f64, t3: f64) -> ModelEstimate {
        use super::super::testdata::{dataset, maneuvers, refs, smooth, with_noise};
        let dr = smooth(9600, -0.2, 0.2, 0.5, 7);
        let r = with_noise(&simulate_plant(&dr, k, t1, t2, t3), 1e-4, 8);
        let ds = dataset(vec![(Signal::Rudder, dr), (Signal::R, r)]);
        let segs = maneuvers(ManeuverKind::Yaw, 4, 120.0, 10.0, 1.5);
        let [_, _, heading] = loop_structures();
        let data = ModelData::new(
            &ds,
            &refs(&segs),
            &heading.signals(),
            &EstimateOptions::default(),
        )
        .unwrap();
        fit_order(&ds, &heading, &data)
    }

    fn chosen_label(me: &ModelEstimate) -> String {
        let c: Vec<_> = me.candidates.iter().filter(|c| c.chosen).collect();
        assert_eq!(c.len(), 1, "{:?}", me.candidates);
        c[0].label.clone()
    }

    #[test]
    fn the_heading_order_is_first_on_a_first_order_plant_and_its_parameters_recovered() {
        // r/δr = 0.5/(1 + 2 s): the second-order candidate cannot add a point of Fit, so the
        // parsimony rule keeps the first order. The 5 Hz ARX sees low-passed (1 Hz), decimated
        // data whose input is not held over its 0.2 s samples, which biases the estimate by a
        // few per cent (measured: K 3.9 %, T 6.8 % low; held-out Fit 96 % on noise-free data):
        // K and T within 8 %.
        let me = heading_order_on(0.5, 2.0, 0.0, 0.0);
        assert_eq!(me.error, None);
        assert_eq!(me.candidates.len(), 2, "{:?}", me.candidates);
        assert_eq!(chosen_label(&me), "first order", "{:?}", me.candidates);
        let r = me.chosen_result().unwrap();
        let (k, t) = (r.value("K").unwrap(), r.value("tau").unwrap());
        assert!((k - 0.5).abs() < 0.08 * 0.5, "K {k}");
        assert!((t - 2.0).abs() < 0.08 * 2.0, "T {t}");
        assert!(r.value("T1").is_none());
        assert!(me
            .notes
            .iter()
            .any(|n| n.starts_with("order from the data: first order")));
    }

    #[test]
    fn the_heading_order_is_nomotos_second_on_a_second_order_plant_and_its_parameters_recovered() {
        // r/δr = 0.5(1 + 0.3 s)/((1 + 3 s)(1 + 0.8 s)): the first order misses the faster pole
        // by ten points of Fit. With the bias of the first-order test, K and Nomoto's
        // T = T1 + T2 − T3 = 3.5 s within 8 % (measured 3.0 %, 4.2 % low), T1 within 10 %
        // (measured 8.0 % low). The fast pole and the zero trade
        // off against each other at 5 Hz (measured T2 1.09 s, T3 0.50 s): their difference
        // T2 − T3 = 0.5 s, what the data pins, within 0.15 s.
        let me = heading_order_on(0.5, 3.0, 0.8, 0.3);
        assert_eq!(me.error, None);
        assert!(
            chosen_label(&me).starts_with("second order"),
            "{:?}",
            me.candidates
        );
        let r = me.chosen_result().unwrap();
        let v = |n: &str| r.value(n).unwrap();
        assert!((v("K") - 0.5).abs() < 0.08 * 0.5, "K {}", v("K"));
        assert!((v("T1") - 3.0).abs() < 0.1 * 3.0, "T1 {}", v("T1"));
        assert!((v("tau") - 3.5).abs() < 0.08 * 3.5, "tau {}", v("tau"));
        let lead = v("T2") - v("T3");
        assert!((lead - 0.5).abs() < 0.15, "T2 {} − T3 {}", v("T2"), v("T3"));
        assert!((v("tau") - (v("T1") + lead)).abs() < 1e-9);
    }
}
