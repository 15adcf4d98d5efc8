//! Model structures (docs/method.md §3), each linear in its parameters so that LS and IV apply:
//! how to form its regression rows from data, and how to simulate it from measured inputs.
//!
//! The files run one way: `piece` (the data) ← `structure` (the trait) ← `nonlinear`, `arx`.

mod arx;
mod nonlinear;
mod piece;
mod structure;

pub use arx::{
    arx_derived, arx_from_nomoto, continuous_gradient, continuous_values, nomoto_from_arx, Arx,
    ContinuousForm,
};
pub use nonlinear::{heave, pitch, surge, yaw, Excitation, Nonlinear, Term};
pub use piece::Piece;
pub(crate) use structure::diverged;
pub use structure::{Fitted, ParamSpec, Structure, Visit};
