//! The controllers the vehicle runs: PID, the depth cascade, heading and speed loops, gain
//! scheduling, heading allocation (differential drive), feedback linearisation, gain sets.

pub mod autopilot;
pub mod laws;
pub mod pid;

pub use autopilot::{
    Autopilot, AutopilotOutput, DepthLoop, Feedback, GainSet, HeadingLoop, References, SpeedLoop,
};
pub use pid::{Pid, PidGains};

#[derive(Debug, thiserror::Error)]
pub enum ControlError {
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
}
