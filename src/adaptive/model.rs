//! The adapted loops and their models: which loops the adapter adapts, each one's offline plant
//! (the centre of its bounds), the ARX prior made from it, the projection of an estimate into
//! the bounds, and the plants with an estimate put in.

use crate::base::Loop;
use crate::ident::estimate::loop_structures;
use crate::ident::structures::Arx;
use crate::tune::plants::Plants;

/// The period of the offline loop models' rows, s (5 Hz: docs/method.md §3.3).
pub(super) const MODEL_PERIOD_S: f64 = 0.2;

/// How the control-rate samples make the estimators' rows: block means of `decimate` samples
/// (an anti-alias filter), one row every `h` s, as near the offline models' 5 Hz as the control
/// rate allows (20 Hz: 4 samples; 10 Hz: 2; 50 Hz: 10; 1 Hz: 1, h = 1 s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct RowRate {
    pub decimate: usize,
    /// The row period, s.
    pub h: f64,
}

impl RowRate {
    /// The rows at the control period `control_period_s` (s, > 0).
    pub(super) fn of(control_period_s: f64) -> RowRate {
        let decimate = (MODEL_PERIOD_S / control_period_s).round().max(1.0) as usize;
        RowRate {
            decimate,
            h: decimate as f64 * control_period_s,
        }
    }

    /// The forgetting factor per row for `lambda` per 5 Hz row: the same memory in seconds,
    /// λ^(h/0.2).
    pub(super) fn forgetting(&self, lambda: f64) -> f64 {
        lambda.powf(self.h / MODEL_PERIOD_S)
    }
}

/// The loops the adapter adapts: the speed loop, the depth cascade's inner pitch loop and the
/// heading loop (the depth loop over pitch is checked, not adapted).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Adapted {
    Speed,
    Pitch,
    Heading,
}

impl Adapted {
    /// The adapted loop `lp` is, if the adapter adapts it.
    pub(super) fn of(lp: Loop) -> Option<Adapted> {
        match lp {
            Loop::Speed => Some(Adapted::Speed),
            Loop::Pitch => Some(Adapted::Pitch),
            Loop::Heading => Some(Adapted::Heading),
            Loop::Depth => None,
        }
    }

    pub(super) fn as_loop(self) -> Loop {
        match self {
            Adapted::Speed => Loop::Speed,
            Adapted::Pitch => Loop::Pitch,
            Adapted::Heading => Loop::Heading,
        }
    }

    /// The loop's name, for a person.
    pub(super) fn name(self) -> &'static str {
        self.as_loop().as_str()
    }

    /// The loop as the interfaces of `tune` and `control` (gain sets, designs) take it.
    pub(super) fn key(self) -> crate::base::Loop {
        self.as_loop()
    }

    /// The loop's linear ARX structure (docs/method.md §3.3).
    pub(super) fn arx(self) -> Arx {
        let [speed, pitch, heading] = loop_structures();
        match self {
            Adapted::Speed => speed,
            Adapted::Pitch => pitch,
            Adapted::Heading => heading,
        }
    }

    /// The names of the continuous parameters of the loop model.
    pub(super) fn parameter_names(self) -> Vec<String> {
        let n: &[&str] = match self {
            Adapted::Pitch => &["K", "a1", "a2"],
            Adapted::Speed | Adapted::Heading => &["K", "T"],
        };
        n.iter().map(|s| s.to_string()).collect()
    }

    /// Where each of [`Adapted::parameter_names`] is in `continuous_values`: first order
    /// [T, K, T63], pitch [K, a1, a2].
    pub(super) fn continuous_order(self) -> &'static [usize] {
        match self {
            Adapted::Pitch => &[0, 1, 2],
            Adapted::Speed | Adapted::Heading => &[1, 0],
        }
    }
}

/// A loop's offline plant as the adapter starts from it.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct OfflinePlant {
    /// The continuous parameters, in the order of [`Adapted::parameter_names`].
    pub nominal: Vec<f64>,
    /// The scale of the loop's output (the offset's prior).
    pub output_scale: f64,
    /// Whether the plant's input is the actuator's command (its lag inside the plant).
    pub from_command: bool,
}

/// A loop's offline plant from the offline plants (their error when there is none).
pub(super) fn offline(plants: &Plants, lp: Adapted) -> Result<OfflinePlant, String> {
    match lp {
        Adapted::Speed => plants
            .speed
            .as_ref()
            .map(|p| OfflinePlant {
                nominal: vec![p.k, p.t_s],
                output_scale: p.u0,
                from_command: p.includes_propeller,
            })
            .map_err(|e| e.clone()),
        Adapted::Pitch => plants
            .pitch
            .as_ref()
            .map(|p| OfflinePlant {
                nominal: vec![p.k, p.a1, p.a2],
                output_scale: 0.1,
                from_command: false,
            })
            .map_err(|e| e.clone()),
        Adapted::Heading => plants
            .heading
            .as_ref()
            .map(|p| OfflinePlant {
                nominal: vec![p.k, p.t_s],
                output_scale: 0.05,
                from_command: false,
            })
            .map_err(|e| e.clone()),
    }
}

/// An ARX prior: θ0 and the variance of each coefficient.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Prior {
    pub theta: Vec<f64>,
    pub variance: Vec<f64>,
}

/// ARX θ0 at the row period `h` (s) from continuous parameters (the offset starts at 0), with
/// its prior σ: ±50 % on the dynamics, `scale`/20 on the offset.
pub(super) fn arx_prior(lp: Adapted, c: &[f64], scale: f64, h: f64) -> Prior {
    let (theta, mut sd): (Vec<f64>, Vec<f64>) = match lp {
        Adapted::Pitch => {
            // K/(1 + a1 s + a2 s²): z² − 2e^{σh}cos(ωh) z + e^{2σh}, B = K·(1 + a1_z + a2_z)
            // split.
            let (k, a1, a2) = (c[0], c[1], c[2]);
            let (sr, disc) = (-a1 / (2.0 * a2), a1 * a1 - 4.0 * a2);
            let (a1z, a2z) = if disc >= 0.0 {
                let d = disc.sqrt() / (2.0 * a2);
                let (z1, z2) = ((h * (sr + d)).exp(), (h * (sr - d)).exp());
                (-(z1 + z2), z1 * z2)
            } else {
                let w = (-disc).sqrt() / (2.0 * a2);
                let m = (h * sr).exp();
                (-2.0 * m * (w * h).cos(), m * m)
            };
            let b = k * (1.0 + a1z + a2z) / 2.0;
            let th = vec![a1z, a2z, b, b];
            let sd = th.iter().map(|v| 0.5 * v.abs() + 1e-6).collect();
            (th, sd)
        }
        Adapted::Speed | Adapted::Heading => {
            let z = (-h / c[1]).exp();
            let th = vec![-z, c[0] * (1.0 - z)];
            let sd = vec![0.5 * (1.0 - z) + 1e-6, 0.5 * th[1].abs() + 1e-12];
            (th, sd)
        }
    };
    let mut theta = theta;
    theta.push(0.0);
    sd.push(scale / 20.0);
    Prior {
        theta,
        variance: sd.iter().map(|s| s * s).collect(),
    }
}

/// Continuous parameters projected into their bounds.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Projected {
    pub values: Vec<f64>,
    /// What was moved, said for a person (`K 3.0000 → 1.5000`).
    pub moved: Vec<String>,
}

/// Projects the continuous parameters into ±`frac` of the offline ones (signs fixed); says
/// which were moved.
pub(super) fn project(est: &[f64], nominal: &[f64], frac: f64, names: &[String]) -> Projected {
    let mut moved = vec![];
    let values = est
        .iter()
        .zip(nominal)
        .zip(names)
        .map(|((e, n), name)| {
            let (lo, hi) = (n * (1.0 - frac), n * (1.0 + frac));
            let (lo, hi) = (lo.min(hi), lo.max(hi));
            let v = e.clamp(lo, hi);
            if v != *e {
                moved.push(format!("{name} {e:.4} → {v:.4}"));
            }
            v
        })
        .collect();
    Projected { values, moved }
}

/// The plants with one loop's plant replaced by the continuous parameters `c`.
pub(super) fn with_plant(plants: &Plants, lp: Adapted, c: &[f64]) -> Plants {
    let mut p = plants.clone();
    match lp {
        Adapted::Speed => {
            if let Ok(s) = p.speed.as_mut() {
                s.k = c[0];
                s.t_s = c[1];
            }
        }
        Adapted::Pitch => {
            if let Ok(s) = p.pitch.as_mut() {
                (s.k, s.a1, s.a2) = (c[0], c[1], c[2]);
            }
        }
        Adapted::Heading => {
            if let Ok(s) = p.heading.as_mut() {
                s.k = c[0];
                s.t_s = c[1];
            }
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_are_as_near_5_hz_as_the_control_rate_allows() {
        for (rate_hz, decimate, h) in [
            (20.0, 4, 0.2),
            (10.0, 2, 0.2),
            (50.0, 10, 0.2),
            (200.0, 40, 0.2),
            (1.0, 1, 1.0),
            (4.0, 1, 0.25),
            (12.0, 2, 1.0 / 6.0),
        ] {
            let r = RowRate::of(1.0 / rate_hz);
            assert_eq!(r.decimate, decimate, "{rate_hz} Hz");
            assert!((r.h - h).abs() < 1e-12, "{rate_hz} Hz: h {}", r.h);
        }
        // The memory in seconds is kept: 1500 rows at 5 Hz, 300 at 1 Hz.
        let lambda = 1.0 - 1.0 / 1500.0;
        let at_1_hz = RowRate::of(1.0).forgetting(lambda);
        assert!((lambda.powi(1500) - at_1_hz.powi(300)).abs() < 1e-12);
        assert!((RowRate::of(0.05).forgetting(lambda) - lambda).abs() < 1e-15);
    }

    #[test]
    fn projection_keeps_the_bounds() {
        let n = Adapted::Heading.parameter_names();
        let p = project(&[3.0, -1.0], &[1.0, 2.0], 0.5, &n);
        assert_eq!(p.values, vec![1.5, 1.0]);
        assert_eq!(p.moved.len(), 2);
    }

    #[test]
    fn every_adapted_loop_is_its_loop_and_depth_is_not_adapted() {
        for a in [Adapted::Speed, Adapted::Pitch, Adapted::Heading] {
            assert_eq!(Adapted::of(a.as_loop()), Some(a));
            assert_eq!(
                a.continuous_order().len(),
                a.parameter_names().len(),
                "{a:?}"
            );
        }
        assert_eq!(Adapted::of(Loop::Depth), None);
    }
}
