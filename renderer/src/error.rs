//! Errors of the renderer: each says what to do about it.

/// An error of the renderer: no usable adapter or device, bad input, or a failed readback.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No adapter of the kind the choice allows (`wanted`) exists; `found` lists those there are.
    #[error(
        "no {wanted} graphics adapter found ({found}); install Mesa's software Vulkan driver \
         (Debian: apt-get install mesa-vulkan-drivers libvulkan1) or a GPU driver, or set \
         BODYSCHEMA_ADAPTER=auto"
    )]
    NoAdapter {
        /// The kind asked for: `usable`, `hardware` or `software`.
        wanted: &'static str,
        /// The adapters there are, or `none at all`.
        found: String,
    },
    /// `BODYSCHEMA_ADAPTER` holds a value other than `auto`, `hardware` or `software`.
    #[error("BODYSCHEMA_ADAPTER={0} is not one of auto, hardware, software")]
    BadAdapterChoice(String),
    /// The adapter was found but its device cannot be opened; the message says why.
    #[error("cannot open the graphics device: {0}")]
    Device(String),
    /// The cameras, meshes, poses, options or output buffers cannot work; the message says which.
    #[error("{0}")]
    Input(String),
    /// Waiting for the GPU or mapping a buffer back to the CPU failed.
    #[error("GPU readback failed: {0}")]
    Readback(String),
}
