//! Pitch by feedback linearisation of the identified pitch model (docs/method.md §5.5, §5.9), for
//! a vehicle whose linear pitch model fails its gate while the nonlinear pitch model passes: the
//! law δe = (v − θ1·q − θ2·|q|q − θ3·sin θ − θ5)/(θ4·u²) turns the pitch into the double
//! integrator θ̈ = v, and v is designed on it by pole placement. The gates judge the pitch
//! model, the closed-loop checks run on it, and the depth cascade is designed over the pitch
//! loop the law closes (its equivalent PID on the pitch model linearised at θ = q = 0).

use super::design::{Method, Structure};
use super::linearised::double_integrator_pid;
use super::loops::{horizon, limits_ok, pitch_margins, pitch_step, to_gains, Candidate};
use super::plants::{self, PitchPlant, Provenance};
use super::spec::Spec;
use super::{Ctx, LoopDesign};
use crate::base::Loop;
use crate::control::laws::{Law, PitchLinearising};
use crate::control::GainSet;
use crate::ident::linear::pitch_from_terms;
use crate::ident::models::Models;
use crate::sim::steps::StepTest;

/// The pitch model as the linearised pitch law uses it: q̇ = θ1·q + θ2·|q|q + θ3·sin θ +
/// θ4·u²·δe + θ5 (0 for the terms the data did not choose), the design speed, and where the
/// model came from.
#[derive(Debug, Clone, PartialEq)]
pub struct PitchLawPlant {
    /// θ1 (1/s), θ2 (1/rad), θ3 (1/s², the restoring moment: < 0), θ4 (1/m²), θ5 (rad/s²).
    pub th1: f64,
    pub th2: f64,
    pub th3: f64,
    pub th4: f64,
    pub th5: f64,
    /// The design speed, m/s.
    pub u0: f64,
    pub from: Provenance,
}

impl PitchLawPlant {
    /// The elevator's authority at the design speed, θ4·u0², (rad/s²)/rad.
    pub fn authority(&self) -> f64 {
        self.th4 * self.u0 * self.u0
    }

    /// The model linearised at θ = q = 0: θ̈ = θ1·θ̇ + θ3·θ + B·δe, i.e. B/(s² − θ1·s − θ3) =
    /// K/(1 + a1·s + a2·s²) with K = −B/θ3, a1 = θ1/θ3, a2 = −1/θ3 (`pitch_from_terms`; θ3 < 0
    /// is checked where the plant is made).
    pub fn linearised(&self) -> PitchPlant {
        let (k, a1, a2) = pitch_from_terms(self.th1, self.th3, self.th4, self.u0).unwrap_or((
            f64::NAN,
            f64::NAN,
            f64::NAN,
        ));
        PitchPlant {
            k,
            a1,
            a2,
            u0: self.u0,
            from: self.from.clone(),
        }
    }
}

/// The pitch model for the linearised law, or why it cannot be used: absent, failing the same
/// gate as the linear models (held-out Fit, the relative σ of θ4), or without the restoring
/// moment the depth cascade's pitch plant needs.
pub fn pitch_law_plant(
    models: &Models,
    spec: &Spec,
    speed_u0: Option<f64>,
) -> Result<PitchLawPlant, String> {
    let (r, from) = plants::law_model(models, "pitch", Loop::Pitch, &["th4"], spec)?;
    let th = |n: &str| r.value(n).filter(|v| v.is_finite()).unwrap_or(0.0);
    let u0 = plants::law_speed(models, "pitch_linear", speed_u0, "pitch")?;
    let th3 = th("th3");
    if !(th3 < 0.0) {
        return Err(format!(
            "pitch: the pitch model has no restoring moment (θ3 = {th3:.4} 1/s² ≥ 0), so the depth cascade has no pitch plant to be designed over; {}",
            "re-run the pitch maneuver (RTS on the elevator) longer, with the vehicle trimmed"
        ));
    }
    Ok(PitchLawPlant {
        th1: th("th1"),
        th2: th("th2"),
        th3,
        th4: th("th4"),
        th5: th("th5"),
        u0,
        from,
    })
}

/// The elevator PID the law is at u0 near θ = q = 0 (sin θ ≈ θ, |q|q ≈ 0, θ5 settled in the
/// integrator): δe = (K_p(bθ_ref − θ) + K_i∫e − K_d·q − θ1·q − θ3·θ)/B, i.e. K_p' = (K_p + θ3)/B,
/// K_i' = K_i/B, K_d' = (K_d + θ1)/B and the setpoint weight b' = b·K_p/(K_p + θ3), with
/// B = θ4·u0². gains.toml's pitch PID (for a controller without the law), the margins and the
/// depth cascade.
pub fn equivalent_pid(
    p: &PitchLawPlant,
    v: &super::design::ParallelPid,
    b: f64,
) -> (super::design::ParallelPid, f64) {
    let bb = p.authority();
    let kp = v.kp + p.th3;
    (
        super::design::ParallelPid {
            kp: kp / bb,
            ki: v.ki / bb,
            kd: (v.kd + p.th1) / bb,
        },
        b * v.kp / kp,
    )
}

/// Pitch at ω by feedback linearisation: v by pole placement on θ̈ = v, the law in the gain
/// set and the pitch PID its equivalent at u0; margins with the elevator.
pub(super) fn design_pitch_linearised(
    cx: &Ctx,
    base: &GainSet,
    omega: f64,
) -> Result<Candidate, String> {
    let p = cx.pitch_law.as_ref().map_err(|e| format!("pitch: {e}"))?;
    let fin = cx
        .plants
        .elevator
        .as_ref()
        .map_err(|e| format!("pitch: {e}"))?;
    limits_ok(cx.plants, Loop::Pitch, false)?;
    let s = &cx.spec.pitch;
    let (v, b) = double_integrator_pid(omega, s.zeta, s.alpha);
    let law = PitchLinearising {
        th1: p.th1,
        th2: p.th2,
        th3: p.th3,
        th4: p.th4,
        th5: p.th5,
        min_speed_m_s: super::linearised::min_speed(cx, p.u0),
        kp: v.kp,
        ki: v.ki,
        kd: v.kd,
        setpoint_weight: b,
    };
    law.validate().map_err(|e| format!("pitch: the law: {e}"))?;
    let (eq, b_eq) = equivalent_pid(p, &v, b);
    let mut gains = base.clone();
    let lim = cx.plants.limits.fin_limit_rad;
    gains.pitch = to_gains(&eq, -lim, lim, b_eq);
    gains.pitch.law = Law::FeedbackLinearised;
    gains.feedback_linearisation.pitch = Some(law);
    let lin = p.linearised();
    let m = pitch_margins(&lin, fin, &gains.pitch);
    let mut warnings = vec![];
    if v.kp + p.th3 < 0.0 {
        warnings.push(format!(
            "pitch: the law's PID at u0 has K_p' of the other sign (K_p = {:.4} 1/s² < −θ3 = {:.4}: ω = {omega:.3} rad/s is slower than the restoring moment's own frequency {:.3} rad/s); a controller without the law should not run these gains",
            v.kp,
            -p.th3,
            (-p.th3).sqrt()
        ));
    }
    Ok(Candidate {
        design: LoopDesign {
            plant: format!(
                "q̇ = θ1q + θ2|q|q + θ3 sin θ + θ4u²δe + θ5: θ1 = {:.4} 1/s, θ2 = {:.3} 1/rad, θ3 = {:.4} 1/s², θ4 = {:.4} 1/m² at u0 = {:.2} m/s, linearised by the law to θ̈ = v",
                p.th1, p.th2, p.th3, p.th4, p.u0
            ),
            model: Some(p.from.clone()),
            structure: Some(Structure::of(&v)),
            method: Some(Method::FeedbackLinearisation),
            omega,
            zeta: s.zeta,
            alpha: s.alpha,
            parallel: Some(eq),
            setpoint_weight: b_eq,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Pitch,
                amplitude: pitch_step(cx, lin.k),
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            warnings,
            ..LoopDesign::blank(Loop::Pitch)
        },
        gains,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::tune::margins::C;

    fn plant() -> PitchLawPlant {
        PitchLawPlant {
            th1: -0.6,
            th2: -4.0,
            th3: -0.35,
            th4: -0.09,
            th5: 0.004,
            u0: 1.4,
            from: Provenance {
                model: "pitch".into(),
                estimator: "IV".into(),
                heldout_fit: Some(96.0),
            },
        }
    }

    /// The linearised model K/(1 + a1 s + a2 s²) is B/(s² − θ1 s − θ3): both polynomials, at
    /// s = 0.3 + 0.7i, give the same value.
    #[test]
    fn the_linearised_pitch_plant_is_the_model_at_rest() {
        let p = plant();
        let l = p.linearised();
        let s = C::new(0.3, 0.7);
        let ours = C::new(l.k, 0.0) / (s * s * l.a2 + s * l.a1 + 1.0);
        let direct = C::new(p.authority(), 0.0) / (s * s - s * p.th1 - p.th3);
        assert!(
            (ours - direct).norm() < 1e-12 * direct.norm(),
            "{ours} vs {direct}"
        );
    }

    /// The equivalent PID on the linearised model K/(1 + a1 s + a2 s²) closes the loop with
    /// the law's poles: a2·s³ + (a1 + K·K_d')s² + (1 + K·K_p')s + K·K_i' over a2 equals
    /// (s + αω)(s² + 2ζωs + ω²) = s³ + (α + 2ζ)ω s² + (1 + 2ζα)ω² s + αω³, coefficient by
    /// coefficient; and the reference path K_p'·b' equals the law's K_p·b/B.
    #[test]
    fn the_equivalent_pid_places_the_laws_poles_on_the_linearised_pitch_model() {
        let p = plant();
        let l = p.linearised();
        for (w, z, a) in [(0.6, 1.0, 1.0), (1.5, 0.7, 0.5), (0.2, 1.0, 2.0)] {
            let (v, b) = double_integrator_pid(w, z, a);
            let (e, be) = equivalent_pid(&p, &v, b);
            let got = [
                (l.a1 + l.k * e.kd) / l.a2,
                (1.0 + l.k * e.kp) / l.a2,
                l.k * e.ki / l.a2,
            ];
            let want = [
                (a + 2.0 * z) * w,
                (1.0 + 2.0 * z * a) * w * w,
                a * w.powi(3),
            ];
            for (g, x) in got.iter().zip(want) {
                assert!(
                    (g - x).abs() < 1e-9 * x.abs().max(1.0),
                    "ω {w}: {got:?} vs {want:?}"
                );
            }
            assert!((e.kp * be - v.kp * b / p.authority()).abs() < 1e-12);
        }
    }
}
