//! The adapter's settings: the TOML file of docs/guide/adaptive.md, its defaults and its checks.

use crate::base::ConfigError;
use serde::{Deserialize, Deserializer, Serialize};

use super::model::Adapted;
use crate::base::Loop;

/// The adapter's settings (documented in docs/guide/adaptive.md).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptiveConfig {
    /// Time between redesigns, s.
    pub period_s: f64,
    /// The estimators' forgetting factor per 5 Hz sample (memory 1/(1 − λ) samples).
    pub lambda: f64,
    /// Persistent excitation: updates need every continuous parameter known to this relative
    /// standard error (see [`crate::sim::Decision::relative_std_err`]).
    pub max_relative_std_err: f64,
    /// Plausible bounds: each continuous parameter within ±this fraction of the offline one.
    pub bound_fraction: f64,
    /// The test for a change: a parameter of the plant at the design point within this many
    /// standard errors of the offline one is taken as the offline one (0: every estimate
    /// taken as it is).
    pub min_change_sigma: f64,
    /// Largest relative change of a gain per update, in (0, 1): a gain moved by its whole value
    /// reaches 0 (and one at 0 stays there), beyond it changes sign.
    pub max_gain_change: f64,
    /// Revert when the probation period's prediction-error variance exceeds this × the one at
    /// the update.
    pub revert_ratio: f64,
    /// The loops adapted.
    #[serde(deserialize_with = "loop_names")]
    pub loops: Vec<Loop>,
    /// The online estimator: `iv` (recursive IV with closed-loop-valid instruments, the
    /// default) or `rls` (recursive least squares: biased on closed-loop data with measurement
    /// noise).
    pub estimator: OnlineEstimator,
}

/// The online estimator of each loop (see [`AdaptiveConfig::estimator`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnlineEstimator {
    /// Recursive IV (Andersson (2019) Algorithm 1): the instruments are the regressors with the measured
    /// outputs replaced by an auxiliary model's (the running estimate simulated from the
    /// measured inputs), taken `na` samples back (and the inputs one more), so that no
    /// instrument holds the measurement noise of the samples the equation error is made of
    /// (y[k+1] … y[k+1−na]) — which, in closed loop, the recent inputs do: the controller
    /// feeds the noise back.
    Iv,
    /// Recursive least squares.
    Rls,
}

impl Default for AdaptiveConfig {
    fn default() -> Self {
        AdaptiveConfig {
            period_s: 45.0,
            lambda: 1.0 - 1.0 / 1500.0,
            max_relative_std_err: 0.1,
            bound_fraction: 0.5,
            min_change_sigma: 2.0,
            max_gain_change: 0.2,
            revert_ratio: 4.0,
            loops: vec![Loop::Speed, Loop::Pitch, Loop::Heading],
            estimator: OnlineEstimator::Iv,
        }
    }
}

/// What the settings file names as the adapted loops.
const ADAPTED_NAMES: &str = "speed, pitch, heading";

/// The `loops` key: loop names, a name that is no loop refused as [`AdaptiveConfig::check`]
/// refuses a loop the adapter does not adapt.
fn loop_names<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Loop>, D::Error> {
    let names = Vec::<String>::deserialize(d)?;
    names
        .iter()
        .map(|n| {
            n.parse::<Loop>().map_err(|_| {
                serde::de::Error::custom(format!("loops: no loop named {n} ({ADAPTED_NAMES})"))
            })
        })
        .collect()
}

impl AdaptiveConfig {
    /// Reads and checks a settings file (TOML; keys left out keep their defaults); what is
    /// wrong is a [`ConfigError`] naming the file and the key.
    pub fn load(path: &std::path::Path) -> Result<AdaptiveConfig, ConfigError> {
        let origin = format!("the adaptive settings {}", path.display());
        let text = crate::base::config::read_file(path)?;
        let cfg: AdaptiveConfig = toml::from_str(&text).map_err(|e| ConfigError::Toml {
            origin: origin.clone(),
            message: format!("not valid: {}", e.message()),
        })?;
        cfg.check().map_err(|message| {
            // Each of check's messages starts with the key it is about.
            let (key, why) = message.split_once(' ').unwrap_or((message.as_str(), ""));
            ConfigError::Invalid {
                origin,
                key: key.to_string(),
                why: why.to_string(),
            }
        })?;
        Ok(cfg)
    }

    /// Refuses settings the adapter cannot run with, naming the key.
    pub fn check(&self) -> Result<(), String> {
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if !positive(self.period_s) {
            return Err(format!("period_s must be > 0 s, not {}", self.period_s));
        }
        if !(self.lambda > 0.0 && self.lambda <= 1.0) {
            return Err(format!("lambda must be in (0, 1], not {}", self.lambda));
        }
        if !positive(self.max_relative_std_err) {
            return Err(format!(
                "max_relative_std_err must be > 0, not {}",
                self.max_relative_std_err
            ));
        }
        if !(positive(self.bound_fraction) && self.bound_fraction < 1.0) {
            return Err(format!(
                "bound_fraction must be in (0, 1) (signs are fixed), not {}",
                self.bound_fraction
            ));
        }
        if !(self.min_change_sigma.is_finite() && self.min_change_sigma >= 0.0) {
            return Err(format!(
                "min_change_sigma must be ≥ 0 (standard errors), not {}",
                self.min_change_sigma
            ));
        }
        if !(positive(self.max_gain_change) && self.max_gain_change < 1.0) {
            return Err(format!(
                "max_gain_change must be in (0, 1) (a relative change of 1 takes a gain to 0, more changes its sign), not {}",
                self.max_gain_change
            ));
        }
        if !(self.revert_ratio.is_finite() && self.revert_ratio > 1.0) {
            return Err(format!(
                "revert_ratio must be > 1, not {}",
                self.revert_ratio
            ));
        }
        if let Some(l) = self.loops.iter().find(|l| Adapted::of(**l).is_none()) {
            return Err(format!("loops: no loop named {l} ({ADAPTED_NAMES})"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_loops_key_reads_loop_names_and_refuses_others_by_name() {
        let cfg: AdaptiveConfig = toml::from_str("loops = [\"heading\", \"speed\"]").unwrap();
        assert_eq!(cfg.loops, vec![Loop::Heading, Loop::Speed]);
        assert_eq!(cfg.check(), Ok(()));
        let e = toml::from_str::<AdaptiveConfig>("loops = [\"roll\"]").unwrap_err();
        assert!(
            e.message()
                .contains("no loop named roll (speed, pitch, heading)"),
            "{e}"
        );
        // A loop, but not one the adapter adapts: the depth loop is designed over pitch.
        let depth = AdaptiveConfig {
            loops: vec![Loop::Depth],
            ..AdaptiveConfig::default()
        };
        assert_eq!(
            depth.check(),
            Err("loops: no loop named depth (speed, pitch, heading)".into())
        );
    }

    #[test]
    fn a_gain_change_that_could_reach_zero_or_flip_a_sign_is_refused() {
        for bad in [1.0, 1.5, 0.0, -0.1, f64::NAN] {
            let cfg = AdaptiveConfig {
                max_gain_change: bad,
                ..AdaptiveConfig::default()
            };
            let e = cfg.check().unwrap_err();
            assert!(
                e.starts_with("max_gain_change must be in (0, 1)"),
                "{bad}: {e}"
            );
        }
        let ok = AdaptiveConfig {
            max_gain_change: 0.99,
            ..AdaptiveConfig::default()
        };
        assert_eq!(ok.check(), Ok(()));
    }

    #[test]
    fn the_default_settings_write_the_loops_as_their_names() {
        let text = toml::to_string(&AdaptiveConfig::default()).unwrap();
        assert!(
            text.contains("loops = [\"speed\", \"pitch\", \"heading\"]"),
            "{text}"
        );
    }
}
