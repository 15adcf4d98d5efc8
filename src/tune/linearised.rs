//! Heading by feedback linearisation of the identified yaw model (docs/method.md §5.5, §5.9), for
//! a vehicle whose linear heading model fails its gate while the nonlinear yaw model passes: the
//! law δr = (v − θ1·r − θ2·|r|r − θ4·D − θ_uv·u·v − θ_pq·p·q)/(θ3·u²) turns the yaw into the
//! double integrator ψ̈ = v, and v is designed on it by pole placement. The gates judge the yaw
//! model, and the closed-loop checks run on it (the identified nonlinear model).

use super::design::{Method, ParallelPid, Structure};
use super::loops::{horizon, limits_ok, to_gains, Candidate};
use super::margins::{margins, pid, C};
use super::plants::{self, Provenance};
use super::spec::Spec;
use super::{Ctx, LoopDesign};
use crate::base::Loop;
use crate::control::laws::{HeadingLinearising, Law};
use crate::control::GainSet;
use crate::ident::models::Models;
use crate::sim::steps::StepTest;

/// The yaw model as the linearised heading law uses it: its parameters (0 for the terms the
/// data did not choose), the speed the loop is designed at, and where the model came from.
#[derive(Debug, Clone, PartialEq)]
pub struct YawLawPlant {
    /// θ1 (1/s), θ2 (1/rad), θ3 (1/m²), θ4 ((rad/s²)/RPM²), θ_uv (1/m²), θ_pq (1).
    pub th1: f64,
    pub th2: f64,
    pub th3: f64,
    pub th4: f64,
    pub th_uv: f64,
    pub th_pq: f64,
    /// The design speed, m/s.
    pub u0: f64,
    pub from: Provenance,
}

impl YawLawPlant {
    /// The rudder's authority at the design speed, θ3·u0², (rad/s²)/rad.
    pub fn authority(&self) -> f64 {
        self.th3 * self.u0 * self.u0
    }
}

/// The yaw model for the linearised law, or why it cannot be used: absent, or failing the
/// same gate as the linear models (held-out Fit, the relative σ of θ3), or without a rudder term.
pub fn yaw_law_plant(
    models: &Models,
    spec: &Spec,
    speed_u0: Option<f64>,
) -> Result<YawLawPlant, String> {
    let (r, from) = plants::law_model(models, "yaw", Loop::Heading, &["th3"], spec)?;
    let th = |n: &str| r.value(n).filter(|v| v.is_finite()).unwrap_or(0.0);
    let u0 = plants::law_speed(models, "heading_linear", speed_u0, "yaw")?;
    Ok(YawLawPlant {
        th1: th("th1"),
        th2: th("th2"),
        th3: th("th3"),
        th4: th("th4"),
        th_uv: th("th_uv"),
        th_pq: th("th_pq"),
        u0,
        from,
    })
}

/// The law's gains on ψ̈ = v for the closed loop (s + αω)(s² + 2ζωs + ω²): K_p = (1 + 2ζα)ω²,
/// K_i = αω³, K_d = (α + 2ζ)ω; and the setpoint weight b = 1/(1 + 2ζα), whose reference zero
/// −K_i/(b·K_p) = −αω cancels the real pole, so the step follows ω²/(s² + 2ζωs + ω²).
pub fn double_integrator_pid(omega: f64, zeta: f64, alpha: f64) -> (ParallelPid, f64) {
    let k = 1.0 + 2.0 * zeta * alpha;
    (
        ParallelPid {
            kp: k * omega * omega,
            ki: alpha * omega.powi(3),
            kd: (alpha + 2.0 * zeta) * omega,
        },
        1.0 / k,
    )
}

/// The rudder PID the law is at u0 near r = 0 (the yaw model linearised there:
/// ṙ = θ1·r + B·δr, B = θ3·u0²): δr = −((K_p + K_i/s)ψ + (K_d + θ1)r)/B, i.e. K_p/B, K_i/B,
/// (K_d + θ1)/B. gains.toml's heading PID (for a controller without the law) and the margins.
pub fn equivalent_pid(p: &YawLawPlant, v: &ParallelPid) -> ParallelPid {
    let b = p.authority();
    ParallelPid {
        kp: v.kp / b,
        ki: v.ki / b,
        kd: (v.kd + p.th1) / b,
    }
}

/// Heading at ω by feedback linearisation: v by pole placement on ψ̈ = v, the law's table in
/// the gain set and the heading PID its equivalent at u0; margins with the rudder servo.
pub(super) fn design_heading_linearised(
    cx: &Ctx,
    base: &GainSet,
    omega: f64,
) -> Result<Candidate, String> {
    let p = match cx.yaw_law {
        Ok(p) => p,
        Err(e) => return Err(format!("heading: {e}")),
    };
    let fin = cx
        .plants
        .rudder
        .as_ref()
        .map_err(|e| format!("heading: {e}"))?;
    limits_ok(cx.plants, Loop::Heading, false)?;
    let s = &cx.spec.heading;
    let (v, b) = double_integrator_pid(omega, s.zeta, s.alpha);
    let law = HeadingLinearising {
        th1: p.th1,
        th2: p.th2,
        th3: p.th3,
        th4: p.th4,
        th_uv: p.th_uv,
        th_pq: p.th_pq,
        min_speed_m_s: min_speed(cx, p.u0),
        kp: v.kp,
        ki: v.ki,
        kd: v.kd,
        setpoint_weight: b,
    };
    law.validate()
        .map_err(|e| format!("heading: the law: {e}"))?;
    let eq = equivalent_pid(p, &v);
    let mut gains = base.clone();
    let lim = cx.plants.limits.fin_limit_rad;
    gains.heading = to_gains(&eq, -lim, lim, b);
    gains.heading.law = Law::FeedbackLinearised;
    gains.feedback_linearisation.heading = Some(law);
    // The law replaces the allocation (rudders alone) and divides by u² itself.
    gains.heading_allocation = None;
    let (bb, th1) = (p.authority(), p.th1);
    let m = margins(|s| {
        pid(s, eq.kp, eq.ki, eq.kd, 0.0) * (C::new(bb, 0.0) / (s * (s - th1))) * fin.tf(s)
    });
    Ok(Candidate {
        design: LoopDesign {
            plant: format!(
                "ṙ = θ1r + θ2|r|r + θ3u²δr{}: θ1 = {:.4} 1/s, θ2 = {:.3} 1/rad, θ3 = {:.4} 1/m² at u0 = {:.2} m/s, linearised by the law to ψ̈ = v",
                terms_note(p),
                p.th1,
                p.th2,
                p.th3,
                p.u0
            ),
            model: Some(p.from.clone()),
            structure: Some(Structure::of(&v)),
            method: Some(Method::FeedbackLinearisation),
            omega,
            zeta: s.zeta,
            alpha: s.alpha,
            standard: None,
            parallel: Some(eq),
            alpha_c: None,
            setpoint_weight: b,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Heading,
                amplitude: cx.spec.steps.heading_deg.to_radians(),
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            ..LoopDesign::blank(Loop::Heading)
        },
        gains,
    })
}

/// The yaw model's other terms the law cancels, as written in the plant's description.
fn terms_note(p: &YawLawPlant) -> String {
    let mut t = String::new();
    for (v, w) in [
        (p.th4, " + θ4D"),
        (p.th_uv, " + θ_uv·uv"),
        (p.th_pq, " + θ_pq·pq"),
    ] {
        if v != 0.0 {
            t.push_str(w);
        }
    }
    t
}

/// The speed below which the law's division by u² is guarded: the spec's, else the log's
/// lowest speed, else half the design speed, m/s.
pub(super) fn min_speed(cx: &Ctx, u0: f64) -> f64 {
    cx.spec
        .laws
        .min_speed_m_s
        .value()
        .or(cx
            .plants
            .speed_range_m_s
            .map(|r| r[0])
            .filter(|v| *v > 0.05))
        .unwrap_or(0.5 * u0)
        .min(u0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> YawLawPlant {
        YawLawPlant {
            th1: -0.04,
            th2: -6.0,
            th3: -0.12,
            th4: 0.0,
            th_uv: 0.03,
            th_pq: 0.0,
            u0: 1.5,
            from: Provenance {
                model: "yaw".into(),
                estimator: "IV".into(),
                heldout_fit: Some(90.0),
            },
        }
    }

    /// Roots of s³ + a s² + b s + c by Newton from a Cauchy bound, then the quadratic left.
    fn cubic_roots(a: f64, b: f64, c: f64) -> Vec<C> {
        let f = |s: C| s * s * s + s * s * a + s * b + c;
        let df = |s: C| s * s * 3.0 + s * 2.0 * a + b;
        let mut s = C::new(-(1.0 + a.abs().max(b.abs()).max(c.abs())), 0.0);
        for _ in 0..200 {
            s -= f(s) / df(s);
        }
        // Deflate: s² + (a + s1)s + (b + s1(a + s1)).
        let (p, q) = (a + s, b + s * (a + s));
        let disc = (p * p - q * 4.0).sqrt();
        vec![s, (-p + disc) / 2.0, (-p - disc) / 2.0]
    }

    /// The equivalent rudder PID on the yaw model linearised at r = 0, B/(s(s − θ1)), closes
    /// the loop with the poles the law places on ψ̈ = v: (s + αω)(s² + 2ζωs + ω²). Multiplied
    /// out independently: s²(s − θ1) + B(K_d' s² + K_p' s + K_i') = 0. Tolerance 1e-5 (a double
    /// root found by Newton is good to about √ε).
    #[test]
    fn the_equivalent_pid_places_the_laws_poles_on_the_linearised_yaw_model() {
        let p = plant();
        for (w, z, a) in [(0.3, 1.0, 2.0), (0.8, 0.7, 0.5)] {
            let (v, _) = double_integrator_pid(w, z, a);
            let e = equivalent_pid(&p, &v);
            let b = p.authority();
            let roots = cubic_roots(-p.th1 + b * e.kd, b * e.kp, b * e.ki);
            let want = [
                C::new(-a * w, 0.0),
                C::new(-z * w, w * (1.0 - z * z).max(0.0).sqrt()),
                C::new(-z * w, -w * (1.0 - z * z).max(0.0).sqrt()),
            ];
            for wr in want {
                let nearest = roots
                    .iter()
                    .map(|r| (r - wr).norm())
                    .fold(f64::MAX, f64::min);
                assert!(nearest < 1e-5 * w.max(1.0), "ω {w}: {roots:?} lacks {wr}");
            }
        }
    }

    /// A PID on a plant with a slow pole (θ1 = −0.019 1/s, the yaw of a vehicle whose damping
    /// is |r|r) is conditionally stable: below the crossover the phase passes −180° where
    /// |L| ≫ 1. The gain margin is the one above the crossover (a finite, positive number with
    /// the rudder servo), not that lower one (−71 dB).
    #[test]
    fn the_linearised_loop_has_the_gain_margin_above_its_crossover() {
        let p = YawLawPlant {
            th1: -0.0187,
            th3: 0.069,
            u0: 1.49,
            ..plant()
        };
        let (v, _) = double_integrator_pid(0.3, 1.0, 1.0);
        let e = equivalent_pid(&p, &v);
        let (b, th1) = (p.authority(), p.th1);
        let servo = |s: C| C::new(27.0, 0.0) / (s * s * 0.05 + s + 27.0);
        let m = margins(|s| {
            pid(s, e.kp, e.ki, e.kd, 0.0) * (C::new(b, 0.0) / (s * (s - th1))) * servo(s)
        });
        assert!(
            m.gain_margin_db > 6.0 && m.gain_margin_db.is_finite(),
            "{m:?}"
        );
        assert!(m.phase_margin_deg > 45.0, "{m:?}");
    }

    /// The setpoint weight's reference zero −K_i/(b·K_p) cancels the real pole −αω.
    #[test]
    fn the_setpoint_weight_cancels_the_real_pole() {
        let (w, z, a) = (0.4, 1.0, 1.0);
        let (v, b) = double_integrator_pid(w, z, a);
        assert!((v.ki / (b * v.kp) - a * w).abs() < 1e-12);
    }
}
