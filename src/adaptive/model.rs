//! The adapted loops and their models: which loops the adapter adapts, each one's offline plant
//! (the centre of its bounds), the ARX prior made from it, the map between the operating point
//! flown and the design point (docs/method.md §6.1), the projection of an estimate into the
//! bounds, and the plants with an estimate put in.

use crate::base::Loop;
use crate::ident::estimate::loop_structures;
use crate::ident::linear::{heading_from_yaw, pitch_from_nonlinear, speed_from_surge};
use crate::ident::structures::Arx;
use crate::tune::plants::{Nonlinear, Plants, SecondOrder};

/// The period of the offline loop models' rows, s (5 Hz: docs/method.md §3.3).
pub(super) const MODEL_PERIOD_S: f64 = 0.2;

/// How the control-rate samples make the estimators' rows: block means of `decimate` samples
/// (an anti-alias filter), one row every `h` s, as near the offline models' 5 Hz as the control
/// rate allows (20 Hz: 4 samples; 10 Hz: 2; 50 Hz: 10; 1 Hz: 1, h = 1 s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RowRate {
    pub decimate: usize,
    /// The row period, s.
    pub h: f64,
}

impl RowRate {
    /// The rows at the control period `control_period_s` (s, > 0).
    pub(super) fn of(control_period_s: f64) -> RowRate {
        let decimate = (MODEL_PERIOD_S / control_period_s).round().max(1.0) as usize;
        RowRate {
            decimate,
            h: decimate as f64 * control_period_s,
        }
    }

    /// The forgetting factor per row for `lambda` per 5 Hz row: the same memory in seconds,
    /// λ^(h/0.2).
    pub(super) fn forgetting(&self, lambda: f64) -> f64 {
        lambda.powf(self.h / MODEL_PERIOD_S)
    }
}

/// The loops the adapter adapts: the speed loop, the depth cascade's inner pitch loop and the
/// heading loop (the depth loop over pitch is checked, not adapted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Adapted {
    Speed,
    Pitch,
    Heading,
}

impl Adapted {
    /// The adapted loop `lp` is, if the adapter adapts it.
    pub(super) fn of(lp: Loop) -> Option<Adapted> {
        match lp {
            Loop::Speed => Some(Adapted::Speed),
            Loop::Pitch => Some(Adapted::Pitch),
            Loop::Heading => Some(Adapted::Heading),
            Loop::Depth => None,
        }
    }

    pub(super) fn as_loop(self) -> Loop {
        match self {
            Adapted::Speed => Loop::Speed,
            Adapted::Pitch => Loop::Pitch,
            Adapted::Heading => Loop::Heading,
        }
    }

    /// The loop's name, for a person.
    pub(super) fn name(self) -> &'static str {
        self.as_loop().as_str()
    }

    /// The loop as the interfaces of `tune` and `control` (gain sets, designs) take it.
    pub(super) fn key(self) -> crate::base::Loop {
        self.as_loop()
    }

    /// The loop's linear ARX structure (docs/method.md §3.3).
    pub(super) fn arx(self) -> Arx {
        let [speed, pitch, heading] = loop_structures();
        match self {
            Adapted::Speed => speed,
            Adapted::Pitch => pitch,
            Adapted::Heading => heading,
        }
    }

    /// The names of the continuous parameters of the loop model.
    pub(super) fn parameter_names(self) -> Vec<String> {
        let n: &[&str] = match self {
            Adapted::Pitch => &["K", "a1", "a2"],
            Adapted::Speed | Adapted::Heading => &["K", "T"],
        };
        n.iter().map(|s| s.to_string()).collect()
    }

    /// The names of a decision's parameters: the estimate at the operating point (projected),
    /// the operating speed `u` (m/s), and the estimate moved to u0.
    pub(super) fn decision_names(self) -> Vec<String> {
        let names = self.parameter_names();
        let at_u0 = names.iter().map(|n| format!("{n}_u0"));
        let mut all = names.clone();
        all.push("u".into());
        all.extend(at_u0);
        all
    }

    /// The offline nonlinear model the loop's plant is linearised from.
    pub(super) fn nonlinear_model(self) -> &'static str {
        match self {
            Adapted::Speed => "surge",
            Adapted::Pitch => "pitch",
            Adapted::Heading => "yaw",
        }
    }

    /// Where each of [`Adapted::parameter_names`] is in `continuous_values`: first order
    /// [T, K, T63], pitch [K, a1, a2].
    pub(super) fn continuous_order(self) -> &'static [usize] {
        match self {
            Adapted::Pitch => &[0, 1, 2],
            Adapted::Speed | Adapted::Heading => &[1, 0],
        }
    }
}

/// A loop's offline plant as the adapter starts from it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OfflinePlant {
    /// The continuous parameters, in the order of [`Adapted::parameter_names`].
    pub nominal: Vec<f64>,
    /// The scale of the loop's output (the offset's prior).
    pub output_scale: f64,
    /// Whether the plant's input is the actuator's command (its lag inside the plant).
    pub from_command: bool,
    /// The design point: the speed the plant is linearised at, m/s.
    pub u0: f64,
}

/// A loop's offline plant from the offline plants (their error when there is none).
pub(super) fn offline(plants: &Plants, lp: Adapted) -> Result<OfflinePlant, String> {
    match lp {
        Adapted::Speed => plants
            .speed
            .as_ref()
            .map(|p| OfflinePlant {
                nominal: vec![p.k, p.t_s],
                output_scale: p.u0,
                from_command: p.includes_propeller,
                u0: p.u0,
            })
            .map_err(|e| e.clone()),
        Adapted::Pitch => plants
            .pitch
            .as_ref()
            .map(|p| OfflinePlant {
                nominal: vec![p.k, p.a1, p.a2],
                output_scale: 0.1,
                from_command: false,
                u0: p.u0,
            })
            .map_err(|e| e.clone()),
        Adapted::Heading => plants
            .heading
            .as_ref()
            .map(|p| OfflinePlant {
                nominal: vec![p.k, p.t_s],
                output_scale: 0.05,
                from_command: false,
                u0: p.u0,
            })
            .map_err(|e| e.clone()),
    }
}

/// A loop's offline nonlinear model linearised at the speed `u` (m/s): its continuous parameters
/// in the order of [`Adapted::parameter_names`] (speed: the surge model, K = 2θ3n0·T with n0
/// the steady propeller speed at u; pitch: the pitch model; heading: the yaw model). None when
/// the loop has no nonlinear model or the model has no stable linearisation at `u`.
pub(super) fn linearised(nonlinear: &Nonlinear, lp: Adapted, u: f64) -> Option<Vec<f64>> {
    match lp {
        Adapted::Speed => nonlinear
            .surge
            .as_ref()
            .and_then(|m| speed_from_surge(m, u))
            .map(|(k, t, _)| vec![k, t]),
        Adapted::Pitch => nonlinear
            .pitch
            .as_ref()
            .and_then(|m| pitch_from_nonlinear(m, u))
            .map(|(k, a1, a2)| vec![k, a1, a2]),
        Adapted::Heading => nonlinear
            .yaw
            .as_ref()
            .and_then(|m| heading_from_yaw(m, u))
            .map(|(k, t)| vec![k, t]),
    }
}

/// How the offline models move a loop's plant between the operating point flown and the
/// design point u0 (docs/method.md §6.1): the estimate is of the plant at the speed flown, the
/// design is at u0, and only what the offline models do not predict is a change of the vehicle.
#[derive(Debug, Clone, PartialEq)]
pub(super) enum OperatingMap {
    /// The offline nonlinear model linearised at the operating speed `u` and at `u0` (m/s),
    /// its continuous parameters at each.
    Mapped {
        u: f64,
        u0: f64,
        at_u: Vec<f64>,
        at_u0: Vec<f64>,
    },
    /// No map (no nonlinear model, or none at these speeds): the estimate is taken as the plant
    /// at u0; why, for the decision.
    Unmapped(String),
}

impl OperatingMap {
    /// The map of loop `lp` from the operating speed `u` to the design point `u0` (m/s) by the
    /// offline nonlinear models; unmapped, saying why, when they cannot give it, or when the
    /// offline plant `nominal` moved to `u` would change a sign (the bounds keep signs).
    pub(super) fn of(
        nonlinear: &Nonlinear,
        lp: Adapted,
        u: f64,
        u0: f64,
        nominal: &[f64],
    ) -> OperatingMap {
        let model = lp.nonlinear_model();
        let unmapped = |why: String| {
            OperatingMap::Unmapped(format!(
                "{why}: the estimate taken as the plant at u0 = {u0:.2} m/s (not mapped)"
            ))
        };
        if !u.is_finite() {
            return unmapped("no speed measured".into());
        }
        let (Some(at_u), Some(at_u0)) =
            (linearised(nonlinear, lp, u), linearised(nonlinear, lp, u0))
        else {
            return unmapped(format!(
                "no {model} model linearised at u = {u:.2} m/s and u0 = {u0:.2} m/s"
            ));
        };
        let map = OperatingMap::Mapped { u, u0, at_u, at_u0 };
        let centre = map.to_operating(nominal);
        let kept = centre
            .iter()
            .zip(nominal)
            .all(|(c, n)| c.is_finite() && c * n > 0.0);
        if !kept {
            return unmapped(format!(
                "the {model} model moves the offline plant to u = {u:.2} m/s across a sign"
            ));
        }
        map
    }

    /// Continuous parameters at the operating speed moved to u0: K by the ratio of the offline
    /// linearisations, K·K_nl(u0)/K_nl(u) (a change that scales the gain at u scales it at u0
    /// alike), every other parameter by their difference, c + c_nl(u0) − c_nl(u) (a lag the
    /// nonlinear model does not hold, as the propeller's inside a speed T fitted from the
    /// command, stays). Unmapped: as they are.
    pub(super) fn to_design(&self, c: &[f64]) -> Vec<f64> {
        self.moved(c, false)
    }

    /// The inverse of [`OperatingMap::to_design`]: parameters at u0 moved to the operating
    /// speed (the offline plant's prediction there).
    pub(super) fn to_operating(&self, c: &[f64]) -> Vec<f64> {
        self.moved(c, true)
    }

    fn moved(&self, c: &[f64], to_operating: bool) -> Vec<f64> {
        let OperatingMap::Mapped { at_u, at_u0, .. } = self else {
            return c.to_vec();
        };
        let (from, to) = if to_operating {
            (at_u0, at_u)
        } else {
            (at_u, at_u0)
        };
        c.iter()
            .enumerate()
            .map(|(i, v)| {
                if i == 0 {
                    v * to[0] / from[0]
                } else {
                    v + to[i] - from[i]
                }
            })
            .collect()
    }

    /// What the map did, for the decision (`the estimate at u = 1.51 m/s moved to u0 = 1.34
    /// m/s by the surge model: K ×1.021, T +0.205`).
    pub(super) fn note(&self, lp: Adapted) -> String {
        let (u, u0, at_u, at_u0) = match self {
            OperatingMap::Unmapped(why) => return why.clone(),
            OperatingMap::Mapped { u, u0, at_u, at_u0 } => (u, u0, at_u, at_u0),
        };
        let moves: Vec<String> = lp
            .parameter_names()
            .iter()
            .enumerate()
            .map(|(i, n)| {
                if i == 0 {
                    format!("{n} ×{:.3}", at_u0[0] / at_u[0])
                } else {
                    format!("{n} {:+.3}", at_u0[i] - at_u[i])
                }
            })
            .collect();
        format!(
            "the estimate at u = {u:.2} m/s moved to u0 = {u0:.2} m/s by the {} model: {}",
            lp.nonlinear_model(),
            moves.join(", ")
        )
    }
}

/// An ARX prior: θ0 and the variance of each coefficient.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Prior {
    pub theta: Vec<f64>,
    pub variance: Vec<f64>,
}

/// ARX θ0 at the row period `h` (s) from continuous parameters (the offset starts at 0), with
/// its prior σ: ±50 % on the dynamics, `scale`/20 on the offset.
pub(super) fn arx_prior(lp: Adapted, c: &[f64], scale: f64, h: f64) -> Prior {
    let (theta, mut sd): (Vec<f64>, Vec<f64>) = match lp {
        Adapted::Pitch => {
            // K/(1 + a1 s + a2 s²): z² − 2e^{σh}cos(ωh) z + e^{2σh}, B = K·(1 + a1_z + a2_z)
            // split.
            let (k, a1, a2) = (c[0], c[1], c[2]);
            let (sr, disc) = (-a1 / (2.0 * a2), a1 * a1 - 4.0 * a2);
            let (a1z, a2z) = if disc >= 0.0 {
                let d = disc.sqrt() / (2.0 * a2);
                let (z1, z2) = ((h * (sr + d)).exp(), (h * (sr - d)).exp());
                (-(z1 + z2), z1 * z2)
            } else {
                let w = (-disc).sqrt() / (2.0 * a2);
                let m = (h * sr).exp();
                (-2.0 * m * (w * h).cos(), m * m)
            };
            let b = k * (1.0 + a1z + a2z) / 2.0;
            let th = vec![a1z, a2z, b, b];
            let sd = th.iter().map(|v| 0.5 * v.abs() + 1e-6).collect();
            (th, sd)
        }
        Adapted::Speed | Adapted::Heading => {
            let z = (-h / c[1]).exp();
            let th = vec![-z, c[0] * (1.0 - z)];
            let sd = vec![0.5 * (1.0 - z) + 1e-6, 0.5 * th[1].abs() + 1e-12];
            (th, sd)
        }
    };
    let mut theta = theta;
    theta.push(0.0);
    sd.push(scale / 20.0);
    Prior {
        theta,
        variance: sd.iter().map(|s| s * s).collect(),
    }
}

/// Continuous parameters projected into their bounds.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Projected {
    pub values: Vec<f64>,
    /// What was moved, said for a person (`K 3.0000 → 1.5000`).
    pub moved: Vec<String>,
}

/// Projects the continuous parameters into ±`frac` of the offline ones (signs fixed); says
/// which were moved.
pub(super) fn project(est: &[f64], nominal: &[f64], frac: f64, names: &[String]) -> Projected {
    let mut moved = vec![];
    let values = est
        .iter()
        .zip(nominal)
        .zip(names)
        .map(|((e, n), name)| {
            let (lo, hi) = (n * (1.0 - frac), n * (1.0 + frac));
            let (lo, hi) = (lo.min(hi), lo.max(hi));
            let v = e.clamp(lo, hi);
            if v != *e {
                moved.push(format!("{name} {e:.4} → {v:.4}"));
            }
            v
        })
        .collect();
    Projected { values, moved }
}

/// The design plant's parameters after the test for a change.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Changed {
    pub values: Vec<f64>,
    /// The parameters kept at the offline plant's values (no significant change), by name.
    pub kept: Vec<String>,
}

/// The test for a change: each parameter of `c` (at the design point) within `z` standard
/// errors of the offline plant's, |c/c_offline − 1| ≤ z·σ_rel (`rel_sd`, relative to the
/// offline value), is the offline value: the data give no evidence that it changed, and a
/// redesign on its noise would move the gains for nothing. `z` = 0 keeps every estimate.
pub(super) fn changed(
    c: &[f64],
    nominal: &[f64],
    rel_sd: &[f64],
    z: f64,
    names: &[String],
) -> Changed {
    let mut kept = vec![];
    let values = c
        .iter()
        .zip(nominal)
        .zip(rel_sd)
        .zip(names)
        .map(|(((v, n), sd), name)| {
            if (v / n - 1.0).abs() <= z * sd {
                kept.push(name.clone());
                *n
            } else {
                *v
            }
        })
        .collect();
    Changed { values, kept }
}

/// The plants with one loop's plant replaced by the continuous parameters `c`. Where the offline
/// plant is second order, the adapter's first-order T is its equivalent T1 + T2 − T3: the
/// second-order model's time constants are scaled by T/T0 (its shape kept), so the margins,
/// which use the full model, see the estimated plant and not the offline one with a new gain.
pub(super) fn with_plant(plants: &Plants, lp: Adapted, c: &[f64]) -> Plants {
    let mut p = plants.clone();
    let rescaled = |so: &mut Option<SecondOrder>, t0: f64, t: f64| {
        if let Some(m) = so.as_mut() {
            *m = m.scaled(t / t0);
        }
    };
    match lp {
        Adapted::Speed => {
            if let Ok(s) = p.speed.as_mut() {
                rescaled(&mut s.second_order, s.t_s, c[1]);
                s.k = c[0];
                s.t_s = c[1];
            }
        }
        Adapted::Pitch => {
            if let Ok(s) = p.pitch.as_mut() {
                (s.k, s.a1, s.a2) = (c[0], c[1], c[2]);
            }
        }
        Adapted::Heading => {
            if let Ok(s) = p.heading.as_mut() {
                rescaled(&mut s.second_order, s.t_s, c[1]);
                s.k = c[0];
                s.t_s = c[1];
            }
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the offline speed plant is second order, an estimate's T (the first-order
    /// equivalent T1 + T2 − T3 the adapter fits) rescales T1, T2, T3 by T/T0: the plant the
    /// margins see is K·G0(s·T/T0), the offline shape on a stretched time axis, compared at three
    /// frequencies with the offline model evaluated there; before, it was K·G0(s), the offline
    /// dynamics with only the new gain.
    #[test]
    fn an_estimate_put_into_a_second_order_plant_rescales_its_time_constants() {
        use crate::tune::margins::C;
        let so = SecondOrder {
            t1_s: 1.6,
            t2_s: 0.6,
            t3_s: 0.25,
        };
        let t0 = so.t1_s + so.t2_s - so.t3_s;
        let plants: Plants = serde_json::from_value(serde_json::json!({
            "speed": {"Ok": {
                "k": 2.1e-3, "t_s": t0, "u0": 1.34, "n0_rpm": 640.0,
                "includes_propeller": true, "lag_s": null, "second_order": so,
                "from": {"model": "speed_linear", "estimator": "IV", "heldout_fit": 91.8}
            }},
            "pitch": {"Err": "-"}, "heading": {"Err": "-"}, "propeller": {"Err": "-"},
            "elevator": {"Err": "-"}, "rudder": {"Err": "-"},
            "limits": {"max_rpm": 1000.0, "min_rpm": -1000.0, "fin_limit_rad": 0.35,
                       "fin_rate_rad_s": null, "sources": [], "guessed": []},
            "speed_range_m_s": null,
            "nonlinear": {"surge": null, "pitch": null, "yaw": null, "heave": null}
        }))
        .unwrap();
        let (k, t) = (1.9e-3, 1.5);
        let s = with_plant(&plants, Adapted::Speed, &[k, t]).speed.unwrap();
        let m = s.second_order.unwrap();
        assert!((m.t1_s + m.t2_s - m.t3_s - t).abs() < 1e-12, "{m:?}");
        for w in [0.1, 0.5, 2.0] {
            let jw = C::new(0.0, w);
            let want = so.tf(jw * (t / t0)) * k;
            assert!((s.tf(jw) - want).norm() < 1e-12 * want.norm(), "ω {w}");
        }
    }

    #[test]
    fn rows_are_as_near_5_hz_as_the_control_rate_allows() {
        for (rate_hz, decimate, h) in [
            (20.0, 4, 0.2),
            (10.0, 2, 0.2),
            (50.0, 10, 0.2),
            (200.0, 40, 0.2),
            (1.0, 1, 1.0),
            (4.0, 1, 0.25),
            (12.0, 2, 1.0 / 6.0),
        ] {
            let r = RowRate::of(1.0 / rate_hz);
            assert_eq!(r.decimate, decimate, "{rate_hz} Hz");
            assert!((r.h - h).abs() < 1e-12, "{rate_hz} Hz: h {}", r.h);
        }
        // The memory in seconds is kept: 1500 rows at 5 Hz, 300 at 1 Hz.
        let lambda = 1.0 - 1.0 / 1500.0;
        let at_1_hz = RowRate::of(1.0).forgetting(lambda);
        assert!((lambda.powi(1500) - at_1_hz.powi(300)).abs() < 1e-12);
        assert!((RowRate::of(0.05).forgetting(lambda) - lambda).abs() < 1e-15);
    }

    /// A surge model u̇ = θ1u + θ2|u|u + θ3|n|n (θ as LoLo's, order of magnitude).
    fn surge() -> Nonlinear {
        let th: crate::ident::param::Named = [("th1", -0.05), ("th2", -0.25), ("th3", 9.0e-7)]
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect();
        Nonlinear {
            surge: Some(th),
            pitch: None,
            yaw: None,
            heave: None,
        }
    }

    /// The surge model linearised at u by finite differences (independent of
    /// `speed_from_surge`): n from the steady state θ1u + θ2u² + θ3n² = 0, T = −1/(∂u̇/∂u),
    /// K = (∂u̇/∂n)·T.
    fn by_differences(u: f64) -> Vec<f64> {
        let (t1, t2, t3) = (-0.05, -0.25, 9.0e-7);
        let f = |u: f64, n: f64| t1 * u + t2 * u.abs() * u + t3 * n.abs() * n;
        let n = (-(t1 * u + t2 * u * u) / t3).sqrt();
        let (du, dn) = (1e-6, 1e-3);
        let fu = (f(u + du, n) - f(u - du, n)) / (2.0 * du);
        let fn_ = (f(u, n + dn) - f(u, n - dn)) / (2.0 * dn);
        vec![-fn_ / fu, -1.0 / fu]
    }

    /// The map against the surge model linearised by hand at two speeds: an estimate equal to
    /// the offline linearisation at the speed flown maps to the one at u0, and a speed plant
    /// fitted from the command (a propeller lag of 0.5 s inside T) keeps its lag; the inverse
    /// undoes it. Tolerance 1e-6 relative: the finite differences' error.
    #[test]
    fn an_estimate_the_offline_models_predict_maps_to_the_offline_plant_at_u0() {
        let (u, u0) = (1.51, 1.34);
        let (at_u, at_u0) = (by_differences(u), by_differences(u0));
        assert!(at_u[1] < at_u0[1], "faster at speed: {at_u:?} {at_u0:?}");
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x / y - 1.0).abs() < 1e-6);
        let map = OperatingMap::of(&surge(), Adapted::Speed, u, u0, &at_u0);
        assert!(matches!(map, OperatingMap::Mapped { .. }), "{map:?}");
        assert!(close(&map.to_design(&at_u), &at_u0), "{map:?}");
        assert!(close(&map.to_operating(&at_u0), &at_u));
        let lag = 0.5;
        let from_command = vec![at_u0[0], at_u0[1] + lag];
        let map = OperatingMap::of(&surge(), Adapted::Speed, u, u0, &from_command);
        let estimate = vec![at_u[0], at_u[1] + lag];
        assert!(close(&map.to_design(&estimate), &from_command));
        // A change the models do not predict stays: 20 % less gain at u is 20 % less at u0.
        let lost = map.to_design(&[0.8 * estimate[0], estimate[1]]);
        assert!((lost[0] / from_command[0] - 0.8).abs() < 1e-6, "{lost:?}");
        assert!(map.note(Adapted::Speed).starts_with(
            "the estimate at u = 1.51 m/s moved to u0 = 1.34 m/s by the surge model: K ×"
        ));
    }

    /// Fin authority ∝ u²: the pitch model's K moves by (u0/u)², a1 and a2 not at all; without
    /// a model (or a speed) there is no map, and the decision says so.
    #[test]
    fn the_pitch_gain_moves_with_the_square_of_the_speed_and_no_model_means_no_map() {
        let th: crate::ident::param::Named = [("th1", -2.0), ("th3", -1.5), ("th4", -0.8)]
            .iter()
            .map(|(k, v)| (k.to_string(), *v))
            .collect();
        let nl = Nonlinear {
            pitch: Some(th),
            ..surge()
        };
        let nominal = [-0.53, 1.33, 0.67];
        let map = OperatingMap::of(&nl, Adapted::Pitch, 1.5, 1.2, &nominal);
        let d = map.to_design(&[-0.8, 1.4, 0.7]);
        assert!(
            (d[0] - -0.8 * (1.2f64 / 1.5).powi(2)).abs() < 1e-12,
            "{d:?}"
        );
        assert!(
            (d[1] - 1.4).abs() < 1e-12 && (d[2] - 0.7).abs() < 1e-12,
            "{d:?}"
        );
        for (nl, u) in [(surge(), 1.5), (nl, f64::NAN)] {
            let none = OperatingMap::of(&nl, Adapted::Heading, u, 1.2, &[0.1, 2.0]);
            let OperatingMap::Unmapped(why) = &none else {
                panic!("mapped: {none:?}")
            };
            assert!(
                why.ends_with("the estimate taken as the plant at u0 = 1.20 m/s (not mapped)"),
                "{why}"
            );
            assert_eq!(none.to_design(&[0.2, 3.0]), vec![0.2, 3.0]);
        }
    }

    /// The test for a change against the rule written out: K 3 % off with σ 2 % is within 2σ
    /// (kept at the offline 1.0), T 10 % off is not (the estimate, 2.2); with z = 0 nothing is
    /// kept.
    #[test]
    fn a_parameter_within_its_standard_errors_of_the_offline_one_is_the_offline_one() {
        let n = Adapted::Speed.parameter_names();
        let c = changed(&[1.03, 2.2], &[1.0, 2.0], &[0.02, 0.02], 2.0, &n);
        assert_eq!(c.values, vec![1.0, 2.2]);
        assert_eq!(c.kept, vec!["K".to_string()]);
        let c = changed(&[1.03, 2.2], &[1.0, 2.0], &[0.02, 0.02], 0.0, &n);
        assert_eq!(c.values, vec![1.03, 2.2]);
        assert!(c.kept.is_empty());
    }

    #[test]
    fn projection_keeps_the_bounds() {
        let n = Adapted::Heading.parameter_names();
        let p = project(&[3.0, -1.0], &[1.0, 2.0], 0.5, &n);
        assert_eq!(p.values, vec![1.5, 1.0]);
        assert_eq!(p.moved.len(), 2);
    }

    #[test]
    fn every_adapted_loop_is_its_loop_and_depth_is_not_adapted() {
        for a in [Adapted::Speed, Adapted::Pitch, Adapted::Heading] {
            assert_eq!(Adapted::of(a.as_loop()), Some(a));
            assert_eq!(
                a.continuous_order().len(),
                a.parameter_names().len(),
                "{a:?}"
            );
        }
        assert_eq!(Adapted::of(Loop::Depth), None);
    }
}
