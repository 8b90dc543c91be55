//! The settings a [`BatchRenderer`](crate::BatchRenderer) is made with, and where it scores
//! its rendered tiles.

/// Settings of a [`BatchRenderer`](crate::BatchRenderer); the defaults suit the bundled robot
/// at 320×240.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RendererOptions {
    /// Views (hypotheses × cameras) per submission, further bounded by the adapter's limits.
    pub max_views_per_submission: usize,
    /// A depth step between two parts larger than this (metres) is an edge.
    pub depth_edge_m: f32,
    /// Near and far planes (metres): nothing of an arm in front of the eyes is clipped.
    pub near_m: f32,
    /// The far clipping plane (metres).
    pub far_m: f32,
    /// Pixels rendered beyond each side of the image. An edge there counts in
    /// [`ChamferSum::edge_pixels`](crate::ChamferSum::edge_pixels) but not in
    /// [`ChamferSum::visible_pixels`](crate::ChamferSum::visible_pixels) nor in
    /// [`ChamferSum::weighted`](crate::ChamferSum::weighted), so a scorer can tell a hypothesis
    /// that moves the hand out of the image from one that fits it.
    pub margin_px: u32,
    /// Where the rendered tiles' edges and Chamfer sums are computed.
    pub scoring: ScoringPlace,
}

impl Default for RendererOptions {
    fn default() -> Self {
        RendererOptions {
            max_views_per_submission: 512,
            depth_edge_m: 0.01,
            near_m: 0.005,
            far_m: 20.0,
            margin_px: 0,
            scoring: ScoringPlace::Auto,
        }
    }
}

/// Where a [`BatchRenderer`](crate::BatchRenderer) computes the edges and Chamfer sums of its
/// rendered tiles. Both give the same edge counts and the same Σ E·D to float rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ScoringPlace {
    /// On the host for a software adapter, on the GPU otherwise.
    #[default]
    Auto,
    /// A compute pass on the adapter; only the sums come back.
    Gpu,
    /// Each view's rectangle is read back and scored on the CPU cores: on a software
    /// rasteriser the adapter is those same cores, and its compute shaders load storage
    /// values one lane at a time.
    Host,
}
