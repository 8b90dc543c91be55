//! The particle filter over joint offsets (Vicente, Jamone, Bernardino, ICRA 2017): M
//! particles β⁽ᵐ⁾ approximate p(β | encoders, images). Each cycle weighs every particle by
//! exp(−λ·d̄) of its rendered edges against the images' distance transforms, resamples when
//! the weights degenerate, and jitters the particles with noise whose spread adapts.
//!
//! Unlike the source code: likelihoods stay in floating point (log space), the resampling
//! test compares the effective sample size with a fraction of M, the kernel-density argmax
//! tracks its running maximum, and M is chosen at run time.

use rand::{Rng as _, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use bodyschema_renderer::ChamferSum;

use super::charge::{charged_mean, typical_counts};
use crate::random::standard_normal;

mod config;
mod snapshot;

pub use config::{DEFAULT_MISSING_EDGE_FRACTION, FilterConfig, FilterError};
pub use snapshot::FilterSnapshot;

/// What the filter believes after a frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// The particle with the highest kernel-density-smoothed weight (radians).
    pub offsets: Vec<f64>,
    /// Weighted mean and per-joint standard deviation of the particles (radians).
    pub mean: Vec<f64>,
    /// The particles' weighted standard deviation per joint (radians).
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
    /// The artificial noise's spread after the frame (degrees).
    pub noise_deg: f64,
    /// Cycles of the frame that resampled.
    pub resamples: usize,
    /// The smallest likelihood sharpness a cycle used (λ unless tempered), per pixel.
    pub lambda: f64,
}
/// The particle filter. Its whole state saves as a [`FilterSnapshot`] (or its JSON,
/// [`ParticleFilter::to_json`]), so a service can resume a session after a restart exactly
/// where it was, random stream included.
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    config: FilterConfig,
    joints: usize,
    /// Each joint's prior width (initial spread, bound, artificial noise) as a fraction of
    /// the settings': 1 for an arm's joints, less for head parameters of a few degrees.
    scale: Vec<f64>,
    /// M × joints offsets, particle-major (radians).
    particles: Vec<f64>,
    log_weights: Vec<f64>,
    noise_rad: f64,
    rng: ChaCha8Rng,
    estimate: Option<Estimate>,
    /// The median particle's edge pixels in the last cycle (the missing-edge charge's base).
    typical_edges: f64,
    /// The median particle's edge pixels beyond the image (a renderer's margin).
    typical_outside: f64,
    frames_used: usize,
    frames_skipped: usize,
    /// The normalised weights of the last cycle.
    weights: Vec<f64>,
    /// Scratch reused every cycle.
    chamfer: Vec<f64>,
}

/// Each particle's sums added over its window slots.
fn window_sums(per_slot: &[ChamferSum], slots: usize) -> Vec<ChamferSum> {
    per_slot.chunks_exact(slots).map(ChamferSum::total).collect()
}

impl ParticleFilter {
    /// A filter at its prior: M particles of `joints` offsets drawn around 0 with the initial spread.
    pub fn new(config: FilterConfig, joints: usize) -> Result<ParticleFilter, FilterError> {
        ParticleFilter::with_prior_scale(config, vec![1.0; joints])
    }

    /// Like [`ParticleFilter::new`], joint i's initial spread, bound and artificial noise
    /// being `scale[i]` times the settings' (one joint per entry). A scale of 0 holds the
    /// joint at 0: the filter does not estimate it (a refinement may).
    pub fn with_prior_scale(config: FilterConfig, scale: Vec<f64>) -> Result<ParticleFilter, FilterError> {
        config.check()?;
        let joints = scale.len();
        if joints == 0 {
            return Err(FilterError::Config("no joints to calibrate".into()));
        }
        if scale.iter().any(|s| !(*s >= 0.0 && s.is_finite())) || scale.iter().all(|s| *s == 0.0) {
            return Err(FilterError::Config(format!(
                "prior scales must be finite and ≥ 0, one at least > 0, got {scale:?}"
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let spread = config.initial_spread_deg.to_radians();
        let particles =
            (0..config.particles * joints).map(|k| spread * scale[k % joints] * standard_normal(&mut rng)).collect();
        Ok(ParticleFilter {
            config,
            joints,
            scale,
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

    /// The filter's settings.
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

    /// Number of joints whose offsets are estimated.
    pub fn joints(&self) -> usize {
        self.joints
    }

    /// Each joint's prior width as a fraction of the settings' (see
    /// [`ParticleFilter::with_prior_scale`]).
    pub fn prior_scale(&self) -> &[f64] {
        &self.scale
    }

    /// The offsets of particle m (radians).
    pub fn particle(&self, m: usize) -> &[f64] {
        &self.particles[m * self.joints..(m + 1) * self.joints]
    }

    /// All particles, particle-major.
    pub fn particles(&self) -> &[f64] {
        &self.particles
    }

    /// The last estimate; `None` before a frame was used.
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

    /// Frames that changed the filter.
    pub fn frames_used(&self) -> usize {
        self.frames_used
    }

    /// Frames skipped because the hand was not visible enough.
    pub fn frames_skipped(&self) -> usize {
        self.frames_skipped
    }

    /// One frame: `cycles` times, `score` fills, for the current particles, `slots`
    /// [`ChamferSum`]s per particle (particle-major, each summed over cameras): slot 0 is the
    /// newest frame, the others earlier frames of a [`FrameWindow`]. A particle is weighed by
    /// its d̄ over all slots; whether the frame is used is judged on slot 0 alone. Then
    /// estimate, resample, jitter.
    ///
    /// A scorer whose d̄ grows by 2 px per degree of distance from offsets of 3° on both
    /// joints (a stand-in for the renderer):
    ///
    /// ```
    /// use bodyschema_calib::estimation::{ChamferSum, FilterConfig, ParticleFilter};
    ///
    /// let truth = [3f64.to_radians(), 3f64.to_radians()];
    /// let mut filter = ParticleFilter::new(FilterConfig { particles: 100, seed: 7, ..Default::default() }, 2)?;
    /// for _ in 0..30 {
    ///     filter.step(1, |particles, out| {
    ///         for (beta, sum) in particles.chunks_exact(2).zip(out.iter_mut()) {
    ///             let error_deg = beta.iter().zip(truth).map(|(b, t)| (b - t).powi(2)).sum::<f64>().sqrt().to_degrees();
    ///             *sum = ChamferSum { weighted: 400.0 * (0.5 + 2.0 * error_deg), edge_pixels: 400.0, visible_pixels: 400.0 };
    ///         }
    ///         Ok(())
    ///     })?;
    /// }
    /// let estimate = filter.estimate().expect("every frame showed the hand");
    /// for (b, t) in estimate.offsets.iter().zip(truth) {
    ///     assert!((b - t).abs().to_degrees() < 1.0);
    /// }
    /// # Ok::<(), bodyschema_calib::estimation::FilterError>(())
    /// ```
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
                z.iter_mut().for_each(|v| *v = standard_normal(&mut self.rng));
                for r in 0..joints {
                    let centre = if h > 0.0 { shrink * particle[r] + (1.0 - shrink) * mean[r] } else { particle[r] };
                    let noise: f64 = match &jitter {
                        Some(l) => (0..=r).map(|c| l[(r, c)] * z[c]).sum(),
                        None => self.noise_rad * self.scale[r] * z[r],
                    };
                    particle[r] = (centre + noise).clamp(-bound * self.scale[r], bound * self.scale[r]);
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
        let scale = &self.scale;
        candidates.extend((0..(n - m) * j).map(|k| {
            let s = scale[k % j];
            (spread * s * standard_normal(&mut self.rng)).clamp(-bound * s, bound * s)
        }));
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
            // Against the schedule's noise for this joint's prior width (a held joint's cloud
            // is a point).
            if self.scale[r] > 0.0 {
                largest = largest.max(h * h * covariance[(r, r)] / (self.scale[r] * self.scale[r]));
            }
        }
        let cap = self.noise_rad * self.noise_rad;
        let shrink = if largest > cap { cap / largest } else { 1.0 };
        // A held joint gets the floor too, so that the factor exists; its bound of 0 undoes it.
        let floors = nalgebra::DVector::from_iterator(
            j,
            self.scale.iter().map(|s| if *s > 0.0 { floor * s * s } else { floor }),
        );
        let shaped = covariance * (h * h * shrink) + nalgebra::DMatrix::from_diagonal(&floors);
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
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::test_scenes::{TRUTH_DEG, run, synthetic};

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
    fn a_joint_of_prior_scale_zero_is_held_and_a_narrow_one_kept_within_its_bound() {
        // Joint 6 (true offset 7°) held at 0, joint 5 (true −20°) within a sixth of the
        // bound (±5°): the filter fits the others around them and never leaves the bounds.
        let scale = vec![1.0, 1.0, 1.0, 1.0, 1.0, 1.0 / 6.0, 0.0];
        let mut filter = ParticleFilter::with_prior_scale(FilterConfig::default(), scale.clone()).expect("filter");
        for _ in 0..30 {
            filter.step(1, synthetic(true)).expect("step");
        }
        let bound = FilterConfig::default().max_offset_deg.to_radians() / 6.0;
        for m in 0..filter.config().particles {
            assert_eq!(filter.particle(m)[6], 0.0, "particle {m}: the held joint moved");
            assert!(filter.particle(m)[5].abs() <= bound + 1e-12, "particle {m}: beyond the narrow bound");
        }
        let estimate = filter.estimate().expect("estimate");
        assert_eq!(estimate.offsets[6], 0.0);
        let narrow = estimate.offsets[5].to_degrees();
        assert!((-5.0..-3.5).contains(&narrow), "toward the truth, within the bound: {narrow}°");
        assert_eq!(ParticleFilter::from_json(&filter.to_json().expect("json")).expect("restored").prior_scale(), scale);
        assert!(
            ParticleFilter::with_prior_scale(FilterConfig::default(), vec![0.0; 3]).is_err(),
            "nothing to estimate"
        );
        assert!(ParticleFilter::with_prior_scale(FilterConfig::default(), vec![1.0, -1.0]).is_err());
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
