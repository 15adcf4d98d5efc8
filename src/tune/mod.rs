//! Control design from models (docs/method.md §5, §7): pole-placement designs for the speed, pitch,
//! depth and heading loops, their margins, closed-loop checks on the identified models and (for
//! simulator logs) on the truth, gates, and the gain set with its provenance.

pub mod auto;
pub mod design;
pub mod laws;
pub mod linearised;
pub mod linearised_pitch;
pub mod linearised_speed;
mod loops;
pub mod margins;
pub mod output;
pub mod plants;
pub mod plants_sim;
pub mod spec;
mod why;

use serde::{Deserialize, Serialize};

use crate::base::Loop;
use crate::control::GainSet;
use crate::ident::models::{Models, MODELS_FORMAT_VERSION};
use crate::sim::steps::{run_step, Response, StepLimits, StepMetrics, StepTest, TruthPlant};
use crate::vehicle::{Params, Vehicle};
use auto::{OmegaChoice, OmegaHow, Trial};
use design::{Method, ParallelPid, StandardPid, Structure};
pub use loops::{design_at, loop_margins};
use loops::{design_depth, design_heading, design_pitch, design_speed, Candidate};
use margins::Margins;
use plants::{ActuatorModel, Plants};
use plants_sim::{LinearPlant, NonlinearPlant};
use spec::Spec;
use why::{narrow_band, refusal, tried_models, why_chosen, Tried};

/// A step response scored against the design's reference response.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verification {
    pub metrics: StepMetrics,
    /// ∫(y − y_ref)²dt / ∫(y_ref − r)²dt against the design's reference response.
    #[serde(with = "crate::base::serde_num::nan_as_null")]
    pub normalised_ise: f64,
    #[serde(skip)]
    pub response: Option<Response>,
}

/// One loop's design, checks and verdict.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LoopDesign {
    pub name: Loop,
    /// None when the loop got gains; otherwise why not (and what would fix it).
    pub refused: Option<String>,
    pub plant: String,
    pub model: Option<plants::Provenance>,
    /// The controller's structure (P, PI, PD, PID, PI+feedforward).
    #[serde(default)]
    pub structure: Option<Structure>,
    /// The design method (pole placement or IMC).
    #[serde(default)]
    pub method: Option<Method>,
    /// Why this structure and method, in words (what the other methods would have needed).
    #[serde(default)]
    pub why: String,
    pub omega: f64,
    /// How ω was chosen and what bound it.
    pub omega_choice: Option<OmegaChoice>,
    pub zeta: f64,
    pub alpha: f64,
    pub standard: Option<StandardPid>,
    pub parallel: Option<ParallelPid>,
    /// The α at which the derivative gain is 0 (the PI case).
    pub alpha_c: Option<f64>,
    /// The setpoint weight b of the reference path (two-degree-of-freedom form).
    pub setpoint_weight: f64,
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
    fn refused(lp: Loop, why: String) -> LoopDesign {
        LoopDesign {
            refused: Some(why),
            ..LoopDesign::blank(lp)
        }
    }

    /// A design with nothing filled in yet but its loop.
    fn blank(lp: Loop) -> LoopDesign {
        LoopDesign {
            name: lp,
            refused: None,
            plant: String::new(),
            model: None,
            structure: None,
            method: None,
            why: String::new(),
            omega: f64::NAN,
            omega_choice: None,
            zeta: f64::NAN,
            alpha: f64::NAN,
            standard: None,
            parallel: None,
            alpha_c: None,
            setpoint_weight: f64::NAN,
            margins: None,
            step: None,
            on_model: None,
            on_truth: None,
            warnings: vec![],
            reference: None,
        }
    }
}

/// Gains of the fin loops at other speeds (docs/method.md §5.6): K(u) = K(u0)(u0/u)² for pitch and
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
    /// The schedule, heading allocation and linearising laws written, and which run.
    pub laws: laws::LawsDesign,
    pub spec: Spec,
    pub plants: Plants,
}

impl TuneResult {
    /// The limits the steps' commands are judged against.
    pub fn step_limits(&self) -> StepLimits {
        step_limits(&self.plants)
    }
    pub fn accepted(&self) -> Vec<Loop> {
        self.loops
            .iter()
            .filter(|l| l.refused.is_none())
            .map(|l| l.name)
            .collect()
    }
    pub fn get(&self, lp: Loop) -> Option<&LoopDesign> {
        self.loops.iter().find(|l| l.name == lp)
    }
}

fn step_limits(p: &Plants) -> StepLimits {
    StepLimits {
        fin_rad: p.limits.fin_limit_rad,
        min_rpm: p.limits.min_rpm,
        max_rpm: p.limits.max_rpm,
    }
}

/// What every loop's design reads: the spec, the plants, and the yaw and surge models for the
/// linearised heading and speed laws (or why there are none).
struct Ctx<'a> {
    spec: &'a Spec,
    plants: &'a Plants,
    yaw_law: &'a Result<linearised::YawLawPlant, String>,
    pitch_law: &'a Result<linearised_pitch::PitchLawPlant, String>,
    surge_law: &'a Result<linearised_speed::SurgeLawPlant, String>,
}

/// The rules a design at ω must keep that need no simulation: margins, and (for depth) the
/// separation from the pitch loop.
fn cheap_rules(cx: &Ctx, c: &Candidate, separation_max: Option<f64>) -> Vec<String> {
    let a = &cx.spec.auto;
    let mut broken = Vec::new();
    if let Some(m) = &c.design.margins {
        if !(m.gain_margin_db >= a.min_gain_margin_db) {
            broken.push(format!(
                "gain margin {:.1} dB < {:.1} dB",
                m.gain_margin_db, a.min_gain_margin_db
            ));
        }
        if !(m.phase_margin_deg >= a.min_phase_margin_deg) {
            broken.push(format!(
                "phase margin {:.0}° < {:.0}°",
                m.phase_margin_deg, a.min_phase_margin_deg
            ));
        }
    }
    if let Some(max) = separation_max {
        if c.design.omega > max * (1.0 + 1e-9) {
            broken.push(format!(
                "cascade separation: ω_z must stay below ω_θ/{} = {max:.4} rad/s",
                cx.spec.depth.separation
            ));
        }
    }
    broken
}

/// The rules checked on the identified nonlinear model: the reference step settles and uses at
/// most `peak_fraction` of the actuator's room.
fn model_rules(cx: &Ctx, c: &Candidate) -> Vec<String> {
    let Some(test) = c.design.step else {
        return vec![];
    };
    let (r, test) = on_model(cx, &c.gains, test);
    step_rules(cx, &r, &test)
}

/// The step `test` on the identified nonlinear model, watched longer (`watched_long`) when it
/// has not settled by the end of its horizon; the response and the test it was run with.
fn on_model(cx: &Ctx, gains: &GainSet, test: StepTest) -> (Response, StepTest) {
    let run = |t: &StepTest| {
        run_step(
            &mut NonlinearPlant::trimmed(cx.plants, t.start_speed(), 20.0),
            gains,
            t,
            &step_limits(cx.plants),
        )
    };
    let r = run(&test);
    if !r.metrics().settling_time_s.is_nan() {
        return (r, test);
    }
    let long = watched_long(test);
    (run(&long), long)
}

/// A step watched 20/ω instead of 12/ω (at most 400 s): the identified model's tail may be
/// slower than the design's, which a horizon at the edge turned into ω's that depend on the
/// recording (slow-heavy's heading, designed on its ARX model, settles in 11.6–12/ω on its yaw
/// model: PID at 0.145 rad/s on seeds 1 and 2, PI at α_c and 0.110 rad/s on seed 3).
fn watched_long(test: StepTest) -> StepTest {
    StepTest {
        horizon_s: (test.horizon_s * 20.0 / 12.0)
            .min(400.0)
            .max(test.horizon_s),
        ..test
    }
}

fn step_rules(cx: &Ctx, r: &Response, test: &StepTest) -> Vec<String> {
    let l = &cx.plants.limits;
    let (lo, hi) = match test.lp {
        Loop::Speed => (l.min_rpm, l.max_rpm),
        Loop::Depth | Loop::Heading | Loop::Pitch => (-l.fin_limit_rad, l.fin_limit_rad),
    };
    let mut broken = Vec::new();
    let end = r.final_command();
    if !(end > lo && end < hi) {
        broken.push(format!(
            "the {} step needs {:.4} at its end, outside the actuator's limits [{lo:.4}, {hi:.4}]: a smaller step",
            test.lp.as_str(),
            end
        ));
        return broken;
    }
    let used = r.room_used(lo, hi);
    let frac = cx.spec.auto.peak_fraction;
    if !(used <= frac) {
        broken.push(format!(
            "actuator room: the {} step uses {:.1} % > {:.0} % of it on the identified model",
            test.lp.as_str(),
            100.0 * used,
            100.0 * frac
        ));
    }
    if r.metrics().settling_time_s.is_nan() {
        broken.push(format!(
            "the {} step does not settle within {:.0} s on the identified model",
            test.lp.as_str(),
            test.horizon_s
        ));
    }
    broken
}

/// One loop's ω (auto or the spec's) and its design there. `design` designs at ω over the gains
/// designed so far; `bandwidth` is the actuator's; `separation_max` bounds ω_z.
fn choose(
    cx: &Ctx,
    lp: Loop,
    fixed: Option<f64>,
    base: &GainSet,
    bandwidth: Option<f64>,
    separation_max: Option<f64>,
    design: impl Fn(&Ctx, &GainSet, f64) -> Result<Candidate, String>,
) -> Result<Candidate, String> {
    let ratio = cx.spec.auto.actuator_ratio;
    let hi = bandwidth.map(|b| b / ratio).unwrap_or(10.0);
    let hi = separation_max.map_or(hi, |s| hi.min(s));
    let hi_rule =
        if separation_max.is_some_and(|s| s <= bandwidth.map_or(f64::INFINITY, |b| b / ratio)) {
            format!("cascade separation ω_θ/{}", cx.spec.depth.separation)
        } else {
            format!("actuator bandwidth / {ratio}")
        };
    let trial = |w: f64| {
        let d = design(cx, base, w);
        let broken = d
            .as_ref()
            .map(|c| cheap_rules(cx, c, separation_max))
            .unwrap_or_default();
        Trial { design: d, broken }
    };
    let search = || auto::fastest(hi, &hi_rule, trial, |c: &Candidate| model_rules(cx, c));
    match fixed {
        None => {
            let (mut c, choice) = search().map_err(|e| format!("{lp}: {e}"))?;
            c.design.omega_choice = Some(choice);
            Ok(c)
        }
        Some(w) => {
            let feasible = search()
                .ok()
                .and_then(|(_, ch)| ch.feasible.map(|f| [f[0], ch.omega.max(f[0])]));
            let range = feasible
                .map(|f| {
                    format!(
                        "; the rules hold for ω in [{:.4}, {:.4}] rad/s (or use omega = \"auto\")",
                        f[0], f[1]
                    )
                })
                .unwrap_or_default();
            let mut c = design(cx, base, w).map_err(|e| format!("{e}{range}"))?;
            let mut broken = cheap_rules(cx, &c, separation_max);
            broken.extend(model_rules(cx, &c));
            if let Some(b) = bandwidth {
                if w > b / ratio {
                    broken.push(format!(
                        "ω = {w:.4} is above the actuator's bandwidth/{ratio} = {:.4} rad/s",
                        b / ratio
                    ));
                }
            }
            if !broken.is_empty() {
                let why = format!(
                    "{lp}: at the spec's ω = {w:.4} rad/s: {}{range}",
                    broken.join("; ")
                );
                if cx.spec.gates.refuse_failed_checks {
                    return Err(why);
                }
                c.design.warnings.push(why);
            }
            c.design.omega_choice = Some(OmegaChoice {
                how: OmegaHow::Spec,
                omega: w,
                bound_by: "the spec's omega".into(),
                feasible,
            });
            Ok(c)
        }
    }
}

/// Designs every loop in turn (speed, pitch, depth over pitch, heading), each over the gains
/// of those before it.
fn design_loops(cx: &Ctx, base: &GainSet) -> (Vec<LoopDesign>, GainSet) {
    let mut gains = base.clone();
    let mut loops: Vec<LoopDesign> = Vec::new();
    for lp in GainSet::LOOPS {
        let pitch = loops.iter().find(|l| l.name == Loop::Pitch);
        loops.push(match design_loop(cx, lp, &gains, pitch) {
            Ok(c) => {
                gains = c.gains;
                c.design
            }
            Err(e) => LoopDesign::refused(lp, e),
        });
    }
    (loops, gains)
}

/// One loop's ω and design over the gains designed so far: its spec's ω (or auto), its
/// actuator's bandwidth, and for the depth loop the cascade's separation from the designed
/// pitch loop `pitch`; each design method of the spec in turn (pole placement, then IMC), the
/// first that finds an ω taken, with why.
fn design_loop(
    cx: &Ctx,
    lp: Loop,
    gains: &GainSet,
    pitch: Option<&LoopDesign>,
) -> Result<Candidate, String> {
    let bw = |a: &Result<ActuatorModel, String>| a.as_ref().ok().map(|a| a.bandwidth());
    let (s, p) = (cx.spec, cx.plants);
    let by = |m: Method| {
        move |cx: &Ctx, g: &GainSet, w: f64| match lp {
            Loop::Speed => design_speed(cx, g, w, m),
            Loop::Pitch => design_pitch(cx, g, w, m),
            Loop::Heading => design_heading(cx, g, w, m),
            Loop::Depth => design_depth(cx, g, w),
        }
    };
    let (fixed, bandwidth, separation) = match lp {
        Loop::Speed => (s.speed.omega.value(), bw(&p.propeller), None),
        Loop::Pitch => (s.pitch.omega.value(), bw(&p.elevator), None),
        Loop::Heading => (s.heading.omega.value(), bw(&p.rudder), None),
        Loop::Depth => match pitch.filter(|l| l.refused.is_none()) {
            Some(pitch) => (
                s.depth.omega.value(),
                None,
                Some(pitch.omega / s.depth.separation),
            ),
            None => return Err("depth: needs the pitch loop, which was refused".into()),
        },
    };
    let mut tried: Vec<(Method, String)> = Vec::new();
    for m in methods(cx, lp)? {
        match choose(cx, lp, fixed, gains, bandwidth, separation, by(m)) {
            Ok(mut c) => {
                c.design.why = match m {
                    Method::FeedbackLinearisation => why::why_linearised(cx, lp, &c.design),
                    _ => why_chosen(lp, m, &c.design, &tried),
                };
                narrow_band(lp, &mut c.design);
                return Ok(c);
            }
            Err(e) => tried.push((m, e)),
        }
    }
    Err(refusal(lp, &tried))
}

/// The methods loop `lp` tries: the spec's on its linear model; for speed, pitch and heading,
/// when the linear model fails its gate, feedback linearisation of the surge, pitch or yaw model
/// if that model passes (else both reasons).
fn methods(cx: &Ctx, lp: Loop) -> Result<Vec<Method>, String> {
    match lp {
        Loop::Speed => fallback(lp, &cx.plants.speed, cx.surge_law, cx.spec.methods(lp)),
        Loop::Pitch => fallback(lp, &cx.plants.pitch, cx.pitch_law, cx.spec.methods(lp)),
        Loop::Heading => fallback(lp, &cx.plants.heading, cx.yaw_law, cx.spec.methods(lp)),
        Loop::Depth => Ok(cx.spec.methods(lp)),
    }
}

/// The gate logic of [`methods`]: a `linear` plant that passes its gate takes the spec's methods;
/// one that fails it takes feedback linearisation when the nonlinear model's `law` passes, and
/// is refused with both reasons when neither does.
fn fallback<L, N>(
    lp: Loop,
    linear: &Result<L, String>,
    law: &Result<N, String>,
    spec_methods: Vec<Method>,
) -> Result<Vec<Method>, String> {
    match (linear, law) {
        (Ok(_), _) => Ok(spec_methods),
        (Err(_), Ok(_)) => Ok(vec![Method::FeedbackLinearisation]),
        (Err(linear), Err(nonlinear)) => Err(format!(
            "{linear}; and feedback linearisation cannot replace it: {}",
            nonlinear
                .strip_prefix(&format!("{lp}: "))
                .unwrap_or(nonlinear)
        )),
    }
}

/// Closed-loop checks of the accepted loops: the design's reference (linear models with the
/// actuators), the identified nonlinear model with its actuators and limits, and the truth
/// when the log carries it. A failed check on the identified model refuses the loop unless the
/// spec says to warn.
fn verify_loops(cx: &Ctx, loops: &mut [LoopDesign], gains: &GainSet, truth: Option<&Vehicle>) {
    let lim = step_limits(cx.plants);
    for l in loops.iter_mut().filter(|l| l.refused.is_none()) {
        let Some(test) = l.step else { continue };
        // Every check of the loop watches as long as its step on the identified model needs.
        let test = on_model(cx, gains, test).1;
        l.step = Some(test);
        let depth0 = 20.0;
        let reference = run_step(
            &mut LinearPlant::new(cx.plants, test.start_speed(), depth0),
            gains,
            &test,
            &lim,
        );
        l.on_model = Some(verify(
            &mut NonlinearPlant::trimmed(cx.plants, test.start_speed(), depth0),
            gains,
            &test,
            &reference,
            &lim,
        ));
        if let Some(v) = truth {
            l.on_truth = Some(verify(
                &mut TruthPlant::trimmed(v.clone(), test.start_speed(), depth0),
                gains,
                &test,
                &reference,
                &lim,
            ));
        }
        let mut broken = l
            .on_model
            .as_ref()
            .and_then(|v| v.response.as_ref())
            .map(|r| step_rules(cx, r, &test))
            .unwrap_or_default();
        if let Some(m) = l.on_model.as_ref().map(|v| v.metrics) {
            if m.saturated_s > 0.0 {
                broken.push(format!(
                    "the reference step saturates the actuator for {:.1} s on the identified model",
                    m.saturated_s
                ));
            }
        }
        if !broken.is_empty() {
            let why = format!(
                "{}: closed-loop check on the identified model: {}",
                l.name,
                broken.join("; ")
            );
            if cx.spec.gates.refuse_failed_checks {
                l.refused = Some(why);
            } else {
                l.warnings.push(why);
            }
        }
        l.reference = Some(reference);
    }
}

/// Gains of the fin loops at other speeds (docs/method.md §5.6).
fn schedule(cx: &Ctx, loops: &[LoopDesign]) -> Vec<ScheduleRow> {
    let plants = cx.plants;
    let pitch_u0 = plants.pitch.as_ref().ok().map(|p| p.u0);
    let heading_u0 = plants.heading.as_ref().ok().map(|p| p.u0);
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
    let accepted = |lp: Loop| {
        loops
            .iter()
            .find(|l| l.name == lp)
            .filter(|l| l.refused.is_none())
            .and_then(|l| l.parallel)
    };
    let speeds: Vec<f64> = if cx.spec.schedule_speeds_m_s.is_empty() {
        match plants.speed_range_m_s {
            Some([lo, hi]) if hi > lo && lo > 0.05 => {
                (0..6).map(|i| lo + (hi - lo) * i as f64 / 5.0).collect()
            }
            _ => vec![],
        }
    } else {
        cx.spec.schedule_speeds_m_s.clone()
    };
    speeds
        .iter()
        .map(|&u| ScheduleRow {
            speed_m_s: u,
            pitch: scale(accepted(Loop::Pitch), pitch_u0, u, 2),
            depth: scale(accepted(Loop::Depth), pitch_u0, u, 1),
            heading: scale(accepted(Loop::Heading), heading_u0, u, 2),
        })
        .collect()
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
    limits: &StepLimits,
) -> Verification {
    let r = run_step(plant, gains, test, limits);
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
    let yaw_law = linearised::yaw_law_plant(models, spec, plants.speed.as_ref().ok().map(|s| s.u0));
    let surge_law = linearised_speed::surge_law_plant(models, spec);
    let pitch_law =
        linearised_pitch::pitch_law_plant(models, spec, plants.speed.as_ref().ok().map(|s| s.u0));
    let cx = Ctx {
        spec,
        plants: &plants,
        yaw_law: &yaw_law,
        pitch_law: &pitch_law,
        surge_law: &surge_law,
    };
    let mut with_laws = base.clone();
    let law_u0 = pitch_law
        .as_ref()
        .map(|p| p.u0)
        .or(yaw_law.as_ref().map(|y| y.u0));
    let mut laws = laws::design_schedule_and_allocation(&plants, spec, law_u0.ok(), &mut with_laws);
    let (mut loops, mut gains) = design_loops(&cx, &with_laws);
    gains.name = format!("lolo-id tune of {}", models.source);
    laws::design_linearising(&plants, spec, &loops, &mut gains, &mut laws);
    let truth = models
        .truth_parameters
        .as_deref()
        .and_then(|t| Params::from_toml(t, "the log's scenario").ok())
        .map(Vehicle::new);
    verify_loops(&cx, &mut loops, &gains, truth.as_ref());
    // A refusal names the models the loop had and what it tried on them.
    let pitch_refused = loops
        .iter()
        .any(|l| l.name == Loop::Pitch && l.refused.is_some());
    for l in loops.iter_mut() {
        let tried = match l.name {
            Loop::Speed => Tried::of(&plants.speed, &surge_law),
            Loop::Pitch => Tried::of(&plants.pitch, &pitch_law),
            Loop::Depth if pitch_refused => Tried::Nothing,
            Loop::Depth => Tried::of(&plants.pitch, &pitch_law),
            Loop::Heading => Tried::of(&plants.heading, &yaw_law),
        };
        if let Some(why) = l.refused.as_mut() {
            why.push_str(&tried_models(models, l.name, tried));
        }
    }
    // Refused loops keep the base gains (and, for heading, its laws).
    for l in loops.iter().filter(|l| l.refused.is_some()) {
        *gains.loop_gains_mut(l.name) = *base.loop_gains(l.name);
        match l.name {
            Loop::Speed => {
                gains.speed_feedforward_rpm_per_m_s = base.speed_feedforward_rpm_per_m_s;
                if l.method == Some(Method::FeedbackLinearisation) {
                    gains.feedback_linearisation.speed = base.feedback_linearisation.speed;
                }
            }
            Loop::Pitch => {
                gains.feedback_linearisation.pitch = base.feedback_linearisation.pitch;
            }
            Loop::Heading => {
                gains.feedback_linearisation.heading = base.feedback_linearisation.heading;
            }
            Loop::Depth => {}
        }
    }
    let schedule = schedule(&cx, &loops);
    TuneResult {
        loops,
        gains,
        schedule,
        schedule_law: "fin loops K(u) = K(u0)·(u0/u)² (fin authority ∝ u², Andersson (2019) eq. 2.28); depth K(u) = K(u0)·(u0/u)".into(),
        laws,
        spec: spec.clone(),
        plants,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear speed plant that fails its gate, beside a surge law that passes, takes feedback
    /// linearisation; both failing is refused with both reasons; a linear plant that passes
    /// keeps the spec's methods.
    #[test]
    fn a_failed_linear_speed_plant_falls_back_to_the_surge_law_only_when_it_passes() {
        let spec = vec![Method::PolePlacement, Method::Imc];
        let linear: Result<(), String> = Err(
            "speed: the model (speed_linear ARX IV) scores a held-out Fit of 61.0 % < 70 %".into(),
        );
        let law: Result<(), String> = Ok(());
        assert_eq!(
            fallback(Loop::Speed, &linear, &law, spec.clone()),
            Ok(vec![Method::FeedbackLinearisation])
        );
        let failed: Result<(), String> =
            Err("speed: the model (surge IV) scores a held-out Fit of 55.0 % < 70 %".into());
        let why = fallback(Loop::Speed, &linear, &failed, spec.clone()).unwrap_err();
        assert!(
            why.starts_with("speed: the model (speed_linear ARX IV) scores a held-out Fit of 61.0 %")
                && why.contains("feedback linearisation cannot replace it: the model (surge IV) scores a held-out Fit of 55.0 %"),
            "{why}"
        );
        let ok: Result<(), String> = Ok(());
        assert_eq!(fallback(Loop::Speed, &ok, &failed, spec.clone()), Ok(spec));
    }
}
