//! LWPR's error.

/// An error of LWPR or of a model built on it: settings, input or a model file.
#[derive(Debug, thiserror::Error)]
pub enum LwprError {
    /// The settings cannot work; the message names the setting.
    #[error("LWPR settings: {0}")]
    Config(String),
    /// A sample or query cannot be learnt or predicted (wrong length, not finite, out of range).
    #[error("LWPR input: {0}")]
    Input(String),
    /// A model file cannot be written or read, or holds an invalid model; the message says why.
    #[error("LWPR model file: {0}")]
    Format(String),
}
