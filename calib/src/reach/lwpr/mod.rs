//! Locally Weighted Projection Regression (Vijayakumar, D'Souza & Schaal, Neural
//! Computation 2005; the reference library of Klanke, Vijayakumar & Schaal, JMLR 2008), for
//! one output: Gaussian receptive fields with a diagonal distance metric D = MᵀM, each
//! holding an incremental partial-least-squares regression around its weighted mean; a
//! projection is added when the last one cut the leave-one-out error enough, D follows the
//! stochastic gradient of the penalised leave-one-out cost, a field is created where no
//! field is active enough and one of two overlapping fields is pruned, and the forgetting
//! factor anneals towards one. Inputs and the output are normalised by given scales.
//! Optionally (`meta`, off by default as in the reference), each element of M learns its own
//! learning rate by the reference's second-order meta-learning.

// Index loops over fields, projections and inputs read like the equations they implement.
#![allow(clippy::needless_range_loop)]

mod config;
mod error;
mod model;
mod receptive_field;
mod saved;

pub use config::LwprConfig;
pub use error::LwprError;
pub use model::{Lwpr, Prediction};

#[cfg(test)]
mod tests;
