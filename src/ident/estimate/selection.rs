//! Structures chosen from the data (docs/method.md §3.1–3.2): an actuator's order, dead time and rate
//! limit, and a nonlinear model's terms, each compared by held-out Fit under one parsimony
//! rule: the simpler structure is kept unless the richer gains more than `PARSIMONY_POINTS`.

use super::data::{mean_std, EstimateOptions, ModelData};
use super::fit::{empty_estimate, failed, fit_model, score, Mode};
use crate::ident::dataset::{Dataset, Signal};
use crate::ident::models::{Candidate, ModelEstimate};
use crate::ident::segment::Segment;
use crate::ident::structures::{Arx, Nonlinear, Piece, Structure, Term};

/// Keep the simpler unless the richer gains more than this many points of held-out Fit.
pub const PARSIMONY_POINTS: f64 = 1.0;

/// The actuator model from the data (docs/method.md §3.1): first order or the second-order servo,
/// each with a dead time of 0 … `max_delay` samples and, where the data shows one, the rate
/// limit; the simplest candidate within `PARSIMONY_POINTS` of the best held-out Fit is kept.
pub(super) fn select_actuator(
    ds: &Dataset,
    name: &'static str,
    cmd: Signal,
    fb: Signal,
    segs: &[&Segment],
    opts: &EstimateOptions,
    rate_limit: Option<f64>,
) -> ModelEstimate {
    let first_order = Arx::actuator(name, cmd, fb, false, 0, None);
    if let Some(why) = one_signal(ds, cmd, fb) {
        return failed(&first_order, segs, &[], why);
    }
    let data = match ModelData::new(ds, segs, &[cmd, fb], opts) {
        Ok(d) => d,
        Err((weak, e)) => return failed(&first_order, segs, &weak, e),
    };
    let fitted = actuator_candidates(ds, &data, &first_order, rate_limit);
    let (best, pick) = simplest_near_best(&fitted);
    let h = ds.h();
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
    let Some(i) = pick else {
        let mut me = fitted
            .into_iter()
            .next()
            .map(|(_, me)| me)
            .unwrap_or_else(|| empty_estimate(&first_order, segs));
        me.error
            .get_or_insert_with(|| "no actuator structure could be estimated".into());
        me.candidates = candidates;
        return me;
    };
    let (c, _) = fitted.into_iter().nth(i).expect("picked from the list");
    let mut me = fit_model(ds, &c, &data, Mode::Full);
    me.notes.push(format!(
        "structure from the data: {} ({} candidates, held-out Fit {:.1} %)",
        c.candidate_label(h),
        candidates.len(),
        score(&me).unwrap_or(f64::NAN)
    ));
    me.candidates = candidates;
    me
}

/// Why an actuator model cannot be estimated when its feedback is its command, sample for
/// sample (the log has one column or topic for both, or the command stands in for a feedback
/// the log does not hold): then nothing shows the actuator's dynamics. "Sample for sample":
/// each feedback sample equals the command at that sample or one beside it, to 1e-9 of the
/// command's largest value (the grid holds commands and interpolates feedback, so a jump may
/// land one sample apart); a real actuator's feedback lies between the levels after a jump.
fn one_signal(ds: &Dataset, cmd: Signal, fb: Signal) -> Option<String> {
    let (c, f) = (ds.get(cmd)?, ds.get(fb)?);
    let n = c.len().min(f.len());
    let largest = c
        .iter()
        .filter(|v| v.is_finite())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let tol = 1e-9 * largest + 1e-12;
    let near =
        |k: usize| (k.saturating_sub(1)..=(k + 1).min(n - 1)).any(|j| (f[k] - c[j]).abs() <= tol);
    let both: Vec<usize> = (0..n)
        .filter(|&k| c[k].is_finite() && f[k].is_finite())
        .collect();
    if both.is_empty() || !both.into_iter().all(near) {
        return None;
    }
    Some(format!(
        "skipped: the feedback `{}` is the command `{}` itself (one column for both, or no \
         feedback logged), so the actuator's dynamics cannot be seen; log the actuator's \
         measured position or speed as its own column or topic to identify it",
        fb.name(),
        cmd.name()
    ))
}

/// Every actuator candidate fitted for comparison: each family (order, rate limit) over growing
/// dead times, until the Fit has fallen two points below the family's best (longer dead times
/// only fall further). `first_order` names the actuator and its signals.
fn actuator_candidates(
    ds: &Dataset,
    data: &ModelData,
    first_order: &Arx,
    rate_limit: Option<f64>,
) -> Vec<(Arx, ModelEstimate)> {
    let (name, cmd, fb) = (first_order.name, first_order.input, first_order.output);
    let max_delay = (0.15 * ds.rate_hz).round() as usize;
    let mut fitted: Vec<(Arx, ModelEstimate)> = Vec::new();
    let limits: Vec<Option<f64>> = match rate_limit {
        Some(l) => vec![None, Some(l)],
        None => vec![None],
    };
    for second in [false, true] {
        for rl in &limits {
            let mut family_best = f64::NEG_INFINITY;
            for delay in 0..=max_delay {
                let c = Arx::actuator(name, cmd, fb, second, delay, *rl);
                let me = fit_model(ds, &c, data, Mode::Selection);
                let s = score(&me).unwrap_or(f64::NEG_INFINITY);
                family_best = family_best.max(s);
                fitted.push((c, me));
                if s < family_best - 2.0 {
                    break;
                }
            }
        }
    }
    fitted
}

/// A candidate without a continuous-time reading (e.g. a negative real pole) cannot be used: an
/// actuator's `time_constant_s`, a loop model's (first-order equivalent) `tau`.
fn usable(me: &ModelEstimate) -> bool {
    me.error.is_none()
        && me
            .chosen_result()
            .and_then(|r| r.value("time_constant_s").or_else(|| r.value("tau")))
            .is_some_and(|t| t.is_finite() && t > 0.0)
}

/// The best held-out Fit of the usable candidates, and the simplest usable one within
/// `PARSIMONY_POINTS` of it (the better scoring of two as simple).
pub(super) fn simplest_near_best(fitted: &[(Arx, ModelEstimate)]) -> (f64, Option<usize>) {
    let best = fitted
        .iter()
        .filter(|(_, me)| usable(me))
        .filter_map(|(_, me)| score(me))
        .fold(f64::NEG_INFINITY, f64::max);
    let pick = fitted
        .iter()
        .enumerate()
        .filter(|(_, (_, me))| {
            usable(me) && score(me).is_some_and(|s| s >= best - PARSIMONY_POINTS)
        })
        .min_by(|(_, (a, ma)), (_, (b, mb))| {
            a.complexity().cmp(&b.complexity()).then(
                score(mb)
                    .unwrap_or(f64::MIN)
                    .total_cmp(&score(ma).unwrap_or(f64::MIN)),
            )
        })
        .map(|(i, _)| i);
    (best, pick)
}

/// Why an actuator candidate was kept or not.
pub(super) fn actuator_verdict(me: &ModelEstimate, kept: bool, best: f64) -> String {
    if kept {
        format!("kept: the simplest within {PARSIMONY_POINTS} point of the best held-out Fit ({best:.1} %)")
    } else if !usable(me) {
        me.error.clone().unwrap_or_else(|| {
            "no continuous-time reading (a pole on the negative real axis)".into()
        })
    } else if score(me).is_some_and(|s| s >= best - PARSIMONY_POINTS) {
        "as good, but a simpler one is".into()
    } else {
        format!(
            "{:.1} points below the best",
            best - score(me).unwrap_or(f64::NAN)
        )
    }
}

/// The nonlinear model's terms from the data: core terms whose input was not excited are dropped
/// (and the model re-estimated without them); each coupling candidate the log can feed is added
/// while it raises the held-out Fit by more than `PARSIMONY_POINTS` (forward selection).
pub(super) fn select_terms(
    ds: &Dataset,
    full: Nonlinear,
    segs: &[&Segment],
    opts: &EstimateOptions,
) -> ModelEstimate {
    let mut notes = Vec::new();
    let mut candidates = Vec::new();
    let core = full.clone().core();
    let mut pool = feedable_candidates(ds, &full, &mut candidates);
    let data = match term_data(ds, segs, &core, &mut pool, &mut notes, opts) {
        Ok(d) => d,
        Err((weak, e)) => return failed(&core, segs, &weak, e),
    };
    let base = without_unexcited(core, &data.all, &mut notes);
    let base = forward_selection(ds, &full, base, pool, &data, &mut candidates);
    notes.push(format!(
        "terms from the data: {}",
        base.terms
            .iter()
            .map(|t| format!("{} ({})", t.name, t.expr))
            .collect::<Vec<_>>()
            .join(", ")
    ));
    let mut me = fit_model(ds, &base, &data, Mode::Full);
    me.notes.extend(notes);
    me.candidates = candidates;
    me
}

/// The coupling candidates the log can feed; each one it cannot is listed as not tried.
fn feedable_candidates(
    ds: &Dataset,
    full: &Nonlinear,
    candidates: &mut Vec<Candidate>,
) -> Vec<Term> {
    let mut pool: Vec<Term> = Vec::new();
    for t in full.terms.iter().filter(|t| t.candidate) {
        match t.needs.iter().find(|s| ds.get(**s).is_none()) {
            Some(s) => candidates.push(Candidate {
                label: format!("+ {} ({})", t.name, t.expr),
                heldout_fit: None,
                chosen: false,
                verdict: format!("not tried: the log has no `{}` signal", s.name()),
            }),
            None => pool.push(*t),
        }
    }
    pool
}

/// The data of the core model with the candidates' signals; where a candidate's signal has
/// gaps that the core ones do not, the core's alone (and no candidate is tried).
fn term_data<'a>(
    ds: &Dataset,
    segs: &[&'a Segment],
    core: &Nonlinear,
    pool: &mut Vec<Term>,
    notes: &mut Vec<String>,
    opts: &EstimateOptions,
) -> Result<ModelData<'a>, (Vec<String>, String)> {
    let mut with_pool = core.clone();
    with_pool.terms.extend(pool.iter().copied());
    match ModelData::new(ds, segs, &with_pool.signals(), opts) {
        Ok(d) => Ok(d),
        Err(_) => {
            let d = ModelData::new(ds, segs, &core.signals(), opts)?;
            pool.clear();
            notes.push(
                "coupling candidates not tried: their signals do not cover the maneuvers".into(),
            );
            Ok(d)
        }
    }
}

/// The model without the terms whose input was not excited, each dropped one noted.
fn without_unexcited(mut model: Nonlinear, ps: &[Piece], notes: &mut Vec<String>) -> Nonlinear {
    model.terms.retain(|t| match not_excited(t, ps) {
        Some(why) => {
            notes.push(format!(
                "{} ({}) dropped: {why}; the model is estimated without it",
                t.name, t.expr
            ));
            false
        }
        None => true,
    });
    model
}

/// Forward selection: the candidate that raises the held-out Fit most is added while it raises
/// it by more than `PARSIMONY_POINTS`; every trial is listed in `candidates`.
fn forward_selection(
    ds: &Dataset,
    full: &Nonlinear,
    mut base: Nonlinear,
    mut pool: Vec<Term>,
    data: &ModelData,
    candidates: &mut Vec<Candidate>,
) -> Nonlinear {
    let mut current = score(&fit_model(ds, &base, data, Mode::Selection));
    loop {
        match best_addition(ds, full, &base, &pool, data, current, candidates) {
            Some((i, m, gain)) if gain > PARSIMONY_POINTS => {
                let t = pool.remove(i);
                if let Some(c) = candidates
                    .iter_mut()
                    .rev()
                    .find(|c| c.label.starts_with(&format!("+ {} ", t.name)))
                {
                    c.chosen = true;
                    c.verdict.push_str(": kept");
                }
                base.terms.push(t);
                in_model_order(full, &mut base.terms);
                current = score(&m);
            }
            _ => break,
        }
    }
    base
}

/// Each candidate of the pool tried on top of `base` (listed in `candidates` with its gain over
/// the `current` score): the one that gains most, its fit and its gain, if any fitted.
fn best_addition(
    ds: &Dataset,
    full: &Nonlinear,
    base: &Nonlinear,
    pool: &[Term],
    data: &ModelData,
    current: Option<f64>,
    candidates: &mut Vec<Candidate>,
) -> Option<(usize, ModelEstimate, f64)> {
    let mut best: Option<(usize, ModelEstimate, f64)> = None;
    for (i, t) in pool.iter().enumerate() {
        let mut trial = base.clone();
        trial.terms.push(*t);
        in_model_order(full, &mut trial.terms);
        let m = fit_model(ds, &trial, data, Mode::Selection);
        let gain = match (score(&m), current) {
            (Some(s), Some(c)) => s - c,
            (Some(_), None) => f64::INFINITY,
            _ => f64::NEG_INFINITY,
        };
        candidates.push(Candidate {
            label: format!("+ {} ({})", t.name, t.expr),
            heldout_fit: score(&m),
            chosen: false,
            verdict: format!("{gain:+.1} points of held-out Fit"),
        });
        if m.error.is_none() && best.as_ref().is_none_or(|b| gain > b.2) {
            best = Some((i, m, gain));
        }
    }
    best
}

/// Sorts terms into the order the full model lists them in.
fn in_model_order(full: &Nonlinear, terms: &mut [Term]) {
    let order = full.term_names();
    terms.sort_by_key(|x| order.iter().position(|n| *n == x.name));
}

/// Why a term's regressor was not excited on the model's data, if it was not.
fn not_excited(t: &Term, ps: &[Piece]) -> Option<String> {
    let mut vals = Vec::new();
    let mut inputs = Vec::new();
    for p in ps {
        for k in 0..p.len() {
            let get = |s: Signal| p.r(s).get(k).copied().unwrap_or(f64::NAN);
            vals.push((t.f)(&get));
            if let Some(e) = &t.excitation {
                inputs.push((e.input)(&get));
            }
        }
    }
    if !vals.iter().any(|v| v.is_finite() && *v != 0.0) {
        return Some("its regressor is zero throughout (the input was not excited)".into());
    }
    let e = t.excitation.as_ref()?;
    let (_, sd) = mean_std(
        &inputs
            .into_iter()
            .filter(|v| v.is_finite())
            .collect::<Vec<_>>(),
    );
    let sd = sd.unwrap_or(0.0);
    (sd < e.min_std).then(|| {
        format!(
            "{} barely varies (σ = {sd:.1} {}, at least {} {} needed: one propeller, or both propeller topics carry the same signal)",
            e.what, e.unit, e.min_std, e.unit
        )
    })
}

#[cfg(test)]
mod tests {
    use super::super::testdata::{
        dataset, first_order_lag, maneuvers, refs, rts, simulated, smooth, with_noise,
    };
    use super::*;
    use crate::base::ManeuverKind;
    use crate::ident::structures;

    /// y[k+1] = −a1 y[k] − a2 y[k−1] + b (x[k−d] + x[k−1−d]): a second-order servo with a dead
    /// time of d samples, from rest.
    fn servo(x: &[f64], a1: f64, a2: f64, b: f64, d: usize) -> Vec<f64> {
        let mut y = vec![0.0; x.len()];
        for k in 1 + d..x.len() - 1 {
            y[k + 1] = -a1 * y[k] - a2 * y[k - 1] + b * (x[k - d] + x[k - 1 - d]);
        }
        y
    }

    /// The candidate the selection kept.
    fn kept(me: &ModelEstimate) -> &Candidate {
        let kept: Vec<&Candidate> = me.candidates.iter().filter(|c| c.chosen).collect();
        assert_eq!(kept.len(), 1, "{:#?}", me.candidates);
        kept[0]
    }

    #[test]
    fn actuator_selection_finds_the_servo_order_and_dead_time_it_simulated() {
        // ω_n = 8 rad/s, ζ = 0.4 at 20 Hz: poles z = e^{(−3.2 ± 7.33j) h}, unit DC gain, and a
        // dead time of 2 samples. A first-order lag cannot follow its 25 % overshoot, and a
        // dead time off by one sample costs more than a point of Fit.
        let (re, im) = (-0.4 * 8.0, 8.0 * (1.0f64 - 0.16).sqrt());
        let r = (re * 0.05f64).exp();
        let (a1, a2) = (-2.0 * r * (im * 0.05f64).cos(), r * r);
        let b = (1.0 + a1 + a2) / 2.0;
        let cmd = rts(2400, 0.1, -0.15, 0.15, 4);
        let fb = with_noise(&servo(&cmd, a1, a2, b, 2), 1e-4, 5);
        let ds = dataset(vec![(Signal::ElevatorCmd, cmd), (Signal::Elevator, fb)]);
        let segs = maneuvers(ManeuverKind::Pitch, 4, 30.0, 5.0, 1.5);
        let opts = EstimateOptions::default();
        let me = select_actuator(
            &ds,
            "elevator",
            Signal::ElevatorCmd,
            Signal::Elevator,
            &refs(&segs),
            &opts,
            None,
        );
        assert_eq!(me.error, None);
        assert_eq!(kept(&me).label, "second order, dead time 100 ms");
        let delay = me.chosen_result().unwrap().value("delay_s").unwrap();
        assert!((delay - 0.1).abs() < 1e-12, "{delay}");
    }

    #[test]
    fn a_dead_time_that_adds_less_than_a_point_of_fit_is_refused() {
        // A propeller whose first-order lag (τ = 0.5 s) is followed by a fast one (τ = 50 ms),
        // measured with noise (σ = 5 RPM): second order without dead time. The first-order
        // candidates fall short by more than a point (a dead time is no fast lag); the servo
        // with a dead time of one sample fits as well (the noise makes it score a little
        // higher or lower), and the parsimony rule refuses it.
        let cmd = rts(2400, 0.05, 500.0, 1500.0, 6);
        let lagged = first_order_lag(&first_order_lag(&cmd, 0.5), 0.05);
        let n = with_noise(&lagged, 5.0, 7);
        let ds = dataset(vec![(Signal::N1Cmd, cmd), (Signal::N1, n)]);
        let segs = maneuvers(ManeuverKind::Speed, 4, 30.0, 100.0, 1.0);
        let opts = EstimateOptions::default();
        let me = select_actuator(
            &ds,
            "propeller1",
            Signal::N1Cmd,
            Signal::N1,
            &refs(&segs),
            &opts,
            None,
        );
        let k = kept(&me);
        assert_eq!(k.label, "second order");
        assert!(
            k.verdict.starts_with("kept: the simplest within 1 point"),
            "{}",
            k.verdict
        );
        let candidate = |label: &str| me.candidates.iter().find(|c| c.label == label).unwrap();
        let richer = candidate("second order, dead time 50 ms");
        assert_eq!(richer.verdict, "as good, but a simpler one is");
        let gain = richer.heldout_fit.unwrap() - k.heldout_fit.unwrap();
        assert!(gain.abs() <= PARSIMONY_POINTS, "{gain}");
        let simpler = candidate("first order, dead time 50 ms");
        assert!(
            simpler.verdict.ends_with("points below the best"),
            "{}",
            simpler.verdict
        );
    }

    #[test]
    fn term_selection_keeps_a_coupling_that_raises_the_fit_and_refuses_one_that_does_not() {
        // The pitch model simulated with a strong Munk moment (θ_uw u w) and no p·r coupling:
        // forward selection adds th_uw (it explains the response to w) and not th_pr (its
        // coefficient is zero, so it adds less than the parsimony rule's point).
        let n = 3600;
        let u = smooth(n, 1.2, 1.8, 3.0, 10);
        let w = smooth(n, -0.1, 0.1, 1.0, 11);
        let p = smooth(n, -0.05, 0.05, 1.0, 12);
        let r = smooth(n, -0.05, 0.05, 1.0, 13);
        let phi = smooth(n, -0.05, 0.05, 2.0, 14);
        let de = rts(n, 0.05, -0.1, 0.1, 15);
        let full = structures::pitch();
        // th1 … th5, th_uw, th_pr.
        let truth = [-0.6, -1.4, -0.5, -0.12, 0.0, 0.3, 0.0];
        let inputs: Vec<(Signal, &[f64])> = vec![
            (Signal::U, &u),
            (Signal::W, &w),
            (Signal::P, &p),
            (Signal::R, &r),
            (Signal::Phi, &phi),
            (Signal::Elevator, &de),
        ];
        let (q, theta) = simulated(&full, &truth, &inputs, 0.0, 0.0);
        let mut signals: Vec<(Signal, Vec<f64>)> =
            inputs.iter().map(|(s, v)| (*s, v.to_vec())).collect();
        signals.extend([(Signal::Q, q), (Signal::Theta, theta)]);
        let ds = dataset(signals);
        let segs = maneuvers(ManeuverKind::Pitch, 3, 60.0, 5.0, 1.5);
        let me = select_terms(&ds, full, &refs(&segs), &EstimateOptions::default());
        assert_eq!(me.error, None);
        let tried = |name: &str| -> Vec<&Candidate> {
            let label = format!("+ {name} ");
            me.candidates
                .iter()
                .filter(|c| c.label.starts_with(&label))
                .collect()
        };
        assert!(
            tried("th_uw").iter().any(|c| c.chosen),
            "{:#?}",
            me.candidates
        );
        assert!(!tried("th_pr").is_empty() && tried("th_pr").iter().all(|c| !c.chosen));
        let names: Vec<&str> = me
            .chosen_result()
            .unwrap()
            .params
            .iter()
            .map(|p| p.name.as_str())
            .collect();
        assert_eq!(names, ["th1", "th2", "th3", "th4", "th5", "th_uw"]);
    }

    #[test]
    fn a_core_term_whose_input_was_not_excited_is_dropped() {
        // Both propeller topics carry the same speed: the differential thrust |n1|n1 − |n2|n2
        // is zero throughout and the yaw model is estimated without th4.
        let n1 = rts(600, 0.05, 800.0, 1200.0, 20);
        let raw = [
            (Signal::U, vec![1.5; 600]),
            (Signal::R, smooth(600, -0.05, 0.05, 1.0, 21)),
            (Signal::Rudder, rts(600, 0.05, -0.1, 0.1, 22)),
            (Signal::N1, n1.clone()),
            (Signal::N2, n1),
        ];
        let piece = Piece {
            segment: 0,
            start: 0,
            h: 0.05,
            raw: raw.into_iter().collect(),
            filt: Default::default(),
        };
        let mut notes = vec![];
        let kept = without_unexcited(structures::yaw().core(), &[piece], &mut notes);
        assert_eq!(kept.term_names(), ["th1", "th2", "th3"]);
        assert_eq!(notes.len(), 1);
        assert!(notes[0].starts_with("th4 (|n1|n1 - |n2|n2) dropped: its regressor is zero"));
    }
}
