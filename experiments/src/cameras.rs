//! The simulated cameras: shaded colour renders of the robot's rendered links over a
//! cluttered wall, each pixel averaging 3×3 sub-pixels, blurred, with sensor noise (what
//! `simulate` writes and the servo experiment sees).

use std::sync::Arc;

use bodyschema_model::{Camera, Intrinsics, ModelError, PartSet, Robot};
use bodyschema_renderer::{BatchRenderer, Gpu, RenderError, RendererOptions};
use rand::SeedableRng;

use super::images::{camera_image, cluttered_background};
use bodyschema_calib::vision::Image8;

/// What stops the simulator; each names the setting or part at fault.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The settings cannot work; the message names the setting.
    #[error("simulator settings: {0}")]
    Settings(String),
    /// The robot model failed (an unknown link, wrong joint positions).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The renderer could not be made or failed.
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The head's gaze could not be made from the profile.
    #[error(transparent)]
    Gaze(#[from] bodyschema_calib::control::gaze::GazeError),
}

/// Sub-pixels per pixel in each direction of the simulated cameras' renders.
const SUB_PIXELS: u32 = 3;

/// The intrinsics of an image `samples` times finer in each direction (the pixel origin at
/// the top-left corner, so everything scales alike).
fn supersampled(k: &Intrinsics, samples: u32) -> Intrinsics {
    let s = samples as f64;
    Intrinsics {
        width: k.width.saturating_mul(samples),
        height: k.height.saturating_mul(samples),
        fx: k.fx * s,
        fy: k.fy * s,
        cx: k.cx * s,
        cy: k.cy * s,
    }
}

/// The robot's cameras as a simulated camera sees it.
#[derive(Debug)]
pub struct CameraSimulator {
    parts: PartSet,
    colours: Vec<[f32; 3]>,
    renderer: BatchRenderer,
    backgrounds: Vec<Vec<u8>>,
    noise: f64,
    noise_rng: rand_chacha::ChaCha8Rng,
    poses: Vec<nalgebra::Isometry3<f32>>,
}

impl CameraSimulator {
    /// The links at or below `links_from` seen by `cameras` over a wall of `clutter` (0: a
    /// plain grey wall, 1: a dense wall of shapes and lines) with Gaussian sensor noise of
    /// `noise` grey levels; the wall and the noise are drawn from `seed`.
    pub fn new<S: AsRef<str>>(
        gpu: Arc<Gpu>,
        robot: &Robot,
        cameras: &[Camera],
        links_from: &[S],
        clutter: f64,
        noise: f64,
        seed: u64,
    ) -> Result<CameraSimulator, SimError> {
        if !(noise >= 0.0 && noise.is_finite()) {
            return Err(SimError::Settings(format!("noise must be a non-negative number of grey levels, got {noise}")));
        }
        if !(0.0..=10.0).contains(&clutter) {
            return Err(SimError::Settings(format!("clutter must be between 0 and 10, got {clutter}")));
        }
        let parts = PartSet::below(robot, cameras, links_from)?;
        let colours: Vec<[f32; 3]> = parts
            .links
            .iter()
            .map(|&l| {
                robot
                    .meshes()
                    .iter()
                    .find(|m| m.link == l)
                    .and_then(|m| m.color)
                    .map_or([0.8; 3], |c| [c[0], c[1], c[2]])
            })
            .collect();
        let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
        let fine: Vec<_> = intrinsics.iter().map(|k| supersampled(k, SUB_PIXELS)).collect();
        let renderer = BatchRenderer::new(gpu, &parts.meshes, &fine, RendererOptions::default())?;
        let backgrounds = intrinsics
            .iter()
            .enumerate()
            .map(|(c, k)| cluttered_background(k.width, k.height, clutter, seed * 31 + c as u64))
            .collect();
        let noise_rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        Ok(CameraSimulator { parts, colours, renderer, backgrounds, noise, noise_rng, poses: Vec::new() })
    }

    /// The rendered links, posed in the cameras.
    pub fn parts(&self) -> &PartSet {
        &self.parts
    }

    /// One RGB image per camera of the robot at real joint positions `q`.
    pub fn images(&mut self, q: &[f64]) -> Result<Vec<Image8>, SimError> {
        self.poses.clear();
        self.parts.push_hypothesis(q, &mut self.poses)?;
        let views = self.renderer.render_images(&self.poses, true)?;
        let images = views
            .iter()
            .zip(&self.backgrounds)
            .map(|(view, background)| {
                let ids = view.part_ids();
                let covered: Vec<bool> = ids.iter().map(|&id| id != 0).collect();
                let rgb: Vec<[u8; 3]> = ids
                    .iter()
                    .zip(view.shaded())
                    .map(|(&id, &shade)| {
                        let colour = self.colours.get((id as usize).wrapping_sub(1)).copied().unwrap_or([0.0; 3]);
                        colour.map(|c| (c * shade as f32).min(255.0) as u8)
                    })
                    .collect();
                let data = camera_image(
                    view.width / SUB_PIXELS,
                    view.height / SUB_PIXELS,
                    SUB_PIXELS,
                    background,
                    &rgb,
                    &covered,
                    self.noise,
                    &mut self.noise_rng,
                );
                Image8 { width: view.width / SUB_PIXELS, height: view.height / SUB_PIXELS, channels: 3, data }
            })
            .collect();
        Ok(images)
    }
}
