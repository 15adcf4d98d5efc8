//! Gain, phase and delay margins of a loop transfer function L(jω), by a dense logarithmic
//! frequency sweep (the loops here are low order; 4000 points from 1e-3 to 1e3 rad/s resolve
//! every crossing well below 0.5 % in frequency).

use nalgebra::Complex;
use serde::{Deserialize, Serialize};

pub type C = Complex<f64>;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Margins {
    /// Gain margin, dB (infinite if the phase never crosses −180°).
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub gain_margin_db: f64,
    /// Phase margin, deg.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub phase_margin_deg: f64,
    /// Delay margin PM/ω_c, s.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub delay_margin_s: f64,
    /// Gain crossover frequency, rad/s.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub crossover_rad_s: f64,
}

/// Margins of L(s) evaluated by `l` at s = jω.
pub fn margins(l: impl Fn(C) -> C) -> Margins {
    let n = 4000;
    let (lo, hi) = (1e-3f64.ln(), 1e3f64.ln());
    let w: Vec<f64> = (0..n)
        .map(|i| (lo + (hi - lo) * i as f64 / (n - 1) as f64).exp())
        .collect();
    let vals: Vec<C> = w.iter().map(|&w| l(C::new(0.0, w))).collect();
    // Continuous phase (unwrapped), deg.
    let mut phase = Vec::with_capacity(n);
    let mut prev = vals[0].arg();
    let mut offset = 0.0;
    for v in &vals {
        let a = v.arg();
        let d = a - prev;
        if d > std::f64::consts::PI {
            offset -= 2.0 * std::f64::consts::PI;
        } else if d < -std::f64::consts::PI {
            offset += 2.0 * std::f64::consts::PI;
        }
        prev = a;
        phase.push((a + offset).to_degrees());
    }
    let mag: Vec<f64> = vals.iter().map(|v| v.norm()).collect();
    let mut pm = f64::INFINITY;
    let mut wc = f64::NAN;
    let mut gm = f64::INFINITY;
    for i in 1..n {
        // Gain crossovers: |L| = 1.
        if (mag[i - 1] - 1.0) * (mag[i] - 1.0) <= 0.0 && mag[i - 1] != mag[i] {
            let a = (1.0 - mag[i - 1]) / (mag[i] - mag[i - 1]);
            let ph = phase[i - 1] + a * (phase[i] - phase[i - 1]);
            // Distance to the nearest odd multiple of −180°.
            let m = ((ph + 180.0) / 360.0).round();
            let this_pm = ph + 180.0 - 360.0 * m;
            if this_pm < pm {
                pm = this_pm;
                wc = w[i - 1] + a * (w[i] - w[i - 1]);
            }
        }
        // Phase crossovers: phase = −180° + k·360°, where |L| < 1: how much the gain may grow.
        // A crossover where |L| > 1 is a lower gain margin (a conditionally stable loop, as a
        // PID on a plant with a slow pole, ψ̈ ≈ v, is): the gain may shrink that far.
        let k0 = ((phase[i - 1] + 180.0) / 360.0).floor();
        let k1 = ((phase[i] + 180.0) / 360.0).floor();
        if k0 != k1 {
            let target = 360.0 * k0.max(k1) - 180.0;
            let a = (target - phase[i - 1]) / (phase[i] - phase[i - 1]);
            let m = mag[i - 1] + a * (mag[i] - mag[i - 1]);
            let g = -20.0 * m.log10();
            if g > 0.0 && g < gm {
                gm = g;
            }
        }
    }
    Margins {
        gain_margin_db: gm,
        phase_margin_deg: pm,
        delay_margin_s: if wc.is_finite() {
            pm.to_radians() / wc
        } else {
            f64::INFINITY
        },
        crossover_rad_s: wc,
    }
}

/// First-order lag 1/(1 + sτ).
pub fn lag(s: C, tau: f64) -> C {
    C::new(1.0, 0.0) / (s * tau + 1.0)
}

/// Fin servo of Andersson (2019) eq. 2.33: k/(τs² + s + k).
pub fn servo(s: C, tau: f64, k: f64) -> C {
    C::new(k, 0.0) / (s * s * tau + s + k)
}

/// Parallel PID with a filtered derivative: K_p + K_i/s + K_d s/(1 + T_f s).
pub fn pid(s: C, kp: f64, ki: f64, kd: f64, tf: f64) -> C {
    s.inv() * ki + kp + s * kd / (s * tf + 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn margins_of_a_textbook_loop() {
        // L = K/(s(s+1)(s+2)) with K = 2: phase −180° at ω = √2 where |L| = 2/(√2·√3·√6) = 1/3:
        // GM = 20 log10 3 = 9.54 dB. Gain crossover where ω²(ω²+1)(ω²+4) = 4: ω ≈ 0.7494,
        // PM = 180 − 90 − atan(ω) − atan(ω/2) ≈ 32.6°.
        let m = margins(|s| C::new(2.0, 0.0) / (s * (s + 1.0) * (s + 2.0)));
        assert!((m.gain_margin_db - 9.542).abs() < 0.02, "{m:?}");
        assert!((m.crossover_rad_s - 0.7494).abs() < 0.003, "{m:?}");
        let pm = 90.0 - 0.7494f64.atan().to_degrees() - (0.7494f64 / 2.0).atan().to_degrees();
        assert!((m.phase_margin_deg - pm).abs() < 0.2, "{m:?} vs {pm}");
        assert!((m.delay_margin_s - pm.to_radians() / 0.7494).abs() < 0.01);
    }

    #[test]
    fn a_first_order_loop_has_infinite_gain_margin() {
        let m = margins(|s| C::new(5.0, 0.0) / (s + 1.0));
        assert!(m.gain_margin_db.is_infinite());
        // |L| = 1 at ω = √24: PM = 180 − atan(√24).
        assert!((m.phase_margin_deg - (180.0 - 24f64.sqrt().atan().to_degrees())).abs() < 0.1);
    }
}
