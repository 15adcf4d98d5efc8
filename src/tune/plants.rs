//! The plants the loops are designed on, taken from the models file, and the gate that refuses
//! a loop whose model is unusable (docs/method.md §7 step 3), saying which experiment would fix it.

use serde::{Deserialize, Serialize};

use super::margins::C;
use super::spec::Spec;
use crate::base::Loop;
use crate::ident::models::{Estimator, EstimatorResult, ModelEstimate, Models, Named};

/// Which estimate a loop model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub model: String,
    pub estimator: String,
    pub heldout_fit: Option<f64>,
}

/// Speed: K/(1 + sT) from both propellers (RPM) to u (m/s), at u0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedPlant {
    pub k: f64,
    pub t_s: f64,
    pub u0: f64,
    /// Steady propeller speed at u0, RPM (for the feedforward).
    pub n0_rpm: f64,
    /// Whether K/(1 + sT) is from the propeller *command* (an ARX model: the propeller lag is
    /// inside it) or from the propeller speed (the linearised surge model: it is not).
    pub includes_propeller: bool,
    /// The propeller's lag τ_n, s, where it belongs inside the plant the design sees: the plant
    /// is from the propeller speed and τ_n is comparable to T (`lag_is_comparable`), so the
    /// design's plant is K/((1 + sT)(1 + sτ_n)). None where the lag is inside the fitted model
    /// already, or small enough beside T for the first-order plant.
    #[serde(default)]
    pub lag_s: Option<f64>,
    /// The second-order model, where the data chose it (from the command: the surge behind the
    /// propeller's lag); `t_s` is then its first-order equivalent.
    #[serde(default)]
    pub second_order: Option<SecondOrder>,
    pub from: Provenance,
}

/// τ_n/T at and above which the propeller's lag goes inside the speed plant. At the surge pole's
/// own frequency 1/T a lag of T/2 costs atan(1/2) = 27° of phase and 11 % of gain, which the
/// first-order plant does not know of and the designs' zeros and poles (set at the scale of 1/T)
/// feel; a lag below T/2 costs less there, and the bandwidth rule ω ≤ 1/(4τ_n) keeps its phase
/// at the crossover under atan(1/4) = 14°. LoLo's 0.5 s lag beside its 1.7–2.4 s surge stays
/// outside (τ_n/T ≤ 0.29); a small vehicle's 1 s lag beside a 0.7–0.9 s surge goes in.
pub const LAG_COMPARABLE: f64 = 0.5;

/// Whether a lag of `lag_s` belongs inside a first-order plant of time constant `t_s` (both s).
pub fn lag_is_comparable(lag_s: f64, t_s: f64) -> bool {
    lag_s.is_finite() && t_s > 0.0 && lag_s >= LAG_COMPARABLE * t_s
}

/// The poles and the zero of a second-order loop model K(1 + T3 s)/((1 + T1 s)(1 + T2 s)), s,
/// where the data chose it over the first order (docs/method.md §3.3; for heading, Nomoto's
/// second-order model). The plant's `t_s` is then the first-order equivalent T = T1 + T2 − T3
/// (Nomoto's reduction: the same low-frequency phase lag, Fossen 2011 eq. 7.37) that the design
/// formulas take; the margins use the full model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SecondOrder {
    pub t1_s: f64,
    pub t2_s: f64,
    pub t3_s: f64,
}

impl SecondOrder {
    /// The model with every time constant × `ratio`: the same shape on a time axis stretched by
    /// `ratio`, G(ratio·s), so its first-order equivalent T1 + T2 − T3 is `ratio` times as long.
    pub fn scaled(&self, ratio: f64) -> SecondOrder {
        SecondOrder {
            t1_s: self.t1_s * ratio,
            t2_s: self.t2_s * ratio,
            t3_s: self.t3_s * ratio,
        }
    }

    /// The model's T1, T2, T3 where the estimate is of the second-order form.
    fn of(r: &EstimatorResult) -> Option<SecondOrder> {
        Some(SecondOrder {
            t1_s: r.value("T1")?,
            t2_s: r.value("T2")?,
            t3_s: r.value("T3")?,
        })
    }

    /// Nomoto's first-order equivalent T1 + T2 − T3, s.
    pub fn reduced_t_s(&self) -> f64 {
        self.t1_s + self.t2_s - self.t3_s
    }

    /// (1 + T3 s)/((1 + T1 s)(1 + T2 s)) at `s`.
    pub fn tf(&self, s: C) -> C {
        (s * self.t3_s + 1.0) / ((s * self.t1_s + 1.0) * (s * self.t2_s + 1.0))
    }
}

impl SpeedPlant {
    /// The plant from its input (the propeller command or speed, RPM) to u (m/s) at `s`:
    /// K/(1 + sT), or the second-order model where the data chose it. The propeller's lag is
    /// not in it unless the model was fitted from the command.
    pub fn tf(&self, s: C) -> C {
        match &self.second_order {
            Some(so) => so.tf(s) * self.k,
            None => C::new(self.k, 0.0) / (s * self.t_s + 1.0),
        }
    }
}

impl HeadingPlant {
    /// ψ/δr at `s`: K/(s(1 + sT)), or K(1 + T3 s)/(s(1 + T1 s)(1 + T2 s)) where the data chose
    /// Nomoto's second-order model.
    pub fn tf(&self, s: C) -> C {
        match &self.second_order {
            Some(so) => so.tf(s) * self.k / s,
            None => C::new(self.k, 0.0) / (s * (s * self.t_s + 1.0)),
        }
    }
}

/// Pitch: K/(1 + a1 s + a2 s²) from δe (rad) to θ (rad), at u0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PitchPlant {
    pub k: f64,
    pub a1: f64,
    pub a2: f64,
    pub u0: f64,
    pub from: Provenance,
}

/// Heading: K/(s(1 + sT)) from δr (rad) to ψ (rad), at u0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeadingPlant {
    pub k: f64,
    pub t_s: f64,
    pub u0: f64,
    /// Nomoto's second-order model, where the data chose it; `t_s` is then T1 + T2 − T3.
    #[serde(default)]
    pub second_order: Option<SecondOrder>,
    pub from: Provenance,
}

/// An actuator's identified (or given) dynamics (Andersson (2019) eqs. 2.32–2.33): a first-order lag or the
/// second-order servo, a dead time, a rate limit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ActuatorModel {
    /// 1: x' = (x_ref(t − T_d) − x)/τ; 2: x'' = (−x' + k(x_ref(t − T_d) − x))/τ.
    pub order: u8,
    pub tau_s: f64,
    /// Servo k of Andersson (2019) eq. 2.33 (order 2), 1/s.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub k: f64,
    /// Time to 63 % of a unit step after the dead time, s.
    pub time_constant_s: f64,
    pub delay_s: f64,
    pub rate_limit: Option<f64>,
    /// Where it comes from.
    pub source: String,
}

impl ActuatorModel {
    /// Its transfer function at s, the dead time included.
    pub fn tf(&self, s: C) -> C {
        let core = if self.order == 2 {
            C::new(self.k, 0.0) / (s * s * self.tau_s + s + self.k)
        } else {
            C::new(1.0, 0.0) / (s * self.tau_s + 1.0)
        };
        core * (-s * self.delay_s).exp()
    }
    /// Its bandwidth 1/(T63 + T_d), rad/s.
    pub fn bandwidth(&self) -> f64 {
        1.0 / (self.time_constant_s + self.delay_s)
    }
}

/// The vehicle's limits the designs respect, each with where it came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VehicleLimits {
    pub max_rpm: f64,
    pub min_rpm: f64,
    pub fin_limit_rad: f64,
    pub fin_rate_rad_s: Option<f64>,
    /// `max_rpm = 1000 RPM (the spec)`, … one line per limit.
    pub sources: Vec<String>,
    /// Limits that were not declared anywhere and were read off the log instead.
    pub guessed: Vec<String>,
}

/// The identified nonlinear models (chosen estimates' parameters by name), for closed-loop
/// simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Nonlinear {
    pub surge: Option<Named>,
    pub pitch: Option<Named>,
    pub yaw: Option<Named>,
    pub heave: Option<Named>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plants {
    pub speed: Result<SpeedPlant, String>,
    pub pitch: Result<PitchPlant, String>,
    pub heading: Result<HeadingPlant, String>,
    pub propeller: Result<ActuatorModel, String>,
    pub elevator: Result<ActuatorModel, String>,
    pub rudder: Result<ActuatorModel, String>,
    pub limits: VehicleLimits,
    /// The speed range the log's speed maneuvers covered, m/s.
    pub speed_range_m_s: Option<[f64; 2]>,
    pub nonlinear: Nonlinear,
    /// Number of propellers the log carries (None: not known, taken as two).
    #[serde(default)]
    pub propellers: Option<u32>,
    /// The largest propeller command range the log flew, RPM.
    #[serde(default)]
    pub rpm_command_range: Option<[f64; 2]>,
}

/// What to record to fix a loop's model (the depth loop is designed on the pitch model).
fn remedy(lp: Loop) -> &'static str {
    match lp {
        Loop::Speed => "re-run the speed maneuver (RTS on both propellers, plan autotune) longer or over a wider RPM range",
        Loop::Pitch | Loop::Depth => "re-run the pitch maneuver (RTS on the elevator) longer or with a larger elevator amplitude",
        Loop::Heading => "re-run the yaw maneuver (RTS on the rudder) longer or with a larger rudder amplitude",
    }
}

/// The better of the loop's linear estimates: the linearised nonlinear model when it simulates
/// the loop's output at least as well on held-out data as the ARX model does (within a point).
/// Each is judged by its own held-out Fit on the loop's data.
fn pick<'a>(
    lin: &'a ModelEstimate,
    nl: Option<&ModelEstimate>,
) -> Option<(&'a EstimatorResult, Provenance)> {
    let arx = lin.chosen_result();
    let arx_fit = arx.and_then(|r| r.fit.heldout_mean);
    let linearised = lin.result(Estimator::Linearised);
    let lin_fit = linearised.and_then(|r| r.fit.heldout_mean);
    match (linearised, lin_fit, arx, arx_fit) {
        (Some(l), Some(nf), _, af) if af.is_none_or(|af| nf >= af - 1.0) => Some((
            l,
            Provenance {
                model: nl.map(|m| m.model.clone()).unwrap_or_default(),
                estimator: format!(
                    "{} linearised at u0",
                    nl.and_then(|m| m.chosen).map(|e| e.as_str()).unwrap_or("")
                ),
                heldout_fit: Some(nf),
            },
        )),
        (_, _, Some(a), af) => Some((
            a,
            Provenance {
                model: lin.model.clone(),
                estimator: format!("ARX {}", a.estimator.as_str()),
                heldout_fit: af,
            },
        )),
        _ => None,
    }
}

/// The speed a linearising law is designed at, m/s: the operating speed of the loop's linear
/// model `linear` (the log's), else `fallback`; or why there is none (`model` names the law's).
pub(super) fn law_speed(
    models: &Models,
    linear: &str,
    fallback: Option<f64>,
    model: &str,
) -> Result<f64, String> {
    models
        .get(linear)
        .and_then(|m| m.operating_speed_m_s)
        .or(fallback)
        .filter(|u| *u > 0.05)
        .ok_or_else(|| format!("the {model} model's operating speed is unknown"))
}

/// A nonlinear model a linearising law is designed on: its chosen estimate and where it came
/// from, gated as the linear models are (held-out Fit, the relative σ of `keys`).
pub(super) fn law_model<'a>(
    models: &'a Models,
    name: &str,
    lp: Loop,
    keys: &[&str],
    spec: &Spec,
) -> Result<(&'a EstimatorResult, Provenance), String> {
    let me = models
        .get(name)
        .filter(|me| me.error.is_none())
        .ok_or_else(|| format!("the {name} model was not estimated"))?;
    let r = me
        .chosen_result()
        .ok_or_else(|| format!("the {name} model has no estimate"))?;
    let from = Provenance {
        model: name.into(),
        estimator: me.chosen.map(|e| e.as_str()).unwrap_or("").to_string(),
        heldout_fit: r.fit.heldout_mean,
    };
    gate(lp, r, &from, keys, spec)?;
    Ok((r, from))
}

/// Gate: the held-out Fit and the relative standard errors of the key parameters, both of the
/// model the loop is designed on. No held-out Fit, or an unknown σ, refuses too.
pub(super) fn gate(
    loop_name: Loop,
    r: &EstimatorResult,
    from: &Provenance,
    keys: &[&str],
    spec: &Spec,
) -> Result<(), String> {
    let what = format!("the model ({} {})", from.model, from.estimator);
    match from.heldout_fit {
        None => {
            return Err(format!(
                "{loop_name}: {what} has no held-out Fit (too little data to hold any out, or its simulation diverged), so it cannot be judged; {}",
                remedy(loop_name)
            ))
        }
        Some(f) if !(f >= spec.gates.min_heldout_fit) => {
            return Err(format!(
                "{loop_name}: {what} scores a held-out Fit of {f:.1} % < {:.0} %; {}",
                spec.gates.min_heldout_fit,
                remedy(loop_name)
            ))
        }
        _ => {}
    }
    for k in keys {
        let Some(p) = r.param(k) else {
            return Err(format!("{loop_name}: {what} has no parameter {k}"));
        };
        let rel = p.std_err / p.value.abs();
        if !rel.is_finite() {
            return Err(format!(
                "{loop_name}: parameter {k} = {:.4} of {what} has no usable standard error (σ = {}); {}",
                p.value,
                p.std_err,
                remedy(loop_name)
            ));
        }
        if rel > spec.gates.max_relative_std {
            return Err(format!(
                "{loop_name}: parameter {k} = {:.4} ± {:.4} is too uncertain ({:.0} % > {:.0} %); {}",
                p.value,
                p.std_err,
                100.0 * rel,
                100.0 * spec.gates.max_relative_std,
                remedy(loop_name)
            ));
        }
    }
    Ok(())
}

fn model<'a>(m: &'a Models, name: &str) -> Result<&'a ModelEstimate, String> {
    let me = m
        .get(name)
        .ok_or_else(|| format!("the models file has no `{name}` model"))?;
    if let Some(e) = &me.error {
        return Err(format!("{name}: not estimated: {e}"));
    }
    Ok(me)
}

/// The speed plant; `propeller_lag_s` is the identified (or given) propeller's 63 % time.
fn speed_plant(
    m: &Models,
    spec: &Spec,
    propeller_lag_s: Option<f64>,
) -> Result<SpeedPlant, String> {
    let lin = model(m, "speed_linear").map_err(|e| format!("{e}; {}", remedy(Loop::Speed)))?;
    let surge = m.get("surge");
    let (r, from) = pick(lin, surge)
        .ok_or_else(|| format!("speed: no usable linear model; {}", remedy(Loop::Speed)))?;
    gate(Loop::Speed, r, &from, &["K", "tau"], spec)?;
    let (k, t) = (
        r.value("K").unwrap_or(f64::NAN),
        r.value("tau").unwrap_or(f64::NAN),
    );
    let u0 = lin.operating_speed_m_s.unwrap_or(f64::NAN);
    if !(t > 0.0 && k > 0.0) {
        return Err(format!(
            "speed: the model is unstable or has the wrong sign where it must not (K = {k:.4}, T = {t:.3} s); {}",
            remedy(Loop::Speed)
        ));
    }
    let n0 = r
        .value("n0")
        .or_else(|| {
            surge
                .and_then(|s| s.chosen_result())
                .and_then(|s| crate::ident::linear::speed_from_surge(&s.named(), u0))
                .map(|v| v.2)
        })
        .unwrap_or(u0 / k);
    let includes_propeller = r.estimator != Estimator::Linearised;
    Ok(SpeedPlant {
        k,
        t_s: t,
        u0,
        n0_rpm: n0,
        includes_propeller,
        lag_s: propeller_lag_s.filter(|lag| !includes_propeller && lag_is_comparable(*lag, t)),
        second_order: SecondOrder::of(r),
        from,
    })
}

fn pitch_plant(m: &Models, spec: &Spec) -> Result<PitchPlant, String> {
    let lin = model(m, "pitch_linear").map_err(|e| format!("{e}; {}", remedy(Loop::Pitch)))?;
    let (r, from) = pick(lin, m.get("pitch"))
        .ok_or_else(|| format!("pitch: no usable linear model; {}", remedy(Loop::Pitch)))?;
    gate(Loop::Pitch, r, &from, &["K", "a1", "a2"], spec)?;
    let (k, a1, a2) = (
        r.value("K").unwrap_or(f64::NAN),
        r.value("a1").unwrap_or(f64::NAN),
        r.value("a2").unwrap_or(f64::NAN),
    );
    if !(a1 > 0.0 && a2 > 0.0 && k.is_finite() && k != 0.0) {
        return Err(format!(
            "pitch: the model is unstable where it should not be (restoring moment): a1 = {a1:.3} s, a2 = {a2:.3} s²; {}",
            remedy(Loop::Pitch)
        ));
    }
    Ok(PitchPlant {
        k,
        a1,
        a2,
        u0: lin.operating_speed_m_s.unwrap_or(f64::NAN),
        from,
    })
}

fn heading_plant(m: &Models, spec: &Spec) -> Result<HeadingPlant, String> {
    let lin = model(m, "heading_linear").map_err(|e| format!("{e}; {}", remedy(Loop::Heading)))?;
    let (r, from) = pick(lin, m.get("yaw"))
        .ok_or_else(|| format!("heading: no usable linear model; {}", remedy(Loop::Heading)))?;
    gate(Loop::Heading, r, &from, &["K", "tau"], spec)?;
    let (k, t) = (
        r.value("K").unwrap_or(f64::NAN),
        r.value("tau").unwrap_or(f64::NAN),
    );
    if !(t > 0.0 && k.is_finite() && k != 0.0) {
        return Err(format!(
            "heading: the yaw-rate model is unstable where it should not be (T = {t:.3} s); {}",
            remedy(Loop::Heading)
        ));
    }
    Ok(HeadingPlant {
        k,
        t_s: t,
        u0: lin.operating_speed_m_s.unwrap_or(f64::NAN),
        second_order: SecondOrder::of(r),
        from,
    })
}

/// An actuator's model: the identified one (the structure chosen from the data), else the
/// constants the spec gives, else none (its loops refuse).
fn actuator(
    m: &Models,
    names: &[&str],
    given: (Option<f64>, Option<f64>),
    what: &str,
    remedy: &str,
) -> Result<ActuatorModel, String> {
    let mut why = Vec::new();
    let mut found = Vec::new();
    for name in names {
        let me = match model(m, name) {
            Ok(me) => me,
            Err(e) => {
                why.push(e);
                continue;
            }
        };
        let Some(r) = me.chosen_result() else {
            why.push(format!("{name}: no estimate"));
            continue;
        };
        let t63 = r
            .value("time_constant_s")
            .filter(|t| t.is_finite() && *t > 0.0);
        let Some(t63) = t63 else {
            why.push(format!(
                "{name}: no time constant could be read off its model"
            ));
            continue;
        };
        let order = if r.value("k").is_some() { 2 } else { 1 };
        found.push(ActuatorModel {
            order,
            tau_s: r.value("tau").unwrap_or(t63),
            k: r.value("k").unwrap_or(f64::NAN),
            time_constant_s: t63,
            delay_s: r.value("delay_s").unwrap_or(0.0),
            rate_limit: r.value("rate_limit"),
            source: format!(
                "identified ({name}, {} {}, held-out Fit {})",
                me.chosen.map(|e| e.as_str()).unwrap_or(""),
                if order == 2 {
                    "second order"
                } else {
                    "first order"
                },
                r.fit
                    .heldout_mean
                    .map(|f| format!("{f:.1} %"))
                    .unwrap_or_else(|| "—".into())
            ),
        });
    }
    // Two propellers: the slower one (the conservative choice for margins).
    if let Some(a) = found
        .into_iter()
        .max_by(|a, b| (a.time_constant_s + a.delay_s).total_cmp(&(b.time_constant_s + b.delay_s)))
    {
        return Ok(a);
    }
    if let (Some(t), d) = given {
        return Ok(ActuatorModel {
            order: 1,
            tau_s: t,
            k: f64::NAN,
            time_constant_s: t,
            delay_s: d.unwrap_or(0.0),
            rate_limit: None,
            source: "given in the spec's [actuators] (not identified)".into(),
        });
    }
    Err(format!(
        "the {what} could not be identified ({}); {remedy}, or give its time constant in the spec's [actuators]",
        why.join("; ")
    ))
}

/// A number with the digits that matter.
pub fn short(v: f64) -> String {
    if v == 0.0 || !v.is_finite() {
        format!("{v}")
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else if v.abs() >= 0.01 {
        format!("{v:.3}")
    } else {
        format!("{v:.2e}")
    }
}

/// The vehicle's limits: the spec's, else the declared ones (topic map or log metadata), else
/// the largest commands the log holds, said so.
fn limits(m: &Models, spec: &Spec, fin_rate_identified: Option<f64>) -> VehicleLimits {
    let declared = m.declared_limits.as_ref();
    let mut sources = Vec::new();
    let mut guessed = Vec::new();
    let mut pick = |name: &str,
                    unit: &str,
                    from_spec: Option<f64>,
                    from_decl: Option<f64>,
                    from_log: Option<(f64, &str)>|
     -> Option<f64> {
        let (v, src) = if let Some(v) = from_spec {
            (v, "the spec".to_string())
        } else if let Some(v) = from_decl {
            (v, declared.map(|d| d.source.clone()).unwrap_or_default())
        } else if let Some((v, how)) = from_log {
            guessed.push(format!(
                "{name} = {v:.4} {unit}: {how} (no limit declared: give it in [limits])"
            ));
            (v, how.to_string())
        } else {
            return None;
        };
        sources.push(format!("{name} = {} {unit} ({src})", short(v)));
        Some(v)
    };
    let d = declared.map(|d| d.limits.clone()).unwrap_or_default();
    let obs = &m.observed;
    let max_rpm = pick(
        "max_rpm",
        "RPM",
        spec.limits.max_rpm,
        d.max_rpm,
        obs.rpm_command_range.map(|r| {
            (
                r[1].abs().max(r[0].abs()),
                "the largest propeller command in the log",
            )
        }),
    )
    .unwrap_or(f64::NAN);
    let min_rpm = pick(
        "min_rpm",
        "RPM",
        spec.limits.min_rpm,
        d.min_rpm,
        obs.rpm_command_range.map(|r| {
            (
                r[0].min(0.0),
                "the lowest propeller command in the log, or 0",
            )
        }),
    )
    .unwrap_or(0.0);
    let fin_limit_deg = pick(
        "fin_limit_deg",
        "deg",
        spec.limits.fin_limit_deg,
        d.fin_limit_deg,
        obs.fin_command_max_deg
            .map(|v| (v, "the largest fin command in the log")),
    )
    .unwrap_or(f64::NAN);
    let fin_rate = pick(
        "fin_rate_deg_s",
        "deg/s",
        spec.limits.fin_rate_deg_s,
        d.fin_rate_deg_s,
        None,
    )
    .map(|v| v.to_radians())
    .or(fin_rate_identified);
    if spec.limits.fin_rate_deg_s.is_none() && d.fin_rate_deg_s.is_none() {
        if let Some(r) = fin_rate_identified {
            sources.push(format!(
                "fin_rate_deg_s = {:.1} deg/s (identified from the fin feedback)",
                r.to_degrees()
            ));
            guessed.push(format!(
                "fin_rate_deg_s = {:.4} deg/s: identified from the fin feedback (no limit declared: give it in [limits])",
                r.to_degrees()
            ));
        }
    }
    VehicleLimits {
        max_rpm,
        min_rpm,
        fin_limit_rad: fin_limit_deg.to_radians(),
        fin_rate_rad_s: fin_rate,
        sources,
        guessed,
    }
}

impl Plants {
    pub fn from_models(m: &Models, spec: &Spec) -> Plants {
        let a = &spec.actuators;
        let propeller = actuator(
            m,
            &["propeller1", "propeller2"],
            (a.propeller_time_constant_s, a.propeller_delay_s),
            "propeller",
            "record the speed maneuver with the propeller speed feedback logged",
        );
        let fin = |name: &str| {
            actuator(
                m,
                &[name],
                (a.fin_time_constant_s, a.fin_delay_s),
                name,
                "record the fin maneuver with the fin angle feedback logged",
            )
        };
        let (elevator, rudder) = (fin("elevator"), fin("rudder"));
        let rate = [&elevator, &rudder]
            .iter()
            .filter_map(|r| r.as_ref().ok().and_then(|a| a.rate_limit))
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.min(v))));
        let nl = |name: &str| {
            m.get(name)
                .filter(|me| me.error.is_none())
                .and_then(|me| me.chosen_result())
                .map(|r| r.named())
        };
        Plants {
            speed: speed_plant(m, spec, propeller.as_ref().ok().map(|p| p.time_constant_s)),
            pitch: pitch_plant(m, spec),
            heading: heading_plant(m, spec),
            propeller,
            elevator,
            rudder,
            limits: limits(m, spec, rate),
            speed_range_m_s: m.observed.speed_range_m_s,
            propellers: m.observed.propellers,
            rpm_command_range: m.observed.rpm_command_range,
            nonlinear: Nonlinear {
                surge: nl("surge"),
                pitch: nl("pitch"),
                yaw: nl("yaw"),
                heave: nl("heave"),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nomotos_reduction_keeps_the_low_frequency_phase_and_the_full_model_is_what_tf_gives() {
        // (1 + T3 s)/((1 + T1 s)(1 + T2 s)) against 1/(1 + T s), T = T1 + T2 − T3: the phase
        // of both is −ω(T1 + T2 − T3) + O(ω³) (Fossen 2011 eq. 7.37), so at ω = 1e-3 rad/s
        // they agree to ~1e-9 rad; at ω = 1 rad/s the full model differs (T2 = 0.8 s matters).
        let so = SecondOrder {
            t1_s: 3.0,
            t2_s: 0.8,
            t3_s: 0.3,
        };
        let t = so.reduced_t_s();
        assert!((t - 3.5).abs() < 1e-12);
        let plant = HeadingPlant {
            k: 0.5,
            t_s: t,
            u0: 1.5,
            second_order: Some(so),
            from: Provenance {
                model: "heading_linear".into(),
                estimator: "ARX IV".into(),
                heldout_fit: Some(90.0),
            },
        };
        let first = HeadingPlant {
            second_order: None,
            ..plant.clone()
        };
        let phase = |p: &HeadingPlant, w: f64| p.tf(C::new(0.0, w)).arg();
        assert!((phase(&plant, 1e-3) - phase(&first, 1e-3)).abs() < 1e-8);
        // The full model, evaluated independently: K(1 + T3 jω)/(jω(1 + T1 jω)(1 + T2 jω)).
        let w = 1.0;
        let s = C::new(0.0, w);
        let want = C::new(0.5, 0.0) * (C::new(1.0, 0.3 * w))
            / (s * C::new(1.0, 3.0 * w) * C::new(1.0, 0.8 * w));
        assert!((plant.tf(s) - want).norm() < 1e-12 * want.norm());
        assert!((phase(&plant, w) - phase(&first, w)).abs() > 0.1);
    }

    #[test]
    fn a_propeller_lag_goes_inside_the_speed_plant_from_half_the_surge_time_constant() {
        // LoLo: 0.5 s beside 1.7–2.4 s stays out; the agile vehicle's 1.0 s beside 0.6–0.9 s
        // goes in; the boundary is τ_n = T/2.
        assert!(!lag_is_comparable(0.5, 1.71));
        assert!(lag_is_comparable(1.0, 0.74));
        assert!(lag_is_comparable(0.5, 1.0));
        assert!(!lag_is_comparable(0.499, 1.0));
        assert!(!lag_is_comparable(f64::NAN, 1.0));
    }
}
