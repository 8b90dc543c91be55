//! A calibrator's renderers: the filter's (window slots × cameras at the filter's
//! resolution), the online refinement's (its frames × cameras, narrow and wide) and the
//! validation gate's, made once and shareable between calibrators of one camera layout.

use std::sync::{Arc, Mutex};

use bodyschema_model::{Camera, Intrinsics, PartSet};
use bodyschema_renderer::{BatchRenderer, Gpu, RendererOptions};

use super::{Calibrator, CalibratorError, CalibratorSettings, Result};
use crate::estimation::OnlineConfig;

/// The renderers of a calibrator, which several calibrators can share (see [`SharedRenderer`]).
#[derive(Debug, Clone)]
pub struct CalibratorRenderers {
    /// The filter's: window slots × cameras at the filter's resolution.
    pub filter: SharedRenderer,
    /// The online refinement's; `None` when the refinement is off.
    pub online: Option<OnlineRenderers>,
    /// The validation gate's: the prior and the estimate in every camera at full resolution.
    pub validation: SharedRenderer,
}

/// The online refinement's renderers, each of its frames × cameras.
#[derive(Debug, Clone)]
pub struct OnlineRenderers {
    /// At full resolution, for the search once it has narrowed.
    pub narrow: SharedRenderer,
    /// At 1/[`OnlineConfig::wide_downscale`] of the resolution, for the search while it is wide.
    pub wide: SharedRenderer,
}

/// What the validation gate scores on each frame: the prior and the estimate.
pub(super) const VALIDATED: [&str; 2] = ["prior", "estimate"];

/// A renderer several calibrators can share: each frame takes it for its scoring, so the
/// sessions of a server use one set of GPU buffers per camera layout.
pub type SharedRenderer = Arc<Mutex<BatchRenderer>>;

/// How a calibrator's renderer scores at 1/`downscale` of the resolution: with a margin
/// around each image wide enough that a hand pushed out of view by a hypothesis still has
/// its edges charged, not hidden.
pub(super) fn scoring_options(downscale: u32) -> RendererOptions {
    RendererOptions { margin_px: 48 / downscale.max(1), ..RendererOptions::default() }
}

/// The intrinsics of every view one of the online refinement's renderers renders: each
/// frame it scores × each camera, at 1/`downscale` of the resolution.
pub(super) fn online_intrinsics(cameras: &[Camera], online: &OnlineConfig, downscale: u32) -> Vec<Intrinsics> {
    (0..online.frames).flat_map(|_| cameras.iter().map(|c| c.intrinsics.downscaled(downscale))).collect()
}

/// Hypotheses in one submission of the online renderer at 1/`downscale` of the resolution
/// (1: the narrow search's, else the wide search's).
fn online_submission_hypotheses(online: &OnlineConfig, downscale: u32) -> usize {
    if downscale == 1 {
        // A generation in two submissions: half the atlas memory for little loss of throughput.
        online.narrow_hypotheses().div_ceil(2)
    } else {
        // Its tiles are 1/downscale² the size: a whole generation fits in one.
        online.wide_hypotheses()
    }
}

/// The intrinsics of every view the filter renders: each window slot × each camera, at
/// the filter's resolution.
pub(super) fn window_intrinsics(cameras: &[Camera], settings: &CalibratorSettings) -> Vec<Intrinsics> {
    let downscale = settings.filter_downscale;
    (0..settings.window).flat_map(|_| cameras.iter().map(move |c| c.intrinsics.downscaled(downscale))).collect()
}

impl Calibrator {
    /// The renderers for calibrators of `parts` seen by `cameras` with the window,
    /// resolution and online refinement of `settings`.
    pub fn renderers_for(
        gpu: Arc<Gpu>,
        parts: &PartSet,
        cameras: &[Camera],
        settings: &CalibratorSettings,
    ) -> Result<CalibratorRenderers> {
        // Checked here at full resolution: the renderers see the downscaled sizes.
        if let Some(first) = cameras.first() {
            let size = |c: &Camera| (c.intrinsics.width, c.intrinsics.height);
            if let Some((i, c)) = cameras.iter().enumerate().find(|(_, c)| size(c) != size(first)) {
                return Err(CalibratorError::Input(format!(
                    "camera {i} ('{}') is {}×{} but camera 0 is {}×{}; one renderer needs one image size",
                    c.name, c.intrinsics.width, c.intrinsics.height, first.intrinsics.width, first.intrinsics.height
                )));
            }
        }
        let intrinsics = window_intrinsics(cameras, settings);
        let options = scoring_options(settings.filter_downscale);
        let filter_meshes = match settings.filter_triangles {
            Some(budget) if parts.triangles() > budget => parts.clone().within_triangle_budget(budget).meshes,
            _ => parts.meshes.clone(),
        };
        let filter = Arc::new(Mutex::new(BatchRenderer::new(gpu.clone(), &filter_meshes, &intrinsics, options)?));
        let online = &settings.online;
        let online = if online.frames > 0 && settings.keep_every > 0 {
            let renderer = |downscale: u32, meshes: &[_]| -> Result<SharedRenderer> {
                let intrinsics = online_intrinsics(cameras, online, downscale);
                let options = RendererOptions {
                    max_views_per_submission: online_submission_hypotheses(online, downscale) * intrinsics.len(),
                    ..scoring_options(downscale)
                };
                Ok(Arc::new(Mutex::new(BatchRenderer::new(gpu.clone(), meshes, &intrinsics, options)?)))
            };
            // The wide search's pixels are as wide as the filter's when it downscales as
            // much, and then it scores the filter's meshes (see `with_scoring_budget`).
            let wide_meshes =
                if online.wide_downscale == settings.filter_downscale { &filter_meshes } else { &parts.meshes };
            Some(OnlineRenderers {
                narrow: renderer(1, &parts.meshes)?,
                wide: renderer(online.wide_downscale, wide_meshes)?,
            })
        } else {
            None
        };
        // One frame in every camera, scored with each of the validated offsets.
        let intrinsics: Vec<Intrinsics> = cameras.iter().map(|c| c.intrinsics).collect();
        let options =
            RendererOptions { max_views_per_submission: VALIDATED.len() * intrinsics.len(), ..scoring_options(1) };
        let validation = Arc::new(Mutex::new(BatchRenderer::new(gpu.clone(), &parts.meshes, &intrinsics, options)?));
        Ok(CalibratorRenderers { filter, online, validation })
    }

    /// Pixels of the render atlases that [`Calibrator::renderers_for`] makes (views per
    /// submission × image with its margin), to budget their memory before making them.
    pub fn atlas_pixels(cameras: &[Camera], settings: &CalibratorSettings) -> u64 {
        let Some(first) = cameras.first() else { return 0 };
        let tile = |f: u32, margin: u32| {
            let i = first.intrinsics.downscaled(f);
            u64::from(i.width + 2 * margin) * u64::from(i.height + 2 * margin)
        };
        let filter = scoring_options(settings.filter_downscale);
        let mut pixels = filter.max_views_per_submission as u64 * tile(settings.filter_downscale, filter.margin_px);
        let online = &settings.online;
        if online.frames > 0 && settings.keep_every > 0 {
            for downscale in [1, online.wide_downscale] {
                let views = (online_submission_hypotheses(online, downscale) * online.frames * cameras.len()) as u64;
                pixels += views * tile(downscale, scoring_options(downscale).margin_px);
            }
        }
        pixels + (VALIDATED.len() * cameras.len()) as u64 * tile(1, scoring_options(1).margin_px)
    }
}
