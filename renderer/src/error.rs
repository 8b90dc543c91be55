//! Errors of the renderer: each says what to do about it.

#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "no {wanted} graphics adapter found ({found}); install Mesa's software Vulkan driver \
         (Debian: apt-get install mesa-vulkan-drivers libvulkan1) or a GPU driver, or set \
         BODYSCHEMA_ADAPTER=auto"
    )]
    NoAdapter { wanted: &'static str, found: String },
    #[error("BODYSCHEMA_ADAPTER={0} is not one of auto, hardware, software")]
    BadAdapterChoice(String),
    #[error("cannot open the graphics device: {0}")]
    Device(String),
    #[error("{0}")]
    Input(String),
    #[error("GPU readback failed: {0}")]
    Readback(String),
}
