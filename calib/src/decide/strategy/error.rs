//! The error of a selection.

use bodyschema_model::ModelError;

use crate::reach::lwpr::LwprError;
use crate::reach::wholebody::WholeBodyError;

/// An error of a selection: the model, the gaze or the map failed.
#[derive(Debug, thiserror::Error)]
pub enum StrategyError {
    /// The whole-body preparation (gaze, model or map) failed.
    #[error(transparent)]
    WholeBody(#[from] WholeBodyError),
    /// The robot model failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The map could not be read.
    #[error(transparent)]
    Map(#[from] LwprError),
    /// The request does not fit the model; the message says how.
    #[error("{0}")]
    Input(String),
}
