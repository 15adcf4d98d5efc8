//! The truth model: parameters (a data file), Fossen dynamics, fins, propellers, actuators,
//! sensors and scenarios (VEHICLE.md §2).

pub mod dynamics;
pub mod params;
pub mod scenario;
pub mod sensors;

pub use dynamics::{Command, State, Vehicle};
pub use params::Params;
pub use scenario::Scenario;

#[derive(Debug, thiserror::Error)]
pub enum VehicleError {
    #[error("{origin}: {message}")]
    Toml { origin: String, message: String },
    #[error("{origin}: `{key}` {why}")]
    Invalid {
        origin: String,
        key: String,
        why: String,
    },
    #[error("failed to read {path}: {source}")]
    Io {
        path: String,
        #[source]
        source: std::io::Error,
    },
    #[error("unknown scenario `{name}`: not a built-in one ({valid}) and no such file")]
    UnknownScenario { name: String, valid: String },
}

impl VehicleError {
    pub(crate) fn toml(origin: &str, e: toml::de::Error) -> VehicleError {
        VehicleError::Toml {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        }
    }
}
