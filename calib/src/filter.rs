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

/// The default [`FilterConfig::missing_edge_fraction`].
pub const DEFAULT_MISSING_EDGE_FRACTION: f64 = 0.5;

fn default_missing_edge_fraction() -> f64 {
    DEFAULT_MISSING_EDGE_FRACTION
}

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
    /// A particle showing fewer edge pixels than `missing_edge_fraction` of the median
    /// particle's is charged this distance (pixels) for each missing one: otherwise pushing
    /// the hand out of the image or behind the arm hides its misfit and lowers d̄. The
    /// fraction leaves alone the differences a pose makes anyway (a hand turned edge-on
    /// shows fewer edges than one seen flat); charging those too favours hypotheses that
    /// look bigger, which is how a wrist pitched 20° toward the camera used to win.
    pub missing_edge_px: f64,
    #[serde(default = "default_missing_edge_fraction")]
    pub missing_edge_fraction: f64,
    /// Offsets are kept within ± this (degrees): encoder offsets beyond it are not offsets.
    pub max_offset_deg: f64,
    /// A cycle never leaves fewer than this fraction of M effective particles: λ is lowered
    /// for that cycle when it would (0: λ stays fixed).
    pub min_ess: f64,
    /// Each joint's jitter is this times the cloud's spread in it (h of Liu and West's
    /// kernel shrinkage, which keeps the cloud's variance), within [noise_min, the schedule's
    /// noise]; 0: every joint gets the schedule's noise and no shrinkage.
    pub jitter_of_spread: f64,
    /// On the first frame that shows the hand, this many times M draws from the prior are
    /// scored and the M best start the filter (1 or 0: the M draws alone).
    #[serde(default)]
    pub screening: usize,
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
            missing_edge_fraction: DEFAULT_MISSING_EDGE_FRACTION,
            max_offset_deg: 30.0,
            min_ess: 0.3,
            jitter_of_spread: 0.3,
            screening: 8,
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
        if !(0.0..1.0).contains(&self.min_ess) {
            return Err(FilterError::Config(format!("min_ess must be in [0, 1), got {}", self.min_ess)));
        }
        if !(0.0..1.0).contains(&self.jitter_of_spread) {
            return Err(FilterError::Config(format!(
                "jitter_of_spread must be in [0, 1), got {}",
                self.jitter_of_spread
            )));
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
    /// The smallest likelihood sharpness a cycle used (λ unless tempered), per pixel.
    pub lambda: f64,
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
    pub typical_edges: f64,
    #[serde(default)]
    pub typical_outside: f64,
    pub frames_used: usize,
    pub frames_skipped: usize,
}

/// The filter's whole state serialises ([`ParticleFilter::to_json`]), so a service can resume
/// a session after a restart exactly where it was, random stream included.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ParticleFilter {
    config: FilterConfig,
    joints: usize,
    /// M × joints offsets, particle-major (radians).
    particles: Vec<f64>,
    log_weights: Vec<f64>,
    noise_rad: f64,
    rng: ChaCha8Rng,
    estimate: Option<Estimate>,
    /// The median particle's edge pixels in the last cycle (the missing-edge charge's base).
    typical_edges: f64,
    /// The median particle's edge pixels beyond the image (a renderer's margin).
    #[serde(default)]
    typical_outside: f64,
    frames_used: usize,
    frames_skipped: usize,
    /// The normalised weights of the last cycle.
    weights: Vec<f64>,
    /// Scratch reused every cycle.
    #[serde(skip)]
    chamfer: Vec<f64>,
}

/// Each particle's sums added over its window slots.
fn window_sums(per_slot: &[ChamferSum], slots: usize) -> Vec<ChamferSum> {
    per_slot.chunks_exact(slots).map(ChamferSum::total).collect()
}

/// A standard normal sample (Box–Muller), so the stream depends only on the seed.
fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

impl ParticleFilter {
    /// The state as JSON (particles, weights, noise, random stream, estimate).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Restores a state written by [`ParticleFilter::to_json`], checking its sizes.
    pub fn from_json(text: &str) -> Result<ParticleFilter, FilterError> {
        let filter: ParticleFilter =
            serde_json::from_str(text).map_err(|e| FilterError::Config(format!("filter snapshot: {e}")))?;
        let m = filter.config.particles;
        if filter.particles.len() != m * filter.joints || filter.log_weights.len() != m {
            return Err(FilterError::Config(format!(
                "filter snapshot: {} offsets and {} weights for {m} particles of {} joints",
                filter.particles.len(),
                filter.log_weights.len(),
                filter.joints
            )));
        }
        Ok(filter)
    }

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
            typical_edges: 0.0,
            typical_outside: 0.0,
            frames_used: 0,
            frames_skipped: 0,
            weights: Vec::with_capacity(config.particles),
            chamfer: Vec::with_capacity(config.particles),
        })
    }

    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    /// Changes the missing-edge charge from the next frame on (it follows the distance cap
    /// when the cap changes over a run).
    pub fn set_missing_edge_px(&mut self, px: f64) {
        if px.is_finite() && px >= 0.0 {
            self.config.missing_edge_px = px;
        }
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

    /// The principal axes of the particle cloud (eigenvectors of its weighted covariance),
    /// the widest first: the directions the images have pinned down least.
    pub fn principal_axes(&self) -> Vec<Vec<f64>> {
        let Some(estimate) = &self.estimate else { return Vec::new() };
        let j = self.joints;
        let m = self.config.particles;
        let mut covariance = nalgebra::DMatrix::<f64>::zeros(j, j);
        let uniform = 1.0 / m as f64;
        for i in 0..m {
            let w = self.weights.get(i).copied().unwrap_or(uniform);
            let d =
                nalgebra::DVector::from_iterator(j, self.particle(i).iter().zip(&estimate.mean).map(|(v, mu)| v - mu));
            covariance += &d * d.transpose() * w;
        }
        let eigen = covariance.symmetric_eigen();
        let mut order: Vec<usize> = (0..j).collect();
        order.sort_by(|&a, &b| eigen.eigenvalues[b].total_cmp(&eigen.eigenvalues[a]));
        order.iter().map(|&k| eigen.eigenvectors.column(k).iter().copied().collect()).collect()
    }

    pub fn frames_used(&self) -> usize {
        self.frames_used
    }

    pub fn frames_skipped(&self) -> usize {
        self.frames_skipped
    }

    /// One frame: `cycles` times, `score` fills, for the current particles, `slots`
    /// [`ChamferSum`]s per particle (particle-major, each summed over cameras): slot 0 is the
    /// newest frame, the others earlier frames of a [`FrameWindow`]. A particle is weighed by
    /// its d̄ over all slots; whether the frame is used is judged on slot 0 alone. Then
    /// estimate, resample, jitter.
    pub fn step(
        &mut self,
        slots: usize,
        mut score: impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError>,
    ) -> Result<FrameOutcome, FilterError> {
        if slots == 0 {
            return Err(FilterError::Input("a frame needs at least one slot to score".into()));
        }
        let m = self.config.particles;
        let mut per_slot = vec![ChamferSum::default(); m * slots];
        let mut outcome = FrameOutcome {
            used: true,
            best_edge_pixels: 0.0,
            noise_deg: 0.0,
            resamples: 0,
            lambda: self.config.lambda,
        };
        if self.frames_used == 0 && self.config.screening > 1 && !self.screen(slots, &mut score, &mut outcome)? {
            return Ok(outcome);
        }
        for cycle in 0..self.config.cycles {
            score(&self.particles, &mut per_slot)?;
            let sums = window_sums(&per_slot, slots);
            (self.typical_edges, self.typical_outside) = typical_counts(&sums);
            self.chamfer = sums.iter().map(|s| self.charged_mean(s)).collect();
            if cycle == 0 {
                // The hand must be visible: judge by the best-fitting particles' edges.
                let best = (0..m).min_by(|&a, &b| self.chamfer[a].total_cmp(&self.chamfer[b])).unwrap_or(0);
                if !self.hand_visible(per_slot[best * slots].visible_pixels, &mut outcome) {
                    return Ok(outcome);
                }
            }
            let best_d = self.chamfer.iter().copied().fold(f64::INFINITY, f64::min);
            let lambda = self.tempered_lambda(best_d);
            outcome.lambda = outcome.lambda.min(lambda);
            for (lw, d) in self.log_weights.iter_mut().zip(&self.chamfer) {
                *lw -= lambda * (d - best_d);
            }
            self.normalise_weights();
            let estimate = self.compute_estimate();
            let jitter = self.jitter_factor(&estimate.mean);
            self.estimate = Some(estimate);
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
            let h = self.config.jitter_of_spread;
            let shrink = (1.0 - h * h).sqrt();
            let mean = self.estimate.as_ref().map(|e| e.mean.clone()).unwrap_or_default();
            let joints = self.joints;
            let mut z = vec![0.0; joints];
            for particle in self.particles.chunks_exact_mut(joints) {
                z.iter_mut().for_each(|v| *v = normal(&mut self.rng));
                for r in 0..joints {
                    let centre = if h > 0.0 { shrink * particle[r] + (1.0 - shrink) * mean[r] } else { particle[r] };
                    let noise: f64 = match &jitter {
                        Some(l) => (0..=r).map(|c| l[(r, c)] * z[c]).sum(),
                        None => self.noise_rad * z[r],
                    };
                    particle[r] = (centre + noise).clamp(-bound, bound);
                }
            }
        }
        self.frames_used += 1;
        outcome.noise_deg = self.noise_rad.to_degrees();
        Ok(outcome)
    }

    /// Screening of the prior on the first frame that shows the hand: `screening`·M
    /// offsets (the M particles and fresh draws from the prior) are scored on the frame and
    /// the M that fit it best become the particles. Why: M draws leave a 7-joint prior
    /// sparsely covered, and the filter then settles in whichever basin its few good
    /// draws lie in (a wrist pitch off by 20° that the shoulder makes up for fits far
    /// better than the truth's neighbourhood when no particle is near the truth). `false`
    /// when the hand is not visible enough: the frame is skipped and the particles stay.
    fn screen(
        &mut self,
        slots: usize,
        score: &mut impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError>,
        outcome: &mut FrameOutcome,
    ) -> Result<bool, FilterError> {
        let (m, j) = (self.config.particles, self.joints);
        let n = m * self.config.screening;
        let spread = self.config.initial_spread_deg.to_radians();
        let bound = self.config.max_offset_deg.to_radians();
        let mut candidates = self.particles.clone();
        candidates.extend((0..(n - m) * j).map(|_| (spread * normal(&mut self.rng)).clamp(-bound, bound)));
        let mut per_slot = vec![ChamferSum::default(); n * slots];
        score(&candidates, &mut per_slot)?;
        let sums = window_sums(&per_slot, slots);
        (self.typical_edges, self.typical_outside) = typical_counts(&sums);
        let chamfer: Vec<f64> = sums.iter().map(|s| self.charged_mean(s)).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| chamfer[a].total_cmp(&chamfer[b]));
        if !self.hand_visible(per_slot[order[0] * slots].visible_pixels, outcome) {
            return Ok(false);
        }
        self.particles = order[..m].iter().flat_map(|&c| candidates[c * j..(c + 1) * j].iter().copied()).collect();
        self.log_weights.iter_mut().for_each(|lw| *lw = 0.0);
        Ok(true)
    }

    /// The Cholesky factor L of the jitter's covariance h²·Σ + σ_min²·I, Σ the weighted
    /// covariance of the cloud (Liu and West's kernel), scaled down so that no joint's
    /// spread exceeds the schedule's noise; `None` when the jitter is the schedule's alone.
    ///
    /// Why the full covariance: the offsets the images leave open are combinations of
    /// joints (a shoulder yaw undone by a wrist yaw), so the cloud lies along a slanted
    /// valley; jitter shaped like the cloud moves along it, jitter per joint mostly leaves it.
    fn jitter_factor(&self, mean: &[f64]) -> Option<nalgebra::DMatrix<f64>> {
        let h = self.config.jitter_of_spread;
        if h <= 0.0 {
            return None;
        }
        let j = self.joints;
        let mut covariance = nalgebra::DMatrix::<f64>::zeros(j, j);
        for (m, w) in self.weights.iter().enumerate() {
            let d: Vec<f64> = self.particle(m).iter().zip(mean).map(|(v, mu)| v - mu).collect();
            for r in 0..j {
                for c in 0..=r {
                    covariance[(r, c)] += w * d[r] * d[c];
                }
            }
        }
        let floor = self.config.noise_min_deg.to_radians().powi(2);
        let mut largest: f64 = 0.0;
        for r in 0..j {
            for c in 0..r {
                covariance[(c, r)] = covariance[(r, c)];
            }
            largest = largest.max(h * h * covariance[(r, r)]);
        }
        let cap = self.noise_rad * self.noise_rad;
        let scale = if largest > cap { cap / largest } else { 1.0 };
        let shaped = covariance * (h * h * scale) + nalgebra::DMatrix::identity(j, j) * floor;
        shaped.cholesky().map(|c| c.l())
    }

    /// λ, lowered when exp(−λ·d̄) would leave fewer than `min_ess`·M effective particles:
    /// then one cycle would throw away nearly all the cloud on the evidence of one frame,
    /// before the other offsets have been seen from other poses (adaptive tempering, as in
    /// sequential Monte Carlo samplers). The frames come back in later windows, so what
    /// tempering holds back is not lost. Found by bisection on the effective sample size.
    fn tempered_lambda(&self, best_d: f64) -> f64 {
        let lambda = self.config.lambda;
        let target = self.config.min_ess * self.config.particles as f64;
        let ess = |lambda: f64| {
            let logs = self.log_weights.iter().zip(&self.chamfer).map(|(lw, d)| lw - lambda * (d - best_d));
            let max = logs.clone().fold(f64::NEG_INFINITY, f64::max);
            let (sum, sum2) = logs.fold((0.0, 0.0), |(a, b), l| {
                let w = (l - max).exp();
                (a + w, b + w * w)
            });
            sum * sum / sum2
        };
        if self.config.min_ess <= 0.0 || ess(lambda) >= target {
            return lambda;
        }
        let (mut lo, mut hi) = (0.0, lambda);
        for _ in 0..40 {
            let mid = 0.5 * (lo + hi);
            if ess(mid) >= target { lo = mid } else { hi = mid }
        }
        lo
    }

    /// Whether the best particle's `visible` edge pixels (newest frame) show the hand well
    /// enough to use the frame; when not, the frame is counted and reported as skipped.
    fn hand_visible(&mut self, visible: f64, outcome: &mut FrameOutcome) -> bool {
        outcome.best_edge_pixels = visible;
        if visible >= self.config.min_edge_pixels {
            return true;
        }
        self.frames_skipped += 1;
        outcome.used = false;
        outcome.noise_deg = self.noise_rad.to_degrees();
        false
    }

    /// A particle's window sum scored against the cloud's median particle (see
    /// [`charged_mean`]).
    fn charged_mean(&self, sum: &ChamferSum) -> f64 {
        charged_mean(
            sum,
            (self.typical_edges, self.typical_outside),
            self.config.missing_edge_px,
            self.config.missing_edge_fraction,
        )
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
            typical_edges: self.typical_edges,
            typical_outside: self.typical_outside,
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
            typical_edges: snapshot.typical_edges,
            typical_outside: snapshot.typical_outside,
            frames_used: snapshot.frames_used,
            frames_skipped: snapshot.frames_skipped,
            weights: Vec::with_capacity(m),
            chamfer: Vec::with_capacity(m),
        })
    }
}

/// The median of the sums' edge pixels, and of their edge pixels beyond the image.
fn typical_counts(sums: &[ChamferSum]) -> (f64, f64) {
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(0.0)
    };
    (
        median(sums.iter().map(|s| s.edge_pixels).collect()),
        median(sums.iter().map(|s| s.edge_pixels - s.visible_pixels).collect()),
    )
}

/// d̄ over a hypothesis's edges inside the image, charged `charge_px` for each edge pixel
/// it has beyond the image more than the typical hypothesis (`typical` = its edge pixels
/// in all and beyond the image), and for each it shows fewer in all than `fraction` of the
/// typical. The first charge is for moving the hand out of view, the second for hiding it
/// behind the arm: either would otherwise hide its misfit. What lies beyond the image for
/// every hypothesis alike (the upper arm below the border) is not charged. No edge in the
/// image, uncharged, scores the worst.
pub fn charged_mean(sum: &ChamferSum, typical: (f64, f64), charge_px: f64, fraction: f64) -> f64 {
    let worst = DistanceImage::MAX as f64;
    let outside = sum.edge_pixels - sum.visible_pixels;
    let moved_out = (outside - typical.1).max(0.0);
    let hidden = (fraction * typical.0 - sum.edge_pixels).max(0.0);
    let charged = moved_out + hidden;
    let pixels = sum.visible_pixels + charged;
    if sum.visible_pixels <= 0.0 || pixels <= 0.0 {
        return worst;
    }
    ((sum.weighted + charged * charge_px) / pixels).min(worst)
}

/// Settings of [`polish`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PolishConfig {
    /// Steps at most.
    pub iterations: usize,
    /// The probe spacing starts here and halves after each step that finds nothing
    /// better, down to the smallest (degrees).
    pub initial_step_deg: f64,
    pub min_step_deg: f64,
    /// The missing-edge charge, as in [`FilterConfig::missing_edge_px`] and
    /// [`FilterConfig::missing_edge_fraction`] (the start's edge pixels are the reference).
    /// The polish charges every edge its start shows and a candidate hides (fraction 1):
    /// its start is one hypothesis near the answer, not a cloud of poses that differ in
    /// how much outline they show, and any edge it may hide for free is an edge whose
    /// misfit it may hide (a hand whose outline the camera barely shows turns to show less).
    pub missing_edge_px: f64,
    pub missing_edge_fraction: f64,
    /// Offsets are kept within ± this (degrees).
    pub max_offset_deg: f64,
    /// Before the pattern search: CMA-ES generations of this many candidates, from a
    /// spread of `initial_step_deg` until it falls below `min_step_deg` (0: none).
    pub population: usize,
    pub generations: usize,
    /// The CMA-ES stage charges missing and moved-out edges against each generation's
    /// median candidate (as the filter does against its cloud's) instead of the start:
    /// for a search whose start is far off, whose hand may be out of view.
    #[serde(default)]
    pub charge_against_population: bool,
    pub seed: u64,
}

impl Default for PolishConfig {
    fn default() -> Self {
        PolishConfig {
            iterations: 60,
            initial_step_deg: 2.0,
            min_step_deg: 0.05,
            missing_edge_px: 10.0,
            missing_edge_fraction: 1.0,
            max_offset_deg: 30.0,
            population: 16,
            generations: 80,
            charge_against_population: false,
            seed: 1,
        }
    }
}

/// What [`polish`] reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polished {
    pub offsets: Vec<f64>,
    /// d̄ over all the frames scored, at the start and at the end (pixels).
    pub start_chamfer_px: f64,
    pub chamfer_px: f64,
    /// CMA-ES generations, then pattern-search steps.
    pub generations: usize,
    pub iterations: usize,
}

/// Multiples of the probe spacing tried along the estimated descent direction.
const POLISH_LINE: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// A pattern search on d̄ over many frames at once, from the filter's estimate. Each step
/// scores, in one batch, the offsets ± the probe spacing along every joint's axis and every
/// extra direction (the filter's cloud's principal axes: the valley's slant), and points
/// along the descent direction the joints' probes give; it moves to the best if that improves d̄ and
/// halves the spacing if not. `score` fills one sum per candidate (candidate-major
/// offsets), added over all the frames it scores.
///
/// Why: summed over many arm poses, d̄ has one broad valley around the true offsets, but
/// its floor is flat in some directions (a wrist roll barely moves the outline) and rough
/// at the scale of a pixel. The filter, seeing a few frames at a time, finds the valley and
/// wanders along its floor; probes at a shrinking scale over all frames follow it down
/// without being fooled by the roughness the way a fine finite difference is.
pub fn polish(
    start: &[f64],
    extra_directions: &[Vec<f64>],
    config: &PolishConfig,
    mut score: impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError>,
) -> Result<Polished, FilterError> {
    let j = start.len();
    let positive = [config.initial_step_deg, config.min_step_deg, config.max_offset_deg];
    if j == 0 || positive.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
        return Err(FilterError::Config("polish needs joints and positive steps and bound".into()));
    }
    if extra_directions.iter().any(|d| d.len() != j || d.iter().any(|v| !v.is_finite())) {
        return Err(FilterError::Input(format!("polish directions need {j} finite values each")));
    }
    // The joints' axes, then the extra directions (unit length).
    let mut directions: Vec<Vec<f64>> =
        (0..j).map(|k| (0..j).map(|i| if i == k { 1.0 } else { 0.0 }).collect()).collect();
    for d in extra_directions {
        let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            directions.push(d.iter().map(|v| v / norm).collect());
        }
    }
    let mut first = vec![ChamferSum::default(); 1];
    score(start, &mut first)?;
    let typical = typical_counts(&first);
    let charged = |s: &ChamferSum| charged_mean(s, typical, config.missing_edge_px, config.missing_edge_fraction);
    let bound = config.max_offset_deg.to_radians();
    let start_chamfer_px = charged(&first[0]);
    // A population first: it follows a valley whose floor slants across several joints and
    // crosses ridges of the size of its spread, which probes along fixed axes do not.
    let (mut x, mut fx, generations) = if config.population > 0 && config.generations > 0 {
        let cma = crate::cmaes::CmaConfig {
            population: config.population,
            initial_sigma: config.initial_step_deg.to_radians(),
            min_sigma: config.min_step_deg.to_radians(),
            generations: config.generations,
            bound,
            seed: config.seed,
        };
        let mut sums = Vec::new();
        let found = crate::cmaes::minimise(start, &cma, |candidates, values| {
            sums.resize(values.len(), ChamferSum::default());
            score(candidates, &mut sums)?;
            let reference = if config.charge_against_population { typical_counts(&sums) } else { typical };
            let charge = |s| charged_mean(s, reference, config.missing_edge_px, config.missing_edge_fraction);
            values.iter_mut().zip(&sums).for_each(|(v, s)| *v = charge(s));
            Ok::<(), FilterError>(())
        })?;
        (found.best, found.value, found.generations)
    } else {
        (start.to_vec(), start_chamfer_px, 0)
    };
    let mut step = config.initial_step_deg.to_radians();
    let mut iterations = 0;
    let mut sums = Vec::new();
    while iterations < config.iterations && step >= config.min_step_deg.to_radians() {
        iterations += 1;
        let probes = 2 * directions.len();
        let mut candidates = Vec::with_capacity((probes + POLISH_LINE.len()) * j);
        for d in &directions {
            for sign in [1.0, -1.0] {
                candidates.extend(x.iter().zip(d).map(|(v, di)| (v + sign * step * di).clamp(-bound, bound)));
            }
        }
        sums.resize(probes, ChamferSum::default());
        score(&candidates, &mut sums)?;
        let mut values: Vec<f64> = sums.iter().map(charged).collect();
        // The descent direction from the joints' own axes (central differences).
        let gradient: Vec<f64> = (0..j).map(|k| (values[2 * k] - values[2 * k + 1]) / (2.0 * step)).collect();
        let norm = gradient.iter().map(|g| g * g).sum::<f64>().sqrt();
        if norm > 0.0 {
            let line_start = candidates.len();
            for t in POLISH_LINE {
                candidates.extend(x.iter().zip(&gradient).map(|(v, g)| (v - t * step * g / norm).clamp(-bound, bound)));
            }
            sums.resize(POLISH_LINE.len(), ChamferSum::default());
            score(&candidates[line_start..], &mut sums)?;
            values.extend(sums.iter().map(charged));
        }
        let (best, f_best) =
            values.iter().copied().enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, f64::INFINITY));
        if f_best < fx {
            x.iter_mut().zip(&candidates[best * j..(best + 1) * j]).for_each(|(v, c)| *v = c.clamp(-bound, bound));
            fx = f_best;
        } else {
            step *= 0.5;
        }
    }
    Ok(Polished { offsets: x, start_chamfer_px, chamfer_px: fx, generations, iterations })
}

/// One frame as the filter scores it: the measured joints and a distance image per camera.
#[derive(Debug, Clone)]
pub struct WindowFrame {
    pub measured: Vec<f64>,
    pub distances: Vec<DistanceImage>,
}

/// Earlier frames in which the hand was seen, scored together with the newest one. One arm
/// pose leaves some offsets nearly unseen (a wrist roll barely moves the outline), and
/// clutter that happens to fit one pose rarely fits another: poses several frames apart pin
/// the offsets down where one pose cannot, so the window keeps the used frames `spacing`,
/// 2·`spacing`, … frames back.
#[derive(Debug, Clone)]
pub struct FrameWindow {
    slots: usize,
    spacing: usize,
    /// The used frames, newest first, as many as the oldest slot reaches back.
    recent: std::collections::VecDeque<WindowFrame>,
}

impl FrameWindow {
    /// A window of `slots` frames, the newest included (1: the newest frame alone), the
    /// earlier ones `spacing` used frames apart.
    pub fn new(slots: usize, spacing: usize) -> Result<FrameWindow, FilterError> {
        if slots == 0 || spacing == 0 {
            return Err(FilterError::Config(format!(
                "the frame window needs at least 1 slot and a spacing of at least 1, got {slots} and {spacing}"
            )));
        }
        Ok(FrameWindow { slots, spacing, recent: std::collections::VecDeque::new() })
    }

    pub fn slots(&self) -> usize {
        self.slots
    }

    /// The frames to score with `newest`: it first, then the kept frames `spacing` apart,
    /// newest first. Until enough frames are kept, `newest` fills the remaining slots, so
    /// the renderer always sees the same number of views.
    pub fn with_newest<'a>(&'a self, newest: &'a WindowFrame) -> Vec<&'a WindowFrame> {
        let earlier = (1..self.slots).filter_map(|k| self.recent.get(k * self.spacing - 1));
        let mut frames: Vec<&WindowFrame> = std::iter::once(newest).chain(earlier).collect();
        frames.resize(self.slots, newest);
        frames
    }

    /// Keeps a frame the filter used, forgetting those beyond the oldest slot.
    pub fn push(&mut self, frame: WindowFrame) {
        self.recent.push_front(frame);
        self.recent.truncate((self.slots - 1) * self.spacing);
    }
}

/// Scores particles through a renderer-backed [`Scorer`](crate::scoring::Scorer) whose
/// cameras are the window's frames × the robot's cameras (frame-major): each particle's
/// offsets are added to each frame's measured joints, every rendered link is posed in every
/// camera, and the per-camera sums of each frame are added up. Buffers are reused.
#[derive(Debug, Default)]
pub struct ParticleScoring {
    q: Vec<f64>,
    poses: Vec<nalgebra::Isometry3<f32>>,
    views: Vec<ChamferSum>,
}

impl ParticleScoring {
    /// `out` gets `frames.len()` sums per particle, particle-major.
    pub fn score(
        &mut self,
        scorer: &mut dyn crate::scoring::Scorer,
        parts: &crate::model::PartSet,
        offsets: &crate::model::JointOffsets,
        frames: &[&WindowFrame],
        particles: &[f64],
        out: &mut [ChamferSum],
    ) -> Result<(), FilterError> {
        let joints = offsets.len();
        let slots = frames.len();
        if joints == 0 || slots == 0 || particles.len() * slots != out.len() * joints {
            return Err(FilterError::Input(format!(
                "{} particle values of {joints} joints for {} sums over {slots} frames",
                particles.len(),
                out.len()
            )));
        }
        let cameras = parts.cameras();
        if scorer.cameras() != cameras * slots || scorer.parts() != parts.links.len() {
            return Err(FilterError::Input(format!(
                "the scorer has {} cameras and {} parts; {slots} frames of {cameras} cameras and {} parts need {}",
                scorer.cameras(),
                scorer.parts(),
                parts.links.len(),
                cameras * slots
            )));
        }
        self.poses.clear();
        for beta in particles.chunks_exact(joints) {
            for frame in frames {
                self.q.clear();
                self.q.extend_from_slice(&frame.measured);
                offsets.apply(&mut self.q, beta)?;
                parts.push_hypothesis(&self.q, &mut self.poses)?;
            }
        }
        self.views.resize(out.len() * cameras, ChamferSum::default());
        scorer.score(&self.poses, &mut self.views)?;
        for (slot, views) in out.iter_mut().zip(self.views.chunks_exact(cameras)) {
            *slot = ChamferSum::total(views);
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
                *slot = ChamferSum { weighted: edges * (0.8 + 2.0 * error), edge_pixels: edges, visible_pixels: edges };
            }
            Ok(())
        }
    }

    fn run(config: FilterConfig, frames: usize) -> ParticleFilter {
        let mut filter = ParticleFilter::new(config, 7).expect("filter");
        for _ in 0..frames {
            filter.step(1, synthetic(true)).expect("step");
        }
        filter
    }

    #[test]
    fn converges_to_the_known_optimum_of_a_synthetic_scorer() {
        // Offsets of up to 20° from an initial cloud around zero, in 60 frames, three seeds:
        // the filter finds the optimum's neighbourhood, the polish pins it down.
        for seed in 1..4 {
            let filter = run(FilterConfig { seed, ..Default::default() }, 60);
            let estimate = filter.estimate().expect("estimate");
            for (joint, (b, t)) in estimate.offsets.iter().zip(TRUTH_DEG).enumerate() {
                assert!((b.to_degrees() - t).abs() < 3.0, "seed {seed} joint {joint}: {:.2}° vs {t}°", b.to_degrees());
            }
            assert!(estimate.std.iter().all(|s| s.to_degrees() < 1.0), "the cloud has converged: {:?}", estimate.std);
            assert!(estimate.confidence > 0.3, "confidence {}", estimate.confidence);
            assert_eq!(filter.frames_used(), 60);
            let polished =
                polish(&estimate.offsets, &filter.principal_axes(), &PolishConfig::default(), synthetic(true))
                    .expect("polish");
            for (joint, (b, t)) in polished.offsets.iter().zip(TRUTH_DEG).enumerate() {
                assert!(
                    (b.to_degrees() - t).abs() < 0.1,
                    "seed {seed} joint {joint} polished: {:.3}° vs {t}°",
                    b.to_degrees()
                );
            }
            assert!(polished.chamfer_px < polished.start_chamfer_px);
        }
    }

    #[test]
    fn the_polish_follows_a_slanted_valley_given_its_axis() {
        // d̄ = 1 + 20·|across| + 0.2·|along| (px, degrees): a valley along (1, 1, 0) of a
        // shoulder offset undone by a wrist one, steep across and nearly flat along it.
        let valley = |particles: &[f64], out: &mut [ChamferSum]| {
            for (b, slot) in particles.chunks_exact(3).zip(out.iter_mut()) {
                let d: Vec<f64> = b.iter().zip([4.0, -4.0, 1.0]).map(|(v, t)| v.to_degrees() - t).collect();
                let along = (d[0] + d[1]) / 2f64.sqrt();
                let across = ((d[0] - d[1]) / 2f64.sqrt()).hypot(d[2]);
                *slot = ChamferSum {
                    weighted: 100.0 * (1.0 + 20.0 * across + 0.2 * along.abs()),
                    edge_pixels: 100.0,
                    visible_pixels: 100.0,
                };
            }
            Ok(())
        };
        let start = [-4.0f64.to_radians(), -12.0f64.to_radians(), 0.0];
        let axis = vec![1.0, 1.0, 0.0];
        let polished = polish(&start, &[axis], &PolishConfig::default(), valley).expect("polish");
        for (b, t) in polished.offsets.iter().zip([4.0, -4.0, 1.0]) {
            assert!((b.to_degrees() - t).abs() < 0.1, "{:.3}° vs {t}°", b.to_degrees());
        }
        assert!(polish(&start, &[vec![1.0]], &PolishConfig::default(), valley).is_err(), "a short direction");
    }

    #[test]
    fn the_polish_does_not_hide_edges_that_fit_badly() {
        // A hand of 100 edge pixels at the true offsets (0°): 60 whose image edges are found,
        // 1 px off plus 0.2 px per degree of the first offset, and 40 whose image edges are
        // missing (6 px off), which turn out of view as the first offset grows to 5°. Hiding
        // them lowers the plain mean (2.0 px at 5° against 3.0 px at the truth).
        let turning = |particles: &[f64], out: &mut [ChamferSum]| {
            for (b, slot) in particles.chunks_exact(2).zip(out.iter_mut()) {
                let (turn, other) = (b[0].to_degrees(), b[1].to_degrees());
                let faint = 40.0 * (1.0 - turn / 5.0).clamp(0.0, 1.0);
                let fitting = 60.0 * (1.0 + 0.2 * turn.abs() + 0.5 * other.abs());
                *slot = ChamferSum {
                    weighted: fitting + 6.0 * faint,
                    edge_pixels: 60.0 + faint,
                    visible_pixels: 60.0 + faint,
                };
            }
            Ok(())
        };
        // The start shows every edge (the polish charges against its start's).
        let start = [-1.0f64.to_radians(), 0.5f64.to_radians()];
        let polished = polish(&start, &[], &PolishConfig::default(), turning).expect("polish");
        for b in &polished.offsets {
            assert!(b.to_degrees().abs() < 0.1, "every edge the start shows is charged: {:.3}°", b.to_degrees());
        }
        // Charged only below half the start's edges, the hand turns its faint edges away.
        let lenient = PolishConfig { missing_edge_fraction: 0.5, ..PolishConfig::default() };
        let hidden = polish(&start, &[], &lenient, turning).expect("polish");
        assert!(hidden.offsets[0].to_degrees() > 4.0, "{:.3}°", hidden.offsets[0].to_degrees());
    }

    #[test]
    fn a_restored_snapshot_goes_on_exactly_as_the_original() {
        let mut original = run(FilterConfig::default(), 5);
        let mut restored = ParticleFilter::from_json(&original.to_json()).expect("restore");
        assert_eq!(restored.estimate(), original.estimate());
        for _ in 0..3 {
            original.step(1, synthetic(true)).expect("step");
            restored.step(1, synthetic(true)).expect("step");
        }
        assert_eq!(restored.particles(), original.particles());
        assert_eq!(restored.estimate(), original.estimate());
        let mut broken: serde_json::Value = serde_json::from_str(&original.to_json()).expect("json");
        broken["log_weights"] = serde_json::json!([0.0]);
        assert!(ParticleFilter::from_json(&broken.to_string()).is_err(), "sizes are checked");
        assert!(ParticleFilter::from_json("{").is_err());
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
            let outcome = filter.step(1, synthetic(false)).expect("step");
            assert!(!outcome.used);
            assert_eq!(outcome.best_edge_pixels, 0.0);
        }
        let after = filter.snapshot();
        assert_eq!(after.particles, before.particles, "no collapse on empty views");
        assert_eq!(after.estimate, before.estimate);
        assert_eq!((after.frames_used, after.frames_skipped), (3, 10));
    }

    /// Each particle's distance to the truth (degrees), sorted.
    fn errors_deg(filter: &ParticleFilter) -> Vec<f64> {
        let mut errors: Vec<f64> = (0..filter.config().particles)
            .map(|m| {
                filter.particle(m).iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).powi(2)).sum::<f64>().sqrt()
            })
            .collect();
        errors.sort_by(f64::total_cmp);
        errors
    }

    #[test]
    fn screening_starts_the_cloud_from_the_best_of_many_prior_draws() {
        let first_frame = |screening: usize| {
            let config = FilterConfig { screening, cycles: 1, min_ess: 0.0, resample_below: 0.0, ..Default::default() };
            let mut filter = ParticleFilter::new(config, 7).expect("filter");
            // The hand is not seen at first: that frame is skipped, the screening waits.
            assert!(!filter.step(1, synthetic(false)).expect("step").used);
            assert!(filter.step(1, synthetic(true)).expect("step").used);
            errors_deg(&filter)
        };
        let (plain, screened) = (first_frame(1), first_frame(8));
        let median = |e: &[f64]| e[e.len() / 2];
        // The M best of 8·M draws: the screened median beats the plain cloud's best eighth.
        assert!(median(&screened) < plain[plain.len() / 8], "{} vs {}", median(&screened), plain[plain.len() / 8]);
    }

    #[test]
    fn the_charges_spare_what_a_pose_changes_and_charge_hiding_the_hand() {
        // 2 px on every edge inside the image; the typical hypothesis shows 1000 edge
        // pixels, 100 of them beyond the image.
        let d = |edges: f64, visible: f64| {
            let sum = ChamferSum { weighted: 2.0 * visible, edge_pixels: edges, visible_pixels: visible };
            charged_mean(&sum, (1000.0, 100.0), 10.0, DEFAULT_MISSING_EDGE_FRACTION)
        };
        assert_eq!(d(1000.0, 900.0), 2.0);
        assert_eq!(d(700.0, 600.0), 2.0, "30 % fewer edges than the median is not charged");
        // Hidden behind the arm: 300 pixels in all, 200 below half the median.
        assert_eq!(d(300.0, 200.0), (400.0 + 200.0 * 10.0) / 400.0);
        // Moved out of view: 400 pixels beyond the image, 300 more than typical.
        assert_eq!(d(1000.0, 600.0), (1200.0 + 300.0 * 10.0) / 900.0);
        assert_eq!(d(500.0, 0.0), DistanceImage::MAX as f64, "nothing in view scores the worst");
    }

    #[test]
    fn a_search_from_a_hidden_start_charges_against_its_population_and_finds_the_hand() {
        // The hand leaves the view when the first three offsets all exceed 15°: 300 of its
        // 400 edge pixels go beyond the image, and the 100 left (the arm) fit at 1 px, better
        // than anything in view but the truth's neighbourhood (0.8 px + 0.1 px per degree).
        let scene = |particles: &[f64], out: &mut [ChamferSum]| {
            for (beta, slot) in particles.chunks_exact(7).zip(out.iter_mut()) {
                let deg: Vec<f64> = beta.iter().map(|b| b.to_degrees()).collect();
                *slot = if deg[..3].iter().all(|&v| v > 15.0) {
                    ChamferSum { weighted: 100.0, edge_pixels: 400.0, visible_pixels: 100.0 }
                } else {
                    let error: f64 = deg.iter().zip(TRUTH_DEG).map(|(b, t)| (b - t).powi(2)).sum::<f64>().sqrt();
                    ChamferSum { weighted: 400.0 * (0.8 + 0.1 * error), edge_pixels: 400.0, visible_pixels: 400.0 }
                };
            }
            Ok(())
        };
        let start = [20f64, 20.0, 20.0, 0.0, 0.0, 0.0, 0.0].map(f64::to_radians);
        let search = |charge_against_population| {
            let config = PolishConfig {
                iterations: 0,
                initial_step_deg: 10.0,
                min_step_deg: 0.5,
                population: 48,
                generations: 300,
                charge_against_population,
                ..PolishConfig::default()
            };
            let found = polish(&start, &[], &config, scene).expect("search");
            found.offsets.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).abs()).fold(0.0, f64::max)
        };
        // Charged against the start, which hides the hand itself, hiding costs nothing.
        assert!(search(false) > 10.0, "the start-charged search left the hidden pocket: {}", search(false));
        assert!(search(true) < 1.0, "the population-charged search is {}° off", search(true));
    }

    #[test]
    fn a_snapshot_restores_the_filter_bit_for_bit() {
        let mut original = run(FilterConfig::default(), 3);
        let snapshot = original.snapshot();
        let json = serde_json_roundtrip(&snapshot);
        let mut restored = ParticleFilter::restore(json).expect("restore");
        for _ in 0..3 {
            original.step(1, synthetic(true)).expect("step");
            restored.step(1, synthetic(true)).expect("step");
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
            .step(1, |_, out| {
                out[0] = ChamferSum::default(); // out of view
                for s in &mut out[1..] {
                    *s = ChamferSum { weighted: 4000.0, edge_pixels: 200.0, visible_pixels: 200.0 }; // d̄ = 20 px
                }
                Ok(())
            })
            .expect("step");
        assert_eq!(filter.estimate().map(|e| e.chamfer_px), Some(20.0));
    }

    #[test]
    fn the_window_keeps_frames_spacing_apart_and_pads_with_the_newest() {
        let frame = |i: usize| WindowFrame {
            measured: vec![i as f64],
            distances: vec![DistanceImage::new(1, 1, vec![0.0]).expect("image")],
        };
        let mut window = FrameWindow::new(3, 2).expect("window");
        let ids = |window: &FrameWindow, newest: &WindowFrame| -> Vec<f64> {
            window.with_newest(newest).iter().map(|f| f.measured[0]).collect()
        };
        assert_eq!(ids(&window, &frame(0)), [0.0, 0.0, 0.0], "padded with the newest");
        for i in 0..5 {
            window.push(frame(i));
        }
        // Kept: 4 3 2 1 (newest first); slots reach back 2 and 4 used frames.
        assert_eq!(ids(&window, &frame(5)), [5.0, 3.0, 1.0]);
        assert!(FrameWindow::new(0, 1).is_err() && FrameWindow::new(2, 0).is_err());
    }

    #[test]
    fn the_newest_slot_alone_decides_whether_a_frame_is_used() {
        // Two slots: the earlier frame shows the hand, the newest does not.
        let mut filter = run(FilterConfig::default(), 2);
        let before = filter.snapshot();
        let mut visible_before = synthetic(true);
        let outcome = filter
            .step(2, |particles, out| {
                let mut earlier = vec![ChamferSum::default(); out.len() / 2];
                visible_before(particles, &mut earlier)?;
                for (pair, e) in out.chunks_exact_mut(2).zip(earlier) {
                    pair[0] = ChamferSum::default();
                    pair[1] = e;
                }
                Ok(())
            })
            .expect("step");
        assert!(!outcome.used);
        assert_eq!(filter.snapshot().particles, before.particles);
        assert!(filter.step(0, synthetic(true)).is_err(), "no slots is an error");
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
