//! The gaze-coded reachability map of Jamone et al. (RAS 2014): R = f_RS(q_gaze), learnt
//! online with LWPR from the robot's own reaching attempts, for one arm. It answers "how well
//! can I reach what I am fixating?" and, through its gradient J_RS, which way to move the
//! gaze (and so the body) to reach better.
//!
//! The map keeps the attempts it learnt from, so that a slice of it can show them.

use serde::{Deserialize, Serialize};

use crate::lwpr::{Lwpr, LwprConfig, LwprError};

const VERSION: u32 = 1;

/// One reaching attempt: where the eyes fixated, its label R and whether the hand got there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// q_gaze = [neck yaw, neck pitch, vergence] (radians).
    pub gaze: [f64; 3],
    pub r: f64,
    pub reached: bool,
}

/// The map of one arm over a box of gaze configurations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachabilityMap {
    version: u32,
    /// The arm the map is for ("right", "left").
    pub arm: String,
    /// The q_gaze box attempts were drawn from (radians): LWPR's input scales, and where the
    /// map is trusted.
    pub lower: [f64; 3],
    pub upper: [f64; 3],
    lwpr: Lwpr,
    attempts: Vec<Attempt>,
}

/// An estimate of R with its gradient ∂R/∂q_gaze (J_RS, per radian).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// R, clamped to [0, 1] (the range of the labels).
    pub r: f64,
    pub gradient: [f64; 3],
    /// LWPR's confidence (one standard deviation of R).
    pub confidence: f64,
    /// Whether q_gaze is inside the box the map was learnt on.
    pub inside: bool,
}

/// A gaze box must be finite and non-empty on every axis (its extents scale LWPR's inputs).
fn check_box(lower: &[f64; 3], upper: &[f64; 3]) -> Result<(), LwprError> {
    if (0..3).any(|k| !(lower[k].is_finite() && upper[k].is_finite() && upper[k] > lower[k])) {
        return Err(LwprError::Config(format!("the gaze box {lower:?}..{upper:?} is empty or not finite")));
    }
    Ok(())
}

impl ReachabilityMap {
    /// An empty map for `arm` over the gaze box [`lower`, `upper`] (radians).
    ///
    /// LWPR runs on inputs scaled by the box's extent, so that its settings see a unit cube;
    /// init_D 25 with a faster metric (alpha 250) learnt best of init_D 4–100 × alpha
    /// 50/250 on the bundled robot: narrower fields (init_D 50–100) end lower after 500
    /// attempts (NMSE 0.05–0.08) but leave most of the box uncovered for the first 50.
    pub fn new(arm: &str, lower: [f64; 3], upper: [f64; 3]) -> Result<ReachabilityMap, LwprError> {
        check_box(&lower, &upper)?;
        let norm_in = (0..3).map(|k| upper[k] - lower[k]).collect();
        let lwpr = Lwpr::new(LwprConfig { init_d: 25.0, init_alpha: 250.0, norm_in, ..LwprConfig::new(3) })?;
        Ok(ReachabilityMap { version: VERSION, arm: arm.into(), lower, upper, lwpr, attempts: Vec::new() })
    }

    /// Learns from one attempt (rejects a non-finite gaze or an R outside [0, 1]).
    pub fn update(&mut self, attempt: Attempt) -> Result<(), LwprError> {
        if !(0.0..=1.0).contains(&attempt.r) {
            return Err(LwprError::Input(format!("R = {} is outside [0, 1]", attempt.r)));
        }
        self.lwpr.update(&attempt.gaze, attempt.r)?;
        self.attempts.push(attempt);
        Ok(())
    }

    /// R at `gaze`, clamped to [0, 1].
    pub fn r(&self, gaze: &[f64; 3]) -> Result<f64, LwprError> {
        Ok(self.lwpr.predict(gaze)?.value.clamp(0.0, 1.0))
    }

    /// R at `gaze` with J_RS by central differences on the unclamped LWPR output (LWPR's
    /// prediction is smooth: Gaussian weights on local linear models).
    pub fn estimate(&self, gaze: &[f64; 3]) -> Result<Estimate, LwprError> {
        let centre = self.lwpr.predict(gaze)?;
        let mut gradient = [0.0; 3];
        for (k, slope) in gradient.iter_mut().enumerate() {
            let h = 1e-4 * (self.upper[k] - self.lower[k]);
            let (mut plus, mut minus) = (*gaze, *gaze);
            plus[k] += h;
            minus[k] -= h;
            *slope = (self.lwpr.predict(&plus)?.value - self.lwpr.predict(&minus)?.value) / (2.0 * h);
        }
        Ok(Estimate {
            r: centre.value.clamp(0.0, 1.0),
            gradient,
            confidence: centre.confidence,
            inside: (0..3).all(|k| gaze[k] >= self.lower[k] && gaze[k] <= self.upper[k]),
        })
    }

    pub fn attempts(&self) -> &[Attempt] {
        &self.attempts
    }

    pub fn receptive_fields(&self) -> usize {
        self.lwpr.receptive_fields()
    }

    /// The map as JSON (versioned; LWPR's state is restored exactly).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// Restores a map written by [`ReachabilityMap::to_json`].
    pub fn from_json(text: &str) -> Result<ReachabilityMap, LwprError> {
        let map: ReachabilityMap =
            serde_json::from_str(text).map_err(|e| LwprError::Format(format!("reachability map: {e}")))?;
        if map.version != VERSION {
            return Err(LwprError::Format(format!("reachability map version {} is not {VERSION}", map.version)));
        }
        check_box(&map.lower, &map.upper)?;
        if map.lwpr.inputs() != 3 {
            return Err(LwprError::Format(format!("the map's LWPR has {} inputs, not 3", map.lwpr.inputs())));
        }
        Ok(ReachabilityMap { lwpr: map.lwpr.checked()?, ..map })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth stand-in for R: high near the box's centre, falling off to its sides.
    fn bump(g: &[f64; 3]) -> f64 {
        0.9 * (-(g[0] * g[0] + 2.0 * g[1] * g[1] + 4.0 * (g[2] - 0.2).powi(2))).exp()
    }

    #[test]
    fn the_map_learns_a_smooth_r_its_gradient_points_uphill_and_it_restores_exactly() {
        use rand::{Rng, SeedableRng};
        let (lower, upper) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]);
        let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..3000 {
            let g = [0, 1, 2].map(|k| rng.random_range(lower[k]..upper[k]));
            map.update(Attempt { gaze: g, r: bump(&g), reached: bump(&g) > 0.5 }).expect("update");
        }
        assert_eq!(map.attempts().len(), 3000);
        let probe = [0.4, -0.3, 0.2];
        let estimate = map.estimate(&probe).expect("estimate");
        assert!((estimate.r - bump(&probe)).abs() < 0.05, "{} vs {}", estimate.r, bump(&probe));
        // Uphill is towards the centre in yaw and pitch.
        assert!(estimate.gradient[0] < 0.0 && estimate.gradient[1] > 0.0, "{:?}", estimate.gradient);
        assert!(estimate.inside && !map.estimate(&[1.5, 0.0, 0.2]).expect("outside").inside);
        let restored = ReachabilityMap::from_json(&map.to_json()).expect("restore");
        assert_eq!(restored, map);
        assert_eq!(restored.r(&probe).expect("r").to_bits(), map.r(&probe).expect("r").to_bits());
    }

    #[test]
    fn bad_attempts_and_bad_files_are_rejected() {
        let mut map = ReachabilityMap::new("left", [-1.0; 3], [1.0; 3]).expect("map");
        assert!(map.update(Attempt { gaze: [0.0, f64::NAN, 0.0], r: 0.5, reached: false }).is_err());
        assert!(map.update(Attempt { gaze: [0.0; 3], r: 1.5, reached: true }).is_err());
        assert!(map.attempts().is_empty(), "a rejected attempt is not kept");
        assert!(ReachabilityMap::new("left", [0.0; 3], [0.0; 3]).is_err(), "empty box");
        let mut text = map.to_json();
        text = text.replacen("\"version\":1", "\"version\":9", 1);
        assert!(ReachabilityMap::from_json(&text).is_err());
        assert!(ReachabilityMap::from_json("{}").is_err());
        let empty_box = map.to_json().replacen("\"upper\":[1.0,1.0,1.0]", "\"upper\":[-1.0,1.0,1.0]", 1);
        assert_ne!(empty_box, map.to_json(), "the test edits the box");
        assert!(ReachabilityMap::from_json(&empty_box).is_err(), "a file's empty gaze box is refused");
    }
}
