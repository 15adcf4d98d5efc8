//! The simulation: the run loop, the maneuver plans and their excitation signals, guards.

pub mod plan;
pub mod plan_export;
pub mod run;
pub mod signal;
pub mod steps;

pub use plan::{ManeuverKind, Plan};
pub use run::{run, Event, ManeuverEvent, ManeuverEventKind, RunSummary, SimConfig, Sink};

#[derive(Debug, thiserror::Error)]
pub enum SimError {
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
    #[error("unknown plan `{name}`: not a built-in one ({valid}) and no such file")]
    UnknownPlan { name: String, valid: String },
    #[error("{0}")]
    Rates(String),
    #[error("the simulation diverged at t = {t_s:.2} s in maneuver `{maneuver}` (non-finite state); check the parameter set")]
    Diverged { t_s: f64, maneuver: String },
    #[error("writing the log failed: {0}")]
    Sink(String),
}
