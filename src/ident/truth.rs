//! Truth-derived values: when a log comes from lolo-id's simulator it carries the parameter set,
//! and every estimate that has a counterpart in it is shown beside it (actuator time constants,
//! servo k and τ, the linearised loop gains and time constants at the operating speed).

use nalgebra::{DMatrix, DVector};

use crate::vehicle::dynamics::{ix, linearise, trim_rpm, State};
use crate::vehicle::{Command, Params, Vehicle};

pub struct Truth {
    pub vehicle: Vehicle,
}

fn sub(a: &nalgebra::SMatrix<f64, 18, 18>, idx: &[usize]) -> DMatrix<f64> {
    DMatrix::from_fn(idx.len(), idx.len(), |i, j| a[(idx[i], idx[j])])
}

/// DC gain −c A⁻¹ b of the subsystem (A, b) to the state at `out`.
fn dc_gain(a: &DMatrix<f64>, b: &DVector<f64>, out: usize) -> Option<f64> {
    let x = a.clone().lu().solve(b)?;
    Some(-x[out])
}

fn eigen(a: &DMatrix<f64>) -> Vec<(f64, f64)> {
    a.complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect()
}

impl Truth {
    pub fn from_toml(text: &str) -> Option<Truth> {
        Params::from_toml(text, "the log's scenario metadata")
            .ok()
            .map(|p| Truth {
                vehicle: Vehicle::new(p),
            })
    }

    /// τ_n of both propellers.
    pub fn propeller_tau(&self) -> f64 {
        self.vehicle.params.propeller.tau_s
    }

    /// Servo (τ, k) of seed 2.33 for ω_n, ζ: τ = 1/(2ζω_n), k = ω_n/(2ζ).
    pub fn servo(&self) -> (f64, f64) {
        let s = &self.vehicle.params.servo;
        (
            1.0 / (2.0 * s.zeta * s.wn_rad_s),
            s.wn_rad_s / (2.0 * s.zeta),
        )
    }

    /// The fin servo's truth values under the names the fin actuator models report.
    pub fn fin_truth(&self, rate_limited: bool) -> Vec<(&'static str, f64)> {
        let (tau, k) = self.servo();
        let mut v = vec![("tau", tau), ("k", k), ("dc_gain", 1.0), ("K", 1.0)];
        let wn = (k / tau).sqrt();
        if let Some(t63) = crate::ident::linear::t63_second_order(-1.0 / tau, wn * wn) {
            v.push(("time_constant_s", t63));
        }
        v.push(("delay_s", 0.0));
        if rate_limited {
            v.push((
                "rate_limit",
                self.vehicle.params.servo.rate_limit_deg_s.to_radians(),
            ));
        }
        v
    }

    fn trim(&self, u0: f64) -> Option<(State, Command)> {
        let n0 = trim_rpm(&self.vehicle, u0)?;
        let mut x = State::zeros();
        x[ix::U] = u0;
        x[ix::N1] = n0;
        x[ix::N2] = n0;
        Some((
            x,
            Command {
                n1_rpm: n0,
                n2_rpm: n0,
                ..Command::default()
            },
        ))
    }

    /// Speed loop at u0: (K_u per RPM of both propellers' command, T_u = −1/(∂u̇/∂u)).
    pub fn speed(&self, u0: f64) -> Option<(f64, f64)> {
        let (x, c) = self.trim(u0)?;
        let (a, b) = linearise(&self.vehicle, &x, &c);
        let idx = [ix::U, ix::N1, ix::N2];
        let bs = DVector::from_fn(3, |i, _| b[(idx[i], 0)] + b[(idx[i], 1)]);
        let k = dc_gain(&sub(&a, &idx), &bs, 0)?;
        Some((k, -1.0 / a[(ix::U, ix::U)]))
    }

    /// Pitch loop at u0 from the fin angle δe: (K, a1, a2) of K/(1 + a1 s + a2 s²) from the
    /// (w, q, θ) subsystem's DC gain and its dominant pole pair.
    pub fn pitch(&self, u0: f64) -> Option<(f64, f64, f64)> {
        let (x, c) = self.trim(u0)?;
        let (a, _) = linearise(&self.vehicle, &x, &c);
        let idx = [ix::W, ix::Q, ix::THETA];
        let asub = sub(&a, &idx);
        let bs = DVector::from_fn(3, |i, _| a[(idx[i], ix::DE)]);
        let k = dc_gain(&asub, &bs, 2)?;
        let mut ev = eigen(&asub);
        ev.sort_by(|p, q| (p.0 * p.0 + p.1 * p.1).total_cmp(&(q.0 * q.0 + q.1 * q.1)));
        let pair = match ev.iter().position(|e| e.1.abs() > 1e-9) {
            Some(i) => [ev[i], (ev[i].0, -ev[i].1)],
            None => [ev[0], ev[1]],
        };
        let sum = pair[0].0 + pair[1].0;
        let prod = pair[0].0 * pair[1].0 + pair[0].1 * pair[0].1;
        Some((k, -sum / prod, 1.0 / prod))
    }

    /// Heading loop at u0 from the fin angle δr: (K = r/δr static, T from the slowest real pole
    /// of the (v, p, r, φ) subsystem).
    pub fn heading(&self, u0: f64) -> Option<(f64, f64)> {
        let (x, c) = self.trim(u0)?;
        let (a, _) = linearise(&self.vehicle, &x, &c);
        let idx = [ix::V, ix::P, ix::R, ix::PHI];
        let asub = sub(&a, &idx);
        let bs = DVector::from_fn(4, |i, _| a[(idx[i], ix::DR)]);
        let k = dc_gain(&asub, &bs, 2)?;
        let slowest = eigen(&asub)
            .into_iter()
            .filter(|e| e.1.abs() < 1e-9 && e.0 < 0.0)
            .map(|e| e.0)
            .fold(f64::NEG_INFINITY, f64::max);
        Some((k, -1.0 / slowest))
    }
}
