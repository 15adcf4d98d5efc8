//! Indirect adaptive control (Andersson (2019) §3.4.1; docs/method.md §6): the autopilot flies a gain set while
//! recursive IV estimators follow the linear loop models (speed, pitch, heading: the ARX models
//! of docs/method.md §3.3, at 5 Hz, on the signals the offline plant was fitted on); every
//! `period_s` each loop's gains are redesigned from the current estimate by the same pole
//! placement at the same ω as the offline design, and applied only when every safeguard holds:
//! 1. persistent excitation: a covariance test on noise-free instruments, every continuous
//!    parameter the design uses known to `max_relative_std_err` (1σ, relative), and no missing
//!    signal;
//! 2. the estimate has a stable continuous counterpart, projected into ±`bound_fraction` of
//!    the offline plant's prediction at the operating speed flown (signs fixed), then moved to
//!    the design point u0 by the offline nonlinear model (docs/method.md §6.1), each parameter
//!    within `min_change_sigma` standard errors of the offline one taken as the offline one;
//! 3. each gain moves by at most `max_gain_change` (relative, < 1) per update, the setpoint
//!    weight alike;
//! 4. the rate-limited set keeps the spec's margins (gain and phase) on the estimated plant
//!    (and, for pitch, the depth loop over it), or, when the flown set is already below them,
//!    is not worse than it and not below the floor set when that excuse first fired;
//! 5. an applied set is on probation for one period: when the prediction error of the model it
//!    was designed on grows beyond `revert_ratio` × its value at the update, or the period gave
//!    no data to judge it on, the last good set is restored.
//!
//! The 5 Hz rows are block means of the control-rate samples: the run loop gives the control
//! period ([`OnlineTuner::start`]), the block length and the row period h follow from it; each
//! row's input is centred on the interval it acts over.
//!
//! Every decision is a [`Decision`], published on `/lolo_id/adaptive`. The [`Adapter`] is the
//! simulator's [`OnlineTuner`].
//!
//! The parts: `config` (the settings), `model` (the adapted loops, their offline plants, priors,
//! the map between the operating point and the design point, and bounds), `estimator` (one loop's online estimator and probation), `safeguards` (the
//! checks of a redesign), `summary` (the decisions for a person).

mod config;
mod estimator;
mod model;
mod safeguards;
mod summary;

use std::collections::BTreeMap;

pub use crate::base::ConfigError;
pub use config::{AdaptiveConfig, OnlineEstimator};
pub use summary::summary;

/// The messages the adapter publishes, defined with the simulator's interface.
pub use crate::sim::{Decision, Outcome};

use estimator::LoopAdapter;
use model::{Adapted, RowRate};
use safeguards::{Candidate, MarginFloor};

use crate::base::Loop;
use crate::control::GainSet;
use crate::sim::{OnlineTuner, Sample, TunerStep};
use crate::tune::TuneResult;

/// The adapter: one estimator per adapted loop and the gain set flown.
#[derive(Debug, Clone)]
pub struct Adapter {
    cfg: AdaptiveConfig,
    /// The offline design: its spec, plants and each loop's ω.
    tuned: TuneResult,
    /// Each loop's equation-noise variance at 5 Hz (see [`Adapter::new`]).
    noise: BTreeMap<Loop, f64>,
    loops: Vec<LoopAdapter>,
    /// The gains flown.
    current: GainSet,
    next_s: f64,
    /// Why the adapter cannot run at all (then it flies the fixed gains and says so).
    disabled: Option<String>,
    /// Each checked loop's margin floor while it flies an excused set (safeguard 4).
    floors: BTreeMap<Loop, MarginFloor>,
}

impl Adapter {
    /// An adapter over the offline design `tuned` (its spec, plants, actuators, limits and
    /// each loop's ω) flying `fixed` first. A loop without an offline plant or design is not
    /// adapted (its decisions say why).
    /// `noise` gives each loop's equation-noise variance at 5 Hz (the offline ARX model's
    /// residual variance): the prior covariance is stated in those units, so that the estimator
    /// weighs data against the prior as a Bayesian update would (σ² = 1 otherwise).
    /// Its estimators are set for a 20 Hz control rate until the run loop gives the plan's
    /// ([`OnlineTuner::start`]).
    pub fn new(
        cfg: AdaptiveConfig,
        tuned: &TuneResult,
        fixed: &GainSet,
        noise: &BTreeMap<Loop, f64>,
    ) -> Adapter {
        let mut a = Adapter {
            next_s: cfg.period_s,
            cfg,
            tuned: tuned.clone(),
            noise: noise.clone(),
            loops: vec![],
            current: fixed.clone(),
            disabled: None,
            floors: BTreeMap::new(),
        };
        a.build_loops(RowRate::of(1.0 / 20.0));
        a
    }

    /// One estimator per configured loop, its rows at `rate`; the adapter disabled when no loop
    /// can be adapted.
    fn build_loops(&mut self, rate: RowRate) {
        let mut loops = vec![];
        let mut why = vec![];
        for &lp in &self.cfg.loops {
            let built = match Adapted::of(lp) {
                Some(a) => LoopAdapter::new(a, &self.cfg, &self.tuned, &self.noise, rate),
                None => Err(format!("no loop named {lp}")),
            };
            match built {
                Ok(l) => loops.push(l),
                Err(e) => why.push(e),
            }
        }
        self.disabled = (loops.is_empty()).then(|| {
            format!(
                "no loop can be adapted ({}): the fixed gains are flown",
                why.join("; ")
            )
        });
        self.loops = loops;
    }

    /// The gains flown.
    pub fn gains(&self) -> &GainSet {
        &self.current
    }

    /// Why the adapter does not run, if it does not.
    pub fn disabled(&self) -> Option<&str> {
        self.disabled.as_deref()
    }

    /// One loop's decision: probation, then the safeguards in order.
    fn decide(&mut self, i: usize, t_s: f64) -> Decision {
        let mut d = self.refusal(i, t_s);
        if self.reverted(i, &mut d) {
            return d;
        }
        match self.candidate(i, &mut d) {
            Ok(Candidate { set, floors }) => {
                let good = std::mem::replace(&mut self.current, set);
                self.loops[i].start_probation(good);
                for (c, floor) in floors {
                    match floor {
                        Some(f) => self.floors.insert(c, f),
                        None => self.floors.remove(&c),
                    };
                }
                d.outcome = Outcome::Applied;
                d.gains = *self.current.loop_gains(self.loops[i].lp.key());
            }
            Err(why) => d.reason = why,
        }
        d
    }

    /// Loop `i`'s decision before anything is decided: refused, the gains flown kept.
    fn refusal(&self, i: usize, t_s: f64) -> Decision {
        let l = &self.loops[i];
        Decision {
            t_s,
            loop_name: l.lp.as_loop(),
            outcome: Outcome::Refused,
            reason: String::new(),
            relative_std_err: l.relative_std_err(),
            prediction_error_ratio: f64::NAN,
            parameter_names: l.lp.decision_names(),
            parameters: vec![],
            gains: *self.current.loop_gains(l.lp.key()),
            gain_margin_db: f64::NAN,
            phase_margin_deg: f64::NAN,
        }
    }

    /// Safeguard 5, the probation: the last update's model against this period's data. When
    /// its prediction error grew beyond `revert_ratio` × the one at the update, or the period
    /// gave no row to judge it on, the last good gains are restored and `d` says so (true).
    fn reverted(&mut self, i: usize, d: &mut Decision) -> bool {
        let (Some(good), Some(th)) = (
            self.loops[i].probation.take(),
            self.loops[i].applied_theta.clone(),
        ) else {
            return false;
        };
        let l = &self.loops[i];
        let probation = l.probation(&th, self.cfg.revert_ratio);
        d.prediction_error_ratio = probation.ratio;
        let Some(why) = probation.failed else {
            return false;
        };
        let lp = l.lp;
        self.restore(lp, &good);
        d.outcome = Outcome::Reverted;
        d.gains = *self.current.loop_gains(lp.key());
        d.reason = why;
        self.loops[i].applied_theta = None;
        true
    }

    /// Puts back the loop's gains (and for pitch the depth loop's) from `good`.
    fn restore(&mut self, lp: Adapted, good: &GainSet) {
        *self.current.loop_gains_mut(lp.key()) = *good.loop_gains(lp.key());
        if lp == Adapted::Pitch {
            self.current.depth = good.depth;
        }
    }
}

impl OnlineTuner for Adapter {
    /// The rows' block length and period from the control period (5 Hz rows, as the offline
    /// models): the estimators start again from the offline plant at that rate.
    fn start(&mut self, control_period_s: f64) {
        self.build_loops(RowRate::of(control_period_s));
    }

    /// One control step's sample at `t_s`; at each period's end, the decisions, and the new
    /// gain set when one was applied or restored.
    fn step(&mut self, t_s: f64, s: &Sample) -> TunerStep {
        for l in self.loops.iter_mut() {
            l.observe(s);
        }
        if t_s + 1e-9 < self.next_s {
            return TunerStep::default();
        }
        self.next_s += self.cfg.period_s;
        let mut decisions = vec![];
        let mut changed = false;
        for i in 0..self.loops.len() {
            let d = self.decide(i, t_s);
            changed |= d.outcome != Outcome::Refused;
            decisions.push(d);
            self.loops[i].end_period();
        }
        TunerStep {
            decisions,
            retuned: changed.then(|| self.current.clone()),
        }
    }

    fn gains(&self) -> &GainSet {
        &self.current
    }

    fn box_clone(&self) -> Box<dyn OnlineTuner> {
        Box::new(self.clone())
    }
}
