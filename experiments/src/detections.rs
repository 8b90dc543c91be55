//! Simulated stereo detections of objects, as the ASIMO paper's vision delivers them: at a
//! frame rate below the control rate, with pixel noise, dropouts, a latency of 150–210 ms,
//! and blobs that touch an image border labelled inaccurate. Each detection is triangulated
//! from the two images at the posture the images were taken in.

use nalgebra::{Point2, Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use bodyschema_calib::control::gaze::{GazeError, GazeModel};
use bodyschema_calib::decide::memory::Blob;
use bodyschema_calib::random::standard_normal;

/// A simulated object: a disc-like blob in the base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimObject {
    /// Its centre (m).
    pub position: Point3<f64>,
    /// Its principal axis (unit).
    pub axis: Vector3<f64>,
    /// Spreads σ1 ≥ σ2 (m).
    pub spread: [f64; 2],
}

impl SimObject {
    /// A ball-like object of radius 3 cm (σ = 1.5 cm) with a slight elongation along x.
    pub fn ball(position: Point3<f64>) -> SimObject {
        SimObject { position, axis: Vector3::x(), spread: [0.015, 0.013] }
    }
}

/// Settings of the simulated vision. The paper reports 12.5 frames/s and 150–210 ms of
/// latency; noise and dropout rates are ours.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DetectorConfig {
    /// Time between frames (s): 0.08, 12.5 frames/s.
    pub frame_period_s: f64,
    /// Latency range (s), drawn uniformly per frame.
    pub latency_s: [f64; 2],
    /// Standard deviation of each blob centre's pixel position (px): colour segmentation of
    /// a 3 cm ball at 0.3 m (about 50 px across) puts its centroid within about a pixel.
    pub pixel_noise_px: f64,
    /// Probability that a frame detects nothing (segmentation failure, motion blur).
    pub dropout: f64,
    /// Relative noise of the spreads.
    pub spread_noise: f64,
    /// Standard deviation of the principal axis' direction (rad).
    pub axis_noise_rad: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        DetectorConfig {
            frame_period_s: 0.08,
            latency_s: [0.15, 0.21],
            pixel_noise_px: 1.0,
            dropout: 0.1,
            spread_noise: 0.1,
            axis_noise_rad: 0.05,
        }
    }
}

/// The simulated stereo vision: call [`StereoDetector::step`] every control cycle.
#[derive(Debug, Clone)]
pub struct StereoDetector {
    config: DetectorConfig,
    rng: ChaCha8Rng,
    next_frame_s: f64,
    /// Blobs taken but not yet delivered, with their arrival times.
    pending: Vec<(f64, Blob)>,
}

impl StereoDetector {
    /// A detector whose first frame is taken at time 0.
    pub fn new(config: DetectorConfig, seed: u64) -> StereoDetector {
        StereoDetector { config, rng: ChaCha8Rng::seed_from_u64(seed), next_frame_s: 0.0, pending: Vec::new() }
    }

    /// The settings.
    pub fn config(&self) -> &DetectorConfig {
        &self.config
    }

    /// At `now_s`, with the robot at `q`: takes a frame if one is due (of `object`, `None`
    /// while it is occluded) and returns the blobs whose latency has passed, oldest first.
    pub fn step(
        &mut self,
        gaze: &GazeModel,
        q: &[f64],
        now_s: f64,
        object: Option<&SimObject>,
    ) -> Result<Vec<Blob>, GazeError> {
        while self.next_frame_s <= now_s + 1e-9 {
            let time_s = self.next_frame_s;
            self.next_frame_s += self.config.frame_period_s;
            // The noise is drawn for every frame, seen or not, so that what one experiment
            // sees does not shift the noise of the frames after it.
            let dropped = self.rng.random::<f64>() < self.config.dropout;
            let latency = self.rng.random_range(self.config.latency_s[0]..=self.config.latency_s[1]);
            let noise: [f64; 4] = std::array::from_fn(|_| standard_normal(&mut self.rng) * self.config.pixel_noise_px);
            let axis_noise = Vector3::from_fn(|_, _| standard_normal(&mut self.rng) * self.config.axis_noise_rad);
            let spread_noise: [f64; 2] =
                std::array::from_fn(|_| 1.0 + standard_normal(&mut self.rng) * self.config.spread_noise);
            let (Some(object), false) = (object, dropped) else { continue };
            let Some(seen) = gaze.stereo_pixels(q, &object.position)? else { continue };
            if !seen.iter().all(|(px, intrinsics, _)| intrinsics.contains(px)) {
                continue;
            }
            // A region whose extent (±2σ1 in pixels) reaches a border is cut by it.
            let accurate = seen.iter().all(|(px, i, depth)| {
                let radius = 2.0 * object.spread[0] * i.fx / depth.max(1e-3);
                px.x >= radius && px.y >= radius && px.x <= i.width as f64 - radius && px.y <= i.height as f64 - radius
            });
            let [(left, _, _), (right, _, _)] = seen;
            let left = Point2::new(left.x + noise[0], left.y + noise[1]);
            let right = Point2::new(right.x + noise[2], right.y + noise[3]);
            let Some(position) = gaze.triangulate(q, &left, &right)? else { continue };
            let axis = (object.axis + axis_noise).try_normalize(1e-9).unwrap_or(object.axis);
            let spread = [object.spread[0] * spread_noise[0].max(0.1), object.spread[1] * spread_noise[1].max(0.1)];
            self.pending.push((time_s + latency, Blob { time_s, position, axis, spread, accurate }));
        }
        let mut arrived: Vec<Blob> = Vec::new();
        self.pending.retain(|(arrival, blob)| {
            if *arrival <= now_s + 1e-9 {
                arrived.push(*blob);
                false
            } else {
                true
            }
        });
        arrived.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        Ok(arrived)
    }
}
