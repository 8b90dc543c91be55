//! Calibration as the CLI, the gRPC sessions and the servo experiment run it: each frame's
//! images become truncated distance transforms, the particle filter weighs its particles
//! over a window of frames on the GPU, and a sample of the used frames is kept so the
//! estimate can be refined over many arm poses at once.

use std::sync::{Arc, Mutex};

use bodyschema_model::{Camera, Intrinsics, JointOffsets, ModelError, PartSet};
use bodyschema_renderer::{AdapterReport, BatchRenderer, ChamferSum, DistanceImage, Gpu, RenderError, RendererOptions};

use super::{
    Estimate, FilterConfig, FilterError, FrameOutcome, FrameWindow, ParticleFilter, ParticleScoring, RefineConfig,
    Refined, WindowFrame, charged_mean, refine,
};
use crate::settings::first_not_positive;
use crate::vision::{self, EdgeOptions, Image8, VisionError};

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
        }
    }
}

/// A running calibration: the particle filter, its frame window, the renderer and the kept frames.
#[derive(Debug)]
pub struct Calibrator {
    gpu: Arc<Gpu>,
    parts: PartSet,
    cameras: Vec<Camera>,
    offsets: JointOffsets,
    settings: CalibratorSettings,
    filter: ParticleFilter,
    window: FrameWindow,
    /// One camera per window slot and camera, slot-major.
    renderer: SharedRenderer,
    scoring: ParticleScoring,
    kept: Vec<WindowFrame>,
    keep_every: usize,
}

/// What [`Calibrator::wide_search`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct WideSearch {
    /// The offsets the search found (radians), one per calibrated joint.
    pub offsets: Vec<f64>,
    /// CMA-ES generations run.
    pub generations: usize,
    /// d̄ over the kept frames at the fine cap, of the search's offsets and of the filter's
    /// estimate, both charged against the better of the two.
    pub chamfer_px: f64,
    /// The same for the filter's estimate (pixels).
    pub filter_chamfer_px: f64,
    /// The search's offsets fit better and replace the filter's estimate as the refinement's start.
    pub adopted: bool,
}

/// A filter at its prior and an empty frame window.
fn prior(settings: &CalibratorSettings, joints: usize) -> Result<(ParticleFilter, FrameWindow)> {
    // The missing-edge charge follows the distance cap, set before each frame (`observe`).
    let filter = ParticleFilter::new(settings.filter, joints)?;
    let window = FrameWindow::new(settings.window, settings.window_spacing)?;
    Ok((filter, window))
}

/// A renderer several calibrators can share: each frame takes it for its scoring, so the
/// sessions of a server use one set of GPU buffers per camera layout.
pub type SharedRenderer = Arc<Mutex<BatchRenderer>>;

/// How a calibrator's renderer scores: with a margin around each image wide enough that a
/// hand pushed out of view by a hypothesis still has its edges charged, not hidden.
fn scoring_options() -> RendererOptions {
    RendererOptions { margin_px: 48, ..RendererOptions::default() }
}

/// The intrinsics of every view a calibrator renders: each window slot × each camera.
fn window_intrinsics(cameras: &[Camera], window: usize) -> Vec<Intrinsics> {
    (0..window).flat_map(|_| cameras.iter().map(|c| c.intrinsics)).collect()
}

impl Calibrator {
    /// A renderer for calibrators of `parts` seen by `cameras` with a window of `window`.
    pub fn renderer_for(gpu: Arc<Gpu>, parts: &PartSet, cameras: &[Camera], window: usize) -> Result<SharedRenderer> {
        let intrinsics = window_intrinsics(cameras, window);
        Ok(Arc::new(Mutex::new(BatchRenderer::new(gpu, &parts.meshes, &intrinsics, scoring_options())?)))
    }

    /// A calibrator with a renderer of its own (see [`Calibrator::renderer_for`]).
    pub fn new(
        gpu: Arc<Gpu>,
        parts: PartSet,
        cameras: Vec<Camera>,
        offsets: JointOffsets,
        settings: CalibratorSettings,
    ) -> Result<Calibrator> {
        let renderer = Calibrator::renderer_for(gpu.clone(), &parts, &cameras, settings.window)?;
        Calibrator::with_renderer(gpu, renderer, parts, cameras, offsets, settings)
    }

    /// A calibrator on a renderer made by [`Calibrator::renderer_for`] with the same parts,
    /// cameras and window (possibly shared with others).
    pub fn with_renderer(
        gpu: Arc<Gpu>,
        renderer: SharedRenderer,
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
        let (filter, window) = prior(&settings, offsets.len())?;
        let expected = window_intrinsics(&cameras, settings.window);
        if renderer.lock().map_err(|_| CalibratorError::RendererPoisoned)?.intrinsics() != expected.as_slice() {
            return Err(CalibratorError::Input(
                "the renderer was made for other cameras or another window than this calibrator's".into(),
            ));
        }
        Ok(Calibrator {
            gpu,
            parts,
            cameras,
            offsets,
            keep_every: settings.keep_every,
            settings,
            filter,
            window,
            renderer,
            scoring: ParticleScoring::default(),
            kept: Vec::new(),
        })
    }

    /// Starts again from the prior: the filter, the window and the kept frames are cleared,
    /// the settings and the renderer kept.
    pub fn reset(&mut self) -> Result<()> {
        (self.filter, self.window) = prior(&self.settings, self.offsets.len())?;
        self.kept.clear();
        self.keep_every = self.settings.keep_every;
        Ok(())
    }

    /// Goes on from a filter state saved with `filter().to_json()` (after a restart): the
    /// particle cloud and its random stream come back; the frame window starts empty.
    pub fn restore_filter(&mut self, snapshot: &str) -> Result<()> {
        let filter = ParticleFilter::from_json(snapshot)?;
        if filter.config().particles != self.settings.filter.particles || filter.joints() != self.offsets.len() {
            return Err(CalibratorError::Input(format!(
                "the snapshot has {} particles of {} joints, the session {} of {}",
                filter.config().particles,
                filter.joints(),
                self.settings.filter.particles,
                self.offsets.len()
            )));
        }
        self.filter = filter;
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

    /// The truncated distance transforms of one frame's images (one per camera).
    pub fn distances(&self, images: &[Image8]) -> Result<Vec<DistanceImage>> {
        if images.len() != self.cameras.len() {
            return Err(CalibratorError::Input(format!("{} images for {} cameras", images.len(), self.cameras.len())));
        }
        images
            .iter()
            .zip(&self.cameras)
            .map(|(image, camera)| {
                let distances = vision::distance_to_edges(image, &self.settings.edges)
                    .map_err(|source| CalibratorError::Vision { camera: camera.name.clone(), source })?;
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

    /// One frame: measured joint positions and one distance image per camera.
    pub fn observe(&mut self, measured: Vec<f64>, distances: Vec<DistanceImage>) -> Result<FrameOutcome> {
        let newest = WindowFrame { measured, distances };
        let slots = self.window.with_newest(&newest);
        let cap = self.distance_cap();
        self.filter.set_missing_edge_px(cap);
        let all: Vec<DistanceImage> =
            slots.iter().flat_map(|f| f.distances.iter().map(|d| d.clone().truncated(cap as f32))).collect();
        let mut guard = self.renderer.lock().map_err(|_| CalibratorError::RendererPoisoned)?;
        guard.set_distances(&all)?;
        let (renderer, scoring, parts, offsets) = (&mut *guard, &mut self.scoring, &self.parts, &self.offsets);
        let outcome = self
            .filter
            .step(slots.len(), |particles, out| scoring.score(renderer, parts, offsets, &slots, particles, out))?;
        // The renderer is free for other calibrators from here.
        drop((slots, guard));
        if outcome.used {
            if self.keep_every > 0 && (self.filter.frames_used() - 1).is_multiple_of(self.keep_every) {
                self.kept.push(newest.clone());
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
        }
        Ok(outcome)
    }

    /// A wide search over all the kept frames, for when the filter settled in a wrong basin
    /// (large offsets put every early particle's hand far from the image's, and a basin
    /// that fits the first frames can hide the hand in the later ones): CMA-ES from the
    /// prior's centre with the prior's spread, on distances capped at the coarse cap, so
    /// outlines tens of pixels off still pull, each candidate charged against its
    /// generation's median. `None` with nothing kept or estimated yet, or `generations` 0.
    pub fn wide_search(&mut self, generations: usize, population: usize) -> Result<Option<WideSearch>> {
        let Some(estimate) = self.filter.estimate().map(|e| e.offsets.clone()) else { return Ok(None) };
        if self.kept.is_empty() || generations == 0 {
            return Ok(None);
        }
        let config = RefineConfig {
            iterations: 0,
            initial_step_deg: self.settings.filter.initial_spread_deg,
            // The refinement takes over from the scale it starts at.
            min_step_deg: RefineConfig::default().initial_step_deg,
            population,
            generations,
            charge_against_population: true,
            // Against a population of far-apart candidates, as the filter charges its cloud.
            missing_edge_fraction: self.settings.filter.missing_edge_fraction,
            ..RefineConfig::default()
        };
        let centre = vec![0.0; estimate.len()];
        let searched = self.descend(&centre, &[], &config, self.widest_cap())?;
        // Judged as the refinement will judge them, at the fine cap, each charged against the
        // better of the two: the more edges shown, the fewer beyond the image.
        let fine = self.settings.truncate_px;
        let sums = self.kept_sums(&[searched.offsets.clone(), estimate], fine)?;
        let outside = |s: &ChamferSum| s.edge_pixels - s.visible_pixels;
        let reference = (sums[0].edge_pixels.max(sums[1].edge_pixels), outside(&sums[0]).min(outside(&sums[1])));
        let [chamfer_px, filter_chamfer_px] =
            [0, 1].map(|k| charged_mean(&sums[k], reference, fine, self.settings.filter.missing_edge_fraction));
        Ok(Some(WideSearch {
            offsets: searched.offsets,
            generations: searched.generations,
            chamfer_px,
            filter_chamfer_px,
            adopted: chamfer_px < filter_chamfer_px,
        }))
    }

    /// [`refine`] over all the kept frames from `start` (the filter's estimate when `None`),
    /// along the joints and the cloud's principal axes. `None` when no frame is kept or
    /// nothing was estimated yet.
    pub fn refine(&mut self, start: Option<&[f64]>, config: &RefineConfig) -> Result<Option<Refined>> {
        let Some(estimate) = self.filter.estimate() else { return Ok(None) };
        if self.kept.is_empty() {
            return Ok(None);
        }
        let start = start.unwrap_or(&estimate.offsets).to_vec();
        let axes = self.filter.principal_axes();
        Ok(Some(self.descend(&start, &axes, config, self.settings.truncate_px)?))
    }

    /// A renderer of the kept frames with their distances capped at `cap` pixels.
    fn kept_renderer(&self, cap: f64) -> Result<BatchRenderer> {
        let intrinsics: Vec<_> = self.kept.iter().flat_map(|_| self.cameras.iter().map(|c| c.intrinsics)).collect();
        let mut renderer = BatchRenderer::new(self.gpu.clone(), &self.parts.meshes, &intrinsics, scoring_options())?;
        let distances: Vec<DistanceImage> =
            self.kept.iter().flat_map(|f| f.distances.iter().map(|d| d.clone().truncated(cap as f32))).collect();
        renderer.set_distances(&distances)?;
        Ok(renderer)
    }

    /// Each of `candidates`' sums over all the kept frames at the cap `cap`.
    fn kept_sums(&mut self, candidates: &[Vec<f64>], cap: f64) -> Result<Vec<ChamferSum>> {
        let mut renderer = self.kept_renderer(cap)?;
        let frames: Vec<&WindowFrame> = self.kept.iter().collect();
        let flat: Vec<f64> = candidates.concat();
        let mut per_frame = vec![ChamferSum::default(); candidates.len() * frames.len()];
        self.scoring.score(&mut renderer, &self.parts, &self.offsets, &frames, &flat, &mut per_frame)?;
        Ok(per_frame.chunks_exact(frames.len()).map(ChamferSum::total).collect())
    }

    /// [`refine`] over all the kept frames with their distances capped at `cap` pixels.
    fn descend(&mut self, start: &[f64], axes: &[Vec<f64>], config: &RefineConfig, cap: f64) -> Result<Refined> {
        let mut renderer = self.kept_renderer(cap)?;
        let frames: Vec<&WindowFrame> = self.kept.iter().collect();
        let config = RefineConfig { missing_edge_px: cap, seed: self.settings.filter.seed, ..*config };
        let (scoring, parts, offsets) = (&mut self.scoring, &self.parts, &self.offsets);
        let mut per_frame = Vec::new();
        let refined = refine(start, axes, &config, |candidates, out| {
            per_frame.resize(out.len() * frames.len(), ChamferSum::default());
            scoring.score(&mut renderer, parts, offsets, &frames, candidates, &mut per_frame)?;
            for (sum, views) in out.iter_mut().zip(per_frame.chunks_exact(frames.len())) {
                *sum = ChamferSum::total(views);
            }
            Ok(())
        })?;
        Ok(refined)
    }
}
