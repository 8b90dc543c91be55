//! The particle filter over joint offsets (Vicente, Jamone, Bernardino, ICRA 2017): M
//! particles β⁽ᵐ⁾ approximate p(β | encoders, images). Each cycle weighs every particle by
//! exp(−λ·d̄) of its rendered edges against the images' distance transforms, resamples when
//! the weights degenerate, and jitters the particles with noise whose spread adapts.
//!
//! Unlike the source code: likelihoods stay in floating point (log space), the resampling
//! test compares the effective sample size with a fraction of M, the kernel-density argmax
//! tracks its running maximum, and M is chosen at run time.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::scoring::{ChamferSum, DistanceImage};

/// Settings; the defaults are the source authors' except where their offsets of up to 20°
/// need a wider initial spread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterConfig {
    pub particles: usize,
    /// Standard deviation of the initial offsets (degrees).
    pub initial_spread_deg: f64,
    /// Artificial noise: starting spread, bounds, and the factors applied after a cycle with
    /// and without resampling (degrees).
    pub noise_start_deg: f64,
    pub noise_min_deg: f64,
    pub noise_max_deg: f64,
    pub noise_shrink: f64,
    pub noise_grow: f64,
    /// Likelihood exp(−λ·d̄), d̄ in pixels (1/px: a pixel of fit is worth a factor e).
    pub lambda: f64,
    /// Cycles (weigh, resample, jitter) per frame.
    pub cycles: usize,
    /// Resample when the effective sample size falls below this fraction of M.
    pub resample_below: f64,
    /// Kernel density smoothing of the estimate: kernel width (degrees) and weight α.
    pub kde_sigma_deg: f64,
    pub kde_alpha: f64,
    /// A frame whose best particles show fewer model edge pixels (all cameras) is skipped.
    pub min_edge_pixels: f64,
    /// A particle showing fewer edge pixels than the median particle is charged this
    /// distance (pixels) for each missing one: otherwise pushing the hand out of the image
    /// or behind the arm hides its misfit and lowers d̄.
    pub missing_edge_px: f64,
    /// Offsets are kept within ± this (degrees): encoder offsets beyond it are not offsets.
    pub max_offset_deg: f64,
    pub seed: u64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        FilterConfig {
            particles: 200,
            initial_spread_deg: 10.0,
            noise_start_deg: 3.0,
            noise_min_deg: 0.04,
            noise_max_deg: 3.5,
            noise_shrink: 0.85,
            noise_grow: 1.2,
            lambda: 1.0,
            cycles: 3,
            resample_below: 0.5,
            kde_sigma_deg: 1.0,
            kde_alpha: 1.0,
            min_edge_pixels: 60.0,
            missing_edge_px: 10.0,
            max_offset_deg: 30.0,
            seed: 1,
        }
    }
}

impl FilterConfig {
    /// Fails with the name of the first setting that cannot work.
    pub fn check(&self) -> Result<(), FilterError> {
        let positive = [
            ("initial_spread_deg", self.initial_spread_deg),
            ("noise_start_deg", self.noise_start_deg),
            ("noise_min_deg", self.noise_min_deg),
            ("noise_max_deg", self.noise_max_deg),
            ("noise_shrink", self.noise_shrink),
            ("noise_grow", self.noise_grow),
            ("lambda", self.lambda),
            ("kde_sigma_deg", self.kde_sigma_deg),
            ("max_offset_deg", self.max_offset_deg),
        ];
        if let Some((name, v)) = positive.iter().find(|(_, v)| !(v.is_finite() && *v > 0.0)) {
            return Err(FilterError::Config(format!("{name} must be a positive number, got {v}")));
        }
        if self.particles < 2 {
            return Err(FilterError::Config(format!("particles must be at least 2, got {}", self.particles)));
        }
        if self.cycles == 0 {
            return Err(FilterError::Config("cycles must be at least 1".into()));
        }
        if self.noise_min_deg > self.noise_max_deg {
            return Err(FilterError::Config("noise_min_deg must not exceed noise_max_deg".into()));
        }
        if !(0.0..=1.0).contains(&self.resample_below) || !(self.kde_alpha >= 0.0) || !(self.min_edge_pixels >= 0.0) {
            return Err(FilterError::Config(
                "resample_below must be in [0, 1]; kde_alpha and min_edge_pixels ≥ 0".into(),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error("filter settings: {0}")]
    Config(String),
    #[error("{0}")]
    Input(String),
    #[error(transparent)]
    Score(#[from] crate::scoring::ScoreError),
    #[error(transparent)]
    Model(#[from] crate::model::ModelError),
}

/// What the filter believes after a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The particle with the highest kernel-density-smoothed weight (radians).
    pub offsets: Vec<f64>,
    /// Weighted mean and per-joint standard deviation of the particles (radians).
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// The Chamfer mean d̄ of the estimate's particle (pixels).
    pub chamfer_px: f64,
    /// In [0, 1]; falls as d̄ grows and as the particles disagree.
    pub confidence: f64,
}

/// What happened in one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameOutcome {
    /// False when the hand was not visible enough and the frame changed nothing.
    pub used: bool,
    /// Model edge pixels of the best particle in the frame's first cycle (all cameras).
    pub best_edge_pixels: f64,
    pub noise_deg: f64,
    pub resamples: usize,
}

/// The filter's whole state, for saving and restoring a session bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterSnapshot {
    pub config: FilterConfig,
    pub joints: usize,
    pub particles: Vec<f64>,
    pub log_weights: Vec<f64>,
    pub noise_rad: f64,
    pub rng_seed: [u8; 32],
    pub rng_stream: u64,
    pub rng_word_pos: u128,
    pub estimate: Option<Estimate>,
    pub frames_used: usize,
    pub frames_skipped: usize,
}

#[derive(Debug, Clone)]
pub struct ParticleFilter {
    config: FilterConfig,
    joints: usize,
    /// M × joints offsets, particle-major (radians).
    particles: Vec<f64>,
    log_weights: Vec<f64>,
    noise_rad: f64,
    rng: ChaCha8Rng,
    estimate: Option<Estimate>,
    frames_used: usize,
    frames_skipped: usize,
    /// Scratch reused every cycle.
    weights: Vec<f64>,
    chamfer: Vec<f64>,
}

/// A standard normal sample (Box–Muller), so the stream depends only on the seed.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl ParticleFilter {
    pub fn new(config: FilterConfig, joints: usize) -> Result<ParticleFilter, FilterError> {
        config.check()?;
        if joints == 0 {
            return Err(FilterError::Config("no joints to calibrate".into()));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let spread = config.initial_spread_deg.to_radians();
        let particles = (0..config.particles * joints).map(|_| spread * normal(&mut rng)).collect();
        Ok(ParticleFilter {
            config,
            joints,
            particles,
            log_weights: vec![0.0; config.particles],
            noise_rad: config.noise_start_deg.to_radians(),
            rng,
            estimate: None,
            frames_used: 0,
            frames_skipped: 0,
            weights: Vec::with_capacity(config.particles),
            chamfer: Vec::with_capacity(config.particles),
        })
    }

    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    pub fn joints(&self) -> usize {
        self.joints
    }

    /// The offsets of particle m (radians).
    pub fn particle(&self, m: usize) -> &[f64] {
        &self.particles[m * self.joints..(m + 1) * self.joints]
    }

    /// All particles, particle-major.
    pub fn particles(&self) -> &[f64] {
        &self.particles
    }

    pub fn estimate(&self) -> Option<&Estimate> {
        self.estimate.as_ref()
    }

    pub fn frames_used(&self) -> usize {
        self.frames_used
    }

    pub fn frames_skipped(&self) -> usize {
        self.frames_skipped
    }

    /// One frame: `cycles` times, `score` fills one [`ChamferSum`] per particle (summed over
    /// cameras) for the current particles; then weigh, estimate, resample, jitter.
    pub fn step(
        &mut self,
        mut score: impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError>,
    ) -> Result<FrameOutcome, FilterError> {
        let m = self.config.particles;
        let mut sums = vec![ChamferSum::default(); m];
        let mut outcome = FrameOutcome { used: true, best_edge_pixels: 0.0, noise_deg: 0.0, resamples: 0 };
        for cycle in 0..self.config.cycles {
            score(&self.particles, &mut sums)?;
            let mut counts: Vec<f64> = sums.iter().map(|s| s.edge_pixels).collect();
            counts.sort_by(f64::total_cmp);
            let typical = counts[m / 2];
            self.chamfer.clear();
            self.chamfer.extend(sums.iter().map(|s| {
                let missing = (typical - s.edge_pixels).max(0.0);
                let charged = ChamferSum {
                    weighted: s.weighted + missing * self.config.missing_edge_px,
                    edge_pixels: s.edge_pixels + missing,
                };
                if s.edge_pixels == 0.0 {
                    DistanceImage::MAX as f64
                } else {
                    charged.mean().map_or(DistanceImage::MAX as f64, |d| d.min(255.0))
                }
            }));
            if cycle == 0 {
                // The hand must be visible: judge by the best-fitting particles' edges.
                let best = (0..m).min_by(|&a, &b| self.chamfer[a].total_cmp(&self.chamfer[b])).unwrap_or(0);
                outcome.best_edge_pixels = sums[best].edge_pixels;
                if sums[best].edge_pixels < self.config.min_edge_pixels {
                    self.frames_skipped += 1;
                    outcome.used = false;
                    outcome.noise_deg = self.noise_rad.to_degrees();
                    return Ok(outcome);
                }
            }
            for (lw, d) in self.log_weights.iter_mut().zip(&self.chamfer) {
                *lw -= self.config.lambda * d;
            }
            self.normalise_weights();
            self.estimate = Some(self.compute_estimate());
            let ess = 1.0 / self.weights.iter().map(|w| w * w).sum::<f64>();
            if ess < self.config.resample_below * m as f64 {
                self.resample();
                outcome.resamples += 1;
                self.noise_rad *= self.config.noise_shrink;
            } else {
                self.noise_rad *= self.config.noise_grow;
            }
            self.noise_rad =
                self.noise_rad.clamp(self.config.noise_min_deg.to_radians(), self.config.noise_max_deg.to_radians());
            let bound = self.config.max_offset_deg.to_radians();
            for i in 0..self.particles.len() {
                self.particles[i] = (self.particles[i] + self.noise_rad * normal(&mut self.rng)).clamp(-bound, bound);
            }
        }
        self.frames_used += 1;
        outcome.noise_deg = self.noise_rad.to_degrees();
        Ok(outcome)
    }

    /// Weights from log-weights, normalised; log-weights re-centred so they never underflow.
    fn normalise_weights(&mut self) {
        let max = self.log_weights.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        for lw in &mut self.log_weights {
            *lw -= max;
        }
        self.weights.clear();
        self.weights.extend(self.log_weights.iter().map(|lw| lw.exp()));
        let total: f64 = self.weights.iter().sum();
        for w in &mut self.weights {
            *w /= total;
        }
    }

    /// Systematic resampling: one uniform draw, M evenly spaced pointers into the CDF.
    fn resample(&mut self) {
        let m = self.config.particles;
        let start: f64 = self.rng.random::<f64>() / m as f64;
        let mut chosen = Vec::with_capacity(m);
        let (mut i, mut cumulative) = (0, self.weights[0]);
        for k in 0..m {
            let pointer = start + k as f64 / m as f64;
            while pointer > cumulative && i + 1 < m {
                i += 1;
                cumulative += self.weights[i];
            }
            chosen.push(i);
        }
        let old = std::mem::take(&mut self.particles);
        self.particles =
            chosen.iter().flat_map(|&c| old[c * self.joints..(c + 1) * self.joints].iter().copied()).collect();
        self.log_weights.iter_mut().for_each(|lw| *lw = 0.0);
    }

    /// Eq. (the KDE estimate) of Vicente et al.: w'ᵢ = wᵢ + α·(1/M)·Σₘ wₘ·K(βᵢ, βₘ), argmax.
    fn compute_estimate(&self) -> Estimate {
        let (m, j) = (self.config.particles, self.joints);
        let inv_two_sigma2 = 1.0 / (2.0 * self.config.kde_sigma_deg.to_radians().powi(2));
        let (mut best, mut best_score) = (0, f64::NEG_INFINITY);
        for i in 0..m {
            let a = self.particle(i);
            let density: f64 = (0..m)
                .map(|k| {
                    let b = self.particle(k);
                    let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
                    self.weights[k] * (-d2 * inv_two_sigma2).exp()
                })
                .sum();
            let smoothed = self.weights[i] + self.config.kde_alpha * density / m as f64;
            if smoothed > best_score {
                best_score = smoothed;
                best = i;
            }
        }
        let mut mean = vec![0.0; j];
        for i in 0..m {
            for (acc, v) in mean.iter_mut().zip(self.particle(i)) {
                *acc += self.weights[i] * v;
            }
        }
        let mut std = vec![0.0; j];
        for i in 0..m {
            for ((acc, v), mu) in std.iter_mut().zip(self.particle(i)).zip(&mean) {
                *acc += self.weights[i] * (v - mu) * (v - mu);
            }
        }
        std.iter_mut().for_each(|s| *s = s.sqrt());
        let chamfer_px = self.chamfer[best];
        let rms_std_deg = (std.iter().map(|s| s * s).sum::<f64>() / j as f64).sqrt().to_degrees();
        // A fit of a few pixels and particles within a degree or so are confident.
        let confidence = (-chamfer_px / 8.0).exp() * (-rms_std_deg / 1.5).exp();
        Estimate { offsets: self.particle(best).to_vec(), mean, std, chamfer_px, confidence }
    }

    pub fn snapshot(&self) -> FilterSnapshot {
        FilterSnapshot {
            config: self.config,
            joints: self.joints,
            particles: self.particles.clone(),
            log_weights: self.log_weights.clone(),
            noise_rad: self.noise_rad,
            rng_seed: self.rng.get_seed(),
            rng_stream: self.rng.get_stream(),
            rng_word_pos: self.rng.get_word_pos(),
            estimate: self.estimate.clone(),
            frames_used: self.frames_used,
            frames_skipped: self.frames_skipped,
        }
    }

    /// Rebuilds a filter from a snapshot; checks that its sizes agree.
    pub fn restore(snapshot: FilterSnapshot) -> Result<ParticleFilter, FilterError> {
        snapshot.config.check()?;
        let m = snapshot.config.particles;
        if snapshot.joints == 0 || snapshot.particles.len() != m * snapshot.joints || snapshot.log_weights.len() != m {
            return Err(FilterError::Input("snapshot sizes do not match its particle and joint counts".into()));
        }
        if snapshot.particles.iter().chain(&snapshot.log_weights).any(|v| !v.is_finite())
            || !snapshot.noise_rad.is_finite()
        {
            return Err(FilterError::Input("snapshot holds non-finite values".into()));
        }
        let mut rng = ChaCha8Rng::from_seed(snapshot.rng_seed);
        rng.set_stream(snapshot.rng_stream);
        rng.set_word_pos(snapshot.rng_word_pos);
        Ok(ParticleFilter {
            config: snapshot.config,
            joints: snapshot.joints,
            particles: snapshot.particles,
            log_weights: snapshot.log_weights,
            noise_rad: snapshot.noise_rad,
            rng,
            estimate: snapshot.estimate,
            frames_used: snapshot.frames_used,
            frames_skipped: snapshot.frames_skipped,
            weights: Vec::with_capacity(m),
            chamfer: Vec::with_capacity(m),
        })
    }
}

/// Scores particles through a renderer-backed [`Scorer`](crate::scoring::Scorer): each
/// particle's offsets are added to the measured joints, every rendered link is posed in
/// every camera, and the per-camera sums are added up. Buffers are reused across calls.
#[derive(Debug, Default)]
pub struct ParticleScoring {
    q: Vec<f64>,
    poses: Vec<nalgebra::Isometry3<f32>>,
    views: Vec<ChamferSum>,
}

impl ParticleScoring {
    pub fn score(
        &mut self,
        scorer: &mut dyn crate::scoring::Scorer,
        parts: &crate::model::PartSet,
        offsets: &crate::model::JointOffsets,
        measured: &[f64],
        particles: &[f64],
        out: &mut [ChamferSum],
    ) -> Result<(), FilterError> {
        let joints = offsets.len();
        if joints == 0 || particles.len() != out.len() * joints {
            return Err(FilterError::Input(format!(
                "{} particle values for {} particles of {joints} joints",
                particles.len(),
                out.len()
            )));
        }
        if scorer.cameras() != parts.cameras() || scorer.parts() != parts.links.len() {
            return Err(FilterError::Input("the scorer and the rendered links disagree on cameras or parts".into()));
        }
        self.poses.clear();
        for beta in particles.chunks_exact(joints) {
            self.q.clear();
            self.q.extend_from_slice(measured);
            offsets.apply(&mut self.q, beta)?;
            parts.push_hypothesis(&self.q, &mut self.poses)?;
        }
        let cameras = parts.cameras();
        self.views.resize(out.len() * cameras, ChamferSum::default());
        scorer.score(&self.poses, &mut self.views)?;
        for (slot, views) in out.iter_mut().zip(self.views.chunks_exact(cameras)) {
            *slot = views.iter().fold(ChamferSum::default(), |a, v| ChamferSum {
                weighted: a.weighted + v.weighted,
                edge_pixels: a.edge_pixels + v.edge_pixels,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TRUTH_DEG: [f64; 7] = [-10.0, -10.0, 6.0, -7.0, -1.0, -20.0, 7.0];

    /// A stand-in for the renderer with a known optimum: d̄ grows by 2 px per degree of
    /// distance from the true offsets (about what a shoulder error does to the hand at
    /// 0.35 m with f = 257 px); `visible` false shows no edges at all.
    fn synthetic(visible: bool) -> impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError> {
        move |particles, out| {
            for (beta, slot) in particles.chunks_exact(7).zip(out.iter_mut()) {
                let error: f64 =
                    beta.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).powi(2)).sum::<f64>().sqrt();
                let edges = if visible { 400.0 } else { 0.0 };
                *slot = ChamferSum { weighted: edges * (0.8 + 2.0 * error), edge_pixels: edges };
            }
            Ok(())
        }
    }

    fn run(config: FilterConfig, frames: usize) -> ParticleFilter {
        let mut filter = ParticleFilter::new(config, 7).expect("filter");
        for _ in 0..frames {
            filter.step(synthetic(true)).expect("step");
        }
        filter
    }

    #[test]
    fn converges_to_the_known_optimum_of_a_synthetic_scorer() {
        // Offsets of up to 20° from an initial cloud around zero, in 60 frames, three seeds.
        for seed in 1..4 {
            let filter = run(FilterConfig { seed, ..Default::default() }, 60);
            let estimate = filter.estimate().expect("estimate");
            for (joint, (b, t)) in estimate.offsets.iter().zip(TRUTH_DEG).enumerate() {
                assert!((b.to_degrees() - t).abs() < 1.0, "seed {seed} joint {joint}: {:.2}° vs {t}°", b.to_degrees());
            }
            assert!(estimate.std.iter().all(|s| s.to_degrees() < 1.0), "the cloud has converged: {:?}", estimate.std);
            assert!(estimate.confidence > 0.3, "confidence {}", estimate.confidence);
            assert_eq!(filter.frames_used(), 60);
        }
    }

    #[test]
    fn the_same_seed_gives_bit_identical_results_and_another_seed_does_not() {
        let a = run(FilterConfig::default(), 5);
        let b = run(FilterConfig::default(), 5);
        assert_eq!(a.particles(), b.particles());
        assert_eq!(a.estimate(), b.estimate());
        let c = run(FilterConfig { seed: 2, ..Default::default() }, 5);
        assert_ne!(a.particles(), c.particles());
    }

    #[test]
    fn frames_without_the_hand_are_skipped_and_change_nothing() {
        let mut filter = run(FilterConfig::default(), 3);
        let before = filter.snapshot();
        for _ in 0..10 {
            let outcome = filter.step(synthetic(false)).expect("step");
            assert!(!outcome.used);
            assert_eq!(outcome.best_edge_pixels, 0.0);
        }
        let after = filter.snapshot();
        assert_eq!(after.particles, before.particles, "no collapse on empty views");
        assert_eq!(after.estimate, before.estimate);
        assert_eq!((after.frames_used, after.frames_skipped), (3, 10));
    }

    #[test]
    fn a_snapshot_restores_the_filter_bit_for_bit() {
        let mut original = run(FilterConfig::default(), 3);
        let snapshot = original.snapshot();
        let json = serde_json_roundtrip(&snapshot);
        let mut restored = ParticleFilter::restore(json).expect("restore");
        for _ in 0..3 {
            original.step(synthetic(true)).expect("step");
            restored.step(synthetic(true)).expect("step");
        }
        assert_eq!(original.snapshot(), restored.snapshot());
        let mut broken = snapshot.clone();
        broken.particles.pop();
        assert!(ParticleFilter::restore(broken).is_err());
    }

    fn serde_json_roundtrip(snapshot: &FilterSnapshot) -> FilterSnapshot {
        // TOML is the crate's text format; a round trip through it proves the snapshot serialises.
        let text = toml::to_string(snapshot).expect("serialise");
        toml::from_str(&text).expect("deserialise")
    }

    #[test]
    fn a_particle_with_no_edges_gets_the_worst_score_not_a_free_pass() {
        let mut filter =
            ParticleFilter::new(FilterConfig { particles: 4, cycles: 1, ..Default::default() }, 7).expect("filter");
        filter
            .step(|_, out| {
                out[0] = ChamferSum { weighted: 0.0, edge_pixels: 0.0 }; // out of view
                for s in &mut out[1..] {
                    *s = ChamferSum { weighted: 4000.0, edge_pixels: 200.0 }; // d̄ = 20 px
                }
                Ok(())
            })
            .expect("step");
        assert_eq!(filter.estimate().map(|e| e.chamfer_px), Some(20.0));
    }

    #[test]
    fn bad_settings_name_the_setting() {
        for (config, name) in [
            (FilterConfig { particles: 1, ..Default::default() }, "particles"),
            (FilterConfig { lambda: f64::NAN, ..Default::default() }, "lambda"),
            (FilterConfig { cycles: 0, ..Default::default() }, "cycles"),
            (FilterConfig { noise_min_deg: 5.0, ..Default::default() }, "noise_min_deg"),
        ] {
            let error = ParticleFilter::new(config, 7).expect_err("invalid").to_string();
            assert!(error.contains(name), "{error}");
        }
    }
}
