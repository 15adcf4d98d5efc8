//! What a person reads: terminal tables, CSV, and the files written (atomically).

mod layout;
pub mod overview;
pub mod recording;
pub mod summary_svg;
pub mod tables;
mod time_axes;

pub use crate::base::write_atomic;
