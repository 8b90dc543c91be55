//! The servo controller's error.

use bodyschema_model::ModelError;

/// An error of the servo controller: settings that cannot work, or a model error.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    /// The settings cannot work (or no joints were given to move); the message names the setting.
    #[error("servo settings: {0}")]
    Config(String),
    /// The robot model failed (an unknown joint or link, wrong joint positions).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The joints or the goal give an error or a Jacobian that is not finite, or J_s's SVD did
    /// not converge within its iteration cap.
    #[error("servo numbers: {0}")]
    Numeric(String),
}
