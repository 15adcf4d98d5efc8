//! Control design (docs/method.md §5): pole placement (Andersson (2019) eqs. 2.48–2.52, Åström et al. 1993) and, where
//! the plant is faster than the loop may be, internal-model control that keeps the plant's poles
//! (Rivera, Morari & Skogestad (1986); Skogestad (2003), SIMC).
//! One small function per law; each names its parameters with units and cites its source.
//! Every law is checked in the tests against an independent computation: the closed-loop
//! characteristic polynomial of plant × controller has the requested roots.

use serde::{Deserialize, Serialize};

use crate::base::Loop;

/// Standard-form PID F(s) = K_c(1 + 1/(T_i s) + T_d s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StandardPid {
    pub kc: f64,
    pub ti_s: f64,
    pub td_s: f64,
}

/// Parallel-form PID F(s) = K_p + K_i/s + K_d s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ParallelPid {
    pub kp: f64,
    pub ki: f64,
    pub kd: f64,
}

impl StandardPid {
    pub fn parallel(&self) -> ParallelPid {
        ParallelPid {
            kp: self.kc,
            ki: if self.ti_s.is_finite() && self.ti_s != 0.0 {
                self.kc / self.ti_s
            } else {
                0.0
            },
            kd: self.kc * self.td_s,
        }
    }
}

/// The controller's structure: which of the P, I and D terms it has (and, for speed, whether
/// the steady-state feedforward n0/u0 acts on the reference).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Structure {
    P,
    PI,
    PD,
    PID,
    /// PI with the steady-state feedforward on the reference (the speed loop).
    #[serde(rename = "PI+feedforward")]
    PiFeedforward,
}

impl Structure {
    pub fn as_str(&self) -> &'static str {
        match self {
            Structure::P => "P",
            Structure::PI => "PI",
            Structure::PD => "PD",
            Structure::PID => "PID",
            Structure::PiFeedforward => "PI+feedforward",
        }
    }

    /// The structure of the parallel gains `p` (a term is present when its gain is not 0).
    pub fn of(p: &ParallelPid) -> Structure {
        match (p.ki != 0.0, p.kd != 0.0) {
            (true, true) => Structure::PID,
            (true, false) => Structure::PI,
            (false, true) => Structure::PD,
            (false, false) => Structure::P,
        }
    }
}

/// How a loop's gains were computed from its plant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The closed-loop poles placed at (s + αω)(s² + 2ζωs + ω²) (Andersson (2019) eq. 2.52, docs/method.md §5.1–5.4).
    PolePlacement,
    /// Internal-model control / λ-tuning with λ = 1/ω: the controller's zeros on the plant's
    /// poles, the closed loop 1/(λs + 1) (Rivera, Morari & Skogestad 1986; Skogestad 2003).
    Imc,
    /// The nonlinear model inverted by the loop's law (docs/method.md §5.5), the poles placed
    /// on the double integrator that is left (ψ̈ = v for heading).
    FeedbackLinearisation,
}

impl Method {
    pub fn as_str(&self) -> &'static str {
        match self {
            Method::PolePlacement => "pole placement",
            Method::Imc => "IMC",
            Method::FeedbackLinearisation => "feedback linearisation",
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DesignError {
    #[error("{loop_name}: the spec asks for impossible poles: {why}")]
    Impossible { loop_name: Loop, why: String },
    #[error("{loop_name}: the plant model is unusable: {why}")]
    Plant { loop_name: Loop, why: String },
}

fn impossible(loop_name: Loop, why: String) -> DesignError {
    DesignError::Impossible { loop_name, why }
}

/// Pitch PID for G(s) = K/(1 + a1 s + a2 s²) placing the closed-loop poles at
/// (s + αω)(s² + 2ζωs + ω²) (Andersson (2019) eqs. 2.51–2.52 with a1 = T1 + T2, a2 = T1T2):
/// K_c = (a2(1+2ζα)ω² − 1)/K, T_i = (a2(1+2ζα)ω² − 1)/(a2αω³),
/// T_d = (a2(α+2ζ)ω − a1)/(a2(1+2ζα)ω² − 1).
/// `k` in output per input (rad/rad for θ/δe), `a1` in s, `a2` in s², `omega` in rad/s.
/// Returns the PID and α_c = a1/(a2ω) − 2ζ, the α at which T_d = 0 (a PI suffices).
pub fn pole_placement_pid_second_order(
    k: f64,
    a1: f64,
    a2: f64,
    omega: f64,
    zeta: f64,
    alpha: f64,
) -> Result<(StandardPid, f64), DesignError> {
    if !(k.is_finite() && k != 0.0 && a2 > 0.0 && a1.is_finite()) {
        return Err(DesignError::Plant {
            loop_name: Loop::Pitch,
            why: format!("needs K ≠ 0 and a2 > 0 (K = {k}, a1 = {a1}, a2 = {a2})"),
        });
    }
    let m = a2 * (1.0 + 2.0 * zeta * alpha) * omega * omega - 1.0;
    if !(m > 0.0) {
        return Err(impossible(
            Loop::Pitch,
            format!(
                "K_c·K = a2(1+2ζα)ω² − 1 = {m:.3} ≤ 0: ω must exceed 1/√(a2(1+2ζα)) = {:.3} rad/s",
                1.0 / (a2 * (1.0 + 2.0 * zeta * alpha)).sqrt()
            ),
        ));
    }
    let kc = m / k;
    let ti = m / (a2 * alpha * omega.powi(3));
    let td = (a2 * (alpha + 2.0 * zeta) * omega - a1) / m;
    if !(ti > 0.0) {
        return Err(impossible(Loop::Pitch, format!("T_i = {ti:.3} s ≤ 0")));
    }
    if td < 0.0 {
        return Err(impossible(
            Loop::Pitch,
            format!(
                "T_d = {td:.3} s < 0: α is below α_c = {:.3}",
                a1 / (a2 * omega) - 2.0 * zeta
            ),
        ));
    }
    Ok((
        StandardPid {
            kc,
            ti_s: ti,
            td_s: td,
        },
        a1 / (a2 * omega) - 2.0 * zeta,
    ))
}

/// Speed PI for G(s) = K/(1 + sT) placing the poles at s² + 2ζωs + ω² (docs/method.md §5.2):
/// K_c = (2ζωT − 1)/K, T_i = (2ζωT − 1)/(Tω²). `k` in (m/s)/RPM, `t` in s.
pub fn pole_placement_pi_first_order(
    k: f64,
    t: f64,
    omega: f64,
    zeta: f64,
) -> Result<StandardPid, DesignError> {
    if !(k.is_finite() && k != 0.0 && t > 0.0) {
        return Err(DesignError::Plant {
            loop_name: Loop::Speed,
            why: format!("needs K ≠ 0 and T > 0 (K = {k}, T = {t})"),
        });
    }
    let m = 2.0 * zeta * omega * t - 1.0;
    if !(m > 0.0) {
        return Err(impossible(
            Loop::Speed,
            format!(
                "K_c·K = 2ζωT − 1 = {m:.3} ≤ 0: ω must exceed 1/(2ζT) = {:.3} rad/s",
                1.0 / (2.0 * zeta * t)
            ),
        ));
    }
    Ok(StandardPid {
        kc: m / k,
        ti_s: m / (t * omega * omega),
        td_s: 0.0,
    })
}

/// Heading PID for G(s) = K/(s(1 + sT)) placing the poles at (s + αω)(s² + 2ζωs + ω²)
/// (docs/method.md §5.3): K_p = (1+2ζα)ω²T/K, K_i = αω³T/K, K_d = ((α+2ζ)ωT − 1)/K.
/// `k` in (rad/s)/rad, `t` in s.
pub fn pole_placement_pid_integrator(
    k: f64,
    t: f64,
    omega: f64,
    zeta: f64,
    alpha: f64,
) -> Result<ParallelPid, DesignError> {
    if !(k.is_finite() && k != 0.0 && t > 0.0) {
        return Err(DesignError::Plant {
            loop_name: Loop::Heading,
            why: format!("needs K ≠ 0 and T > 0 (K = {k}, T = {t})"),
        });
    }
    let kd = ((alpha + 2.0 * zeta) * omega * t - 1.0) / k;
    if kd * k < 0.0 {
        return Err(impossible(
            Loop::Heading,
            format!(
                "K_d·K = (α+2ζ)ωT − 1 < 0: ω must exceed 1/((α+2ζ)T) = {:.3} rad/s",
                1.0 / ((alpha + 2.0 * zeta) * t)
            ),
        ));
    }
    Ok(ParallelPid {
        kp: (1.0 + 2.0 * zeta * alpha) * omega * omega * t / k,
        ki: alpha * omega.powi(3) * t / k,
        kd,
    })
}

/// α_c of the heading PID: the α at which K_d = 0, (α + 2ζ)ωT = 1.
pub fn heading_alpha_c(t: f64, omega: f64, zeta: f64) -> f64 {
    1.0 / (omega * t) - 2.0 * zeta
}

/// Setpoint weight b of a PID loop that puts the zero of the reference path b·K_p·s + K_i on
/// the real pole −αω: the reference step then follows the design's dominant pair alone
/// (ζ = 1: no overshoot). K_p, K_i in the loop's own units.
pub fn setpoint_weight_pid(kp: f64, ki: f64, alpha: f64, omega: f64) -> f64 {
    ki / (alpha * omega * kp)
}

/// Setpoint weight b of a PI loop with a feedforward `ff` on the reference (0 without): the
/// reference path (ff + b·K_p)s + K_i gets its zero at −ω, where over the double pole of a ζ = 1
/// design it gives y = 1 − e^{−ωt}, without overshoot.
pub fn setpoint_weight_pi(kp: f64, ki: f64, ff: f64, omega: f64) -> f64 {
    (ki / omega - ff) / kp
}

/// Depth outer loop (docs/method.md §5.4, Andersson (2019) §2.5.3): with the pitch loop fast, ż ≈ −u0·θ_ref and
/// θ_ref = −(K_z e_z + K_zi ∫e_z) gives s² + u0K_z s + u0K_zi = s² + 2ζ_zω_z s + ω_z²:
/// K_z = 2ζ_zω_z/u0 [rad/m], K_zi = ω_z²/u0 [rad/(m s)].
pub fn depth_outer_pi(u0: f64, omega_z: f64, zeta_z: f64) -> Result<ParallelPid, DesignError> {
    if !(u0 > 0.1) {
        return Err(DesignError::Plant {
            loop_name: Loop::Depth,
            why: format!("the operating speed u0 = {u0} m/s is too low for depth control by pitch"),
        });
    }
    Ok(ParallelPid {
        kp: 2.0 * zeta_z * omega_z / u0,
        ki: omega_z * omega_z / u0,
        kd: 0.0,
    })
}

/// Gains for a double integrator under feedback linearisation (docs/method.md §5.5): the same
/// (s + αω)(s² + 2ζωs + ω²): K_d = (α+2ζ)ω, K_p = (1+2ζα)ω², K_i = αω³.
pub fn feedback_linearisation_pid(omega: f64, zeta: f64, alpha: f64) -> ParallelPid {
    ParallelPid {
        kp: (1.0 + 2.0 * zeta * alpha) * omega * omega,
        ki: alpha * omega.powi(3),
        kd: (alpha + 2.0 * zeta) * omega,
    }
}

fn check_lambda(lp: Loop, k: f64, lambda: f64) -> Result<(), DesignError> {
    if !(k.is_finite() && k != 0.0) {
        return Err(DesignError::Plant {
            loop_name: lp,
            why: format!("needs a gain K ≠ 0 (K = {k})"),
        });
    }
    if !(lambda > 0.0 && lambda.is_finite()) {
        return Err(impossible(lp, format!("λ = {lambda} s must be > 0")));
    }
    Ok(())
}

/// IMC / λ-tuning PI for G(s) = K/(Ts + 1) (Rivera, Morari & Skogestad (1986); Skogestad (2003)
/// SIMC without dead time): the PI zero on the plant pole, K_p = T/(Kλ), K_i = 1/(Kλ), so that
/// the loop is L = 1/(λs) and the closed loop 1/(λs + 1) whatever T is: the plant keeps its pole.
/// `k` in output per input (e.g. (m/s)/RPM), `t` and `lambda` (the closed-loop time constant,
/// 1/ω) in s. `lp` names the loop in errors.
pub fn imc_pi_first_order(
    lp: Loop,
    k: f64,
    t: f64,
    lambda: f64,
) -> Result<ParallelPid, DesignError> {
    check_lambda(lp, k, lambda)?;
    if !(t > 0.0 && t.is_finite()) {
        return Err(DesignError::Plant {
            loop_name: lp,
            why: format!("needs a time constant T > 0 (T = {t} s)"),
        });
    }
    Ok(ParallelPid {
        kp: t / (k * lambda),
        ki: 1.0 / (k * lambda),
        kd: 0.0,
    })
}

/// IMC PID for G(s) = K/(a2 s² + a1 s + 1) (two lags T and τ: a1 = T + τ, a2 = Tτ; Rivera,
/// Morari & Skogestad (1986), Table 1): K_p = a1/(Kλ), K_i = 1/(Kλ), K_d = a2/(Kλ); the PID's
/// zeros on the plant's poles, L = 1/(λs), closed loop 1/(λs + 1). `k` in output per input,
/// `a1` in s, `a2` in s², `lambda` in s.
pub fn imc_pid_second_order(
    lp: Loop,
    k: f64,
    a1: f64,
    a2: f64,
    lambda: f64,
) -> Result<ParallelPid, DesignError> {
    check_lambda(lp, k, lambda)?;
    if !(a1 > 0.0 && a2 >= 0.0 && a1.is_finite() && a2.is_finite()) {
        return Err(DesignError::Plant {
            loop_name: lp,
            why: format!("needs a stable plant, a1 > 0 and a2 ≥ 0 (a1 = {a1} s, a2 = {a2} s²)"),
        });
    }
    Ok(ParallelPid {
        kp: a1 / (k * lambda),
        ki: 1.0 / (k * lambda),
        kd: a2 / (k * lambda),
    })
}

/// IMC PD for the heading plant G(s) = K/(s(Ts + 1)) (Skogestad (2003) SIMC for an integrating
/// process with a lag): the PD zero on the plant pole, K_p = 1/(Kλ), K_d = T/(Kλ) — the
/// derivative is never negative — so that L = 1/(λs) and the closed loop is 1/(λs + 1). With
/// `integral`, SIMC's integral time τ_I = 4λ in series, C = K_p(1 + Ts)(1 + 1/(τ_I s)): parallel
/// K_p(1 + T/τ_I), K_i = K_p/τ_I, K_d = K_pT, and the closed loop (2λs + 1)² (ζ = 1).
/// `k` in (rad/s)/rad, `t` and `lambda` in s.
pub fn imc_pd_integrator(
    k: f64,
    t: f64,
    lambda: f64,
    integral: bool,
) -> Result<ParallelPid, DesignError> {
    check_lambda(Loop::Heading, k, lambda)?;
    if !(t >= 0.0 && t.is_finite()) {
        return Err(DesignError::Plant {
            loop_name: Loop::Heading,
            why: format!("needs a time constant T ≥ 0 (T = {t} s)"),
        });
    }
    let kc = 1.0 / (k * lambda);
    if !integral {
        return Ok(ParallelPid {
            kp: kc,
            ki: 0.0,
            kd: kc * t,
        });
    }
    let ti = 4.0 * lambda;
    Ok(ParallelPid {
        kp: kc * (1.0 + t / ti),
        ki: kc / ti,
        kd: kc * t,
    })
}

/// Fin-loop gain scheduling (docs/method.md §5.6): fin authority ∝ u², so K(u) = K(u0)·(u0/u)².
pub fn fin_schedule(gain_at_u0: f64, u0: f64, u: f64) -> f64 {
    gain_at_u0 * (u0 / u).powi(2)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Polynomial product, coefficients highest power first.
    fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
        let mut c = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                c[i + j] += x * y;
            }
        }
        c
    }

    fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
        let n = a.len().max(b.len());
        let pad = |v: &[f64]| {
            let mut p = vec![0.0; n - v.len()];
            p.extend_from_slice(v);
            p
        };
        pad(a).iter().zip(pad(b)).map(|(x, y)| x + y).collect()
    }

    fn monic(p: &[f64]) -> Vec<f64> {
        p.iter().map(|c| c / p[0]).collect()
    }

    fn assert_poly(got: &[f64], want: &[f64]) {
        let (g, w) = (monic(got), monic(want));
        assert_eq!(g.len(), w.len(), "{g:?} vs {w:?}");
        for (a, b) in g.iter().zip(&w) {
            // Tolerance relative to the coefficient: the laws are exact, only rounding remains.
            assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{g:?} vs {w:?}");
        }
    }

    fn target3(omega: f64, zeta: f64, alpha: f64) -> Vec<f64> {
        mul(
            &[1.0, alpha * omega],
            &[1.0, 2.0 * zeta * omega, omega * omega],
        )
    }

    #[test]
    fn pitch_pid_places_the_three_poles() {
        // G = K/(a2 s² + a1 s + 1), F = K_c(T_iT_d s² + T_i s + 1)/(T_i s):
        // closed loop T_i s (a2 s² + a1 s + 1) + K K_c (T_iT_d s² + T_i s + 1).
        for (k, a1, a2) in [(-1.4, 3.3, 5.2), (2.0, 0.5, 3.0), (0.7, 1.0, 2.0)] {
            let (omega, zeta, alpha) = (0.6, 0.8, 1.5);
            let (pid, alpha_c) =
                pole_placement_pid_second_order(k, a1, a2, omega, zeta, alpha).unwrap();
            let plant_side = mul(&[pid.ti_s, 0.0], &[a2, a1, 1.0]);
            let ctrl_side: Vec<f64> = [pid.ti_s * pid.td_s, pid.ti_s, 1.0]
                .iter()
                .map(|c| c * k * pid.kc)
                .collect();
            assert_poly(&add(&plant_side, &ctrl_side), &target3(omega, zeta, alpha));
            // At α = α_c the derivative vanishes.
            if alpha_c > 0.0 {
                let (pi, _) =
                    pole_placement_pid_second_order(k, a1, a2, omega, zeta, alpha_c).unwrap();
                assert!(pi.td_s.abs() < 1e-12, "{}", pi.td_s);
            }
        }
    }

    #[test]
    fn speed_pi_places_the_two_poles() {
        // G = K/(T s + 1), F = K_c(T_i s + 1)/(T_i s): T_i s (T s + 1) + K K_c (T_i s + 1).
        let (k, t, omega, zeta) = (0.0021, 2.0, 0.5, 0.9);
        let pi = pole_placement_pi_first_order(k, t, omega, zeta).unwrap();
        let cl = add(
            &mul(&[pi.ti_s, 0.0], &[t, 1.0]),
            &[k * pi.kc * pi.ti_s, k * pi.kc],
        );
        assert_poly(&cl, &[1.0, 2.0 * zeta * omega, omega * omega]);
    }

    #[test]
    fn heading_pid_places_the_three_poles() {
        // G = K/(s(T s + 1)), F = (K_d s² + K_p s + K_i)/s: s²(T s + 1) + K(K_d s² + K_p s + K_i).
        let (k, t, omega, zeta, alpha) = (0.75, 3.5, 0.25, 0.9, 1.0);
        let pid = pole_placement_pid_integrator(k, t, omega, zeta, alpha).unwrap();
        let cl = add(&[t, 1.0, 0.0, 0.0], &[k * pid.kd, k * pid.kp, k * pid.ki]);
        assert_poly(&cl, &target3(omega, zeta, alpha));
    }

    #[test]
    fn depth_cascade_places_the_outer_poles() {
        let (u0, omega, zeta) = (1.5, 0.1, 1.0);
        let pi = depth_outer_pi(u0, omega, zeta).unwrap();
        assert_poly(
            &[1.0, u0 * pi.kp, u0 * pi.ki],
            &[1.0, 2.0 * zeta * omega, omega * omega],
        );
    }

    #[test]
    fn feedback_linearisation_gains_place_the_poles() {
        // Double integrator with PID: s³ + K_d s² + K_p s + K_i.
        let (omega, zeta, alpha) = (0.8, 0.7, 2.0);
        let g = feedback_linearisation_pid(omega, zeta, alpha);
        assert_poly(&[1.0, g.kd, g.kp, g.ki], &target3(omega, zeta, alpha));
    }

    #[test]
    fn impossible_specs_are_refused_with_the_bound() {
        let e = pole_placement_pid_second_order(-1.4, 3.3, 5.2, 0.1, 0.8, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ω must exceed"), "{e}");
        let e = pole_placement_pi_first_order(0.002, 2.0, 0.1, 0.7)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ω must exceed"), "{e}");
        let e = pole_placement_pid_integrator(0.75, 3.5, 0.05, 0.7, 1.0)
            .unwrap_err()
            .to_string();
        assert!(e.contains("ω must exceed"), "{e}");
    }

    /// Step response of the closed loop Y/R = N(s)/D(s) by fine integration of its controllable
    /// canonical form; returns the overshoot in % of the step.
    fn overshoot(num: &[f64], den: &[f64]) -> f64 {
        let (num, den) = (monic_num(num, den[0]), monic(den));
        let n = den.len() - 1;
        let mut x = vec![0.0; n];
        let (dt, mut peak, mut last) = (1e-3, f64::NEG_INFINITY, 0.0);
        for _ in 0..200_000 {
            let xd_last = 1.0 - (0..n).map(|i| den[n - i] * x[i]).sum::<f64>();
            let mut xd: Vec<f64> = x[1..].to_vec();
            xd.push(xd_last);
            for i in 0..n {
                x[i] += dt * xd[i];
            }
            // y = Σ b_j x_{j+1}, b_j the coefficient of s^j.
            let y: f64 = num.iter().rev().enumerate().map(|(j, b)| b * x[j]).sum();
            peak = peak.max(y);
            last = y;
        }
        100.0 * (peak / last - 1.0).max(0.0)
    }

    fn monic_num(p: &[f64], lead: f64) -> Vec<f64> {
        p.iter().map(|c| c / lead).collect()
    }

    #[test]
    fn setpoint_weights_remove_the_overshoot_of_the_zero() {
        // Heading: G = K/(s(Ts + 1)), PID; Y/R = K(bK_p s + K_i)/(Ts³ + (1 + KK_d)s² + KK_p s + KK_i).
        let (k, t, omega, zeta, alpha) = (0.75, 3.5, 0.25, 1.0, 1.0);
        let g = pole_placement_pid_integrator(k, t, omega, zeta, alpha).unwrap();
        let den = [t, 1.0 + k * g.kd, k * g.kp, k * g.ki];
        let plain = overshoot(&[k * g.kp, k * g.ki], &den);
        let b = setpoint_weight_pid(g.kp, g.ki, alpha, omega);
        let weighted = overshoot(&[k * b * g.kp, k * g.ki], &den);
        assert!(plain > 10.0, "plain PID overshoots {plain:.1} %");
        assert!(weighted < 0.5, "weighted overshoots {weighted:.2} %");
        // Speed: G = K/(Ts + 1), PI with feedforward ff = 1/K; Y/R = K((ff + bK_p)s + K_i)/(Ts² + (1 + KK_p)s + KK_i).
        let (k, t, omega) = (0.0021, 4.0, 0.5);
        let pi = pole_placement_pi_first_order(k, t, omega, 1.0)
            .unwrap()
            .parallel();
        let ff = 1.0 / k;
        let den = [t, 1.0 + k * pi.kp, k * pi.ki];
        let plain = overshoot(&[k * (ff + pi.kp), k * pi.ki], &den);
        let b = setpoint_weight_pi(pi.kp, pi.ki, ff, omega);
        let weighted = overshoot(&[k * (ff + b * pi.kp), k * pi.ki], &den);
        assert!(
            plain > 5.0,
            "plain PI with feedforward overshoots {plain:.1} %"
        );
        assert!(weighted < 0.5, "weighted overshoots {weighted:.2} %");
    }

    /// Roots of a real cubic or quadratic by the closed form (independent of the laws): the
    /// characteristic polynomial is compared at its roots instead of by its coefficients.
    fn eval(p: &[f64], x: f64) -> f64 {
        p.iter().fold(0.0, |acc, c| acc * x + c)
    }

    #[test]
    fn imc_pi_keeps_the_plant_pole_and_gives_a_first_order_loop() {
        // G = K/(Ts + 1), F = (K_p s + K_i)/s: closed loop s(Ts + 1) + K(K_p s + K_i)
        // = (Ts + 1)(s + 1/λ): the plant pole −1/T stays, the new one is −1/λ; the reference
        // path K(K_p s + K_i) = (K/λ)(Ts + 1) cancels the plant pole: Y/R = 1/(λs + 1).
        for (k, t, lambda) in [(0.0021, 0.8, 4.0), (0.0021, 4.0, 1.0), (-1.5, 0.3, 2.0)] {
            let g = imc_pi_first_order(Loop::Speed, k, t, lambda).unwrap();
            let cl = add(&[t, 1.0, 0.0], &[k * g.kp, k * g.ki]);
            for root in [-1.0 / t, -1.0 / lambda] {
                assert!(
                    eval(&cl, root).abs() < 1e-9 * eval(&cl, 0.0).abs().max(1.0),
                    "{cl:?}"
                );
            }
            assert!(g.kp * k > 0.0 && g.ki * k > 0.0, "{g:?}");
            let num = [k * g.kp, k * g.ki];
            // Numerator ∝ (Ts + 1): its root is the plant pole.
            assert!((num[1] / num[0] - 1.0 / t).abs() < 1e-12);
        }
        assert!(imc_pi_first_order(Loop::Speed, 0.0, 1.0, 1.0).is_err());
        assert!(imc_pi_first_order(Loop::Speed, 1.0, 1.0, -1.0).is_err());
    }

    #[test]
    fn imc_pid_cancels_both_lags() {
        // G = K/((Ts + 1)(τs + 1)), F = (K_d s² + K_p s + K_i)/s:
        // closed loop s(a2 s² + a1 s + 1) + K(K_d s² + K_p s + K_i) = (a2 s² + a1 s + 1)(s + 1/λ).
        let (k, t, tau, lambda) = (0.002, 0.8, 1.0, 3.0);
        let (a1, a2) = (t + tau, t * tau);
        let g = imc_pid_second_order(Loop::Speed, k, a1, a2, lambda).unwrap();
        let cl = add(&[a2, a1, 1.0, 0.0], &[k * g.kd, k * g.kp, k * g.ki]);
        assert_poly(&cl, &mul(&[a2, a1, 1.0], &[1.0, 1.0 / lambda]));
        assert!(
            (g.kp - (t + tau) / (k * lambda)).abs() < 1e-9
                && (g.kd - t * tau / (k * lambda)).abs() < 1e-9
        );
    }

    #[test]
    fn imc_heading_pd_has_a_positive_derivative_and_a_first_order_loop() {
        // G = K/(s(Ts + 1)), F = K_d s + K_p: s(Ts + 1) + K(K_d s + K_p) = (Ts + 1)(s + 1/λ) for
        // any T, also where pole placement needs K_d < 0 (ω < 1/((α + 2ζ)T)).
        for (k, t, lambda) in [(0.75, 0.2, 1.0), (0.75, 3.5, 4.0), (2.0, 0.05, 0.5)] {
            let g = imc_pd_integrator(k, t, lambda, false).unwrap();
            assert!(g.kd >= 0.0 && g.ki == 0.0, "{g:?}");
            let cl = add(&[t, 1.0, 0.0], &[k * g.kd, k * g.kp]);
            assert_poly(&cl, &mul(&[t, 1.0], &[1.0, 1.0 / lambda]));
            // Pole placement at ω = 1/λ (ζ = α = 1) needs K_d < 0 exactly when 3ωT < 1.
            assert_eq!(
                pole_placement_pid_integrator(k, t, 1.0 / lambda, 1.0, 1.0).is_err(),
                3.0 * t / lambda < 1.0
            );
            // With SIMC's integral (τ_I = 4λ): s²(Ts + 1) + K(K_d s² + K_p s + K_i)
            // = (Ts + 1)(s² + s/λ + 1/(4λ²)) = (Ts + 1)(s + 1/(2λ))².
            let g = imc_pd_integrator(k, t, lambda, true).unwrap();
            let cl = add(&[t, 1.0, 0.0, 0.0], &[k * g.kd, k * g.kp, k * g.ki]);
            let half = 1.0 / (2.0 * lambda);
            assert_poly(&cl, &mul(&[t, 1.0], &mul(&[1.0, half], &[1.0, half])));
        }
    }

    #[test]
    fn structures_follow_the_gains() {
        let g = |kp, ki, kd| ParallelPid { kp, ki, kd };
        assert_eq!(Structure::of(&g(1.0, 0.0, 0.0)), Structure::P);
        assert_eq!(Structure::of(&g(1.0, 1.0, 0.0)), Structure::PI);
        assert_eq!(Structure::of(&g(1.0, 0.0, 1.0)), Structure::PD);
        assert_eq!(Structure::of(&g(1.0, 1.0, 1.0)), Structure::PID);
        assert_eq!(
            serde_json::to_string(&Structure::PiFeedforward).unwrap(),
            "\"PI+feedforward\""
        );
        assert_eq!(serde_json::to_string(&Method::Imc).unwrap(), "\"imc\"");
    }

    #[test]
    fn schedule_scales_with_the_inverse_square_of_speed() {
        assert!((fin_schedule(2.0, 1.5, 0.75) - 8.0).abs() < 1e-12);
    }
}
