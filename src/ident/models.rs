//! The models file: what `estimate` writes and `tune` reads (plain data, JSON).

use serde::{Deserialize, Serialize};

/// JSON has no NaN: a non-finite number is written as `null` and read back as NaN.
pub mod nan_as_null {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// The models file's format version; `tune` refuses others.
pub const MODELS_FORMAT_VERSION: u32 = 1;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Estimator {
    /// Least squares (seed 2.46).
    LS,
    /// Instrumental variables (seed 2.47) with simulated-output instruments.
    IV,
    /// Read off the linearised nonlinear model (METHOD.md §3.3).
    Linearised,
}

impl Estimator {
    pub fn as_str(&self) -> &'static str {
        match self {
            Estimator::LS => "LS",
            Estimator::IV => "IV",
            Estimator::Linearised => "lin. NL",
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Param {
    pub name: String,
    pub unit: String,
    /// Its physical meaning, e.g. `(X_u + X_prop,u)/(m − X_u̇)`.
    pub meaning: String,
    #[serde(with = "nan_as_null")]
    pub value: f64,
    #[serde(with = "nan_as_null")]
    pub std_err: f64,
    /// The value the simulator's parameter set implies, when the log carries it.
    #[serde(default)]
    pub truth: Option<f64>,
}

/// Fit (seed 2.42) of the simulated output, on the estimation data and on held-out data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct FitScores {
    pub estimation: Option<f64>,
    pub heldout_mean: Option<f64>,
    pub heldout_std: Option<f64>,
    pub heldout_folds: Vec<f64>,
    /// How the data was split: `k-fold over N maneuvers` or `halves of each maneuver`.
    pub scheme: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorResult {
    pub estimator: Estimator,
    pub params: Vec<Param>,
    /// Continuous-time quantities derived from the parameters (τ, K, a1, a2, …).
    pub derived: Vec<Param>,
    #[serde(with = "nan_as_null")]
    pub condition: f64,
    #[serde(with = "nan_as_null")]
    pub sigma2: f64,
    pub samples: usize,
    pub fit: FitScores,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelEstimate {
    /// `surge`, `pitch`, `yaw`, `heave`, `propeller1`, `propeller2`, `rudder`, `elevator`,
    /// `speed_linear`, `pitch_linear`, `heading_linear`.
    pub model: String,
    /// `nonlinear`, `actuator` or `linear`.
    pub family: String,
    pub equation: String,
    /// The output whose simulated trajectory the Fit scores.
    pub output: String,
    pub segments: Vec<usize>,
    #[serde(default)]
    pub operating_speed_m_s: Option<f64>,
    pub results: Vec<EstimatorResult>,
    /// The estimator whose parameters downstream stages use.
    pub chosen: Option<Estimator>,
    /// Why the model could not be estimated.
    #[serde(default)]
    pub error: Option<String>,
    #[serde(default)]
    pub notes: Vec<String>,
    /// Measured and simulated outputs per maneuver piece (for the report; not written to
    /// models.json).
    #[serde(skip)]
    pub traces: Vec<Trace>,
}

/// A model's simulated output beside the measured one on a piece of a maneuver.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    pub segment: usize,
    /// Time of the first sample, s from the dataset's start, and the sample period.
    pub t0_s: f64,
    pub dt_s: f64,
    pub measured: Vec<f64>,
    pub simulated: Vec<f64>,
    /// Simulated by a model that did not see this data (cross-validation).
    pub heldout: bool,
}

impl ModelEstimate {
    pub fn chosen_result(&self) -> Option<&EstimatorResult> {
        let c = self.chosen?;
        self.results.iter().find(|r| r.estimator == c)
    }
    pub fn result(&self, e: Estimator) -> Option<&EstimatorResult> {
        self.results.iter().find(|r| r.estimator == e)
    }
}

impl EstimatorResult {
    pub fn param(&self, name: &str) -> Option<&Param> {
        self.params
            .iter()
            .chain(&self.derived)
            .find(|p| p.name == name)
    }
    pub fn value(&self, name: &str) -> Option<f64> {
        self.param(name).map(|p| p.value)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Models {
    pub format: String,
    pub version: u32,
    pub tool_version: String,
    pub source: String,
    pub log_sha256: String,
    pub rate_hz: f64,
    pub models: Vec<ModelEstimate>,
    pub warnings: Vec<String>,
    /// The simulator's parameter set (TOML) when the log came from `record`: tune verifies the
    /// gains against this truth.
    #[serde(default)]
    pub truth_parameters: Option<String>,
}

impl Models {
    pub fn get(&self, model: &str) -> Option<&ModelEstimate> {
        self.models.iter().find(|m| m.model == model)
    }
}
