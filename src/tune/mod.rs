//! Control design from models (METHOD.md §5, §7): pole-placement designs for the speed, pitch,
//! depth and heading loops, their margins, closed-loop checks on the identified models and (for
//! simulator logs) on the truth, gates, and the gain set with its provenance.

pub mod design;
pub mod margins;
pub mod output;
pub mod plants;
pub mod plants_sim;
pub mod spec;

use serde::{Deserialize, Serialize};

use crate::control::{GainSet, PidGains};
use crate::ident::models::{Models, MODELS_FORMAT_VERSION};
use crate::sim::steps::{run_step, Loop, Response, StepMetrics, StepTest, TruthPlant};
use crate::vehicle::{Params, Vehicle};
use design::{ParallelPid, StandardPid};
use margins::{lag, margins, pid, servo, Margins, C};
use plants::Plants;
use plants_sim::{LinearPlant, NonlinearPlant};
use spec::Spec;

/// A step response scored against the design's reference response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub metrics: StepMetrics,
    /// ∫(y − y_ref)²dt / ∫(y_ref − r)²dt against the design's reference response.
    #[serde(with = "crate::ident::models::nan_as_null")]
    pub normalised_ise: f64,
    #[serde(skip)]
    pub response: Option<Response>,
}

/// One loop's design, checks and verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopDesign {
    pub name: String,
    /// None when the loop got gains; otherwise why not (and what would fix it).
    pub refused: Option<String>,
    pub plant: String,
    pub model: Option<plants::Provenance>,
    pub omega: f64,
    pub zeta: f64,
    pub alpha: f64,
    pub standard: Option<StandardPid>,
    pub parallel: Option<ParallelPid>,
    /// Pitch: the α at which T_d = 0.
    pub alpha_c: Option<f64>,
    pub margins: Option<Margins>,
    pub step: Option<StepTest>,
    /// The reference step on the identified nonlinear model with its actuators.
    pub on_model: Option<Verification>,
    /// The same step on the truth simulator (logs from `record` only).
    pub on_truth: Option<Verification>,
    pub warnings: Vec<String>,
    #[serde(skip)]
    pub reference: Option<Response>,
}

impl LoopDesign {
    fn refused(name: &str, why: String) -> LoopDesign {
        LoopDesign {
            name: name.into(),
            refused: Some(why),
            plant: String::new(),
            model: None,
            omega: f64::NAN,
            zeta: f64::NAN,
            alpha: f64::NAN,
            standard: None,
            parallel: None,
            alpha_c: None,
            margins: None,
            step: None,
            on_model: None,
            on_truth: None,
            warnings: vec![],
            reference: None,
        }
    }
}

/// Gains of the fin loops at other speeds (METHOD.md §5.6): K(u) = K(u0)(u0/u)² for pitch and
/// heading, K(u) = K(u0)(u0/u) for the depth loop (K_z ∝ 1/u0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScheduleRow {
    pub speed_m_s: f64,
    pub pitch: Option<ParallelPid>,
    pub depth: Option<ParallelPid>,
    pub heading: Option<ParallelPid>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TuneResult {
    pub loops: Vec<LoopDesign>,
    /// The gains the vehicle should run; refused loops keep `base`'s gains here (they are not
    /// written to the gains files).
    pub gains: GainSet,
    pub schedule: Vec<ScheduleRow>,
    pub schedule_law: String,
    pub spec: Spec,
    pub plants: Plants,
}

impl TuneResult {
    pub fn accepted(&self) -> Vec<&str> {
        self.loops
            .iter()
            .filter(|l| l.refused.is_none())
            .map(|l| l.name.as_str())
            .collect()
    }
    pub fn get(&self, name: &str) -> Option<&LoopDesign> {
        self.loops.iter().find(|l| l.name == name)
    }
}

fn to_gains(p: &ParallelPid, min: f64, max: f64) -> PidGains {
    PidGains {
        kp: p.kp,
        ki: p.ki,
        kd: p.kd,
        tf_s: 0.0,
        output_min: min,
        output_max: max,
    }
}

/// Refuses the models file of another format version.
pub fn check_models(m: &Models) -> anyhow::Result<()> {
    if m.format != "lolo-id models" {
        anyhow::bail!(
            "not a lolo-id models file (format `{}`); write one with `lolo-id estimate`",
            m.format
        );
    }
    if m.version != MODELS_FORMAT_VERSION {
        anyhow::bail!(
            "models file version {} (lolo-id {}), this lolo-id reads version {MODELS_FORMAT_VERSION}: re-run `lolo-id estimate` on the log",
            m.version,
            m.tool_version
        );
    }
    Ok(())
}

fn verify(
    plant: &mut dyn crate::sim::steps::Plant,
    gains: &GainSet,
    test: &StepTest,
    reference: &Response,
    spec: &Spec,
) -> Verification {
    let r = run_step(
        plant,
        gains,
        test,
        spec.limits.fin_limit_deg.to_radians(),
        spec.limits.max_rpm,
    );
    Verification {
        metrics: r.metrics(),
        normalised_ise: r.normalised_ise(reference),
        response: Some(r),
    }
}

/// Designs, checks and gates every loop. `base` provides the gains of refused loops (the
/// previous set, or the nominal one).
pub fn tune(models: &Models, spec: &Spec, base: &GainSet) -> TuneResult {
    let plants = Plants::from_models(models, spec);
    let act = &plants.actuators;
    let fin = spec.limits.fin_limit_deg.to_radians();
    let mut gains = base.clone();
    gains.name = format!("lolo-id tune of {}", models.source);
    let mut loops = Vec::new();

    // Speed PI (METHOD.md §5.2) with the steady-state feedforward n0/u0.
    let speed = match &plants.speed {
        Err(e) => LoopDesign::refused("speed", e.clone()),
        Ok(p) => match design::pole_placement_pi_first_order(
            p.k,
            p.t_s,
            spec.speed.omega,
            spec.speed.zeta,
        ) {
            Err(e) => LoopDesign::refused("speed", e.to_string()),
            Ok(pi) => {
                let par = pi.parallel();
                gains.speed = to_gains(&par, -spec.limits.max_rpm, spec.limits.max_rpm);
                gains.speed_feedforward_rpm_per_m_s = p.n0_rpm / p.u0;
                let m = margins(|s| {
                    pid(s, par.kp, par.ki, 0.0, 0.0)
                        * (C::new(p.k, 0.0) / (s * p.t_s + 1.0))
                        * lag(s, act.propeller_tau_s)
                });
                LoopDesign {
                    name: "speed".into(),
                    refused: None,
                    plant: format!(
                        "K/(1 + sT): K = {:.3e} (m/s)/RPM, T = {:.2} s at u0 = {:.2} m/s",
                        p.k, p.t_s, p.u0
                    ),
                    model: Some(p.from.clone()),
                    omega: spec.speed.omega,
                    zeta: spec.speed.zeta,
                    alpha: f64::NAN,
                    standard: Some(pi),
                    parallel: Some(par),
                    alpha_c: None,
                    margins: Some(m),
                    step: Some(StepTest {
                        lp: Loop::Speed,
                        amplitude: spec.steps.speed_m_s,
                        u0: p.u0,
                        horizon_s: 60.0,
                    }),
                    on_model: None,
                    on_truth: None,
                    warnings: vec![],
                    reference: None,
                }
            }
        },
    };
    loops.push(speed);

    // Pitch PID (METHOD.md §5.1, seed 2.52) and the depth cascade over it (§5.4).
    let pitch = match &plants.pitch {
        Err(e) => LoopDesign::refused("pitch", e.clone()),
        Ok(p) => match design::pole_placement_pid_second_order(
            p.k,
            p.a1,
            p.a2,
            spec.pitch.omega,
            spec.pitch.zeta,
            spec.pitch.alpha,
        ) {
            Err(e) => LoopDesign::refused("pitch", e.to_string()),
            Ok((pidd, alpha_c)) => {
                let par = pidd.parallel();
                gains.pitch = to_gains(&par, -fin, fin);
                let m = margins(|s| {
                    pid(s, par.kp, par.ki, par.kd, 0.0)
                        * (C::new(p.k, 0.0) / (s * s * p.a2 + s * p.a1 + 1.0))
                        * servo(s, act.fin_tau_s, act.fin_k)
                });
                LoopDesign {
                    name: "pitch".into(),
                    refused: None,
                    plant: format!(
                        "K/(1 + a1 s + a2 s²): K = {:.3} rad/rad, a1 = {:.2} s, a2 = {:.2} s² at u0 = {:.2} m/s",
                        p.k, p.a1, p.a2, p.u0
                    ),
                    model: Some(p.from.clone()),
                    omega: spec.pitch.omega,
                    zeta: spec.pitch.zeta,
                    alpha: spec.pitch.alpha,
                    standard: Some(pidd),
                    parallel: Some(par),
                    alpha_c: Some(alpha_c),
                    margins: Some(m),
                    step: None,
                    on_model: None,
                    on_truth: None,
                    warnings: vec![],
                    reference: None,
                }
            }
        },
    };
    let pitch_ok = pitch.refused.is_none();
    let pitch_par = pitch.parallel;
    loops.push(pitch);

    let depth = match (&plants.pitch, pitch_ok, pitch_par) {
        (Ok(p), true, Some(ppar)) => {
            let mut warnings = vec![];
            let mut omega_z = spec.depth.omega;
            let max_z = spec.pitch.omega / spec.depth.separation;
            if omega_z > max_z {
                warnings.push(format!(
                    "depth: ω_z = {omega_z:.3} rad/s is above ω_θ/{} = {max_z:.3} rad/s: lowered to keep the bandwidths apart",
                    spec.depth.separation
                ));
                omega_z = max_z;
            }
            match design::depth_outer_pi(p.u0, omega_z, spec.depth.zeta) {
                Err(e) => LoopDesign::refused("depth", e.to_string()),
                Ok(par) => {
                    let lim = spec.depth.theta_ref_limit_deg.to_radians();
                    gains.depth = to_gains(&par, -lim, lim);
                    // Outer loop through the inner closed loop θ/θ_ref (derivative on measurement).
                    let m = margins(|s| {
                        let g = C::new(p.k, 0.0) / (s * s * p.a2 + s * p.a1 + 1.0)
                            * servo(s, act.fin_tau_s, act.fin_k);
                        let inner = pid(s, ppar.kp, ppar.ki, 0.0, 0.0) * g
                            / (pid(s, ppar.kp, ppar.ki, ppar.kd, 0.0) * g + 1.0);
                        pid(s, par.kp, par.ki, 0.0, 0.0) * inner * (C::new(p.u0, 0.0) / s)
                    });
                    LoopDesign {
                        name: "depth".into(),
                        refused: None,
                        plant: format!("ż ≈ −u0·θ over the pitch loop, u0 = {:.2} m/s", p.u0),
                        model: Some(p.from.clone()),
                        omega: omega_z,
                        zeta: spec.depth.zeta,
                        alpha: f64::NAN,
                        standard: None,
                        parallel: Some(par),
                        alpha_c: None,
                        margins: Some(m),
                        step: Some(StepTest {
                            lp: Loop::Depth,
                            amplitude: spec.steps.depth_m,
                            u0: p.u0,
                            horizon_s: 150.0,
                        }),
                        on_model: None,
                        on_truth: None,
                        warnings,
                        reference: None,
                    }
                }
            }
        }
        _ => LoopDesign::refused(
            "depth",
            "depth: needs the pitch loop, which was refused".into(),
        ),
    };
    loops.push(depth);

    // Heading PID (METHOD.md §5.3).
    let heading = match &plants.heading {
        Err(e) => LoopDesign::refused("heading", e.clone()),
        Ok(p) => match design::pole_placement_pid_integrator(
            p.k,
            p.t_s,
            spec.heading.omega,
            spec.heading.zeta,
            spec.heading.alpha,
        ) {
            Err(e) => LoopDesign::refused("heading", e.to_string()),
            Ok(par) => {
                gains.heading = to_gains(&par, -fin, fin);
                let m = margins(|s| {
                    pid(s, par.kp, par.ki, par.kd, 0.0)
                        * (C::new(p.k, 0.0) / (s * (s * p.t_s + 1.0)))
                        * servo(s, act.fin_tau_s, act.fin_k)
                });
                LoopDesign {
                    name: "heading".into(),
                    refused: None,
                    plant: format!(
                        "K/(s(1 + sT)): K = {:.3} (rad/s)/rad, T = {:.2} s at u0 = {:.2} m/s",
                        p.k, p.t_s, p.u0
                    ),
                    model: Some(p.from.clone()),
                    omega: spec.heading.omega,
                    zeta: spec.heading.zeta,
                    alpha: spec.heading.alpha,
                    standard: None,
                    parallel: Some(par),
                    alpha_c: None,
                    margins: Some(m),
                    step: Some(StepTest {
                        lp: Loop::Heading,
                        amplitude: spec.steps.heading_deg.to_radians(),
                        u0: p.u0,
                        horizon_s: 90.0,
                    }),
                    on_model: None,
                    on_truth: None,
                    warnings: vec![],
                    reference: None,
                }
            }
        },
    };
    loops.push(heading);

    // Closed-loop checks: the design's reference (linear models, ideal actuators), the
    // identified nonlinear model with its actuators, and the truth when the log carries it.
    let truth = models
        .truth_parameters
        .as_deref()
        .and_then(|t| Params::from_toml(t, "the log's scenario").ok())
        .map(Vehicle::new);
    let fin_lim = spec.limits.fin_limit_deg.to_radians();
    for l in loops.iter_mut().filter(|l| l.refused.is_none()) {
        let Some(test) = l.step else { continue };
        let depth0 = 20.0;
        let reference = run_step(
            &mut LinearPlant::new(&plants, test.start_speed(), depth0),
            &gains,
            &test,
            fin_lim,
            spec.limits.max_rpm,
        );
        l.on_model = Some(verify(
            &mut NonlinearPlant::trimmed(&plants, test.start_speed(), depth0),
            &gains,
            &test,
            &reference,
            spec,
        ));
        if let Some(v) = &truth {
            l.on_truth = Some(verify(
                &mut TruthPlant::trimmed(v.clone(), test.start_speed(), depth0),
                &gains,
                &test,
                &reference,
                spec,
            ));
        }
        if let Some(m) = l.on_model.as_ref().map(|v| v.metrics) {
            if m.saturated_s > 0.0 {
                l.warnings.push(format!(
                    "{}: the reference step saturates the actuator for {:.1} s on the identified model; lower ω in the spec",
                    l.name, m.saturated_s
                ));
            }
            if m.settling_time_s.is_nan() {
                l.warnings.push(format!(
                    "{}: the reference step does not settle within {:.0} s on the identified model",
                    l.name, test.horizon_s
                ));
            }
        }
        if let Some(m) = &l.margins {
            if m.phase_margin_deg < 30.0 || m.gain_margin_db < 6.0 {
                l.warnings.push(format!(
                    "{}: thin margins (phase {:.0}°, gain {:.1} dB)",
                    l.name, m.phase_margin_deg, m.gain_margin_db
                ));
            }
        }
        l.reference = Some(reference);
    }

    // Schedule over speed.
    let design_u = |name: &str| match name {
        "pitch" | "depth" => plants.pitch.as_ref().ok().map(|p| p.u0),
        _ => plants.heading.as_ref().ok().map(|p| p.u0),
    };
    let scale = |p: Option<ParallelPid>, u0: Option<f64>, u: f64, power: i32| match (p, u0) {
        (Some(p), Some(u0)) => {
            let f = (u0 / u).powi(power);
            Some(ParallelPid {
                kp: p.kp * f,
                ki: p.ki * f,
                kd: p.kd * f,
            })
        }
        _ => None,
    };
    let accepted = |n: &str| {
        loops
            .iter()
            .find(|l| l.name == n)
            .filter(|l| l.refused.is_none())
            .and_then(|l| l.parallel)
    };
    let schedule = spec
        .schedule_speeds_m_s
        .iter()
        .map(|&u| ScheduleRow {
            speed_m_s: u,
            pitch: scale(accepted("pitch"), design_u("pitch"), u, 2),
            depth: scale(accepted("depth"), design_u("depth"), u, 1),
            heading: scale(accepted("heading"), design_u("heading"), u, 2),
        })
        .collect();
    TuneResult {
        loops,
        gains,
        schedule,
        schedule_law: "fin loops K(u) = K(u0)·(u0/u)² (fin authority ∝ u², seed 2.28); depth K(u) = K(u0)·(u0/u)".into(),
        spec: spec.clone(),
        plants,
    }
}
