//! Linear models at an operating point (METHOD.md §3.3): continuous-time parameters of ARX
//! models through their poles and DC gain, and the same read off the linearised nonlinear models.

use super::models::{Named, Param};
use super::structures::Arx;

fn param(name: &str, unit: &str, meaning: &str, value: f64, std_err: f64) -> Param {
    Param {
        name: name.into(),
        unit: unit.into(),
        meaning: meaning.into(),
        value,
        std_err,
        truth: None,
    }
}

/// Continuous poles s = ln(z)/h of z² + a1 z + a2 (possibly complex: returns (Re, Im) pairs).
fn poles2(a1: f64, a2: f64, h: f64) -> Option<[(f64, f64); 2]> {
    let disc = a1 * a1 - 4.0 * a2;
    let ln = |re: f64, im: f64| {
        let r = (re * re + im * im).sqrt();
        (r.ln() / h, im.atan2(re) / h)
    };
    if disc >= 0.0 {
        let z1 = (-a1 + disc.sqrt()) / 2.0;
        let z2 = (-a1 - disc.sqrt()) / 2.0;
        if z1 <= 0.0 || z2 <= 0.0 {
            return None; // a pole on the negative real axis has no continuous counterpart
        }
        Some([ln(z1, 0.0), ln(z2, 0.0)])
    } else {
        let (re, im) = (-a1 / 2.0, (-disc).sqrt() / 2.0);
        Some([ln(re, im), ln(re, -im)])
    }
}

/// Continuous quantities of an ARX model, as a function of θ (for error propagation, and the
/// adapter's plants): `first_order` [τ, K, τ], `pitch` [K, a1, a2]; None without a stable
/// continuous counterpart.
pub fn continuous_values(arx: &Arx, th: &[f64], h: f64) -> Option<Vec<f64>> {
    match (arx.continuous, arx.na, arx.nb) {
        ("first_order", 1, 1) => {
            let z = -th[0];
            if !(z > 0.0 && z < 1.0) {
                return None;
            }
            let tau = -h / z.ln();
            Some(vec![tau, th[1] / (1.0 - z), tau])
        }
        ("servo", 2, _) | ("pitch", 2, _) => {
            let [p1, p2] = poles2(th[0], th[1], h)?;
            // Products/sums of a conjugate or real pair are real.
            let sum = p1.0 + p2.0;
            let prod = p1.0 * p2.0 - p1.1 * p2.1;
            let b: f64 = th[2..2 + arx.nb].iter().sum();
            let dc = b / (1.0 + th[0] + th[1]);
            if arx.continuous == "servo" {
                // δ̈ = (−δ̇ + k(δ_ref − δ))/τ: s² + s/τ + k/τ → τ = −1/Σs, k = τ·Πs.
                let tau = -1.0 / sum;
                Some(vec![tau, tau * prod, dc, t63_second_order(sum, prod)?])
            } else {
                // K/(1 + a1 s + a2 s²): a2 = 1/Πs, a1 = −Σs/Πs.
                Some(vec![dc, -sum / prod, 1.0 / prod])
            }
        }
        _ => None,
    }
}

/// Time to 63 % of the unit step of Πs/(s² − Σs·s + Πs) (two stable poles, real or a complex
/// pair), s: the response y(t) = 1 − (p2·e^{p1 t} − p1·e^{p2 t})/(p2 − p1) solved by bisection
/// before its first peak.
pub fn t63_second_order(sum: f64, prod: f64) -> Option<f64> {
    if !(sum < 0.0 && prod > 0.0) {
        return None;
    }
    let wn = prod.sqrt();
    let zeta = -sum / (2.0 * wn);
    let y = |t: f64| {
        if (zeta - 1.0).abs() < 1e-9 {
            1.0 - (-wn * t).exp() * (1.0 + wn * t)
        } else if zeta > 1.0 {
            let d = wn * (zeta * zeta - 1.0).sqrt();
            let (p1, p2) = (-zeta * wn + d, -zeta * wn - d);
            1.0 - (p2 * (p1 * t).exp() - p1 * (p2 * t).exp()) / (p2 - p1)
        } else {
            let wd = wn * (1.0 - zeta * zeta).sqrt();
            1.0 - (-zeta * wn * t).exp() * ((wd * t).cos() + zeta * wn / wd * (wd * t).sin())
        }
    };
    // The response rises monotonically up to its first peak (at π/ω_d, or never when real).
    let mut hi = if zeta < 1.0 {
        std::f64::consts::PI / (wn * (1.0 - zeta * zeta).sqrt())
    } else {
        50.0 / (-sum)
    };
    let target = 1.0 - (-1.0f64).exp();
    if y(hi) < target {
        hi *= 4.0;
        if y(hi) < target {
            return None;
        }
    }
    let mut lo = 0.0;
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if y(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// The continuous parameters of `continuous_values` and their gradients with respect to the
/// ARX θ (one row per continuous parameter), by central differences; None where θ has no
/// continuous counterpart.
pub fn continuous_gradient(arx: &Arx, th: &[f64], h: f64) -> Option<(Vec<f64>, Vec<Vec<f64>>)> {
    let v = continuous_values(arx, th, h)?;
    let p = th.len();
    let mut grad = vec![vec![0.0; p]; v.len()];
    for j in 0..p {
        let d = (th[j].abs() * 1e-6).max(1e-12);
        let (mut tp, mut tm) = (th.to_vec(), th.to_vec());
        tp[j] += d;
        tm[j] -= d;
        if let (Some(a), Some(b)) = (
            continuous_values(arx, &tp, h),
            continuous_values(arx, &tm, h),
        ) {
            for i in 0..v.len() {
                grad[i][j] = (a[i] - b[i]) / (2.0 * d);
            }
        }
    }
    Some((v, grad))
}

/// Derived continuous parameters with standard errors by first-order propagation of the
/// parameter covariance Σ: var(g) = ∇gᵀ Σ ∇g, the gradient by central differences.
pub fn arx_derived(arx: &Arx, th: &[f64], cov: &[f64], h: f64) -> Vec<Param> {
    let Some((v, grad)) = continuous_gradient(arx, th, h) else {
        return vec![];
    };
    let p = th.len();
    let se: Vec<f64> = grad
        .iter()
        .map(|g| {
            let mut var = 0.0;
            for a in 0..p {
                for b in 0..p {
                    var += g[a] * cov.get(a * p + b).copied().unwrap_or(0.0) * g[b];
                }
            }
            var.max(0.0).sqrt()
        })
        .collect();
    let (iu, ou) = (arx.input.unit(), arx.output.unit());
    let t63 = |i: usize| {
        param(
            "time_constant_s",
            "s",
            "time to 63 % of a unit step, after the dead time",
            v[i],
            se[i],
        )
    };
    let delay = param(
        "delay_s",
        "s",
        "dead time (whole samples)",
        arx.delay as f64 * h,
        0.0,
    );
    let mut out = match arx.continuous {
        "first_order" => vec![
            param("tau", "s", "time constant, -h/ln(-a1_z)", v[0], se[0]),
            param(
                "K",
                &format!("{ou}/{iu}"),
                "static gain, b1_z/(1 + a1_z)",
                v[1],
                se[1],
            ),
        ],
        "servo" => vec![
            param(
                "tau",
                "s",
                "servo tau of d'' = (-d' + k (d_ref - d))/tau (seed 2.33)",
                v[0],
                se[0],
            ),
            param("k", "1/s", "servo k of seed 2.33", v[1], se[1]),
            param("dc_gain", "1", "static gain", v[2], se[2]),
            t63(3),
        ],
        _ => vec![
            param(
                "K",
                &format!("{ou}/{iu}"),
                "static gain of K/(1 + a1 s + a2 s^2)",
                v[0],
                se[0],
            ),
            param(
                "a1",
                "s",
                "a1 of K/(1 + a1 s + a2 s^2) (= T1 + T2)",
                v[1],
                se[1],
            ),
            param(
                "a2",
                "s^2",
                "a2 of K/(1 + a1 s + a2 s^2) (= T1 T2)",
                v[2],
                se[2],
            ),
        ],
    };
    if arx.family == "actuator" {
        if arx.continuous == "first_order" {
            out.push(t63(2));
        }
        out.push(delay);
    }
    out
}

/// A nonlinear model's parameters by name (a term left out reads as zero).
fn th(p: &Named, name: &str) -> f64 {
    p.get(name).copied().unwrap_or(0.0)
}

/// Speed loop from the surge model at u0: T_u = −1/(θ1 + 2θ2u0), with the steady propeller
/// speed n0 = sqrt(−(θ1u0 + θ2u0²)/θ3) and K_u = 2θ3n0·T_u (per RPM of both propellers).
pub fn speed_from_surge(p: &Named, u0: f64) -> Option<(f64, f64, f64)> {
    let (t1, t2, t3) = (th(p, "th1"), th(p, "th2"), th(p, "th3"));
    let slope = t1 + 2.0 * t2 * u0.abs();
    let n2 = -(t1 * u0 + t2 * u0 * u0.abs()) / t3;
    if !(slope < 0.0) || !(n2 > 0.0) {
        return None;
    }
    let t = -1.0 / slope;
    let n0 = n2.sqrt();
    Some((2.0 * t3 * n0 * t, t, n0))
}

/// Pitch loop from the pitch model at u0 (sin θ ≈ θ, q ≈ 0): a2 = −1/θ3, a1 = θ1/θ3,
/// K = −θ4u0²/θ3.
pub fn pitch_from_nonlinear(p: &Named, u0: f64) -> Option<(f64, f64, f64)> {
    let (t1, t3, t4) = (th(p, "th1"), th(p, "th3"), th(p, "th4"));
    if !(t3 < 0.0) {
        return None;
    }
    Some((-t4 * u0 * u0 / t3, t1 / t3, -1.0 / t3))
}

/// Heading loop from the yaw model at u0 (r ≈ 0): T = −1/θ1, K = θ3u0²·T.
pub fn heading_from_yaw(p: &Named, u0: f64) -> Option<(f64, f64)> {
    let (t1, t3) = (th(p, "th1"), th(p, "th3"));
    if !(t1 < 0.0) {
        return None;
    }
    let t = -1.0 / t1;
    Some((t3 * u0 * u0 * t, t))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ident::dataset::Signal;

    fn arx(kind: &'static str, na: usize, nb: usize) -> Arx {
        Arx {
            name: "t",
            family: "actuator",
            equation: "",
            input: Signal::ElevatorCmd,
            output: Signal::Elevator,
            na,
            nb,
            offset: false,
            continuous: kind,
            max_rate: None,
            decimate: 1,
            delay: 0,
            rate_limit: None,
        }
    }

    #[test]
    fn first_order_maps_back_to_tau_and_gain() {
        // ZOH discretisation of K/(1 + sτ): a = e^{−h/τ}, b = K(1 − a).
        let (tau, k, h) = (0.5f64, 2.0, 0.05);
        let a = (-h / tau).exp();
        let v = continuous_values(&arx("first_order", 1, 1), &[-a, k * (1.0 - a)], h).unwrap();
        assert!((v[0] - tau).abs() < 1e-12 && (v[1] - k).abs() < 1e-12);
    }

    #[test]
    fn servo_maps_back_through_its_poles() {
        // Poles of s² + s/τ + k/τ for τ = 0.0625, k = 6.25 (ω_n = 10, ζ = 0.8): −8 ± 6j.
        let h = 0.05;
        let (re, im) = (-8.0f64, 6.0f64);
        let r = (re * h).exp();
        let a1 = -2.0 * r * (im * h).cos();
        let a2 = r * r;
        let v = continuous_values(&arx("servo", 2, 2), &[a1, a2, 0.1, 0.1], h).unwrap();
        assert!((v[0] - 0.0625).abs() < 1e-9, "tau {}", v[0]);
        assert!((v[1] - 6.25).abs() < 1e-9, "k {}", v[1]);
    }

    #[test]
    fn t63_matches_a_fine_simulation() {
        // Independent check: integrate ÿ = ω²(1 − y) − 2ζω ẏ finely and find y = 1 − 1/e.
        for (wn, zeta) in [(10.0f64, 0.8f64), (5.0, 1.0), (3.0, 2.5), (20.0, 0.3)] {
            let (mut y, mut yd, mut t, dt) = (0.0f64, 0.0f64, 0.0f64, 1e-6);
            while y < 1.0 - (-1.0f64).exp() {
                let ydd = wn * wn * (1.0 - y) - 2.0 * zeta * wn * yd;
                yd += dt * ydd;
                y += dt * yd;
                t += dt;
            }
            let got = t63_second_order(-2.0 * zeta * wn, wn * wn).unwrap();
            assert!(
                (got - t).abs() < 1e-4 * t.max(0.01) + 2e-6,
                "wn {wn} zeta {zeta}: {got} vs {t}"
            );
        }
        // First order reported as τ.
        let (tau, h) = (0.1f64, 0.05);
        let a = (-h / tau).exp();
        let v = continuous_values(&arx("first_order", 1, 1), &[-a, 1.0 - a], h).unwrap();
        assert!((v[2] - tau).abs() < 1e-12);
    }

    #[test]
    fn linearised_surge_matches_a_hand_computation() {
        // u̇ = −0.1u − 0.15|u|u + 5e-7 n²: at u0 = 1.5, n0² = (0.15 + 0.3375)/5e-7.
        let th: Named = [("th1", -0.1), ("th2", -0.15), ("th3", 5e-7)]
            .iter()
            .map(|(n, v)| (n.to_string(), *v))
            .collect();
        let (k, t, n0) = speed_from_surge(&th, 1.5).unwrap();
        assert!((t - 1.0 / 0.55).abs() < 1e-12);
        assert!((n0 - (0.4875f64 / 5e-7).sqrt()).abs() < 1e-9);
        assert!((k - 2.0 * 5e-7 * n0 * t).abs() < 1e-15);
    }
}
