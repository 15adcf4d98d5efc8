//! Linear models at an operating point (docs/method.md §3.3): the continuous-time mathematics of
//! second-order loops (poles of a discrete pair, the time to 63 % of a step), and the loop models
//! read off the linearised nonlinear models. The continuous-time reading of an ARX model, which
//! uses these, is the ARX structure's own (`structures::arx`).

use super::param::Named;

/// Continuous poles s = ln(z)/h of z² + a1 z + a2 (possibly complex: returns (Re, Im) pairs).
pub fn poles2(a1: f64, a2: f64, h: f64) -> Option<[(f64, f64); 2]> {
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
    pitch_from_terms(th(p, "th1"), th(p, "th3"), th(p, "th4"), u0)
}

/// [`pitch_from_nonlinear`] from the terms themselves: (K, a1, a2), None without a restoring
/// moment (θ3 ≥ 0).
pub fn pitch_from_terms(t1: f64, t3: f64, t4: f64, u0: f64) -> Option<(f64, f64, f64)> {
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
