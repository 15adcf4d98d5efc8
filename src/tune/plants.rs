//! The plants the loops are designed on, taken from the models file, and the gate that refuses
//! a loop whose model is unusable (METHOD.md §7 step 3), saying which experiment would fix it.

use serde::{Deserialize, Serialize};

use super::spec::Spec;
use crate::ident::models::{Estimator, EstimatorResult, ModelEstimate, Models};

/// Which estimate a loop model came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub model: String,
    pub estimator: String,
    pub heldout_fit: Option<f64>,
}

/// Speed: K/(1 + sT) from both propellers' command (RPM) to u (m/s), at u0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpeedPlant {
    pub k: f64,
    pub t_s: f64,
    pub u0: f64,
    /// Steady propeller speed at u0, RPM (for the feedforward).
    pub n0_rpm: f64,
    pub from: Provenance,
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
    pub from: Provenance,
}

/// Actuator dynamics (seed 2.32–2.33) and limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Actuators {
    pub propeller_tau_s: f64,
    pub fin_tau_s: f64,
    pub fin_k: f64,
    pub fin_rate_limit_rad_s: Option<f64>,
    pub fin_limit_rad: f64,
    pub max_rpm: f64,
}

/// The identified nonlinear models (chosen estimates' θ), for closed-loop simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Nonlinear {
    pub surge: Option<Vec<f64>>,
    pub pitch: Option<Vec<f64>>,
    pub yaw: Option<Vec<f64>>,
    pub heave: Option<Vec<f64>>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Plants {
    pub speed: Result<SpeedPlant, String>,
    pub pitch: Result<PitchPlant, String>,
    pub heading: Result<HeadingPlant, String>,
    pub actuators: Actuators,
    pub nonlinear: Nonlinear,
}

/// What to record to fix a loop's model.
fn remedy(loop_name: &str) -> &'static str {
    match loop_name {
        "speed" => "re-run the speed maneuver (RTS on both propellers, plan autotune) longer or over a wider RPM range",
        "pitch" => "re-run the pitch maneuver (RTS on the elevator) longer or with a larger elevator amplitude",
        _ => "re-run the yaw maneuver (RTS on the rudder) longer or with a larger rudder amplitude",
    }
}

fn theta(r: &EstimatorResult) -> Vec<f64> {
    r.params.iter().map(|p| p.value).collect()
}

/// The better of the loop's linear estimates: the linearised nonlinear model when that model
/// simulates the loop's output at least as well on held-out data as the ARX model does.
fn pick<'a>(
    lin: &'a ModelEstimate,
    nl: Option<&'a ModelEstimate>,
) -> Option<(&'a EstimatorResult, Provenance)> {
    let arx = lin.chosen_result();
    let arx_fit = arx.and_then(|r| r.fit.heldout_mean);
    let linearised = lin.result(Estimator::Linearised);
    let nl_fit = nl
        .and_then(|m| m.chosen_result())
        .and_then(|r| r.fit.heldout_mean);
    match (linearised, nl_fit, arx, arx_fit) {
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

/// Gate: held-out Fit and the relative standard errors of the key parameters.
fn gate(
    loop_name: &str,
    lin: &ModelEstimate,
    r: &EstimatorResult,
    from: &Provenance,
    keys: &[&str],
    spec: &Spec,
) -> Result<(), String> {
    if let Some(f) = from.heldout_fit {
        if f < spec.gates.min_heldout_fit {
            return Err(format!(
                "{loop_name}: the model ({} {}) scores a held-out Fit of {f:.1} % < {:.0} %; {}",
                from.model,
                from.estimator,
                spec.gates.min_heldout_fit,
                remedy(loop_name)
            ));
        }
    }
    // σ of the linearised values are not propagated: judge them by the ARX estimate's σ.
    let sigma_source = if r.estimator == Estimator::Linearised {
        lin.chosen_result().unwrap_or(r)
    } else {
        r
    };
    for k in keys {
        if let Some(p) = sigma_source.param(k) {
            let rel = p.std_err / p.value.abs();
            if rel.is_finite() && rel > spec.gates.max_relative_std {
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

fn speed_plant(m: &Models, spec: &Spec) -> Result<SpeedPlant, String> {
    let lin = model(m, "speed_linear").map_err(|e| format!("{e}; {}", remedy("speed")))?;
    let surge = m.get("surge");
    let (r, from) = pick(lin, surge)
        .ok_or_else(|| format!("speed: no usable linear model; {}", remedy("speed")))?;
    gate("speed", lin, r, &from, &["K", "tau"], spec)?;
    let (k, t) = (
        r.value("K").unwrap_or(f64::NAN),
        r.value("tau").unwrap_or(f64::NAN),
    );
    let u0 = lin.operating_speed_m_s.unwrap_or(f64::NAN);
    if !(t > 0.0 && k > 0.0) {
        return Err(format!(
            "speed: the model is unstable or has the wrong sign where it must not (K = {k:.4}, T = {t:.3} s); {}",
            remedy("speed")
        ));
    }
    let n0 = r
        .value("n0")
        .or_else(|| {
            surge
                .and_then(|s| s.chosen_result())
                .and_then(|s| crate::ident::linear::speed_from_surge(&theta(s), u0))
                .map(|v| v.2)
        })
        .unwrap_or(u0 / k);
    Ok(SpeedPlant {
        k,
        t_s: t,
        u0,
        n0_rpm: n0,
        from,
    })
}

fn pitch_plant(m: &Models, spec: &Spec) -> Result<PitchPlant, String> {
    let lin = model(m, "pitch_linear").map_err(|e| format!("{e}; {}", remedy("pitch")))?;
    let (r, from) = pick(lin, m.get("pitch"))
        .ok_or_else(|| format!("pitch: no usable linear model; {}", remedy("pitch")))?;
    gate("pitch", lin, r, &from, &["K", "a1", "a2"], spec)?;
    let (k, a1, a2) = (
        r.value("K").unwrap_or(f64::NAN),
        r.value("a1").unwrap_or(f64::NAN),
        r.value("a2").unwrap_or(f64::NAN),
    );
    if !(a1 > 0.0 && a2 > 0.0 && k.is_finite() && k != 0.0) {
        return Err(format!(
            "pitch: the model is unstable where it should not be (restoring moment): a1 = {a1:.3} s, a2 = {a2:.3} s²; {}",
            remedy("pitch")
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
    let lin = model(m, "heading_linear").map_err(|e| format!("{e}; {}", remedy("heading")))?;
    let (r, from) = pick(lin, m.get("yaw"))
        .ok_or_else(|| format!("heading: no usable linear model; {}", remedy("heading")))?;
    gate("heading", lin, r, &from, &["K", "tau"], spec)?;
    let (k, t) = (
        r.value("K").unwrap_or(f64::NAN),
        r.value("tau").unwrap_or(f64::NAN),
    );
    if !(t > 0.0 && k.is_finite() && k != 0.0) {
        return Err(format!(
            "heading: the yaw-rate model is unstable where it should not be (T = {t:.3} s); {}",
            remedy("heading")
        ));
    }
    Ok(HeadingPlant {
        k,
        t_s: t,
        u0: lin.operating_speed_m_s.unwrap_or(f64::NAN),
        from,
    })
}

impl Plants {
    pub fn from_models(m: &Models, spec: &Spec) -> Plants {
        let chosen = |name: &str| m.get(name).and_then(|me| me.chosen_result());
        let value = |name: &str, p: &str| chosen(name).and_then(|r| r.value(p));
        let prop_tau = [value("propeller1", "tau"), value("propeller2", "tau")];
        let prop_tau: Vec<f64> = prop_tau
            .iter()
            .flatten()
            .copied()
            .filter(|t| *t > 0.0)
            .collect();
        let fin = |p: &str| {
            let v: Vec<f64> = [value("elevator", p), value("rudder", p)]
                .iter()
                .flatten()
                .copied()
                .collect();
            (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        };
        let actuators = Actuators {
            propeller_tau_s: if prop_tau.is_empty() {
                0.5
            } else {
                prop_tau.iter().sum::<f64>() / prop_tau.len() as f64
            },
            fin_tau_s: fin("tau").filter(|t| *t > 0.0).unwrap_or(0.0625),
            fin_k: fin("k").filter(|k| *k > 0.0).unwrap_or(6.25),
            fin_rate_limit_rad_s: fin("rate_limit"),
            fin_limit_rad: spec.limits.fin_limit_deg.to_radians(),
            max_rpm: spec.limits.max_rpm,
        };
        let nl = |name: &str| {
            chosen(name)
                .filter(|_| m.get(name).is_some_and(|me| me.error.is_none()))
                .map(theta)
        };
        Plants {
            speed: speed_plant(m, spec),
            pitch: pitch_plant(m, spec),
            heading: heading_plant(m, spec),
            actuators,
            nonlinear: Nonlinear {
                surge: nl("surge"),
                pitch: nl("pitch"),
                yaw: nl("yaw"),
                heave: nl("heave"),
            },
        }
    }
}
