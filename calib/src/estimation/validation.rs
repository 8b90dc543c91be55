//! The validation gate: an estimate replaces what the robot believes about its body only when
//! it fits frames it was not fitted to better than the prior does, by more than the noise of
//! that comparison. Each used frame is scored, before the calibration sees it, with the
//! estimate published so far and with the prior (zero offsets); the last
//! [`ValidationConfig::frames`] such pairs are the evidence. The estimate is published when
//! the prior's d̄ exceeds the estimate's on average by more than
//! [`ValidationConfig::z`] standard errors of that mean; otherwise the prior stays in force
//! and the verdict says why.

use serde::{Deserialize, Serialize};

/// How much evidence the gate asks for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValidationConfig {
    /// The newest this many validated frames are the evidence: the estimate changes, and
    /// older frames judged older estimates.
    pub frames: usize,
    /// Fewer validated frames than this: too few to tell.
    pub min_frames: usize,
    /// The margin, in standard errors of the mean gain, the gain must exceed.
    pub z: f64,
}

impl Default for ValidationConfig {
    fn default() -> Self {
        ValidationConfig { frames: 12, min_frames: 6, z: 2.0 }
    }
}

/// One validated frame: the charged d̄ (pixels, full resolution, at the fine distance cap)
/// of the prior and of the estimate published before the frame was seen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValidatedFrame {
    /// The prior's charged d̄ (pixels).
    pub prior_px: f64,
    /// The estimate's charged d̄ (pixels).
    pub estimate_px: f64,
}

/// Whether the estimate is in force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum CalibrationState {
    /// The estimate beat the prior on frames it was not fitted to: it is published.
    Converged,
    /// It did not (or there is too little evidence): the prior stays in force.
    NotConverged,
}

impl CalibrationState {
    /// The name result files and logs use.
    pub fn name(self) -> &'static str {
        match self {
            CalibrationState::Converged => "converged",
            CalibrationState::NotConverged => "not_converged",
        }
    }
}

/// The gate's verdict on the evidence so far.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    /// Whether the estimate is in force.
    pub state: CalibrationState,
    /// Why the prior stays in force; `None` when converged.
    pub reason: Option<String>,
    /// Validated frames the verdict rests on.
    pub frames: usize,
    /// Mean of prior d̄ − estimate d̄ over them (pixels): positive when the estimate fits better.
    pub gain_px: f64,
    /// The standard error of that mean (pixels).
    pub noise_px: f64,
}

/// The validated frames of a calibration, newest last.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    frames: Vec<ValidatedFrame>,
}

impl Validation {
    /// Adds a validated frame; frames not finite are not evidence and are left out.
    pub fn push(&mut self, frame: ValidatedFrame, config: &ValidationConfig) {
        if frame.prior_px.is_finite() && frame.estimate_px.is_finite() {
            self.frames.push(frame);
            let excess = self.frames.len().saturating_sub(config.frames.max(1));
            self.frames.drain(..excess);
        }
    }

    /// The validated frames kept, oldest first.
    pub fn frames(&self) -> &[ValidatedFrame] {
        &self.frames
    }

    /// The verdict on the kept frames.
    pub fn verdict(&self, config: &ValidationConfig) -> Verdict {
        let n = self.frames.len();
        let gains: Vec<f64> = self.frames.iter().map(|f| f.prior_px - f.estimate_px).collect();
        let gain = if n > 0 { gains.iter().sum::<f64>() / n as f64 } else { 0.0 };
        let noise = if n > 1 {
            (gains.iter().map(|g| (g - gain).powi(2)).sum::<f64>() / (n - 1) as f64 / n as f64).sqrt()
        } else {
            f64::INFINITY
        };
        let mean = |f: fn(&ValidatedFrame) -> f64| self.frames.iter().map(f).sum::<f64>() / n.max(1) as f64;
        let (prior, estimate) = (mean(|f| f.prior_px), mean(|f| f.estimate_px));
        let reason = if n < config.min_frames.max(2) {
            Some(format!(
                "too few frames with the hand in view to validate the estimate against the prior ({n} of {})",
                config.min_frames.max(2)
            ))
        } else if gain <= 0.0 {
            Some(format!(
                "diverged: on the {n} frames it was not fitted to, the estimate fits no better than the prior \
                 (d̄ {estimate:.2} px against {prior:.2} px)"
            ))
        } else if gain <= config.z * noise {
            Some(format!(
                "ambiguous: on the {n} frames it was not fitted to, the estimate fits better than the prior by \
                 {gain:.2} px, within the noise ({:.2} px at {} standard errors)",
                config.z * noise,
                config.z
            ))
        } else {
            None
        };
        let state = if reason.is_none() { CalibrationState::Converged } else { CalibrationState::NotConverged };
        Verdict { state, reason, frames: n, gain_px: gain, noise_px: if noise.is_finite() { noise } else { 0.0 } }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(pairs: &[(f64, f64)]) -> Validation {
        let mut validation = Validation::default();
        for &(prior_px, estimate_px) in pairs {
            validation.push(ValidatedFrame { prior_px, estimate_px }, &ValidationConfig::default());
        }
        validation
    }

    #[test]
    fn an_estimate_is_published_only_when_it_beats_the_prior_beyond_the_noise() {
        let config = ValidationConfig::default();
        let verdict = |pairs: &[(f64, f64)]| with(pairs).verdict(&config);
        let few = verdict(&[(6.0, 2.0); 5]);
        assert_eq!(few.state, CalibrationState::NotConverged);
        assert!(few.reason.as_deref().is_some_and(|r| r.starts_with("too few")), "{few:?}");
        let clear = verdict(&[(6.0, 2.0), (5.5, 2.1), (6.4, 1.9), (5.8, 2.2), (6.1, 2.0), (5.9, 2.3)]);
        assert_eq!((clear.state, clear.reason.clone()), (CalibrationState::Converged, None), "{clear:?}");
        assert!((clear.gain_px - 3.87).abs() < 0.01 && clear.noise_px > 0.0, "{clear:?}");
        let worse = verdict(&[(2.0, 6.0); 8]);
        assert!(worse.reason.as_deref().is_some_and(|r| r.starts_with("diverged")), "{worse:?}");
        // Better on average, but by less than two standard errors of the gains.
        let noisy = verdict(&[(5.0, 2.0), (2.0, 5.0), (6.0, 2.0), (2.0, 4.0), (5.0, 2.0), (2.0, 4.5)]);
        assert!(noisy.gain_px > 0.0, "{noisy:?}");
        assert!(noisy.reason.as_deref().is_some_and(|r| r.starts_with("ambiguous")), "{noisy:?}");
    }

    #[test]
    fn only_the_newest_frames_count_and_frames_not_finite_are_left_out() {
        let config = ValidationConfig::default();
        let mut validation = with(&[(2.0, 6.0); 12]);
        validation.push(ValidatedFrame { prior_px: f64::NAN, estimate_px: 1.0 }, &config);
        assert_eq!(validation.frames().len(), 12);
        for _ in 0..12 {
            validation.push(
                ValidatedFrame { prior_px: 6.0, estimate_px: 2.0 + 0.01 * validation.frames().len() as f64 },
                &config,
            );
        }
        assert_eq!(
            validation.verdict(&config).state,
            CalibrationState::Converged,
            "the early, worse estimates age out"
        );
    }
}
