//! The filter's one save format: its whole state, checked when it is restored.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::{Estimate, FilterConfig, FilterError, ParticleFilter};

/// The filter's whole state, for saving and restoring a session bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FilterSnapshot {
    /// The filter's settings, the missing-edge charge as last set.
    pub config: FilterConfig,
    /// Number of joints whose offsets are estimated.
    pub joints: usize,
    /// M × joints offsets, particle-major (radians).
    pub particles: Vec<f64>,
    /// The particles' unnormalised log-weights.
    pub log_weights: Vec<f64>,
    /// The artificial noise's current spread (radians).
    pub noise_rad: f64,
    /// The seed of the filter's ChaCha8 random stream.
    pub rng_seed: [u8; 32],
    /// The ChaCha8 stream number.
    pub rng_stream: u64,
    /// The position in the random stream (in 32-bit words).
    pub rng_word_pos: u128,
    /// The last estimate; `None` before a frame was used.
    pub estimate: Option<Estimate>,
    /// The median particle's edge pixels in the last cycle (the missing-edge charge's base).
    pub typical_edges: f64,
    /// The median particle's edge pixels beyond the image in the last cycle.
    pub typical_outside: f64,
    /// Frames that changed the filter.
    pub frames_used: usize,
    /// Frames skipped because the hand was not visible enough.
    pub frames_skipped: usize,
    /// The normalised weights of the last cycle (empty before the first); the cloud's
    /// principal axes are weighted by them.
    pub weights: Vec<f64>,
    /// Each joint's prior width relative to the settings' (empty: 1 for every joint).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prior_scale: Vec<f64>,
}
impl ParticleFilter {
    /// The state as JSON: the [`FilterSnapshot`], the one save format.
    pub fn to_json(&self) -> Result<String, FilterError> {
        serde_json::to_string(&self.snapshot()).map_err(|e| FilterError::Input(format!("filter snapshot: {e}")))
    }

    /// Restores a state written by [`ParticleFilter::to_json`], checked as [`ParticleFilter::restore`] checks.
    pub fn from_json(text: &str) -> Result<ParticleFilter, FilterError> {
        let snapshot: FilterSnapshot =
            serde_json::from_str(text).map_err(|e| FilterError::Input(format!("filter snapshot: {e}")))?;
        ParticleFilter::restore(snapshot)
    }

    /// The filter's whole state, for saving.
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
            weights: self.weights.clone(),
            prior_scale: if self.scale.iter().all(|s| *s == 1.0) { Vec::new() } else { self.scale.clone() },
        }
    }

    /// Rebuilds a filter from a snapshot; checks that its sizes agree.
    pub fn restore(snapshot: FilterSnapshot) -> Result<ParticleFilter, FilterError> {
        snapshot.config.check()?;
        let m = snapshot.config.particles;
        if snapshot.joints == 0 || snapshot.particles.len() != m * snapshot.joints || snapshot.log_weights.len() != m {
            return Err(FilterError::Input("snapshot sizes do not match its particle and joint counts".into()));
        }
        if !(snapshot.weights.is_empty() || snapshot.weights.len() == m) {
            return Err(FilterError::Input("snapshot weights do not match its particle count".into()));
        }
        let scale = if snapshot.prior_scale.is_empty() { vec![1.0; snapshot.joints] } else { snapshot.prior_scale };
        if scale.len() != snapshot.joints || scale.iter().any(|s| !(*s >= 0.0 && s.is_finite())) {
            return Err(FilterError::Input("snapshot prior scales do not match its joints or are negative".into()));
        }
        let finite = |v: &f64| v.is_finite();
        if !(snapshot.particles.iter().chain(&snapshot.log_weights).chain(&snapshot.weights).all(finite)
            && finite(&snapshot.noise_rad)
            && finite(&snapshot.typical_edges)
            && finite(&snapshot.typical_outside))
        {
            return Err(FilterError::Input("snapshot holds non-finite values".into()));
        }
        let mut rng = ChaCha8Rng::from_seed(snapshot.rng_seed);
        rng.set_stream(snapshot.rng_stream);
        rng.set_word_pos(snapshot.rng_word_pos);
        Ok(ParticleFilter {
            config: snapshot.config,
            joints: snapshot.joints,
            scale,
            particles: snapshot.particles,
            log_weights: snapshot.log_weights,
            noise_rad: snapshot.noise_rad,
            rng,
            estimate: snapshot.estimate,
            typical_edges: snapshot.typical_edges,
            typical_outside: snapshot.typical_outside,
            frames_used: snapshot.frames_used,
            frames_skipped: snapshot.frames_skipped,
            weights: snapshot.weights,
            chamfer: Vec::with_capacity(m),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::test_scenes::{run, synthetic};

    #[test]
    fn a_restored_snapshot_goes_on_exactly_as_the_original() {
        let mut original = run(FilterConfig::default(), 5);
        let mut restored = ParticleFilter::from_json(&original.to_json().expect("json")).expect("restore");
        assert_eq!(restored.estimate(), original.estimate());
        for _ in 0..3 {
            original.step(1, synthetic(true)).expect("step");
            restored.step(1, synthetic(true)).expect("step");
        }
        assert_eq!(restored.snapshot(), original.snapshot());
        assert_eq!(restored.principal_axes(), original.principal_axes());
        let mut short = original.snapshot();
        short.particles.pop();
        assert!(ParticleFilter::restore(short).is_err(), "sizes are checked");
        let mut infinite = original.snapshot();
        infinite.noise_rad = f64::INFINITY;
        assert!(ParticleFilter::restore(infinite).is_err(), "values are checked");
        let mut broken: serde_json::Value = serde_json::from_str(&original.to_json().expect("json")).expect("json");
        broken["log_weights"] = serde_json::json!([0.0]);
        assert!(ParticleFilter::from_json(&broken.to_string()).is_err(), "sizes are checked");
        assert!(ParticleFilter::from_json("{").is_err());
    }
}
