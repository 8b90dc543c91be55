//! The online motor map of Gaskett and Cheng (the ATR humanoid): a Kohonen self-organising
//! map on a 10 × 8 × 5 lattice whose units each hold a posture, the gaze code and the arm
//! joints, that puts the hand at the images' centres. It is trained online whenever the hand
//! is seen, each sample's learning rate scaled down by the hand's distance from the image
//! centres; the best-matching unit is found by a weighted Euclidean distance (weight 1 on
//! the gaze, less on the arm), and only the arm is driven towards it.
//!
//! The paper gives no schedules; ours: the learning rate falls from 0.5 to 0.05 and the
//! neighbourhood's σ from 2.5 to 0.7 lattice units, both exponentially over the first
//! `anneal_samples` samples (1 500, two minutes of frames at 12.5/s), then stay. The lattice
//! starts ordered: its three axes laid over the gaze box (yaw, pitch, vergence), every arm
//! part at the rest posture, so the map unfolds from the start instead of twisting.

use serde::{Deserialize, Serialize};

/// The largest angle a unit's posture or a scale may hold when read back (rad, 720°).
const MAX_ANGLE: f64 = 4.0 * std::f64::consts::PI;

/// Settings of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SomConfig {
    /// Units along yaw, pitch and vergence: 10 × 8 × 5 = 400, the paper's.
    pub shape: [usize; 3],
    /// Weight of the arm joints in the best-matching distance (the gaze's is 1): 0.3, so a
    /// unit is chosen by where the eyes look, and among near ones by the arm's posture.
    pub arm_weight: f64,
    /// Learning rate at the start and after annealing.
    pub rate: [f64; 2],
    /// Neighbourhood σ (lattice units) at the start and after annealing.
    pub sigma: [f64; 2],
    /// Samples over which rate and σ anneal.
    pub anneal_samples: u64,
    /// A sample's rate is scaled by max(0, 1 − d/this), d the hand's mean pixel distance from
    /// the image centres: 80 px, half the image's width at 320 px.
    pub centre_scale_px: f64,
}

impl Default for SomConfig {
    fn default() -> Self {
        SomConfig {
            shape: [10, 8, 5],
            arm_weight: 0.3,
            rate: [0.5, 0.05],
            sigma: [2.5, 0.7],
            anneal_samples: 1500,
            centre_scale_px: 80.0,
        }
    }
}

/// Why the map refused a sample or a query.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SomError {
    /// The posture has the wrong length or a value that is not finite; the message says.
    #[error("SOM: {0}")]
    Input(String),
}

/// The map: 400 postures [yaw, pitch, vergence, arm joints…] (rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotorMap {
    config: SomConfig,
    arm_joints: usize,
    units: Vec<Vec<f64>>,
    samples: u64,
    /// Per dimension, the scale distances are measured in (the gaze box and joint box sizes),
    /// so that radians of vergence and of shoulder count alike.
    scale: Vec<f64>,
}

impl MotorMap {
    /// An ordered map over the gaze box `gaze_lower`..`gaze_upper`, every unit's arm at `rest`;
    /// `arm_range` is each arm joint's range (for the distance's scale).
    pub fn new(
        config: SomConfig,
        gaze_lower: [f64; 3],
        gaze_upper: [f64; 3],
        rest: &[f64],
        arm_range: &[f64],
    ) -> Result<MotorMap, SomError> {
        if rest.len() != arm_range.len() || arm_range.iter().any(|r| !(r.is_finite() && *r > 0.0)) {
            return Err(SomError::Input("the arm's rest and ranges need one positive range per joint".into()));
        }
        if config.shape.contains(&0) {
            return Err(SomError::Input("the lattice needs at least one unit along each axis".into()));
        }
        let [a, b, c] = config.shape;
        let along = |k: usize, i: usize, n: usize| {
            let t = if n > 1 { i as f64 / (n - 1) as f64 } else { 0.5 };
            gaze_lower[k] + t * (gaze_upper[k] - gaze_lower[k])
        };
        let mut units = Vec::with_capacity(a * b * c);
        for i in 0..a {
            for j in 0..b {
                for k in 0..c {
                    let mut unit = vec![along(0, i, a), along(1, j, b), along(2, k, c)];
                    unit.extend_from_slice(rest);
                    units.push(unit);
                }
            }
        }
        let mut scale: Vec<f64> = (0..3).map(|k| (gaze_upper[k] - gaze_lower[k]).abs().max(1e-6)).collect();
        scale.extend_from_slice(arm_range);
        Ok(MotorMap { config, arm_joints: rest.len(), units, samples: 0, scale })
    }

    /// The map if its lattice, postures and settings are consistent and finite: a map read
    /// from a file goes through this.
    pub fn checked(self) -> Result<MotorMap, SomError> {
        let c = &self.config;
        let units = c.shape.iter().try_fold(1_usize, |n, &k| n.checked_mul(k));
        let settings_ok = c.shape.iter().all(|&k| k >= 1)
            && c.arm_weight.is_finite()
            && c.arm_weight >= 0.0
            && c.rate.iter().all(|r| r.is_finite() && *r > 0.0 && *r <= 1.0)
            && c.sigma.iter().all(|s| s.is_finite() && *s > 0.0)
            && c.centre_scale_px.is_finite()
            && c.centre_scale_px > 0.0;
        if !settings_ok {
            return Err(SomError::Input(
                "the SOM's settings are out of range (lattice ≥ 1 per axis, rates in (0, 1], σ and centre scale > 0)"
                    .into(),
            ));
        }
        let dims = 3 + self.arm_joints;
        if units != Some(self.units.len())
            || self.scale.len() != dims
            || self.scale.iter().any(|s| !(*s > 0.0 && *s <= MAX_ANGLE))
            || self.units.iter().any(|u| u.len() != dims || u.iter().any(|v| !(v.abs() <= MAX_ANGLE)))
        {
            return Err(SomError::Input(format!(
                "the SOM needs {} units of {dims} angles within ±720° and {dims} scales in (0, 720°]",
                units.map_or_else(|| "?".into(), |n| n.to_string())
            )));
        }
        Ok(self)
    }

    /// Arm joints in a unit's posture.
    pub fn arm_joints(&self) -> usize {
        self.arm_joints
    }

    /// The units' postures, lattice order (vergence fastest, then pitch, then yaw).
    pub fn units(&self) -> &[Vec<f64>] {
        &self.units
    }

    /// Samples learnt.
    pub fn samples(&self) -> u64 {
        self.samples
    }

    fn check(&self, posture: &[f64]) -> Result<(), SomError> {
        if posture.len() != 3 + self.arm_joints {
            return Err(SomError::Input(format!(
                "a posture is the gaze code and {} arm joints, {} values; got {}",
                self.arm_joints,
                3 + self.arm_joints,
                posture.len()
            )));
        }
        if posture.iter().any(|v| !v.is_finite()) {
            return Err(SomError::Input("a posture value is not finite".into()));
        }
        Ok(())
    }

    /// The best-matching unit for `posture` ([gaze…, arm…]): weight 1 on the gaze, `arm_weight`
    /// on the arm (0 picks by the gaze alone), distances in units of each dimension's range.
    pub fn best_match(&self, posture: &[f64], arm_weight: f64) -> Result<usize, SomError> {
        self.check(posture)?;
        let distance = |unit: &Vec<f64>| -> f64 {
            unit.iter()
                .zip(posture)
                .zip(&self.scale)
                .enumerate()
                .map(|(d, ((u, p), s))| (if d < 3 { 1.0 } else { arm_weight }) * ((u - p) / s).powi(2))
                .sum()
        };
        Ok((0..self.units.len())
            .min_by(|&x, &y| distance(&self.units[x]).total_cmp(&distance(&self.units[y])))
            .unwrap_or(0))
    }

    /// The arm posture the map gives for the eyes fixating with `gaze`, the arm now at `arm`:
    /// the best-matching unit's arm part.
    pub fn open_loop(&self, gaze: &[f64; 3], arm: &[f64]) -> Result<&[f64], SomError> {
        let mut posture = gaze.to_vec();
        posture.extend_from_slice(arm);
        let unit = self.best_match(&posture, self.config.arm_weight)?;
        Ok(&self.units[unit][3..])
    }

    /// Learns the posture at which the hand was seen `distance_px` (mean over the images) from
    /// the image centres; returns the rate used (0: too far to learn from).
    pub fn train(&mut self, posture: &[f64], distance_px: f64) -> Result<f64, SomError> {
        self.check(posture)?;
        let closeness = (1.0 - distance_px.max(0.0) / self.config.centre_scale_px).max(0.0);
        if closeness == 0.0 || !distance_px.is_finite() {
            return Ok(0.0);
        }
        let progress = (self.samples as f64 / self.config.anneal_samples.max(1) as f64).min(1.0);
        let anneal = |[start, end]: [f64; 2]| start * (end / start).powf(progress);
        let (rate, sigma) = (anneal(self.config.rate) * closeness, anneal(self.config.sigma));
        let winner = self.best_match(posture, self.config.arm_weight)?;
        let [_, b, c] = self.config.shape;
        let at = |u: usize| [(u / (b * c)) as f64, ((u / c) % b) as f64, (u % c) as f64];
        let w = at(winner);
        for (u, unit) in self.units.iter_mut().enumerate() {
            let l = at(u);
            let lattice_squared: f64 = (0..3).map(|k| (l[k] - w[k]).powi(2)).sum();
            let h = rate * (-lattice_squared / (2.0 * sigma * sigma)).exp();
            if h < 1e-6 {
                continue;
            }
            for (value, target) in unit.iter_mut().zip(posture) {
                *value += h * (target - *value);
            }
        }
        self.samples += 1;
        Ok(rate)
    }
}

/// The visibility confidence of the blending: ramps from 0 to 1 over `ramp_s` while the
/// object is seen, drops to 0 when it is lost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Confidence {
    /// The ramp's duration (s): 0.5, the paper's.
    pub ramp_s: f64,
    /// The confidence now.
    pub value: f64,
}

impl Default for Confidence {
    fn default() -> Self {
        Confidence { ramp_s: 0.5, value: 0.0 }
    }
}

impl Confidence {
    /// The confidence of an object seen for the last `seen_for_s` without a break (0: not
    /// seen now): the ramp's value after that long.
    pub fn after(seen_for_s: f64, ramp_s: f64) -> f64 {
        if seen_for_s.is_finite() && seen_for_s > 0.0 { (seen_for_s / ramp_s.max(1e-9)).min(1.0) } else { 0.0 }
    }

    /// The confidence after `dt_s` in which the object was `seen` or not.
    pub fn step(&mut self, seen: bool, dt_s: f64) -> f64 {
        self.value = if seen { (self.value + dt_s.max(0.0) / self.ramp_s.max(1e-9)).min(1.0) } else { 0.0 };
        self.value
    }
}

/// The blended command c·closed + (1 − c)·open.
pub fn blend(confidence: f64, closed: &[f64], open: &[f64]) -> Vec<f64> {
    let c = confidence.clamp(0.0, 1.0);
    closed.iter().zip(open).map(|(a, b)| c * a + (1.0 - c) * b).collect()
}

/// The gains of the blended command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepGains {
    /// k of the closed loop q̇ = −k·Ĵ⁺·u (1/s).
    pub closed: f64,
    /// k_o of the open loop q̇ = k_o·(q_open − q) (1/s).
    pub open: f64,
    /// Each joint's speed limit (rad/s).
    pub max_speed: f64,
}

/// One cycle's joint velocity: the closed loop's `closed` and the open loop towards `goal`
/// from `q`, blended by `confidence`, each joint clamped to the speed limit.
pub fn blended_velocity(confidence: f64, closed: &[f64], goal: &[f64], q: &[f64], gains: &StepGains) -> Vec<f64> {
    let open: Vec<f64> = goal.iter().zip(q).map(|(g, q)| gains.open * (g - q)).collect();
    blend(confidence, closed, &open).into_iter().map(|v| v.clamp(-gains.max_speed, gains.max_speed)).collect()
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// A made-up smooth "posture that fixates the hand": arm joints as functions of the gaze.
    fn arm_for(gaze: &[f64; 3]) -> [f64; 2] {
        [0.5 * gaze[0] + 0.2 * gaze[1], -0.3 * gaze[1] + 1.5 * gaze[2]]
    }

    #[test]
    fn the_map_learns_postures_online_and_hands_back_the_arm_for_a_gaze() {
        let (lower, upper) = ([-0.6, -0.7, 0.15], [0.2, 0.1, 0.34]);
        let mut map = MotorMap::new(SomConfig::default(), lower, upper, &[0.0, 0.0], &[1.0, 1.0]).expect("map");
        assert_eq!(map.units().len(), 400);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let draw = |rng: &mut ChaCha8Rng| -> [f64; 3] { [0, 1, 2].map(|k| rng.random_range(lower[k]..upper[k])) };
        for _ in 0..3000 {
            let gaze = draw(&mut rng);
            let mut posture = gaze.to_vec();
            posture.extend(arm_for(&gaze));
            map.train(&posture, rng.random_range(0.0..40.0)).expect("train");
        }
        // Queried by the gaze alone (the arm far away) and from near the answer, the unit's
        // arm is within about the lattice's spacing of the truth: neighbouring units differ by
        // 0.045 rad in the first joint (yaw spacing 0.089 × 0.5) and 0.071 in the second
        // (vergence spacing 0.0475 × 1.5), so a nearest unit is up to half that off, more at
        // the lattice's edges, which a SOM pulls inwards.
        for (arm_now, bound) in [(None, 0.08), (Some(0.05), 0.1)] {
            let mut errors = Vec::new();
            for _ in 0..200 {
                let gaze = draw(&mut rng);
                let truth = arm_for(&gaze);
                let unit = match arm_now {
                    None => map.best_match(&[gaze[0], gaze[1], gaze[2], 0.0, 0.0], 0.0).expect("bmu"),
                    Some(off) => {
                        let posture = [gaze[0], gaze[1], gaze[2], truth[0] + off, truth[1] - off];
                        map.best_match(&posture, SomConfig::default().arm_weight).expect("bmu")
                    }
                };
                let arm = &map.units()[unit][3..];
                errors.push((0..2).map(|k| (arm[k] - truth[k]).abs()).fold(0.0, f64::max));
            }
            errors.sort_by(f64::total_cmp);
            assert!(
                errors[100] < 0.03 && errors[199] < bound,
                "{arm_now:?}: median {} worst {}",
                errors[100],
                errors[199]
            );
        }
        assert!(map.open_loop(&[-0.2, -0.3, 0.25], &[0.0, 0.0]).is_ok());
        // Seen far from the centres, the hand teaches nothing; a wrong posture is refused.
        let before = map.clone();
        assert_eq!(map.train(&[0.0, 0.0, 0.2, 0.0, 0.0], 200.0), Ok(0.0));
        assert_eq!(map, before);
        assert!(map.train(&[0.0, 0.0, 0.2, f64::NAN, 0.0], 0.0).is_err());
        assert!(map.open_loop(&[0.0, 0.0, 0.2], &[0.0]).is_err());
    }

    #[test]
    fn the_confidence_ramps_over_half_a_second_and_drops_when_lost() {
        let mut c = Confidence::default();
        let values: Vec<f64> = (0..30).map(|_| c.step(true, 0.02)).collect();
        assert!((values[12] - 0.52).abs() < 1e-9 && values[29] == 1.0, "{values:?}");
        assert_eq!(c.step(false, 0.02), 0.0);
        assert_eq!(blend(0.25, &[4.0, 8.0], &[0.0, 0.0]), vec![1.0, 2.0]);
    }
}
