//! Calibration as the CLI, the gRPC sessions and the servo experiment run it: each frame's
//! images become truncated distance transforms, the particle filter weighs its particles
//! over a window of frames on the GPU, and a sample of the used frames is kept so the
//! estimate can be refined over many arm poses at once.

use std::sync::Arc;

use bodyschema_model::{Camera, Intrinsics, JointOffsets, ModelError, PartSet};
use bodyschema_renderer::{AdapterReport, ChamferSum, DistanceImage, Gpu, RenderError};

use super::charge::charged_terms;
use super::intervals::{self, FrameTerms};
use super::{
    Estimate, FilterConfig, FilterError, FrameOutcome, FrameWindow, OnlineConfig, OnlineEstimate, OnlineRefiner,
    ParticleFilter, ParticleScoring, ValidatedFrame, Validation, ValidationConfig, Verdict, WindowFrame, charged_mean,
};
use crate::settings::first_not_positive;
use crate::vision::{self, EdgeMap, EdgeOptions, Image8, VisionError};

mod renderers;
mod searches;
mod snapshot;
pub use renderers::{CalibratorRenderers, OnlineRenderers, SharedRenderer};
use renderers::{VALIDATED, online_intrinsics, window_intrinsics};
pub use searches::WideSearch;
pub use snapshot::{CalibratorSnapshot, SavedFrame};

/// What can stop a calibrator; each names the setting, camera or state at fault.
#[derive(Debug, thiserror::Error)]
pub enum CalibratorError {
    /// The settings cannot work; the message names the setting.
    #[error("calibrator settings: {0}")]
    Settings(String),
    /// The images, a snapshot or a renderer do not fit this calibrator; the message says how.
    #[error("{0}")]
    Input(String),
    /// Finding the edges of a camera's image failed; `camera` names it.
    #[error("camera '{camera}': {source}")]
    Vision {
        /// The camera's name.
        camera: String,
        /// The edge detection's error.
        source: VisionError,
    },
    /// The shared renderer's lock is poisoned: a panic happened while it was in use.
    #[error("the shared renderer failed earlier (a panic while it was in use)")]
    RendererPoisoned,
    /// The particle filter or the refinement failed.
    #[error(transparent)]
    Filter(#[from] FilterError),
    /// The renderer could not be made or failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The robot model failed (an unknown joint or link, wrong joint positions).
    #[error(transparent)]
    Model(#[from] ModelError),
}

type Result<T, E = CalibratorError> = std::result::Result<T, E>;

/// The calibrator's settings (the CLI's flags).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibratorSettings {
    /// The particle filter's settings.
    pub filter: FilterConfig,
    /// Frames scored together (the newest included) and the used frames between them.
    pub window: usize,
    /// Used frames between two frames of the window.
    pub window_spacing: usize,
    /// Distances beyond this count as this (pixels).
    pub truncate_px: f64,
    /// Coarse to fine: the cap starts at this (pixels) and falls linearly to `truncate_px`
    /// over the first `coarse_frames` used frames (0 frames: `truncate_px` throughout).
    pub truncate_start_px: f64,
    /// Used frames over which the distance cap falls from `truncate_start_px` to `truncate_px`.
    pub coarse_frames: usize,
    /// How each camera image's edges are found.
    pub edges: EdgeOptions,
    /// Every this many used frames one is kept for [`Calibrator::refine`] and
    /// [`Calibrator::wide_search`] (0: none kept).
    pub keep_every: usize,
    /// At most this many frames are kept; beyond, every other kept frame is dropped and
    /// `keep_every` doubles, so the kept frames stay spread over the whole run.
    pub keep_at_most: usize,
    /// The filter renders and scores at 1/`filter_downscale` of the cameras' resolution
    /// (1: full). The filter only needs to find the right basin and the refinement works
    /// at full resolution; half the resolution scores a particle about 2.5 times as fast.
    pub filter_downscale: u32,
    /// The filter renders the scoring meshes simplified to at most this many triangles
    /// (`None`: as given). See [`CalibratorSettings::with_scoring_budget`].
    pub filter_triangles: Option<usize>,
    /// The refinement after every used frame over a sample of the kept frames.
    pub online: OnlineConfig,
    /// The gate an estimate passes before it is published.
    pub validation: ValidationConfig,
}

impl Default for CalibratorSettings {
    fn default() -> Self {
        CalibratorSettings {
            filter: FilterConfig::default(),
            window: 4,
            window_spacing: 4,
            truncate_px: 10.0,
            truncate_start_px: 40.0,
            coarse_frames: 20,
            edges: EdgeOptions::default(),
            keep_every: 2,
            keep_at_most: 40,
            filter_downscale: 2,
            filter_triangles: None,
            online: OnlineConfig::default(),
            validation: ValidationConfig::default(),
        }
    }
}

impl CalibratorSettings {
    /// These settings for scoring meshes of at most `scoring_triangles`, and the filter's
    /// meshes at most `filter_triangles` (a profile's `filter_triangles`). Unset, the
    /// filter gets 1/`filter_downscale` of the scoring budget: a filter pixel is
    /// `filter_downscale` times as wide, and a simplified smooth surface's error falls
    /// about as its triangles grow, so its outline is about as far off in the filter's
    /// pixels as the full budget's is in the cameras'. The refinement keeps the full
    /// budget. Meshes already within it (the bundled robot's 968 triangles) are not touched.
    pub fn with_scoring_budget(self, scoring_triangles: usize, filter_triangles: Option<usize>) -> CalibratorSettings {
        let filter_triangles = filter_triangles.unwrap_or(scoring_triangles / self.filter_downscale.max(1) as usize);
        CalibratorSettings { filter_triangles: Some(filter_triangles.max(1)), ..self }
    }
}

/// A running calibration: the particle filter, its frame window, the renderer and the kept frames.
#[derive(Debug)]
pub struct Calibrator {
    gpu: Arc<Gpu>,
    parts: PartSet,
    cameras: Vec<Camera>,
    offsets: JointOffsets,
    /// Each joint's prior width as a fraction of the settings' (see [`Calibrator::with_prior_scale`]).
    prior_scale: Vec<f64>,
    settings: CalibratorSettings,
    filter: ParticleFilter,
    window: FrameWindow,
    /// The filter's: one camera per window slot and camera, slot-major; the online
    /// refinement's: one per scored frame and camera.
    renderers: CalibratorRenderers,
    scoring: ParticleScoring,
    /// Kept frames at full resolution.
    kept: Vec<WindowFrame>,
    keep_every: usize,
    online: OnlineRefiner,
    /// The validation gate's evidence.
    validation: Validation,
    /// Each offset's standard deviation (radians) from the kept frames
    /// ([`intervals::offset_std`]), updated every [`INTERVALS_EVERY`] used frames.
    intervals: Option<Vec<f64>>,
}

/// Used frames between updates of the intervals, and the most kept frames an update scores
/// (spread over all that are kept): an update scores them at 1 + n(n + 3)/2 offsets (36 for
/// 7 joints), so every 10 frames over all 40 kept frames would add about 15 % to a frame's
/// time on two CPU cores (measured: 0.29 → 0.34 s), every 20 over at most 20 about 5 %.
const INTERVALS_EVERY: usize = 20;
const INTERVAL_FRAMES: usize = 20;

/// One frame's edges and their truncated distance transforms, one per camera: what
/// [`Calibrator::observe`] takes.
#[derive(Debug, Clone)]
pub struct FrameEdges {
    /// Each camera's edge map.
    pub edges: Vec<EdgeMap>,
    /// Each camera's distances to the edges, truncated at the widest cap (pixels).
    pub distances: Vec<DistanceImage>,
}

/// A filter at its prior (each joint's width `scale` times the settings') and an empty
/// frame window.
fn prior(settings: &CalibratorSettings, scale: &[f64]) -> Result<(ParticleFilter, FrameWindow)> {
    // The missing-edge charge follows the distance cap, set before each frame (`observe`).
    // Edge pixels are counted at the filter's resolution: an outline's length in pixels
    // shrinks with it.
    let config = FilterConfig {
        min_edge_pixels: settings.filter.min_edge_pixels / settings.filter_downscale.max(1) as f64,
        ..settings.filter
    };
    let filter = ParticleFilter::with_prior_scale(config, scale.to_vec())?;
    let window = FrameWindow::new(settings.window, settings.window_spacing)?;
    Ok((filter, window))
}

impl Calibrator {
    /// A calibrator with a renderer of its own (see [`Calibrator::renderer_for`]).
    pub fn new(
        gpu: Arc<Gpu>,
        parts: PartSet,
        cameras: Vec<Camera>,
        offsets: JointOffsets,
        settings: CalibratorSettings,
    ) -> Result<Calibrator> {
        let renderers = Calibrator::renderers_for(gpu.clone(), &parts, &cameras, &settings)?;
        Calibrator::with_renderers(gpu, renderers, parts, cameras, offsets, settings)
    }

    /// A calibrator on renderers made by [`Calibrator::renderers_for`] with the same parts,
    /// cameras and settings (possibly shared with others).
    pub fn with_renderers(
        gpu: Arc<Gpu>,
        renderers: CalibratorRenderers,
        parts: PartSet,
        cameras: Vec<Camera>,
        offsets: JointOffsets,
        settings: CalibratorSettings,
    ) -> Result<Calibrator> {
        let caps = [("truncate_px", settings.truncate_px), ("truncate_start_px", settings.truncate_start_px)];
        if let Some(problem) = first_not_positive(&caps) {
            return Err(CalibratorError::Settings(problem));
        }
        settings.edges.checked().map_err(|e| {
            CalibratorError::Settings(format!(
                "canny_low {}, canny_high {}: {e}",
                settings.edges.canny_low, settings.edges.canny_high
            ))
        })?;
        if !(1..=8).contains(&settings.filter_downscale) {
            return Err(CalibratorError::Settings(format!(
                "filter_downscale must be 1 to 8, got {}",
                settings.filter_downscale
            )));
        }
        if settings.filter_triangles == Some(0) {
            return Err(CalibratorError::Settings("filter_triangles must be at least 1".into()));
        }
        let prior_scale = vec![1.0; offsets.len()];
        let (filter, window) = prior(&settings, &prior_scale)?;
        let online = OnlineRefiner::new(OnlineConfig { seed: settings.filter.seed, ..settings.online })?;
        let expected = window_intrinsics(&cameras, &settings);
        let online_expected = (settings.online.frames > 0 && settings.keep_every > 0).then(|| {
            [1, settings.online.wide_downscale]
                .map(|downscale| online_intrinsics(&cameras, &settings.online, downscale))
        });
        let intrinsics_of = |r: &SharedRenderer| {
            r.lock().map(|r| r.intrinsics().to_vec()).map_err(|_| CalibratorError::RendererPoisoned)
        };
        let online_made = match &renderers.online {
            Some(r) => Some([intrinsics_of(&r.narrow)?, intrinsics_of(&r.wide)?]),
            None => None,
        };
        let filter_made = renderers.filter.lock().map_err(|_| CalibratorError::RendererPoisoned)?.intrinsics().to_vec();
        let validation_made = intrinsics_of(&renderers.validation)?;
        let validation_expected: Vec<Intrinsics> = cameras.iter().map(|c| c.intrinsics).collect();
        if filter_made != expected || online_made != online_expected || validation_made != validation_expected {
            return Err(CalibratorError::Input(
                "the renderers were made for other cameras, window or refinement than this calibrator's".into(),
            ));
        }
        Ok(Calibrator {
            gpu,
            parts,
            cameras,
            offsets,
            prior_scale,
            keep_every: settings.keep_every,
            settings,
            filter,
            window,
            renderers,
            scoring: ParticleScoring::default(),
            kept: Vec::new(),
            online,
            validation: Validation::default(),
            intervals: None,
        })
    }

    /// This calibrator with joint i's prior (the refinements' bound and first steps, the
    /// intervals' ceiling) `scale[i]` times the settings', and the filter's (initial spread,
    /// bound, noise) `filter_scale[i]` times: head parameters of a few degrees beside an
    /// arm's tens. A filter scale of 0 leaves a joint to the refinements: the filter finds
    /// the arm's basin, where a camera turned at random in every particle would blur it.
    /// Before the first frame only.
    pub fn with_prior_scale(mut self, scale: Vec<f64>, filter_scale: Vec<f64>) -> Result<Calibrator> {
        let joints = self.offsets.len();
        if scale.len() != joints || filter_scale.len() != joints {
            return Err(CalibratorError::Settings(format!(
                "prior scales: {} and {} for {joints} joints",
                scale.len(),
                filter_scale.len()
            )));
        }
        if scale.iter().any(|s| !(*s > 0.0 && s.is_finite())) {
            return Err(CalibratorError::Settings(format!("prior scales must be positive and finite, got {scale:?}")));
        }
        if self.filter.frames_used() + self.filter.frames_skipped() > 0 {
            return Err(CalibratorError::Input("the prior's scales are set before the first frame".into()));
        }
        (self.filter, self.window) = prior(&self.settings, &filter_scale)?;
        self.online.set_prior_scale(scale.clone());
        self.prior_scale = scale;
        Ok(self)
    }

    /// Each joint's prior width as a fraction of the settings' (1 for every joint unless
    /// [`Calibrator::with_prior_scale`] set them).
    pub fn prior_scale(&self) -> &[f64] {
        &self.prior_scale
    }

    /// Starts again from the prior: the filter, the window and the kept frames are cleared,
    /// the settings and the renderer kept.
    pub fn reset(&mut self) -> Result<()> {
        // The filter's scales are its own (`ParticleFilter::prior_scale`).
        let filter_scale = self.filter.prior_scale().to_vec();
        (self.filter, self.window) = prior(&self.settings, &filter_scale)?;
        self.online.reset();
        self.kept.clear();
        self.keep_every = self.settings.keep_every;
        self.validation = Validation::default();
        self.intervals = None;
        Ok(())
    }

    /// The cameras whose images each frame holds, in order.
    pub fn cameras(&self) -> &[Camera] {
        &self.cameras
    }

    /// The graphics adapter the calibrator renders on.
    pub fn adapter(&self) -> &AdapterReport {
        &self.gpu.report
    }

    /// The particle filter.
    pub fn filter(&self) -> &ParticleFilter {
        &self.filter
    }

    /// The filter's current estimate; `None` before a frame was used.
    pub fn estimate(&self) -> Option<&Estimate> {
        self.filter.estimate()
    }

    /// The joints being calibrated.
    pub fn offsets(&self) -> &JointOffsets {
        &self.offsets
    }

    /// The frames kept for the refinement and the wide search.
    pub fn kept_frames(&self) -> usize {
        self.kept.len()
    }

    /// The edges of one frame's images (one per camera) and their truncated distance
    /// transforms, for [`Calibrator::observe`].
    pub fn frame_edges(&self, images: &[Image8]) -> Result<FrameEdges> {
        if images.len() != self.cameras.len() {
            return Err(CalibratorError::Input(format!("{} images for {} cameras", images.len(), self.cameras.len())));
        }
        let mut frame = FrameEdges { edges: Vec::with_capacity(images.len()), distances: Vec::new() };
        for (image, camera) in images.iter().zip(&self.cameras) {
            let vision_error = |source| CalibratorError::Vision { camera: camera.name.clone(), source };
            let mask = vision::edges(image, &self.settings.edges).map_err(vision_error)?;
            frame.edges.push(EdgeMap::from_mask(image.width, image.height, &mask).map_err(vision_error)?);
        }
        frame.distances = self.distances_of(&frame.edges)?;
        Ok(frame)
    }

    /// The truncated distance transforms of edge maps (one per camera).
    fn distances_of(&self, edges: &[EdgeMap]) -> Result<Vec<DistanceImage>> {
        edges
            .iter()
            .zip(&self.cameras)
            .map(|(edges, camera)| {
                let vision_error = |source| CalibratorError::Vision { camera: camera.name.clone(), source };
                // Checked before any image is made: a saved state is not trusted.
                if (edges.width, edges.height) != (camera.intrinsics.width, camera.intrinsics.height) {
                    return Err(CalibratorError::Input(format!(
                        "camera '{}': an edge map of {}×{} for a {}×{} camera",
                        camera.name, edges.width, edges.height, camera.intrinsics.width, camera.intrinsics.height
                    )));
                }
                let mask = edges.to_mask().ok_or_else(|| {
                    CalibratorError::Input(format!("camera '{}': an edge map's bits do not fit its size", camera.name))
                })?;
                let distances =
                    vision::distance_transform(edges.width, edges.height, &mask, self.settings.edges.precise_distance)
                        .map_err(vision_error)?;
                Ok(distances.truncated(self.widest_cap() as f32))
            })
            .collect()
    }

    /// The largest distance cap the frames are scored with; frames are kept capped at it.
    fn widest_cap(&self) -> f64 {
        if self.settings.coarse_frames == 0 {
            self.settings.truncate_px
        } else {
            self.settings.truncate_start_px.max(self.settings.truncate_px)
        }
    }

    /// The distance cap (pixels) for the next frame: wide while the particles are still
    /// spread over centimetres of hand position, so an outline tens of pixels from its
    /// image is pulled toward it rather than charged the same as one anywhere else; then
    /// narrow, so clutter and outlines the camera does not show stop pulling the fit.
    pub fn distance_cap(&self) -> f64 {
        let (start, end, frames) =
            (self.widest_cap(), self.settings.truncate_px, self.settings.coarse_frames.max(1) as f64);
        let progress = (self.filter.frames_used() as f64 / frames).min(1.0);
        start + (end - start) * progress
    }

    /// One frame: measured joint positions and the frame's edges ([`Calibrator::frame_edges`]).
    /// The filter weighs its particles on it; when it used the frame, the online refinement
    /// runs its generations.
    pub fn observe(&mut self, measured: Vec<f64>, frame: FrameEdges) -> Result<FrameOutcome> {
        let (full, newest) = self.window_frames(measured, frame)?;
        // Scored before the calibration sees the frame: evidence it was not fitted to.
        let validated = match self.published_offsets().map(<[f64]>::to_vec) {
            Some(estimate) => Some(self.validate(&full, &estimate)?),
            None => None,
        };
        let slots = self.window.with_newest(&newest);
        let cap = self.distance_cap();
        self.filter.set_missing_edge_px(cap);
        let all: Vec<DistanceImage> =
            slots.iter().flat_map(|f| f.distances.iter().map(|d| d.clone().truncated(cap as f32))).collect();
        let mut guard = self.renderers.filter.lock().map_err(|_| CalibratorError::RendererPoisoned)?;
        guard.set_distances(&all)?;
        let (renderer, scoring, parts, offsets) = (&mut *guard, &mut self.scoring, &self.parts, &self.offsets);
        let outcome = self
            .filter
            .step(slots.len(), |particles, out| scoring.score(renderer, parts, offsets, &slots, particles, out))?;
        // The renderer is free for other calibrators from here.
        drop((slots, guard));
        if outcome.used {
            if let Some(validated) = validated {
                self.validation.push(validated, &self.settings.validation);
            }
            if self.keep_every > 0 && (self.filter.frames_used() - 1).is_multiple_of(self.keep_every) {
                self.kept.push(full);
                if self.kept.len() > self.settings.keep_at_most.max(1) {
                    let mut index = 0;
                    self.kept.retain(|_| {
                        index += 1;
                        index % 2 == 1
                    });
                    self.keep_every *= 2;
                }
            }
            self.window.push(newest);
            self.refine_online(cap)?;
            if self.filter.frames_used().is_multiple_of(INTERVALS_EVERY) {
                self.update_intervals()?;
            }
        }
        Ok(outcome)
    }

    /// The charged d̄ of the prior (zero offsets) and of `estimate` on `frame`, at full
    /// resolution and the fine distance cap: the validation gate's evidence.
    fn validate(&mut self, frame: &WindowFrame, estimate: &[f64]) -> Result<ValidatedFrame> {
        let cap = self.settings.truncate_px;
        let distances: Vec<DistanceImage> = frame.distances.iter().map(|d| d.clone().truncated(cap as f32)).collect();
        let mut renderer = self.renderers.validation.lock().map_err(|_| CalibratorError::RendererPoisoned)?;
        renderer.set_distances(&distances)?;
        let candidates = [vec![0.0; self.offsets.len()], estimate.to_vec()].concat();
        let mut sums = [ChamferSum::default(); VALIDATED.len()];
        self.scoring.score(&mut *renderer, &self.parts, &self.offsets, &[frame], &candidates, &mut sums)?;
        // Charged against each other: the one with more of the hand out of view, or less of
        // it in view, pays for what it does not show.
        let typical = (
            sums.iter().map(|s| s.edge_pixels).fold(0.0, f64::max),
            sums.iter().map(|s| s.edge_pixels - s.visible_pixels).fold(f64::INFINITY, f64::min),
        );
        let fraction = self.settings.filter.missing_edge_fraction;
        let [prior_px, estimate_px] = sums.map(|s| charged_mean(&s, typical, cap, fraction));
        Ok(ValidatedFrame { prior_px, estimate_px })
    }

    /// The intervals of the estimate published now, from at most [`INTERVAL_FRAMES`] of the
    /// kept frames at full resolution and the fine cap (frames where it shows no edge in the
    /// image left out); the prior's spread bounds them.
    fn update_intervals(&mut self) -> Result<()> {
        let Some(estimate) = self.published_offsets().map(<[f64]>::to_vec) else { return Ok(()) };
        if self.kept.len() < 2 {
            return Ok(());
        }
        let cap = self.settings.truncate_px;
        let points = intervals::design(&estimate, &self.prior_scale);
        let every = self.kept.len().div_ceil(INTERVAL_FRAMES);
        let frames: Vec<&WindowFrame> = self.kept.iter().step_by(every).collect();
        let mut renderer = self.frames_renderer(&frames, cap)?;
        let mut per_frame = vec![ChamferSum::default(); points.len() * frames.len()];
        self.scoring.score(&mut renderer, &self.parts, &self.offsets, &frames, &points.concat(), &mut per_frame)?;
        let sums: Vec<&[ChamferSum]> = per_frame.chunks_exact(frames.len()).collect();
        let fraction = self.settings.filter.missing_edge_fraction;
        let centre = sums[0];
        let terms: Option<Vec<Vec<FrameTerms>>> = sums
            .iter()
            .map(|point| {
                (0..frames.len())
                    .filter(|&f| centre[f].visible_pixels > 0.0)
                    .map(|f| {
                        // Charged against the estimate's own view of the frame.
                        let typical = (centre[f].edge_pixels, centre[f].edge_pixels - centre[f].visible_pixels);
                        let (distance, pixels) = charged_terms(&point[f], typical, cap, fraction)?;
                        Some(FrameTerms { distance, pixels })
                    })
                    .collect()
            })
            .collect();
        let prior_std = self.settings.filter.initial_spread_deg.to_radians();
        self.intervals = terms.and_then(|t| intervals::offset_std(&t, &self.prior_scale, prior_std));
        Ok(())
    }

    /// Each offset's standard deviation (radians) from the kept frames' disagreement, as last
    /// updated (every 20 used frames); `None` before the first update.
    pub fn intervals(&self) -> Option<&[f64]> {
        self.intervals.as_deref()
    }

    /// The validation gate's verdict on the estimate published now.
    pub fn verdict(&self) -> Verdict {
        self.validation.verdict(&self.settings.validation)
    }

    /// The frame at full resolution (kept for the refinement) and at the filter's (for the
    /// window), after checking it has one image per camera of the cameras' size.
    fn window_frames(&self, measured: Vec<f64>, frame: FrameEdges) -> Result<(WindowFrame, WindowFrame)> {
        let sizes_fit = frame.edges.len() == self.cameras.len()
            && frame.distances.len() == self.cameras.len()
            && self.cameras.iter().zip(frame.edges.iter().zip(&frame.distances)).all(|(c, (e, d))| {
                let size = (c.intrinsics.width, c.intrinsics.height);
                (e.width, e.height) == size && (d.width, d.height) == size
            });
        if !sizes_fit {
            return Err(CalibratorError::Input(format!(
                "a frame needs one edge map and one distance image per camera ({}), each of the camera's size",
                self.cameras.len()
            )));
        }
        let downscale = self.settings.filter_downscale;
        let coarse = frame.distances.iter().map(|d| d.downscaled(downscale)).collect();
        let newest = WindowFrame { measured: measured.clone(), distances: coarse, edges: frame.edges.clone() };
        let full = WindowFrame { measured, distances: frame.distances, edges: frame.edges };
        Ok((full, newest))
    }

    /// The online refinement's generations after a used frame.
    fn refine_online(&mut self, cap: f64) -> Result<()> {
        let Some(filter_offsets) = self.filter.estimate().map(|e| e.offsets.clone()) else { return Ok(()) };
        let Some(renderers) = &self.renderers.online else { return Ok(()) };
        if self.kept.is_empty() {
            return Ok(());
        }
        let mut narrow = renderers.narrow.lock().map_err(|_| CalibratorError::RendererPoisoned)?;
        let mut wide = renderers.wide.lock().map_err(|_| CalibratorError::RendererPoisoned)?;
        let (parts, offsets, kept) = (&self.parts, &self.offsets, &self.kept);
        self.online.after_frame(
            &mut *narrow,
            &mut *wide,
            parts,
            offsets,
            kept,
            &filter_offsets,
            cap,
            &mut self.scoring,
        )?;
        Ok(())
    }

    /// The online refinement's estimate; `None` before its first generation (or when it is
    /// off: [`OnlineConfig::frames`] 0).
    pub fn online_estimate(&self) -> Option<&OnlineEstimate> {
        self.online.estimate()
    }

    /// The offsets a calibration publishes after each frame: the online refinement's, or
    /// the filter's until the refinement has run (or when it is off); `None` before the
    /// first used frame.
    pub fn published_offsets(&self) -> Option<&[f64]> {
        match self.online.estimate() {
            Some(online) => Some(&online.offsets),
            None => self.filter.estimate().map(|e| e.offsets.as_slice()),
        }
    }
}
