//! Speed by feedback linearisation of the identified surge model (docs/method.md §5.5, §5.9), for
//! a vehicle whose linear speed model fails its gate while the surge model passes it: the law
//! |n|n = (v − θ1·u − θ2·|u|u)/θ3 turns the surge into the integrator u̇ = v, and v is a PI
//! designed on it by pole placement. The gates judge the surge model, and the closed-loop checks
//! run on it (the identified nonlinear model).

use super::design::{Method, ParallelPid, Structure};
use super::loops::{horizon, limits_ok, speed_step, to_gains, Candidate};
use super::margins::{margins, pid, C};
use super::plants::{self, Provenance};
use super::spec::Spec;
use super::{Ctx, LoopDesign};
use crate::base::Loop;
use crate::control::laws::{Law, SpeedLinearising};
use crate::control::GainSet;
use crate::ident::models::Models;
use crate::sim::steps::StepTest;

/// The surge model as the linearised speed law uses it: u̇ = θ1·u + θ2·|u|u + θ3·|n|n with n the
/// speed loop's common command, the trim at the design speed, and where the model came from.
#[derive(Debug, Clone, PartialEq)]
pub struct SurgeLawPlant {
    /// θ1 (1/s), θ2 (1/m), θ3 ((m/s²)/RPM²: the model's thrust is (|n1|n1 + |n2|n2)/2, and a
    /// single propeller stands for both (`base::propellers`), so θ3 is its own).
    pub th1: f64,
    pub th2: f64,
    pub th3: f64,
    /// The design speed, m/s, and the RPM that holds it.
    pub u0: f64,
    pub n0_rpm: f64,
    pub from: Provenance,
}

impl SurgeLawPlant {
    /// The surge model linearised at (u0, n0): δu̇ = a·δu + B·δn, with a = θ1 + 2θ2|u0| (1/s) and
    /// B = 2θ3|n0| ((m/s²)/RPM).
    pub fn linearised(&self) -> (f64, f64) {
        (
            self.th1 + 2.0 * self.th2 * self.u0.abs(),
            2.0 * self.th3 * self.n0_rpm.abs(),
        )
    }
}

/// The surge model for the linearised law, or why it cannot be used: absent, failing the same
/// gate as the linear models (held-out Fit, the relative σ of θ3), or without a trim at u0.
pub fn surge_law_plant(models: &Models, spec: &Spec) -> Result<SurgeLawPlant, String> {
    let (r, from) = plants::law_model(models, "surge", Loop::Speed, &["th3"], spec)?;
    let th = |n: &str| r.value(n).filter(|v| v.is_finite()).unwrap_or(0.0);
    let (th1, th2, th3) = (th("th1"), th("th2"), th("th3"));
    let u0 = plants::law_speed(models, "speed_linear", None, "surge")?;
    let nn = -(th1 * u0 + th2 * u0.abs() * u0) / th3;
    if !(th3 > 0.0 && nn > 0.0) {
        return Err(format!(
            "speed: the surge model has no forward trim at u0 = {u0:.2} m/s (θ1 = {th1:.4}, θ2 = {th2:.4}, θ3 = {th3:.3e}); {}",
            "re-run the speed maneuver (RTS on both propellers, plan autotune) longer or over a wider RPM range"
        ));
    }
    Ok(SurgeLawPlant {
        th1,
        th2,
        th3,
        u0,
        n0_rpm: nn.sqrt(),
        from,
    })
}

/// The law's gains on u̇ = v for the closed loop s² + 2ζωs + ω²: K_p = 2ζω (1/s), K_i = ω²
/// (1/s²), with setpoint weight 0 (no reference zero: the step follows ω²/(s² + 2ζωs + ω²)).
pub fn integrator_pi(omega: f64, zeta: f64) -> ParallelPid {
    ParallelPid {
        kp: 2.0 * zeta * omega,
        ki: omega * omega,
        kd: 0.0,
    }
}

/// The RPM PI the law is at (u0, n0) on the linearised surge δu̇ = a·δu + B·δn: with b = 0,
/// δn = (v − a·δu)/B = −((K_p + a)/B)·u + (K_i/B)·∫e + const, i.e. K_p' = (K_p + a)/B,
/// K_i' = K_i/B (the constant settles in the integrator). gains.toml's speed PI (for a
/// controller without the law) and the margins.
pub fn equivalent_pi(p: &SurgeLawPlant, v: &ParallelPid) -> ParallelPid {
    let (a, b) = p.linearised();
    ParallelPid {
        kp: (v.kp + a) / b,
        ki: v.ki / b,
        kd: 0.0,
    }
}

/// Speed at ω by feedback linearisation: v by pole placement on u̇ = v, the law in the gain set
/// and the speed PI its equivalent at u0; margins with the propeller's lag.
pub(super) fn design_speed_linearised(
    cx: &Ctx,
    base: &GainSet,
    omega: f64,
) -> Result<Candidate, String> {
    let p = cx.surge_law.as_ref().map_err(|e| format!("speed: {e}"))?;
    let prop = cx
        .plants
        .propeller
        .as_ref()
        .map_err(|e| format!("speed: {e}"))?;
    limits_ok(cx.plants, Loop::Speed, true)?;
    let zeta = cx.spec.speed.zeta;
    let v = integrator_pi(omega, zeta);
    let law = SpeedLinearising {
        th1: p.th1,
        th2: p.th2,
        th3: p.th3,
        kp: v.kp,
        ki: v.ki,
        setpoint_weight: 0.0,
    };
    law.validate().map_err(|e| format!("speed: the law: {e}"))?;
    let eq = equivalent_pi(p, &v);
    let mut gains = base.clone();
    let l = &cx.plants.limits;
    gains.speed = to_gains(&eq, l.min_rpm, l.max_rpm, 0.0);
    gains.speed.law = Law::FeedbackLinearised;
    gains.speed_feedforward_rpm_per_m_s = 0.0;
    gains.feedback_linearisation.speed = Some(law);
    let (a, b) = p.linearised();
    let m = margins(|s| pid(s, eq.kp, eq.ki, 0.0, 0.0) * (C::new(b, 0.0) / (s - a)) * prop.tf(s));
    let mut warnings = vec![];
    if eq.kp < 0.0 {
        warnings.push(format!(
            "speed: the law's PI at u0 is K_p' = {:.3e} < 0 (ω = {omega:.3} rad/s is slower than the surge's own pole {:.3} rad/s): a controller without the law cannot run these gains",
            eq.kp, -a
        ));
    }
    Ok(Candidate {
        design: LoopDesign {
            plant: format!(
                "u̇ = θ1u + θ2|u|u + θ3|n|n: θ1 = {:.4} 1/s, θ2 = {:.4} 1/m, θ3 = {:.3e} (m/s²)/RPM² at u0 = {:.2} m/s (n0 = {:.0} RPM), linearised by the law to u̇ = v",
                p.th1, p.th2, p.th3, p.u0, p.n0_rpm
            ),
            model: Some(p.from.clone()),
            structure: Some(Structure::PI),
            method: Some(Method::FeedbackLinearisation),
            omega,
            zeta,
            alpha: f64::NAN,
            parallel: Some(eq),
            setpoint_weight: 0.0,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Speed,
                amplitude: speed_step(cx, p.u0),
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            warnings,
            ..LoopDesign::blank(Loop::Speed)
        },
        gains,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plant() -> SurgeLawPlant {
        SurgeLawPlant {
            th1: -0.3,
            th2: -0.2,
            th3: 2.0e-6,
            u0: 1.2,
            n0_rpm: 500.0,
            from: Provenance {
                model: "surge".into(),
                estimator: "IV".into(),
                heldout_fit: Some(90.0),
            },
        }
    }

    /// The equivalent RPM PI on the linearised surge B/(s − a) closes the loop with the poles
    /// the law places on u̇ = v: s² + 2ζωs + ω². Multiplied out independently:
    /// s(s − a) + B(K_p' s + K_i') = s² + (B·K_p' − a)s + B·K_i'.
    #[test]
    fn the_equivalent_pi_places_the_laws_poles_on_the_linearised_surge() {
        let p = plant();
        let (a, b) = p.linearised();
        // a = θ1 + 2θ2|u0| and B = 2θ3|n0|, by the derivative of the model at (u0, n0).
        let f = |u: f64, n: f64| p.th1 * u + p.th2 * u.abs() * u + p.th3 * n.abs() * n;
        let h = 1e-4;
        assert!((a - (f(p.u0 + h, p.n0_rpm) - f(p.u0 - h, p.n0_rpm)) / (2.0 * h)).abs() < 1e-9);
        let db = (f(p.u0, p.n0_rpm + h) - f(p.u0, p.n0_rpm - h)) / (2.0 * h);
        assert!((b - db).abs() < 1e-9 * b.abs().max(1e-12) + 1e-12);
        for (w, z) in [(0.3, 1.0), (1.1, 0.7)] {
            let v = integrator_pi(w, z);
            let e = equivalent_pi(&p, &v);
            assert!((b * e.kp - a - 2.0 * z * w).abs() < 1e-12, "ω {w}");
            assert!((b * e.ki - w * w).abs() < 1e-12, "ω {w}");
        }
    }
}
