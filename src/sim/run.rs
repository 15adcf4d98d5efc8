//! The run loop: the truth model integrated by fixed-step RK4, the vehicle's controllers at the
//! command rate, the maneuver plan with its excitation and guards, and the sensors; everything
//! that a log records is handed to a [`Sink`] as it happens.

use std::iter::Peekable;
use std::sync::atomic::{AtomicBool, Ordering};

use super::plan::{Guards, Maneuver, Plan};
use super::signal::SignalGenerator;
use super::tuner::{Decision, OnlineTuner, Sample};
use super::SimError;
use crate::base::{propellers, ManeuverKind};
use crate::control::{Autopilot, Feedback, GainSet, References};
use crate::vehicle::dynamics::{ix, FinDelay};
use crate::vehicle::sensors::{
    AbsentTopics, ActuatorFeedback, NavMeasurement, NoiseConfig, Sensors,
};
use crate::vehicle::{Command, State, Vehicle};

const DEG: f64 = std::f64::consts::PI / 180.0;

/// Maneuver annotation events (the /lolo_id/maneuver topic).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ManeuverEventKind {
    Start = 0,
    End = 1,
    Guard = 2,
}

#[derive(Debug, Clone, PartialEq)]
pub struct ManeuverEvent {
    pub event: ManeuverEventKind,
    pub kind: ManeuverKind,
    pub index: u32,
    pub name: String,
    /// The maneuver's settings (JSON).
    pub settings: String,
    pub detail: String,
}

/// What the simulation hands to its sink; `t_ns` is the log time in nanoseconds.
#[derive(Debug, Clone, Copy)]
pub enum Event<'a> {
    Command(&'a Command),
    Feedback(&'a ActuatorFeedback),
    /// Odometry.
    Navigation(&'a NavMeasurement),
    /// The separate depth, roll, pitch and yaw topics.
    AttitudeDepth(&'a NavMeasurement),
    Truth(&'a State),
    Maneuver(&'a ManeuverEvent),
    /// A decision of the adaptive controller (the /lolo_id/adaptive topic).
    Adaptive(&'a Decision),
}

pub trait Sink {
    fn record(&mut self, t_ns: u64, event: Event<'_>) -> Result<(), SimError>;
}

/// Everything a run needs.
#[derive(Debug, Clone)]
pub struct SimConfig {
    pub vehicle: Vehicle,
    pub plan: Plan,
    pub gains: GainSet,
    pub noise: NoiseConfig,
    pub seed: u64,
    /// Log time of the first sample, ns since the Unix epoch.
    pub start_time_ns: u64,
    /// Rate of the /lolo/sim/truth/* topics, Hz.
    pub truth_rate_hz: f64,
    /// The online tuner (`record --adaptive`): it retunes the autopilot as it flies.
    pub adaptive: Option<Box<dyn OnlineTuner>>,
    /// Mid-mission changes of the vehicle, in time order.
    pub changes: Vec<VehicleChange>,
}

/// At `at_s` into the run the vehicle becomes `vehicle` (a payload released, fin lift lost).
#[derive(Debug, Clone)]
pub struct VehicleChange {
    pub at_s: f64,
    pub vehicle: Vehicle,
    pub what: String,
}

/// 2026-01-01T00:00:00Z: simulated logs start here, so that a given seed gives the same file.
pub const DEFAULT_START_NS: u64 = 1_767_225_600_000_000_000;

#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunSummary {
    pub simulated_s: f64,
    pub steps: u64,
    pub maneuvers_completed: usize,
    pub guard_trips: usize,
    pub interrupted: bool,
    /// The gains the adaptive controller flew at the end (None: not adaptive).
    pub final_gains: Option<GainSet>,
    /// Every decision the adaptive controller made.
    pub decisions: Vec<Decision>,
}

fn every(rate_hz: f64, sim_rate_hz: f64, what: &str) -> Result<u64, SimError> {
    let n = sim_rate_hz / rate_hz;
    if (n - n.round()).abs() > 1e-9 || n.round() < 1.0 {
        return Err(SimError::Rates(format!(
            "{what} at {rate_hz} Hz does not divide the integration rate {sim_rate_hz} Hz"
        )));
    }
    Ok(n.round() as u64)
}

/// Runs the plan to its end or until `stop` is set; `progress` is called about once a simulated
/// second with the simulated time.
pub fn run(
    cfg: &SimConfig,
    sink: &mut impl Sink,
    stop: &AtomicBool,
    mut progress: impl FnMut(f64),
) -> Result<RunSummary, SimError> {
    let mut flight = Flight::new(cfg)?;
    for (index, m) in cfg.plan.maneuvers.iter().enumerate() {
        let mut leg = flight.begin(index as u32, m);
        if flight.fly(&mut leg, sink, stop, &mut progress)? == Flown::Interrupted {
            break;
        }
    }
    Ok(flight.finish())
}

/// How many integration steps apart each thing happens.
struct Every {
    control: u64,
    navigation: u64,
    attitude_depth: u64,
    feedback: u64,
    truth: u64,
    progress: u64,
}

impl Every {
    /// The rates of the plan and the sensors as multiples of the integration step; a rate that
    /// does not divide the integration rate is refused.
    fn new(cfg: &SimConfig) -> Result<Every, SimError> {
        let sim_rate = cfg.vehicle.params.integration.rate_hz;
        Ok(Every {
            control: every(cfg.plan.control_rate_hz, sim_rate, "the control rate")?,
            navigation: every(cfg.noise.odom_rate_hz, sim_rate, "odometry")?,
            attitude_depth: every(
                cfg.noise.attitude_depth_rate_hz,
                sim_rate,
                "depth and attitude",
            )?,
            feedback: every(
                cfg.noise.actuator_feedback_rate_hz,
                sim_rate,
                "actuator feedback",
            )?,
            truth: every(cfg.truth_rate_hz, sim_rate, "the truth topics")?,
            progress: sim_rate.round().max(1.0) as u64,
        })
    }
}

/// Whether a maneuver (or a control step) ran to its end or the run was interrupted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Flown {
    Completed,
    Interrupted,
}

/// A run between two integration steps: the vehicle, its sensors and controllers, the online
/// tuner, and what the summary counts so far.
struct Flight<'c> {
    cfg: &'c SimConfig,
    every: Every,
    /// The integration step, s (the first vehicle's; a change keeps it).
    h: f64,
    /// The control period, s.
    dt_ctrl: f64,
    /// The vehicle flown now (a mid-mission change replaces it).
    vehicle: &'c Vehicle,
    changes: Peekable<std::slice::Iter<'c, VehicleChange>>,
    tuner: Option<Box<dyn OnlineTuner>>,
    sensors: Sensors,
    x: State,
    step: u64,
    nav: NavMeasurement,
    /// The actuator drivers' last report (the tuner's measured inputs).
    actuators: Option<ActuatorFeedback>,
    feedback_absent: bool,
    cmd: Command,
    /// The fins' dead time: what the servos act on lags the commands written to the log.
    fin_delay: FinDelay,
    summary: RunSummary,
    held_rpm: f64,
    /// The controllers run through the whole plan (no bump at a maneuver change): only their
    /// references change.
    autopilot: Autopilot,
}

/// One maneuver as it is flown: its annotation, references, excitation and guard.
struct Leg<'m> {
    m: &'m Maneuver,
    index: u32,
    name: String,
    /// The maneuver's settings (JSON).
    settings: String,
    depth_ref: f64,
    heading_ref: f64,
    signal: Option<SignalGenerator>,
    guard: GuardState,
    settle_steps: u64,
    total_steps: u64,
}

impl Leg<'_> {
    /// The maneuver's annotation of kind `event`.
    fn event(&self, event: ManeuverEventKind, detail: String) -> ManeuverEvent {
        ManeuverEvent {
            event,
            kind: self.m.kind,
            index: self.index,
            name: self.name.clone(),
            settings: self.settings.clone(),
            detail,
        }
    }
}

impl<'c> Flight<'c> {
    /// The vehicle at the plan's initial state, cruising, its controllers on the configured
    /// gains.
    fn new(cfg: &'c SimConfig) -> Result<Flight<'c>, SimError> {
        let v = &cfg.vehicle;
        let plan = &cfg.plan;
        let every = Every::new(cfg)?;
        let h = v.h;
        let mut sensors = Sensors::new(cfg.noise.clone(), cfg.seed);
        let mut x = v.cruise_state(plan.initial.speed_m_s, plan.initial.rpm);
        x[ix::Z] = plan.initial.depth_m;
        x[ix::PSI] = plan.initial.heading_deg * DEG;
        let nav = sensors.navigation(&x);
        let cmd = Command {
            n1_rpm: plan.initial.rpm,
            n2_rpm: plan.initial.rpm,
            ..Command::default()
        };
        let dt_ctrl = every.control as f64 * h;
        let mut tuner = cfg.adaptive.clone();
        if let Some(t) = tuner.as_mut() {
            t.start(dt_ctrl);
        }
        Ok(Flight {
            cfg,
            dt_ctrl,
            every,
            h,
            vehicle: v,
            changes: cfg.changes.iter().peekable(),
            tuner,
            sensors,
            x,
            step: 0,
            nav,
            actuators: None,
            feedback_absent: cfg.noise.absent.contains(&AbsentTopics::ActuatorFeedback),
            fin_delay: v.fin_delay(&cmd),
            cmd,
            summary: RunSummary::default(),
            held_rpm: plan.initial.rpm,
            autopilot: Autopilot::new(&cfg.gains),
        })
    }

    /// The log time of integration step `step`, ns.
    fn t_ns(&self, step: u64) -> u64 {
        self.cfg.start_time_ns + (step as f64 * self.h * 1e9).round() as u64
    }

    /// Maneuver `index` set up from where the vehicle is: its held RPM, the depth and heading
    /// it holds (the current ones unless it names them), and its excitation signal.
    fn begin<'m>(&mut self, index: u32, m: &'m Maneuver) -> Leg<'m> {
        if let Some(r) = m.rpm {
            self.held_rpm = r;
        }
        let seed = self.cfg.seed.wrapping_mul(1000).wrapping_add(index as u64);
        let settle_steps = (m.settle_s / self.h).round() as u64;
        Leg {
            m,
            index,
            name: if m.name.is_empty() {
                format!("{} {}", m.kind.as_str(), index)
            } else {
                m.name.clone()
            },
            settings: serde_json::to_string(m).unwrap_or_default(),
            depth_ref: m.depth_m.unwrap_or(self.x[ix::Z]),
            heading_ref: m.heading_deg.map(|d| d * DEG).unwrap_or(self.x[ix::PSI]),
            signal: m.excitation.clone().map(|e| SignalGenerator::new(e, seed)),
            guard: GuardState::default(),
            settle_steps,
            total_steps: settle_steps + (m.duration_s / self.h).round() as u64,
        }
    }

    /// Flies one maneuver: its settling, then its excitation, step by step; the end annotated
    /// unless the run was interrupted.
    fn fly(
        &mut self,
        leg: &mut Leg<'_>,
        sink: &mut impl Sink,
        stop: &AtomicBool,
        progress: &mut impl FnMut(f64),
    ) -> Result<Flown, SimError> {
        for k in 0..leg.total_steps {
            if self.tick(leg, k, sink, stop)? == Flown::Interrupted {
                return Ok(Flown::Interrupted);
            }
            self.integrate(leg, progress)?;
        }
        let ev = leg.event(ManeuverEventKind::End, String::new());
        sink.record(self.t_ns(self.step), Event::Maneuver(&ev))?;
        self.summary.maneuvers_completed += 1;
        Ok(Flown::Completed)
    }

    /// Step `k` of the maneuver before integration: a vehicle change due, the maneuver's start,
    /// the sensors due, and at the control rate the controllers.
    fn tick(
        &mut self,
        leg: &mut Leg<'_>,
        k: u64,
        sink: &mut impl Sink,
        stop: &AtomicBool,
    ) -> Result<Flown, SimError> {
        let t = self.t_ns(self.step);
        let t_s = self.step as f64 * self.h;
        if let Some(c) = self.changes.next_if(|c| t_s + 1e-9 >= c.at_s) {
            self.vehicle = &c.vehicle;
            let ev = leg.event(
                ManeuverEventKind::Guard,
                format!("vehicle change: {}", c.what),
            );
            sink.record(t, Event::Maneuver(&ev))?;
        }
        if k == leg.settle_steps {
            sink.record(
                t,
                Event::Maneuver(&leg.event(ManeuverEventKind::Start, String::new())),
            )?;
        }
        self.publish_sensors(t, sink)?;
        if self.step % self.every.control == 0 {
            return self.control(leg, k, t, t_s, sink, stop);
        }
        Ok(Flown::Completed)
    }

    /// The sensors due at this step, measured and recorded (the navigation kept for the
    /// controllers, the actuator feedback for the tuner unless the vehicle publishes none).
    fn publish_sensors(&mut self, t: u64, sink: &mut impl Sink) -> Result<(), SimError> {
        let step = self.step;
        if step % self.every.navigation == 0 {
            self.nav = self.sensors.navigation(&self.x);
            sink.record(t, Event::Navigation(&self.nav))?;
        }
        if step % self.every.attitude_depth == 0 {
            let m = self.sensors.navigation(&self.x);
            sink.record(t, Event::AttitudeDepth(&m))?;
        }
        if step % self.every.truth == 0 {
            sink.record(t, Event::Truth(&self.x))?;
        }
        if step % self.every.feedback == 0 {
            let fb = self.sensors.actuators(&self.x);
            if !self.feedback_absent {
                sink.record(t, Event::Feedback(&fb))?;
                self.actuators = Some(fb);
            }
        }
        Ok(())
    }

    /// One control step: stop if asked; the excitation's next value, the guards, the command
    /// (recorded), then the online tuner.
    fn control(
        &mut self,
        leg: &mut Leg<'_>,
        k: u64,
        t: u64,
        t_s: f64,
        sink: &mut impl Sink,
        stop: &AtomicBool,
    ) -> Result<Flown, SimError> {
        if stop.load(Ordering::Relaxed) {
            self.summary.interrupted = true;
            if k >= leg.settle_steps {
                let ev = leg.event(ManeuverEventKind::End, "interrupted".into());
                sink.record(t, Event::Maneuver(&ev))?;
            }
            return Ok(Flown::Interrupted);
        }
        let fb = feedback(&self.nav);
        let exciting = k >= leg.settle_steps;
        let t_exc = (k.saturating_sub(leg.settle_steps)) as f64 * self.h;
        let raw = match (&mut leg.signal, exciting) {
            (Some(g), true) => Some(g.sample(t_exc)),
            _ => None,
        };
        // Guards (docs/method.md §2): trip, act, log; clear with hysteresis.
        let cfg = self.cfg;
        let gd = &cfg.plan.guards;
        match leg.guard.update(gd, &self.nav, exciting, leg.m.kind) {
            Some(GuardChange::Tripped(detail)) => {
                sink.record(
                    t,
                    Event::Maneuver(&leg.event(ManeuverEventKind::Guard, detail)),
                )?;
                self.summary.guard_trips += 1;
            }
            Some(GuardChange::Cleared(detail)) => {
                sink.record(
                    t,
                    Event::Maneuver(&leg.event(ManeuverEventKind::Guard, detail)),
                )?;
            }
            None => {}
        }
        let guarded = leg.guard.active.is_some();
        let mut c = self.autopilot_command(leg, &fb, t_s);
        excite(&mut c, leg.m.kind, raw, guarded, &fb, gd, self.held_rpm);
        self.cmd = on_the_wire(c);
        sink.record(t, Event::Command(&self.cmd))?;
        self.tune_online(t, t_s, &fb, sink)?;
        Ok(Flown::Completed)
    }

    /// The autopilot's command on the maneuver's references with the dither on them. The
    /// propellers are held open loop (the maneuvers fly RPM, not speed); the heading
    /// allocation may add its Δn around them.
    fn autopilot_command(&mut self, leg: &Leg<'_>, fb: &Feedback, t_s: f64) -> Command {
        let dither = self.cfg.plan.dither.as_ref().filter(|d| d.enabled);
        let d = dither.map(|d| d.at(t_s)).unwrap_or_default();
        let refs = References {
            u: fb.u,
            z: leg.depth_ref + d.depth_m,
            psi: leg.heading_ref + d.heading_rad,
            theta: None,
            theta_offset: d.pitch_rad,
        };
        self.autopilot
            .update(&refs, fb, Some(self.held_rpm + d.rpm), self.dt_ctrl)
            .command
    }

    /// The online tuner's step on this control step's sample: its decisions recorded and
    /// kept, its new gains (if any) flown from the next step on.
    fn tune_online(
        &mut self,
        t: u64,
        t_s: f64,
        fb: &Feedback,
        sink: &mut impl Sink,
    ) -> Result<(), SimError> {
        let Some(tuner) = self.tuner.as_mut() else {
            return Ok(());
        };
        let two = self.vehicle.params.propeller.count >= 2;
        let sample = tuner_sample(fb, &self.cmd, self.actuators.as_ref(), two);
        let out = tuner.step(t_s + self.dt_ctrl, &sample);
        for dec in &out.decisions {
            sink.record(t, Event::Adaptive(dec))?;
        }
        self.summary.decisions.extend(out.decisions);
        if let Some(g) = out.retuned {
            self.autopilot.retune(&g);
        }
        Ok(())
    }

    /// One integration step of the truth model on the (fin-delayed) command; a state that is
    /// no longer finite ends the run.
    fn integrate(&mut self, leg: &Leg<'_>, progress: &mut impl FnMut(f64)) -> Result<(), SimError> {
        self.vehicle
            .step(&mut self.x, &self.fin_delay.apply(&self.cmd));
        self.step += 1;
        if !Vehicle::is_finite(&self.x) {
            return Err(SimError::Diverged {
                t_s: self.step as f64 * self.h,
                maneuver: leg.name.clone(),
            });
        }
        if self.step % self.every.progress == 0 {
            progress(self.step as f64 * self.h);
        }
        Ok(())
    }

    /// The summary, with the gains the tuner flew at the end.
    fn finish(self) -> RunSummary {
        let h = self.h;
        let step = self.step;
        RunSummary {
            final_gains: self.tuner.map(|a| a.gains().clone()),
            steps: step,
            simulated_s: step as f64 * h,
            ..self.summary
        }
    }
}

/// The controllers' feedback: the navigation's measurements.
fn feedback(nav: &NavMeasurement) -> Feedback {
    Feedback {
        u: nav.velocity_body_m_s[0],
        v: nav.velocity_body_m_s[1],
        z: nav.depth_m,
        theta: nav.attitude_rad[1],
        p: nav.rate_body_rad_s[0],
        q: nav.rate_body_rad_s[1],
        psi: nav.attitude_rad[2],
        r: nav.rate_body_rad_s[2],
    }
}

/// The excitation put on the command by maneuver kind (docs/method.md §2's table): `raw` is the
/// signal's value (RPM, deg), None while settling; a guard that holds pauses it, or for pitch
/// mirrors it.
fn excite(
    c: &mut Command,
    kind: ManeuverKind,
    raw: Option<f64>,
    guarded: bool,
    fb: &Feedback,
    gd: &Guards,
    held_rpm: f64,
) {
    match (kind, raw) {
        (ManeuverKind::Speed, Some(rpm)) if !guarded => {
            c.n1_rpm = rpm;
            c.n2_rpm = rpm;
        }
        (ManeuverKind::Pitch, Some(deg)) => {
            let de = deg * DEG;
            c.elevator_rad = if guarded {
                mirrored(de, fb.theta, fb.z, gd)
            } else {
                de
            };
        }
        (ManeuverKind::Pitch, None) => {
            // Settling before the pitch maneuver: hold depth.
        }
        (ManeuverKind::Yaw, Some(deg)) => {
            c.rudder_rad = if guarded { 0.0 } else { deg * DEG };
        }
        (ManeuverKind::Differential, exc) => {
            let dn = if guarded { 0.0 } else { exc.unwrap_or(0.0) };
            c.n1_rpm = held_rpm + dn;
            c.n2_rpm = held_rpm - dn;
            c.rudder_rad = 0.0;
        }
        _ => {}
    }
}

/// The elevator excitation `de` (rad) mirrored: the sign that brings the vehicle back inside
/// the guards (nose down when pitched up beyond 80 % of the limit, or above mid-depth).
fn mirrored(de: f64, theta: f64, z: f64, gd: &Guards) -> f64 {
    let nose_down = if theta.abs() > gd.pitch_limit_deg * DEG * 0.8 {
        theta > 0.0
    } else {
        z < 0.5 * (gd.depth_min_m + gd.depth_max_m)
    };
    if nose_down {
        de.abs()
    } else {
        -de.abs()
    }
}

/// What goes on the wire is what the vehicle gets: int32 RPM, float32 angles.
fn on_the_wire(mut c: Command) -> Command {
    c.n1_rpm = c.n1_rpm.round();
    c.n2_rpm = c.n2_rpm.round();
    c.rudder_rad = c.rudder_rad as f32 as f64;
    c.elevator_rad = c.elevator_rad as f32 as f64;
    c
}

/// The tuner's sample: the navigation's speed, pitch and yaw rate, the commanded propeller
/// speed, and the drivers' last report (NaN without one). The propeller speeds are the ones
/// the offline models take (`base::propellers::mean`): a vehicle without thruster 2 (`two`
/// false; its log has no thruster-2 topics) has its one propeller's.
fn tuner_sample(
    fb: &Feedback,
    cmd: &Command,
    actuators: Option<&ActuatorFeedback>,
    two: bool,
) -> Sample {
    let act = |f: fn(&ActuatorFeedback) -> f64| actuators.map_or(f64::NAN, f);
    let n2 = |n: f64| two.then_some(n);
    Sample {
        u: fb.u,
        theta: fb.theta,
        r: fb.r,
        rpm_cmd: propellers::mean(cmd.n1_rpm, n2(cmd.n2_rpm)),
        rpm: actuators.map_or(f64::NAN, |a| {
            propellers::mean(f64::from(a.n1_rpm), n2(f64::from(a.n2_rpm)))
        }),
        elevator: act(|a| a.elevator_rad),
        rudder: act(|a| a.rudder_rad),
    }
}

/// The guard state of a maneuver: which guard holds.
#[derive(Debug, Clone, Default)]
struct GuardState {
    active: Option<String>,
}

/// A guard's change, with its annotation.
#[derive(Debug, Clone, PartialEq)]
enum GuardChange {
    Tripped(String),
    Cleared(String),
}

impl GuardState {
    /// Trips on a limit crossed while the maneuver excites (none holding yet); clears once
    /// the vehicle is well inside every limit again (hysteresis).
    fn update(
        &mut self,
        gd: &Guards,
        nav: &NavMeasurement,
        exciting: bool,
        kind: ManeuverKind,
    ) -> Option<GuardChange> {
        let (phi, theta, z) = (nav.attitude_rad[0], nav.attitude_rad[1], nav.depth_m);
        if self.active.is_none() && exciting {
            let why = tripped(gd, phi, theta, z)?;
            let action = if kind == ManeuverKind::Pitch {
                "elevator excitation mirrored"
            } else {
                "excitation paused"
            };
            let detail = format!("guard tripped: {why}; {action}");
            self.active = Some(why);
            Some(GuardChange::Tripped(detail))
        } else if self.active.is_some() && inside(gd, phi, theta, z) {
            Some(GuardChange::Cleared(format!(
                "guard cleared ({})",
                self.active.take().unwrap_or_default()
            )))
        } else {
            None
        }
    }
}

/// The first limit crossed (depth, pitch, roll), said for a person.
fn tripped(gd: &Guards, phi: f64, theta: f64, z: f64) -> Option<String> {
    if z > gd.depth_max_m {
        Some(format!(
            "depth {z:.2} m below the {:.1} m limit",
            gd.depth_max_m
        ))
    } else if z < gd.depth_min_m {
        Some(format!(
            "depth {z:.2} m above the {:.1} m limit",
            gd.depth_min_m
        ))
    } else if theta.abs() > gd.pitch_limit_deg * DEG {
        Some(format!(
            "pitch {:.1}° beyond ±{:.0}°",
            theta / DEG,
            gd.pitch_limit_deg
        ))
    } else if phi.abs() > gd.roll_limit_deg * DEG {
        Some(format!(
            "roll {:.1}° beyond ±{:.0}°",
            phi / DEG,
            gd.roll_limit_deg
        ))
    } else {
        None
    }
}

/// Well inside the limits: 1 m from the depth limits, within 80 % of the pitch limit and 70 %
/// of the roll limit (the hysteresis a guard clears with).
fn inside(gd: &Guards, phi: f64, theta: f64, z: f64) -> bool {
    z < gd.depth_max_m - 1.0
        && z > gd.depth_min_m + 1.0
        && theta.abs() < 0.8 * gd.pitch_limit_deg * DEG
        && phi.abs() < 0.7 * gd.roll_limit_deg * DEG
}
