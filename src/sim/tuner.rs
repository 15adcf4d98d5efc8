//! The online tuner the run loop drives: the trait an online tuner (`adaptive::Adapter`)
//! implements, the sample the run loop hands it at every control step, and the decisions it
//! publishes (the /lolo_id/adaptive topic). The simulator knows only this interface; `record`
//! wires an implementation in.

use serde::Serialize;

use crate::base::Loop;
use crate::control::{GainSet, PidGains};

/// Samples one control step hands the tuner (NaN: not measured).
#[derive(Debug, Clone, Copy)]
pub struct Sample {
    pub u: f64,
    pub theta: f64,
    pub r: f64,
    /// The propellers' commanded speed as the models take it (`base::propellers::mean`: a
    /// single propeller's own), RPM.
    pub rpm_cmd: f64,
    /// The propellers' measured speed (driver feedback) as the models take it, RPM.
    pub rpm: f64,
    /// The measured fin angles (driver feedback), rad.
    pub elevator: f64,
    pub rudder: f64,
}

/// What the tuner did at one redesign of one loop.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Applied,
    Refused,
    Reverted,
}

impl Outcome {
    pub fn as_str(&self) -> &'static str {
        match self {
            Outcome::Applied => "applied",
            Outcome::Refused => "refused",
            Outcome::Reverted => "reverted",
        }
    }
}

/// One decision, as published on `/lolo_id/adaptive`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Decision {
    /// Time since the start of the run, s.
    pub t_s: f64,
    /// The loop redesigned (written as its lowercase name).
    pub loop_name: Loop,
    pub outcome: Outcome,
    pub reason: String,
    /// The persistent-excitation measure: the largest relative standard error of the
    /// continuous parameters (K, T; pitch K, a1, a2) from the data and the prior.
    pub relative_std_err: f64,
    /// The probation's prediction-error variance over the one at the last update (NaN: none).
    pub prediction_error_ratio: f64,
    /// The continuous estimates at the operating point flown (projected into the bounds):
    /// speed and heading `K`, `T`; pitch `K`, `a1`, `a2`; then `u`, that operating speed (m/s),
    /// and the estimate moved to the design point u0 (`K_u0`, `T_u0`, …; the redesign is on it, with
    /// the parameters the test for a change kept at the offline plant's, as `reason` says).
    pub parameter_names: Vec<String>,
    pub parameters: Vec<f64>,
    /// The loop's gains flown after the decision.
    pub gains: PidGains,
    pub gain_margin_db: f64,
    pub phase_margin_deg: f64,
}

/// What one control step of the tuner gives back.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TunerStep {
    /// The decisions made at this step (at the end of a period; none in between).
    pub decisions: Vec<Decision>,
    /// The new gain set to fly, when one was applied or restored.
    pub retuned: Option<GainSet>,
}

/// An online tuner: it watches the vehicle fly and retunes the autopilot as it goes. The run
/// loop calls [`OnlineTuner::step`] once per control step, after the command is written.
pub trait OnlineTuner: std::fmt::Debug + Send {
    /// Called once before the first step with the control period the run flies (s: the
    /// plan's control rate, 1–200 Hz, on the integration grid); the samples come at that period.
    fn start(&mut self, control_period_s: f64);
    /// One control step's sample at `t_s` (s since the start of the run).
    fn step(&mut self, t_s: f64, sample: &Sample) -> TunerStep;
    /// The gains flown.
    fn gains(&self) -> &GainSet;
    /// A copy in a box (a run flies its own copy of the configured tuner).
    fn box_clone(&self) -> Box<dyn OnlineTuner>;
}

impl Clone for Box<dyn OnlineTuner> {
    fn clone(&self) -> Self {
        self.box_clone()
    }
}
