//! The filter's settings, their check, and its error.

use serde::{Deserialize, Serialize};

use crate::settings::first_not_positive;

/// The default [`FilterConfig::missing_edge_fraction`].
pub const DEFAULT_MISSING_EDGE_FRACTION: f64 = 0.5;

/// Settings; the defaults are the source authors' except where their offsets of up to 20°
/// need a wider initial spread.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FilterConfig {
    /// Number of particles M (at least 2).
    pub particles: usize,
    /// Standard deviation of the initial offsets (degrees).
    pub initial_spread_deg: f64,
    /// Artificial noise: starting spread, bounds, and the factors applied after a cycle with
    /// and without resampling (degrees).
    pub noise_start_deg: f64,
    /// The artificial noise's smallest spread (degrees).
    pub noise_min_deg: f64,
    /// The artificial noise's largest spread (degrees).
    pub noise_max_deg: f64,
    /// Factor on the noise's spread after a cycle that resampled.
    pub noise_shrink: f64,
    /// Factor on the noise's spread after a cycle that did not resample.
    pub noise_grow: f64,
    /// Likelihood exp(−λ·d̄), d̄ in pixels (1/px: a pixel of fit is worth a factor e).
    pub lambda: f64,
    /// Cycles (weigh, resample, jitter) per frame.
    pub cycles: usize,
    /// Resample when the effective sample size falls below this fraction of M.
    pub resample_below: f64,
    /// Kernel density smoothing of the estimate: kernel width (degrees) and weight α.
    pub kde_sigma_deg: f64,
    /// The weight α of the kernel density in the smoothed weights.
    pub kde_alpha: f64,
    /// A frame whose best particles show fewer model edge pixels (all cameras) is skipped.
    pub min_edge_pixels: f64,
    /// A particle showing fewer edge pixels than `missing_edge_fraction` of the median
    /// particle's is charged this distance (pixels) for each missing one: otherwise pushing
    /// the hand out of the image or behind the arm hides its misfit and lowers d̄. The
    /// fraction leaves alone the differences a pose makes anyway (a hand turned edge-on
    /// shows fewer edges than one seen flat); charging those too favours hypotheses that
    /// look bigger, such as a wrist pitched 20° toward the camera.
    pub missing_edge_px: f64,
    /// The fraction of the median particle's edge pixels below which missing ones are charged.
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
    pub screening: usize,
    /// Seed of the filter's random stream.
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
        if let Some(problem) = first_not_positive(&positive) {
            return Err(FilterError::Config(problem));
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

/// An error of the particle filter, the frame window or the refinement.
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    /// The settings cannot work; the message names the setting.
    #[error("filter settings: {0}")]
    Config(String),
    /// The scores, sizes or snapshot given do not fit the filter; the message says how.
    #[error("{0}")]
    Input(String),
    /// The scorer (the renderer behind it) failed.
    #[error(transparent)]
    Score(#[from] bodyschema_renderer::ScoreError),
    /// The robot model failed while posing the particles (wrong joint positions).
    #[error(transparent)]
    Model(#[from] bodyschema_model::ModelError),
}
