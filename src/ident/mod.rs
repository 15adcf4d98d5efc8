//! Identification: dataset alignment, segmentation, regressors and estimators (LS, IV, recursive),
//! models and validation (METHOD.md §2–4).

pub mod dataset;
pub mod estimate;
pub mod filter;
pub mod linear;
pub mod load;
pub mod models;
pub mod recursive;
pub mod regression;
pub mod segment;
pub mod structures;
pub mod truth;

pub use dataset::{Dataset, Signal};
pub use models::Models;
pub use segment::{Segment, Segments};

#[derive(Debug, thiserror::Error)]
pub enum IdentError {
    #[error("missing signal `{signal}`: {why}")]
    MissingSignal { signal: String, why: String },
    #[error("{0}")]
    Other(String),
}
