//! Scenarios: changes of the vehicle applied to a parameter set (METHOD.md §8, VEHICLE.md §2).

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::params::{FinActuator, Params};
use super::VehicleError;

/// The scenarios shipped with lolo-id: (name, TOML).
pub const BUILTIN: &[(&str, &str)] = &[
    ("nominal", include_str!("scenarios/nominal.toml")),
    ("case1-mass", include_str!("scenarios/case1-mass.toml")),
    (
        "case2-mass-nosat",
        include_str!("scenarios/case2-mass-nosat.toml"),
    ),
    (
        "case3-elevator",
        include_str!("scenarios/case3-elevator.toml"),
    ),
    ("case4-rudder", include_str!("scenarios/case4-rudder.toml")),
];

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// A parameter file to start from instead of the nominal set (relative to the scenario file).
    #[serde(default)]
    pub parameters: Option<String>,
    #[serde(default)]
    pub payload: Option<Payload>,
    #[serde(default = "one")]
    pub elevator_lift_scale: f64,
    #[serde(default = "one")]
    pub rudder_lift_scale: f64,
    /// Overrides the propeller saturation (false = removed, evaluation case 2).
    #[serde(default)]
    pub propeller_saturation: Option<bool>,
    /// Added to B − W, N.
    #[serde(default)]
    pub buoyancy_offset_n: f64,
    /// Replaces the current, NED m/s.
    #[serde(default)]
    pub current_ned_m_s: Option<[f64; 3]>,
}

fn one() -> f64 {
    1.0
}

/// A payload of `mass_kg` at `position_m` (body frame). With `neutral` (the default) the payload
/// module carries its own buoyancy at its position, so the vehicle stays neutral and trimmed; only
/// mass and inertia change.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Payload {
    pub mass_kg: f64,
    pub position_m: [f64; 3],
    #[serde(default = "yes")]
    pub neutral: bool,
}

fn yes() -> bool {
    true
}

impl Scenario {
    pub fn from_toml(text: &str, origin: &str) -> Result<Scenario, VehicleError> {
        let s: Scenario = toml::from_str(text).map_err(|e| VehicleError::toml(origin, e))?;
        let bad = |key: &str, why: &str| {
            Err(VehicleError::Invalid {
                origin: origin.to_string(),
                key: key.to_string(),
                why: why.to_string(),
            })
        };
        for (k, v) in [
            ("elevator_lift_scale", s.elevator_lift_scale),
            ("rudder_lift_scale", s.rudder_lift_scale),
        ] {
            if !(v.is_finite() && (0.0..=10.0).contains(&v)) {
                return bad(k, "must be between 0 and 10");
            }
        }
        if !s.buoyancy_offset_n.is_finite() || s.buoyancy_offset_n.abs() > 1e5 {
            return bad("buoyancy_offset_n", "must be finite and below 1e5 N");
        }
        if let Some(p) = &s.payload {
            if !(p.mass_kg.is_finite() && p.mass_kg > -1e4 && p.mass_kg < 1e5) {
                return bad("payload.mass_kg", "must be between -1e4 and 1e5 kg");
            }
            if !p
                .position_m
                .iter()
                .all(|x| x.is_finite() && x.abs() < 100.0)
            {
                return bad("payload.position_m", "must be finite and within 100 m");
            }
        }
        Ok(s)
    }

    /// A built-in scenario by name, or a scenario file by path.
    pub fn resolve(name_or_path: &str) -> Result<(Scenario, Params), VehicleError> {
        if let Some((_, text)) = BUILTIN.iter().find(|(n, _)| *n == name_or_path) {
            let s = Scenario::from_toml(text, &format!("scenario {name_or_path}"))?;
            let p = s.apply(Params::nominal(), name_or_path)?;
            return Ok((s, p));
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            return Err(VehicleError::UnknownScenario {
                name: name_or_path.to_string(),
                valid: BUILTIN
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", "),
            });
        }
        let text = std::fs::read_to_string(path).map_err(|e| VehicleError::Io {
            path: path.display().to_string(),
            source: e,
        })?;
        let origin = path.display().to_string();
        let s = Scenario::from_toml(&text, &origin)?;
        let base = match &s.parameters {
            Some(rel) => {
                let p = path.parent().unwrap_or(Path::new(".")).join(rel);
                Params::load(&p)?
            }
            None => Params::nominal(),
        };
        let p = s.apply(base, &origin)?;
        Ok((s, p))
    }

    /// Applies the scenario to a parameter set.
    pub fn apply(&self, mut p: Params, origin: &str) -> Result<Params, VehicleError> {
        p.name = self.name.clone();
        if let Some(pl) = &self.payload {
            let rb = &mut p.rigid_body;
            let m0 = rb.mass_kg;
            let m1 = m0 + pl.mass_kg;
            let r = pl.position_m;
            // New CG (mass-weighted) and inertia about the body origin (point mass, parallel axis).
            for i in 0..3 {
                rb.cg_m[i] = (m0 * rb.cg_m[i] + pl.mass_kg * r[i]) / m1;
            }
            let r2 = [
                r[1] * r[1] + r[2] * r[2],
                r[0] * r[0] + r[2] * r[2],
                r[0] * r[0] + r[1] * r[1],
            ];
            for i in 0..3 {
                rb.inertia_kg_m2[i] += pl.mass_kg * r2[i];
            }
            if pl.neutral {
                // The payload's buoyancy equals its weight and acts at its position: B stays = W
                // and the buoyancy centre moves with the mass, so trim is kept.
                let b0 = m0 * rb.gravity_m_s2 + rb.buoyancy_offset_n;
                let db = pl.mass_kg * rb.gravity_m_s2;
                for i in 0..3 {
                    rb.cb_m[i] = (b0 * rb.cb_m[i] + db * r[i]) / (b0 + db);
                }
            } else {
                rb.buoyancy_offset_n -= pl.mass_kg * rb.gravity_m_s2;
            }
            rb.mass_kg = m1;
        }
        for f in p.fins.iter_mut() {
            match f.actuator {
                FinActuator::Elevator => f.lift_scale *= self.elevator_lift_scale,
                FinActuator::Rudder => f.lift_scale *= self.rudder_lift_scale,
                FinActuator::None => {}
            }
        }
        if let Some(sat) = self.propeller_saturation {
            p.propeller.saturation = sat;
        }
        p.rigid_body.buoyancy_offset_n += self.buoyancy_offset_n;
        if let Some(c) = self.current_ned_m_s {
            p.current.ned_m_s = c;
        }
        p.validate(origin)?;
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_builtin_scenario_applies() {
        for (name, _) in BUILTIN {
            let (s, p) = Scenario::resolve(name).unwrap();
            assert_eq!(&s.name, name);
            assert_eq!(&p.name, name);
        }
    }

    #[test]
    fn unknown_scenario_lists_the_valid_ones() {
        let err = Scenario::resolve("case9").unwrap_err().to_string();
        assert!(
            err.contains("case1-mass") && err.contains("nominal"),
            "{err}"
        );
    }

    #[test]
    fn neutral_payload_keeps_trim_and_adds_inertia() {
        let (_, p) = Scenario::resolve("case1-mass").unwrap();
        let n = Params::nominal();
        let rb = &p.rigid_body;
        assert!(rb.mass_kg > n.rigid_body.mass_kg);
        assert!(rb.inertia_kg_m2[1] > n.rigid_body.inertia_kg_m2[1]);
        // Moment of W at r_g equals moment of B at r_b in x: no pitch trim moment.
        let w = rb.mass_kg * rb.gravity_m_s2;
        let b = w + rb.buoyancy_offset_n;
        assert!((w * rb.cg_m[0] - b * rb.cb_m[0]).abs() < 1e-9);
    }
}
