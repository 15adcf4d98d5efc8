//! Each loop designed at a given ω (docs/method.md §5.1–5.4): the pole-placement gains written into
//! a full gain set, the loop's margins with its actuator, and the reference step that checks it.
//! The ω search and the checks that choose among these designs are in the module above.

use super::design::{self, Method, ParallelPid, Structure};
use super::margins::{margins, pid, Margins, C};
use super::plants::{self, ActuatorModel, Plants};
use super::spec::Spec;
use super::{Ctx, LoopDesign};
use crate::base::Loop;
use crate::control::laws::Law;
use crate::control::{GainSet, PidGains};
use crate::sim::steps::StepTest;

pub(super) fn to_gains(p: &ParallelPid, min: f64, max: f64, b: f64) -> PidGains {
    PidGains {
        kp: p.kp,
        ki: p.ki,
        kd: p.kd,
        tf_s: 0.0,
        output_min: min,
        output_max: max,
        setpoint_weight: b,
        law: crate::control::laws::Law::Pid,
    }
}

/// A loop designed at one ω: its gains (in a full gain set), margins and step.
#[derive(Clone)]
pub(super) struct Candidate {
    pub(super) design: LoopDesign,
    pub(super) gains: GainSet,
}

/// How long a step of a loop designed at ω is watched first, s: twice the time a ζ = 1 design
/// takes to settle to 2 % (about 6/ω). A step that has not settled by then is watched longer
/// (`super::watched_long`).
pub(super) fn horizon(omega: f64) -> f64 {
    (12.0 / omega).clamp(60.0, 400.0)
}

/// The loop's plant, or why it has none; and the actuator it needs.
fn need<'a, T>(
    plant: &'a Result<T, String>,
    act: &'a Result<ActuatorModel, String>,
    lp: Loop,
) -> Result<(&'a T, &'a ActuatorModel), String> {
    let p = plant.as_ref().map_err(|e| e.clone())?;
    let a = act.as_ref().map_err(|e| format!("{lp}: {e}"))?;
    Ok((p, a))
}

pub(super) fn limits_ok(p: &Plants, lp: Loop, rpm: bool) -> Result<(), String> {
    let l = &p.limits;
    let known = match rpm {
        true => l.max_rpm > l.min_rpm && !l.max_rpm.is_nan(),
        false => l.fin_limit_rad > 0.0 && l.fin_limit_rad.is_finite(),
    };
    match (known, rpm) {
        (true, _) => Ok(()),
        (false, true) => Err(format!("{lp}: the propeller limits are unknown (no [limits] max_rpm and no propeller command in the log)")),
        (false, false) => Err(format!("{lp}: the fin limit is unknown (no [limits] fin_limit_deg and no fin command in the log)")),
    }
}

/// Speed PI at ω by `method`: pole placement (docs/method.md §5.2) with the steady-state feedforward
/// n0/u0 and the setpoint weight that puts the reference path's zero at −ω; or IMC (λ = 1/ω, the
/// PI zero on the dominant lag of the surge plant and the propeller, no feedforward, b = 1: the
/// reference step follows 1/(λs + 1)).
pub(super) fn design_speed(
    cx: &Ctx,
    base: &GainSet,
    omega: f64,
    method: Method,
) -> Result<Candidate, String> {
    if method == Method::FeedbackLinearisation {
        return super::linearised_speed::design_speed_linearised(cx, base, omega);
    }
    let (p, prop) = need(&cx.plants.speed, &cx.plants.propeller, Loop::Speed)?;
    limits_ok(cx.plants, Loop::Speed, true)?;
    let zeta = cx.spec.speed.zeta;
    let (pi, par, ff, b, structure) = match method {
        Method::PolePlacement => {
            let pi = design::pole_placement_pi_first_order(p.k, p.t_s, omega, zeta)
                .map_err(|e| e.to_string())?;
            let par = pi.parallel();
            let ff = p.n0_rpm / p.u0;
            let b = design::setpoint_weight_pi(par.kp, par.ki, ff, omega);
            (Some(pi), par, ff, b, Structure::PiFeedforward)
        }
        Method::Imc => {
            // The propeller's lag counts when it is outside the fitted plant; the PI zero goes
            // on the slower of the two lags (the faster one stays inside 1/(λs)).
            let lag = p.lag_s.unwrap_or(0.0);
            let par = design::imc_pi_first_order(Loop::Speed, p.k, p.t_s.max(lag), 1.0 / omega)
                .map_err(|e| e.to_string())?;
            (None, par, 0.0, 1.0, Structure::PI)
        }
        // Designed above, on the surge model.
        Method::FeedbackLinearisation => return Err(not_linear(Loop::Speed)),
    };
    let mut gains = base.clone();
    let l = &cx.plants.limits;
    gains.speed = to_gains(&par, l.min_rpm, l.max_rpm, b);
    gains.speed_feedforward_rpm_per_m_s = ff;
    let m = speed_margins(p, prop, &gains.speed);
    let amplitude = speed_step(cx, p.u0);
    Ok(Candidate {
        design: LoopDesign {
            plant: format!(
                "K/(1 + sT): K = {:.3e} (m/s)/RPM, T = {:.2} s at u0 = {:.2} m/s, from the propeller {}",
                p.k,
                p.t_s,
                p.u0,
                if p.includes_propeller { "command (lag inside)" } else { "speed" }
            ),
            model: Some(p.from.clone()),
            structure: Some(structure),
            method: Some(method),
            omega,
            zeta,
            alpha: f64::NAN,
            standard: pi,
            parallel: Some(par),
            alpha_c: None,
            setpoint_weight: b,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Speed,
                amplitude,
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            ..LoopDesign::blank(Loop::Speed)
        },
        gains,
    })
}

/// The linear design's answer to a method it does not take (each loop's linearising law is
/// designed on its nonlinear model, before the linear plant is read).
fn not_linear(lp: Loop) -> String {
    format!("{lp}: feedback linearisation is designed on the nonlinear model, not the linear one")
}

/// The speed step: the spec's, or a quarter of the speed range the log's speed maneuvers covered.
pub(super) fn speed_step(cx: &Ctx, u0: f64) -> f64 {
    cx.spec.steps.speed_m_s.value().unwrap_or_else(|| {
        let range = cx.plants_speed_range().unwrap_or(0.5 * u0);
        (0.25 * range).max(0.02)
    })
}

impl Ctx<'_> {
    fn plants_speed_range(&self) -> Option<f64> {
        self.plants
            .speed_range_m_s
            .map(|r| r[1] - r[0])
            .filter(|w| *w > 0.0)
    }
}

/// The pitch step: the spec's, or half the depth loop's θ_ref limit but at most 40 % of the
/// pitch the elevator holds at its limit (|K|·δ_max), rad.
pub(super) fn pitch_step(cx: &Ctx, k: f64) -> f64 {
    match cx.spec.steps.pitch_deg.value() {
        Some(d) => d.to_radians(),
        None => (0.5 * cx.spec.depth.theta_ref_limit_deg.to_radians())
            .min(0.4 * k.abs() * cx.plants.limits.fin_limit_rad),
    }
}

/// Pitch PID at ω by `method`: pole placement (docs/method.md §5.1, Andersson (2019) eq. 2.52; where T_d would be
/// negative, α = α_c, the PI case); or IMC (λ = 1/ω, the PID's zeros on the plant's poles).
pub(super) fn design_pitch(
    cx: &Ctx,
    base: &GainSet,
    omega: f64,
    method: Method,
) -> Result<Candidate, String> {
    if method == Method::FeedbackLinearisation {
        return super::linearised_pitch::design_pitch_linearised(cx, base, omega);
    }
    let (p, fin) = need(&cx.plants.pitch, &cx.plants.elevator, Loop::Pitch)?;
    limits_ok(cx.plants, Loop::Pitch, false)?;
    let s = &cx.spec.pitch;
    let alpha_c = p.a1 / (p.a2 * omega) - 2.0 * s.zeta;
    let mut warnings = vec![];
    let (alpha, pidd, par, b) = match method {
        Method::PolePlacement => {
            let (alpha, pidd) = pitch_pole_placement(p, s, omega, alpha_c, &mut warnings)?;
            let par = pidd.parallel();
            let b = design::setpoint_weight_pid(par.kp, par.ki, alpha, omega);
            (alpha, Some(pidd), par, b)
        }
        Method::Imc => {
            let lambda = 1.0 / omega;
            let par = design::imc_pid_second_order(Loop::Pitch, p.k, p.a1, p.a2, lambda)
                .map_err(|e| e.to_string())?;
            // The reference path's zero on the new pole −1/λ: Y/R = 1/(a2 s² + a1 s + 1).
            (f64::NAN, None, par, lambda / p.a1)
        }
        // Designed above, on the pitch model.
        Method::FeedbackLinearisation => return Err(not_linear(Loop::Pitch)),
    };
    let mut gains = base.clone();
    let lim = cx.plants.limits.fin_limit_rad;
    gains.pitch = to_gains(&par, -lim, lim, b);
    let m = pitch_margins(p, fin, &gains.pitch);
    Ok(Candidate {
        design: LoopDesign {
            plant: format!(
                "K/(1 + a1 s + a2 s²): K = {:.3} rad/rad, a1 = {:.2} s, a2 = {:.2} s² at u0 = {:.2} m/s",
                p.k, p.a1, p.a2, p.u0
            ),
            model: Some(p.from.clone()),
            structure: Some(Structure::of(&par)),
            method: Some(method),
            omega,
            zeta: s.zeta,
            alpha,
            standard: pidd,
            parallel: Some(par),
            alpha_c: Some(alpha_c),
            setpoint_weight: b,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Pitch,
                amplitude: pitch_step(cx, p.k),
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            warnings,
            ..LoopDesign::blank(Loop::Pitch)
        },
        gains,
    })
}

/// The seed's pitch pole placement at ω, with α = α_c where T_d would be negative.
fn pitch_pole_placement(
    p: &plants::PitchPlant,
    s: &super::spec::LoopSpec,
    omega: f64,
    alpha_c: f64,
    warnings: &mut Vec<String>,
) -> Result<(f64, design::StandardPid), String> {
    match design::pole_placement_pid_second_order(p.k, p.a1, p.a2, omega, s.zeta, s.alpha) {
        Ok((r, _)) => Ok((s.alpha, r)),
        Err(e) if alpha_c > 0.0 && e.to_string().contains("T_d") => {
            warnings.push(format!(
                "pitch: α = {:.2} would make T_d < 0 at ω = {omega:.3} rad/s: α = α_c = {alpha_c:.2} (T_d = 0, the PI case of Andersson (2019) eq. 2.52)",
                s.alpha
            ));
            let (r, _) =
                design::pole_placement_pid_second_order(p.k, p.a1, p.a2, omega, s.zeta, alpha_c)
                    .map_err(|e| e.to_string())?;
            Ok((alpha_c, r))
        }
        Err(e) => Err(e.to_string()),
    }
}

/// Depth outer PI (docs/method.md §5.4) over the designed pitch loop at ω_z: on the linear pitch
/// plant, or, where the pitch loop is the linearising law's, on the pitch model linearised at rest.
pub(super) fn design_depth(cx: &Ctx, base: &GainSet, omega: f64) -> Result<Candidate, String> {
    let by_law = match (&cx.plants.pitch, cx.pitch_law) {
        (Err(_), Ok(l)) if base.pitch.law == Law::FeedbackLinearised => Some(Ok(l.linearised())),
        _ => None,
    };
    let pitch = by_law.as_ref().unwrap_or(&cx.plants.pitch);
    let (p, fin) = need(pitch, &cx.plants.elevator, Loop::Depth)?;
    let s = &cx.spec.depth;
    let par = design::depth_outer_pi(p.u0, omega, s.zeta).map_err(|e| e.to_string())?;
    let b = design::setpoint_weight_pi(par.kp, par.ki, 0.0, omega);
    let mut gains = base.clone();
    let lim = s.theta_ref_limit_deg.to_radians();
    gains.depth = to_gains(&par, -lim, lim, b);
    let m = depth_margins(p, fin, &base.pitch, &gains.depth);
    Ok(Candidate {
        design: LoopDesign {
            plant: format!("ż ≈ −u0·θ over the pitch loop, u0 = {:.2} m/s", p.u0),
            model: Some(p.from.clone()),
            structure: Some(Structure::PI),
            method: Some(Method::PolePlacement),
            omega,
            zeta: s.zeta,
            alpha: f64::NAN,
            standard: None,
            parallel: Some(par),
            alpha_c: None,
            setpoint_weight: b,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Depth,
                amplitude: cx.spec.steps.depth_m,
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            ..LoopDesign::blank(Loop::Depth)
        },
        gains,
    })
}

/// Heading at ω by `method`: the PID of pole placement (docs/method.md §5.3; not realisable where
/// K_d would be negative); or the IMC PD (λ = 1/ω, the zero on the plant pole, K_d ≥ 0),
/// with SIMC's integral when the spec's `integral` asks for it; or by feedback linearisation of
/// the yaw model (docs/method.md §5.9).
pub(super) fn design_heading(
    cx: &Ctx,
    base: &GainSet,
    omega: f64,
    method: Method,
) -> Result<Candidate, String> {
    if method == Method::FeedbackLinearisation {
        // Designed on the yaw model, not on the linear one.
        return super::linearised::design_heading_linearised(cx, base, omega);
    }
    let (p, fin) = need(&cx.plants.heading, &cx.plants.rudder, Loop::Heading)?;
    limits_ok(cx.plants, Loop::Heading, false)?;
    let s = &cx.spec.heading;
    let alpha_c = design::heading_alpha_c(p.t_s, omega, s.zeta);
    let warnings = vec![];
    let (alpha, par, b) = match method {
        Method::PolePlacement => {
            let (alpha, par) = heading_pole_placement(p, s, omega, alpha_c)?;
            (
                alpha,
                par,
                design::setpoint_weight_pid(par.kp, par.ki, alpha, omega),
            )
        }
        Method::Imc => {
            let lambda = 1.0 / omega;
            let par = design::imc_pd_integrator(p.k, p.t_s, lambda, s.integral)
                .map_err(|e| e.to_string())?;
            // With the integral the reference zero goes on one of the double pole −1/(2λ).
            let b = if s.integral {
                2.0 * lambda * par.ki / par.kp
            } else {
                1.0
            };
            (f64::NAN, par, b)
        }
        Method::FeedbackLinearisation => {
            return super::linearised::design_heading_linearised(cx, base, omega)
        }
    };
    let mut gains = base.clone();
    let lim = cx.plants.limits.fin_limit_rad;
    gains.heading = to_gains(&par, -lim, lim, b);
    let m = heading_margins(p, fin, &gains.heading);
    Ok(Candidate {
        design: LoopDesign {
            plant: format!(
                "K/(s(1 + sT)): K = {:.3} (rad/s)/rad, T = {:.2} s at u0 = {:.2} m/s",
                p.k, p.t_s, p.u0
            ),
            model: Some(p.from.clone()),
            structure: Some(Structure::of(&par)),
            method: Some(method),
            omega,
            zeta: s.zeta,
            alpha,
            standard: None,
            parallel: Some(par),
            alpha_c: Some(alpha_c),
            setpoint_weight: b,
            margins: Some(m),
            step: Some(StepTest {
                lp: Loop::Heading,
                amplitude: cx.spec.steps.heading_deg.to_radians(),
                u0: p.u0,
                horizon_s: horizon(omega),
            }),
            warnings,
            ..LoopDesign::blank(Loop::Heading)
        },
        gains,
    })
}

/// The seed's heading pole placement at ω with the spec's α. Where K_d would be negative the
/// method is not realisable at ω: taking α = α_c instead (K_d = 0, a PI) would hold only in a
/// sliver of ω just above 1/((α_c + 2ζ)T), which moves with the identified T from one log of a
/// vehicle to the next (a small vehicle got a PI at 0.63 rad/s on one seed and none on another);
/// the IMC PD, whose derivative is never negative, designs the heading there instead.
fn heading_pole_placement(
    p: &plants::HeadingPlant,
    s: &super::spec::LoopSpec,
    omega: f64,
    alpha_c: f64,
) -> Result<(f64, ParallelPid), String> {
    design::pole_placement_pid_integrator(p.k, p.t_s, omega, s.zeta, s.alpha)
        .map(|r| (s.alpha, r))
        .map_err(|e| {
            if alpha_c > 0.0 {
                format!("{e} (α = α_c = {alpha_c:.2} would drop the derivative: IMC keeps it)")
            } else {
                e.to_string()
            }
        })
}

/// The speed loop's margins with the PI `g` on K/(1 + sT) and the propeller.
fn speed_margins(p: &plants::SpeedPlant, prop: &ActuatorModel, g: &PidGains) -> Margins {
    // The propeller lag counts once: inside the plant when it was fitted from the command.
    let with_prop = !p.includes_propeller;
    margins(|s| {
        let plant = p.tf(s);
        let a = if with_prop {
            prop.tf(s)
        } else {
            C::new(1.0, 0.0)
        };
        pid(s, g.kp, g.ki, 0.0, 0.0) * plant * a
    })
}

/// The pitch loop's margins with the PID `g` on K/(1 + a1 s + a2 s²) and the elevator.
pub(super) fn pitch_margins(p: &plants::PitchPlant, fin: &ActuatorModel, g: &PidGains) -> Margins {
    margins(|s| {
        pid(s, g.kp, g.ki, g.kd, 0.0)
            * (C::new(p.k, 0.0) / (s * s * p.a2 + s * p.a1 + 1.0))
            * fin.tf(s)
    })
}

/// The depth loop's margins: the PI `dg` through the inner closed loop θ/θ_ref of the pitch
/// PID `pg` (derivative on measurement, the inner reference path weighted by its setpoint
/// weight) and ż ≈ −u0·θ.
fn depth_margins(
    p: &plants::PitchPlant,
    fin: &ActuatorModel,
    pg: &PidGains,
    dg: &PidGains,
) -> Margins {
    margins(|s| {
        let g = C::new(p.k, 0.0) / (s * s * p.a2 + s * p.a1 + 1.0) * fin.tf(s);
        let inner = pid(s, pg.setpoint_weight * pg.kp, pg.ki, 0.0, 0.0) * g
            / (pid(s, pg.kp, pg.ki, pg.kd, 0.0) * g + 1.0);
        pid(s, dg.kp, dg.ki, 0.0, 0.0) * inner * (C::new(p.u0, 0.0) / s)
    })
}

/// The heading loop's margins with the PID `g` on K/(s(1 + sT)) and the rudder.
fn heading_margins(p: &plants::HeadingPlant, fin: &ActuatorModel, g: &PidGains) -> Margins {
    margins(|s| pid(s, g.kp, g.ki, g.kd, 0.0) * p.tf(s) * fin.tf(s))
}

/// One loop designed at a given ω on `plants` over `base`, by the same laws as
/// [`tune`](super::tune) but without the ω search or the step checks: the adapter's redesign
/// (docs/method.md §6). Pole placement where it is realisable at ω, else IMC (λ = 1/ω), unless the
/// spec fixes the loop's method. Returns the gain set with that loop's gains replaced, or why
/// the design failed.
pub fn design_at(
    plants: &Plants,
    spec: &Spec,
    base: &GainSet,
    lp: Loop,
    omega: f64,
) -> Result<GainSet, String> {
    let mut first = None;
    for m in spec.methods(lp) {
        match design_at_with(plants, spec, base, lp, omega, m) {
            Ok(g) => return Ok(g),
            Err(e) => {
                first.get_or_insert(e);
            }
        }
    }
    Err(first.unwrap_or_else(|| format!("{lp}: no design method")))
}

/// [`design_at`] by the one method `method` (depth is always pole placement).
pub fn design_at_with(
    plants: &Plants,
    spec: &Spec,
    base: &GainSet,
    lp: Loop,
    omega: f64,
    method: Method,
) -> Result<GainSet, String> {
    let yaw_law = Err("the yaw model is not used in a redesign".to_string());
    let surge_law = Err("the surge model is not used in a redesign".to_string());
    let pitch_law = Err("the pitch model is not used in a redesign".to_string());
    let cx = Ctx {
        spec,
        plants,
        yaw_law: &yaw_law,
        pitch_law: &pitch_law,
        surge_law: &surge_law,
    };
    let c = match lp {
        Loop::Speed => design_speed(&cx, base, omega, method),
        Loop::Pitch => design_pitch(&cx, base, omega, method),
        Loop::Depth => design_depth(&cx, base, omega),
        Loop::Heading => design_heading(&cx, base, omega, method),
    }?;
    Ok(c.gains)
}

/// The margins of `gains`' loop `lp` on `plants` (the depth loop over `gains`' pitch loop),
/// or why there are none (no plant or actuator model).
pub fn loop_margins(plants: &Plants, lp: Loop, gains: &GainSet) -> Result<Margins, String> {
    match lp {
        Loop::Speed => need(&plants.speed, &plants.propeller, lp)
            .map(|(p, a)| speed_margins(p, a, &gains.speed)),
        Loop::Pitch => need(&plants.pitch, &plants.elevator, lp)
            .map(|(p, a)| pitch_margins(p, a, &gains.pitch)),
        Loop::Depth => need(&plants.pitch, &plants.elevator, lp)
            .map(|(p, a)| depth_margins(p, a, &gains.pitch, &gains.depth)),
        Loop::Heading => need(&plants.heading, &plants.rudder, lp)
            .map(|(p, a)| heading_margins(p, a, &gains.heading)),
    }
}
