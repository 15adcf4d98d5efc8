//! The bottom layer: the words every other layer shares, and nothing else. Loop names,
//! maneuver kinds, the vehicle's declared limits, the propeller speed the models read, the
//! log's topic names, serde helpers for numbers JSON cannot hold, atomic file writing,
//! configuration loading with its one error type, and the number and table formatting of what
//! a person reads. It imports no other module of
//! the crate (docs/architecture.md).

pub mod config;
pub mod files;
pub mod format;
pub mod limits;
pub mod loops;
pub mod maneuver;
pub mod propellers;
pub mod serde_num;
pub mod topics;

pub use config::ConfigError;
pub use files::write_atomic;
pub use limits::LimitsTable;
pub use loops::Loop;
pub use maneuver::ManeuverKind;
