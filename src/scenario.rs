//! Scenarios: changes of the vehicle applied to a parameter set (docs/method.md §8, docs/vehicle.md §2).

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::base::config;
use crate::base::ManeuverKind;
use crate::vehicle::params::{FinActuator, Params};
use crate::vehicle::VehicleError;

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
    ("rudder-stuck", include_str!("scenarios/rudder-stuck.toml")),
    (
        "one-propeller",
        include_str!("scenarios/one-propeller.toml"),
    ),
    (
        "first-order-fins",
        include_str!("scenarios/first-order-fins.toml"),
    ),
    ("half-scale", include_str!("scenarios/half-scale.toml")),
    ("slow-heavy", include_str!("scenarios/slow-heavy.toml")),
    ("agile", include_str!("scenarios/agile.toml")),
    (
        "nonlinear-yaw",
        include_str!("scenarios/nonlinear-yaw.toml"),
    ),
    (
        "case5-payload-release",
        include_str!("scenarios/case5-payload-release.toml"),
    ),
    (
        "case5-fin-loss",
        include_str!("scenarios/case5-fin-loss.toml"),
    ),
];

/// The files built-in scenarios name (`parameters`, `gains`): (file name, TOML).
pub const BUILTIN_FILES: &[(&str, &str)] = &[
    (
        "half-scale.params.toml",
        include_str!("scenarios/half-scale.params.toml"),
    ),
    (
        "half-scale.gains.toml",
        include_str!("scenarios/half-scale.gains.toml"),
    ),
    (
        "slow-heavy.gains.toml",
        include_str!("scenarios/slow-heavy.gains.toml"),
    ),
    (
        "agile.params.toml",
        include_str!("scenarios/agile.params.toml"),
    ),
    (
        "agile.gains.toml",
        include_str!("scenarios/agile.gains.toml"),
    ),
    (
        "nonlinear-yaw.params.toml",
        include_str!("scenarios/nonlinear-yaw.params.toml"),
    ),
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
    /// Scale factors of the mass properties and fins (a bigger or smaller hull).
    #[serde(default)]
    pub scale: Option<Scale>,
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
    /// Replaces propeller keys (how many, their size, whether they reverse).
    #[serde(default)]
    pub propeller: Option<PropellerChange>,
    /// Replaces fin-servo keys (order, time constants, dead time).
    #[serde(default)]
    pub servo: Option<ServoChange>,
    /// The gain set this vehicle's own controllers run when it is recorded, instead of the
    /// nominal LoLo set (a gains TOML, relative to the scenario file); `--gains` overrides it.
    #[serde(default)]
    pub gains: Option<String>,
    /// How this vehicle flies the built-in plans (written for LoLo: two propellers, ±1000 RPM).
    #[serde(default)]
    pub plan: Option<PlanChange>,
    /// Mid-mission changes (evaluation case 5), in time order.
    #[serde(default)]
    pub changes: Vec<Change>,
    /// Where the scenario came from, to find the files it names.
    #[serde(skip)]
    source: Source,
}

/// Where a scenario was read from.
#[derive(Debug, Clone, PartialEq, Default)]
enum Source {
    /// Built in: the files it names are [`BUILTIN_FILES`].
    #[default]
    Builtin,
    /// A file: the files it names are relative to its folder.
    Folder(PathBuf),
}

/// Factors on the nominal mass properties and fins; neutral buoyancy and trim are kept
/// (B = W + the unchanged offset, CG and CB where they were).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scale {
    /// On m.
    #[serde(default = "one")]
    pub mass: f64,
    /// On I_x, I_y, I_z.
    #[serde(default = "one")]
    pub inertia: f64,
    /// On all six added-mass coefficients.
    #[serde(default = "one")]
    pub added_mass: f64,
    /// On the area of every fin, moved or fixed.
    #[serde(default = "one")]
    pub fin_area: f64,
    /// On the hull's cross-flow damping, linear and quadratic (sway, heave, roll, pitch, yaw;
    /// not surge), and its lift (Y_uv, Z_uw, M_uw, N_uv).
    #[serde(default = "one")]
    pub cross_flow_damping: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PropellerChange {
    #[serde(default)]
    pub count: Option<u32>,
    #[serde(default)]
    pub diameter_m: Option<f64>,
    #[serde(default)]
    pub reversible: Option<bool>,
}

/// Servo keys to replace. Setting `order` to the other order drops the old order's keys.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoChange {
    #[serde(default)]
    pub order: Option<u32>,
    #[serde(default)]
    pub tau_s: Option<f64>,
    #[serde(default)]
    pub wn_rad_s: Option<f64>,
    #[serde(default)]
    pub zeta: Option<f64>,
    #[serde(default)]
    pub delay_s: Option<f64>,
    /// A fault: the rudders stuck at this angle, deg.
    #[serde(default)]
    pub rudder_stuck_deg: Option<f64>,
}

/// How the vehicle flies a built-in plan: its RPM levels scaled (a vehicle whose speed range
/// needs other RPM), its fin excitation scaled (a vehicle that answers the fins more or less
/// strongly), maneuvers it cannot fly left out (differential drive without two propellers).
/// A plan file is flown as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanChange {
    /// On every RPM level of the plan.
    #[serde(default = "one")]
    pub rpm_scale: f64,
    /// On the fin angles of the pitch and yaw excitations.
    #[serde(default = "one")]
    pub fin_scale: f64,
    #[serde(default)]
    pub skip: Vec<ManeuverKind>,
}

fn one() -> f64 {
    1.0
}

fn bad(origin: &str, key: &str, why: &str) -> VehicleError {
    VehicleError::Invalid {
        origin: origin.into(),
        key: key.into(),
        why: why.into(),
    }
}

/// At `at_s` into the run: the payload released (mass and inertia back to the vehicle's
/// without it) and/or the fins' lift scaled further.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Change {
    pub at_s: f64,
    #[serde(default)]
    pub release_payload: bool,
    #[serde(default = "one")]
    pub elevator_lift_scale: f64,
    #[serde(default = "one")]
    pub rudder_lift_scale: f64,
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
        if let Some(sc) = &s.scale {
            for (k, v) in [
                ("scale.mass", sc.mass),
                ("scale.inertia", sc.inertia),
                ("scale.added_mass", sc.added_mass),
                ("scale.fin_area", sc.fin_area),
                ("scale.cross_flow_damping", sc.cross_flow_damping),
            ] {
                if !(v.is_finite() && v > 0.0 && v <= 100.0) {
                    return bad(k, "must be in (0, 100]");
                }
            }
        }
        if let Some(pc) = &s.plan {
            if !(pc.rpm_scale.is_finite() && pc.rpm_scale > 0.0 && pc.rpm_scale <= 100.0) {
                return bad("plan.rpm_scale", "must be in (0, 100]");
            }
            if !(pc.fin_scale.is_finite() && pc.fin_scale > 0.0 && pc.fin_scale <= 10.0) {
                return bad("plan.fin_scale", "must be in (0, 10]");
            }
        }
        for (k, v) in [("parameters", &s.parameters), ("gains", &s.gains)] {
            if v.as_ref().is_some_and(|f| f.trim().is_empty()) {
                return bad(k, "must name a file");
            }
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
        let (s, origin) = Scenario::load(name_or_path)?;
        let base = match &s.parameters {
            Some(file) => {
                let (file_origin, text) = s.read_file(file, "parameters")?;
                Params::from_toml(&text, &file_origin)?
            }
            None => Params::nominal(),
        };
        let p = s.apply(base, &origin)?;
        Ok((s, p))
    }

    /// The scenario alone (its files not read), and its origin for errors.
    pub fn load(name_or_path: &str) -> Result<(Scenario, String), VehicleError> {
        let c = config::builtin_or_file(name_or_path, BUILTIN, "scenario")?;
        let mut s = Scenario::from_toml(&c.text, &c.origin)?;
        if let Some(path) = &c.path {
            s.source = Source::Folder(path.parent().unwrap_or(Path::new(".")).to_path_buf());
        }
        Ok((s, c.origin))
    }

    /// A file the scenario names under `key`: (its origin for errors, its text). A built-in
    /// scenario names built-in files; a scenario file names files beside it.
    pub fn read_file(&self, file: &str, key: &str) -> Result<(String, String), VehicleError> {
        match &self.source {
            Source::Builtin => BUILTIN_FILES
                .iter()
                .find(|(n, _)| *n == file)
                .map(|(n, text)| (format!("built-in {n}"), text.to_string()))
                .ok_or_else(|| VehicleError::Invalid {
                    origin: format!("scenario {}", self.name),
                    key: key.to_string(),
                    why: format!(
                        "names `{file}`, which is not a built-in file ({})",
                        BUILTIN_FILES
                            .iter()
                            .map(|(n, _)| *n)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                }),
            Source::Folder(dir) => {
                let p = dir.join(file);
                Ok((p.display().to_string(), config::read_file(&p)?))
            }
        }
    }

    /// The gain set the scenario's vehicle runs, as (origin, TOML text), if it names one.
    pub fn gains_toml(&self) -> Result<Option<(String, String)>, VehicleError> {
        self.gains
            .as_deref()
            .map(|g| self.read_file(g, "gains"))
            .transpose()
    }

    /// The vehicle's parameters after each of its mid-mission changes (each change on top of
    /// the ones before), with when and what; `params` are the parameters at the start.
    pub fn changes_over(
        &self,
        _params: &Params,
    ) -> Result<Vec<(f64, Params, String)>, VehicleError> {
        let mut out = vec![];
        let mut now = self.clone();
        let mut last = -f64::INFINITY;
        for c in &self.changes {
            if !(c.at_s.is_finite() && c.at_s >= last && c.at_s >= 0.0) {
                return Err(bad(
                    &self.name,
                    "changes",
                    &format!("times must be finite, ≥ 0 and in order (at_s = {})", c.at_s),
                ));
            }
            last = c.at_s;
            let mut what = vec![];
            if c.release_payload && now.payload.take().is_some() {
                what.push("payload released".to_string());
            }
            for (scale, lift, fin) in [
                (
                    c.elevator_lift_scale,
                    &mut now.elevator_lift_scale,
                    "elevator",
                ),
                (c.rudder_lift_scale, &mut now.rudder_lift_scale, "rudder"),
            ] {
                if scale != 1.0 {
                    *lift *= scale;
                    what.push(format!("{fin} lift ×{scale}"));
                }
            }
            if now.parameters.is_some() {
                return Err(bad(
                    &self.name,
                    "changes",
                    "are only for scenarios over the nominal parameters",
                ));
            }
            let p = now.apply(Params::nominal(), &self.name)?;
            out.push((c.at_s, p, what.join(", ")));
        }
        Ok(out)
    }

    /// Applies the scenario to a parameter set.
    pub fn apply(&self, mut p: Params, origin: &str) -> Result<Params, VehicleError> {
        p.name = self.name.clone();
        if let Some(sc) = &self.scale {
            scale(&mut p, sc);
        }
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
        if let Some(pc) = &self.propeller {
            let pp = &mut p.propeller;
            pp.count = pc.count.unwrap_or(pp.count);
            pp.diameter_m = pc.diameter_m.unwrap_or(pp.diameter_m);
            pp.reversible = pc.reversible.unwrap_or(pp.reversible);
        }
        if let Some(sc) = &self.servo {
            let s = &mut p.servo;
            if let Some(order) = sc.order.filter(|o| *o != s.order) {
                s.order = order;
                s.tau_s = None;
                s.wn_rad_s = None;
                s.zeta = None;
            }
            s.tau_s = sc.tau_s.or(s.tau_s);
            s.wn_rad_s = sc.wn_rad_s.or(s.wn_rad_s);
            s.zeta = sc.zeta.or(s.zeta);
            s.delay_s = sc.delay_s.unwrap_or(s.delay_s);
            s.rudder_stuck_deg = sc.rudder_stuck_deg.or(s.rudder_stuck_deg);
        }
        p.validate(origin)?;
        Ok(p)
    }
}

/// A bigger or smaller hull: mass, inertia, added mass and fin areas by their factors. W and B
/// change together (the offset B − W is kept) and CG, CB stay put, so trim is kept.
fn scale(p: &mut Params, s: &Scale) {
    p.rigid_body.mass_kg *= s.mass;
    for i in p.rigid_body.inertia_kg_m2.iter_mut() {
        *i *= s.inertia;
    }
    let am = &mut p.added_mass;
    for a in [
        &mut am.x_udot,
        &mut am.y_vdot,
        &mut am.z_wdot,
        &mut am.k_pdot,
        &mut am.m_qdot,
        &mut am.n_rdot,
    ] {
        *a *= s.added_mass;
    }
    for f in p.fins.iter_mut() {
        f.area_m2 *= s.fin_area;
    }
    let (dl, dq, hl) = (
        &mut p.damping_linear,
        &mut p.damping_quadratic,
        &mut p.hull_lift,
    );
    for d in [
        &mut dl.y_v,
        &mut dl.z_w,
        &mut dl.k_p,
        &mut dl.m_q,
        &mut dl.n_r,
        &mut dq.y_vv,
        &mut dq.z_ww,
        &mut dq.k_pp,
        &mut dq.m_qq,
        &mut dq.n_rr,
        &mut hl.y_uv,
        &mut hl.z_uw,
        &mut hl.m_uw,
        &mut hl.n_uv,
    ] {
        *d *= s.cross_flow_damping;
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
    fn every_file_a_builtin_names_is_built_in_and_parses() {
        for (name, _) in BUILTIN {
            let (s, _) = Scenario::load(name).unwrap();
            if let Some((origin, text)) = s.gains_toml().unwrap() {
                crate::control::GainSet::from_toml(&text, &origin).unwrap();
            }
        }
        let s = Scenario::from_toml("name = \"x\"\ngains = \"nope.toml\"\n", "x").unwrap();
        let err = s.gains_toml().unwrap_err().to_string();
        assert!(err.contains("gains") && err.contains("nope.toml"), "{err}");
    }

    #[test]
    fn half_scale_set_is_the_nominal_one_scaled() {
        // λ = 1/2 at the same speed: each coefficient by the power of λ its unit carries.
        let (_, h) = Scenario::resolve("half-scale").unwrap();
        let n = Params::nominal();
        let close = |a: f64, b: f64, what: &str| {
            assert!(
                (a - b).abs() <= 1e-12 * b.abs().max(1.0),
                "{what}: {a} vs {b}"
            )
        };
        let (l, l2, l3, l4, l5) = (0.5, 0.25, 0.125, 0.0625, 0.03125);
        close(h.rigid_body.mass_kg, n.rigid_body.mass_kg * l3, "mass");
        for i in 0..3 {
            close(
                h.rigid_body.inertia_kg_m2[i],
                n.rigid_body.inertia_kg_m2[i] * l5,
                "inertia",
            );
            close(h.rigid_body.cg_m[i], n.rigid_body.cg_m[i] * l, "cg");
        }
        let (ha, na) = (&h.added_mass, &n.added_mass);
        for (a, b, k) in [
            (ha.x_udot, na.x_udot, l3),
            (ha.y_vdot, na.y_vdot, l3),
            (ha.z_wdot, na.z_wdot, l3),
            (ha.k_pdot, na.k_pdot, l5),
            (ha.m_qdot, na.m_qdot, l5),
            (ha.n_rdot, na.n_rdot, l5),
        ] {
            close(a, b * k, "added mass");
        }
        let (hl, nl) = (&h.damping_linear, &n.damping_linear);
        for (a, b, k) in [
            (hl.x_u, nl.x_u, l2),
            (hl.y_v, nl.y_v, l2),
            (hl.z_w, nl.z_w, l2),
            (hl.k_p, nl.k_p, l4),
            (hl.m_q, nl.m_q, l4),
            (hl.n_r, nl.n_r, l4),
        ] {
            close(a, b * k, "linear damping");
        }
        let (hq, nq) = (&h.damping_quadratic, &n.damping_quadratic);
        for (a, b, k) in [
            (hq.x_uu, nq.x_uu, l2),
            (hq.y_vv, nq.y_vv, l2),
            (hq.z_ww, nq.z_ww, l2),
            (hq.k_pp, nq.k_pp, l5),
            (hq.m_qq, nq.m_qq, l5),
            (hq.n_rr, nq.n_rr, l5),
        ] {
            close(a, b * k, "quadratic damping");
        }
        let (hh, nh) = (&h.hull_lift, &n.hull_lift);
        for (a, b, k) in [
            (hh.z_uw, nh.z_uw, l2),
            (hh.y_uv, nh.y_uv, l2),
            (hh.m_uw, nh.m_uw, l3),
            (hh.n_uv, nh.n_uv, l3),
        ] {
            close(a, b * k, "hull lift");
        }
        let (hp, np) = (&h.propeller, &n.propeller);
        close(hp.diameter_m, np.diameter_m * l, "D");
        close(hp.max_rpm, np.max_rpm / l, "max RPM");
        close(hp.tau_s, np.tau_s * l, "tau_n");
        close(hp.x_m, np.x_m * l, "x_p");
        close(hp.y_m, np.y_m * l, "y_p");
        assert_eq!(
            (hp.kt0, hp.j0, hp.wake_fraction, hp.kq0),
            (np.kt0, np.j0, np.wake_fraction, np.kq0)
        );
        assert_eq!(h.servo, n.servo);
        assert_eq!(h.fins.len(), n.fins.len());
        for (hf, nf) in h.fins.iter().zip(&n.fins) {
            close(hf.area_m2, nf.area_m2 * l2, &nf.name);
            for i in 0..3 {
                close(hf.position_m[i], nf.position_m[i] * l, &nf.name);
            }
            assert_eq!(
                (hf.cl_alpha, hf.stall_deg, hf.aspect_ratio, hf.cd0),
                (nf.cl_alpha, nf.stall_deg, nf.aspect_ratio, nf.cd0)
            );
        }
    }

    #[test]
    fn slow_heavy_is_twice_as_heavy_half_the_fins_neutral_and_trimmed() {
        let (_, p) = Scenario::resolve("slow-heavy").unwrap();
        let n = Params::nominal();
        assert_eq!(p.rigid_body.mass_kg, 2.0 * n.rigid_body.mass_kg);
        assert_eq!(
            p.rigid_body.inertia_kg_m2[1],
            2.0 * n.rigid_body.inertia_kg_m2[1]
        );
        assert_eq!(p.added_mass.n_rdot, 2.0 * n.added_mass.n_rdot);
        assert_eq!(
            (p.rigid_body.cg_m, p.rigid_body.cb_m),
            (n.rigid_body.cg_m, n.rigid_body.cb_m)
        );
        assert_eq!(p.rigid_body.buoyancy_offset_n, 0.0);
        for (f, nf) in p.fins.iter().zip(&n.fins) {
            assert_eq!(f.area_m2, 0.5 * nf.area_m2);
        }
        // Neutral and trimmed: at rest it stays at rest.
        let v = crate::vehicle::Vehicle::new(p);
        let mut x = crate::vehicle::Vehicle::rest_state();
        for _ in 0..1000 {
            v.step(&mut x, &crate::vehicle::Command::default());
        }
        assert!(x.norm() < 1e-9, "drifted to {x}");
    }

    #[test]
    fn structural_changes_reach_the_parameters_and_bad_ones_name_their_key() {
        let (_, p) = Scenario::resolve("one-propeller").unwrap();
        assert_eq!(p.propeller.count, 1);
        let (_, p) = Scenario::resolve("first-order-fins").unwrap();
        assert_eq!(
            (p.servo.order, p.servo.tau_s, p.servo.wn_rad_s),
            (1, Some(0.1), None)
        );
        for (text, key) in [
            ("[propeller]\ncount = 3\n", "propeller.count"),
            ("[servo]\norder = 1\n", "servo.tau_s"),
            ("[servo]\ndelay_s = 0.0421\n", "servo.delay_s"),
            ("[scale]\nmass = 0.0\n", "scale.mass"),
            ("[plan]\nrpm_scale = -2.0\n", "plan.rpm_scale"),
            ("[plan]\nskip = [\"sideways\"]\n", "sideways"),
            ("[servo]\ntau = 0.1\n", "tau"),
        ] {
            let text = format!("name = \"x\"\n{text}");
            let err = Scenario::from_toml(&text, "x.toml")
                .and_then(|s| s.apply(Params::nominal(), "x.toml"))
                .unwrap_err()
                .to_string();
            assert!(err.contains(key), "{key}: {err}");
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
