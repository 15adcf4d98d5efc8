//! Linear models at an operating point (METHOD.md §3.3): continuous-time parameters of ARX
//! models through their poles and DC gain, and the same read off the linearised nonlinear models.

use super::models::Param;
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

/// Continuous quantities of an ARX model, as a function of θ (for error propagation).
fn continuous_values(arx: &Arx, th: &[f64], h: f64) -> Option<Vec<f64>> {
    match (arx.continuous, arx.na, arx.nb) {
        ("first_order", 1, 1) => {
            let z = -th[0];
            if !(z > 0.0 && z < 1.0) {
                return None;
            }
            Some(vec![-h / z.ln(), th[1] / (1.0 - z)])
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
                Some(vec![tau, tau * prod, dc])
            } else {
                // K/(1 + a1 s + a2 s²): a2 = 1/Πs, a1 = −Σs/Πs.
                Some(vec![dc, -sum / prod, 1.0 / prod])
            }
        }
        _ => None,
    }
}

/// Derived continuous parameters with standard errors by first-order propagation of the
/// parameter covariance Σ: var(g) = ∇gᵀ Σ ∇g, the gradient by central differences.
pub fn arx_derived(arx: &Arx, th: &[f64], cov: &[f64], h: f64) -> Vec<Param> {
    let Some(v) = continuous_values(arx, th, h) else {
        return vec![];
    };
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
    match arx.continuous {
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
    }
}

/// Speed loop from the surge model at u0: T_u = −1/(θ1 + 2θ2u0), with the steady propeller
/// speed n0 = sqrt(−(θ1u0 + θ2u0²)/θ3) and K_u = 2θ3n0·T_u (per RPM of both propellers).
pub fn speed_from_surge(th: &[f64], u0: f64) -> Option<(f64, f64, f64)> {
    let slope = th[0] + 2.0 * th[1] * u0.abs();
    let n2 = -(th[0] * u0 + th[1] * u0 * u0.abs()) / th[2];
    if !(slope < 0.0) || !(n2 > 0.0) {
        return None;
    }
    let t = -1.0 / slope;
    let n0 = n2.sqrt();
    Some((2.0 * th[2] * n0 * t, t, n0))
}

/// Pitch loop from the pitch model at u0 (sin θ ≈ θ, q ≈ 0): a2 = −1/θ3, a1 = θ1/θ3,
/// K = −θ4u0²/θ3.
pub fn pitch_from_nonlinear(th: &[f64], u0: f64) -> Option<(f64, f64, f64)> {
    if !(th[2] < 0.0) {
        return None;
    }
    Some((-th[3] * u0 * u0 / th[2], th[0] / th[2], -1.0 / th[2]))
}

/// Heading loop from the yaw model at u0 (r ≈ 0): T = −1/θ1, K = θ3u0²·T.
pub fn heading_from_yaw(th: &[f64], u0: f64) -> Option<(f64, f64)> {
    if !(th[0] < 0.0) {
        return None;
    }
    let t = -1.0 / th[0];
    Some((th[2] * u0 * u0 * t, t))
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
    fn linearised_surge_matches_a_hand_computation() {
        // u̇ = −0.1u − 0.15|u|u + 5e-7 n²: at u0 = 1.5, n0² = (0.15 + 0.3375)/5e-7.
        let th = [-0.1, -0.15, 5e-7];
        let (k, t, n0) = speed_from_surge(&th, 1.5).unwrap();
        assert!((t - 1.0 / 0.55).abs() < 1e-12);
        assert!((n0 - (0.4875f64 / 5e-7).sqrt()).abs() < 1e-9);
        assert!((k - 2.0 * 5e-7 * n0 * t).abs() < 1e-15);
    }
}
