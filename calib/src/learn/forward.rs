//! The eye–arm forward map of the James paper: x = f_arm(q_arm), from the arm's first joints
//! (shoulder and elbow) to the gaze code x = [neck yaw, neck pitch, vergence] that fixates the
//! hand, learnt incrementally from babbling while the head tracks the hand; one LWPR model per
//! gaze value. A reach inverts it with the downhill simplex inside the joint box, minimising
//! ‖f_arm(q) − x_target‖² + w·(q_k − q_k0)², the second term picking one of the redundant
//! solutions (the paper holds the second joint near its reference).

use serde::{Deserialize, Serialize};

use crate::learn::simplex;
use crate::reach::lwpr::{Lwpr, LwprConfig, LwprError};

/// Settings of the forward map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ForwardMapConfig {
    /// LWPR's initial distance metric on inputs normalised by the joint box (each joint's range
    /// is 1): 16, fields about a quarter of each range wide, where the gaze code of the hand
    /// bends little (the map is smooth: angles of a four-joint chain seen from the head).
    pub init_d: f64,
    /// LWPR's learning rate of the distance metric.
    pub init_alpha: f64,
    /// The RFWR mode: each field a full local linear regression (no projection), the
    /// James paper's learner.
    pub rfwr: bool,
}

impl Default for ForwardMapConfig {
    fn default() -> Self {
        ForwardMapConfig { init_d: 16.0, init_alpha: 100.0, rfwr: false }
    }
}

/// The redundancy term of the inversion: `weight`·(q[`joint`] − `value`)², radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Redundancy {
    /// Which input joint (index into q_arm).
    pub joint: usize,
    /// Its preferred value (rad).
    pub value: f64,
    /// Weight against the squared gaze error (both in rad²): 1e-3, so 0.1 rad of the joint
    /// away from its preference weighs as much as 0.18° of gaze error.
    pub weight: f64,
}

/// A posture the inversion found.
#[derive(Debug, Clone, PartialEq)]
pub struct Inversion {
    /// The arm joints (rad), inside the joint box.
    pub q: Vec<f64>,
    /// The map's gaze code there.
    pub gaze: [f64; 3],
    /// ‖f_arm(q) − x_target‖ (rad).
    pub gaze_error: f64,
}

/// The learnt forward map.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ForwardMap {
    models: Vec<Lwpr>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl ForwardMap {
    /// An empty map over the joint box `lower`..`upper` (rad); `gaze_scale` is each gaze
    /// value's typical range (rad), LWPR's output normalisation.
    pub fn new(
        lower: &[f64],
        upper: &[f64],
        gaze_scale: [f64; 3],
        config: &ForwardMapConfig,
    ) -> Result<ForwardMap, LwprError> {
        if lower.len() != upper.len() || lower.iter().zip(upper).any(|(l, u)| !(l < u)) {
            return Err(LwprError::Config(format!("the joint box {lower:?} to {upper:?} is empty")));
        }
        let norm_in: Vec<f64> = lower.iter().zip(upper).map(|(l, u)| u - l).collect();
        let models = gaze_scale
            .iter()
            .map(|&norm_out| {
                Lwpr::new(LwprConfig {
                    init_d: config.init_d,
                    init_alpha: config.init_alpha,
                    norm_in: norm_in.clone(),
                    norm_out,
                    full_rank: config.rfwr,
                    ..LwprConfig::new(lower.len())
                })
            })
            .collect::<Result<_, _>>()?;
        Ok(ForwardMap { models, lower: lower.to_vec(), upper: upper.to_vec() })
    }

    /// The map if its parts are consistent (three models over the joint box's inputs, a box
    /// that is not empty, every model checked): a map read from a file goes through this.
    pub fn checked(self) -> Result<ForwardMap, LwprError> {
        let n = self.lower.len();
        let box_ok = n == self.upper.len()
            && self.lower.iter().zip(&self.upper).all(|(l, u)| l.is_finite() && u.is_finite() && l < u);
        if !box_ok || self.models.len() != 3 || self.models.iter().any(|m| m.inputs() != n) {
            return Err(LwprError::Format(format!(
                "the forward map needs three models over a joint box of {n} joints with lower < upper"
            )));
        }
        let models = self.models.into_iter().map(Lwpr::checked).collect::<Result<_, _>>()?;
        Ok(ForwardMap { models, ..self })
    }

    /// The joint box (rad).
    pub fn joint_box(&self) -> (&[f64], &[f64]) {
        (&self.lower, &self.upper)
    }

    /// Samples learnt.
    pub fn updates(&self) -> u64 {
        self.models[0].updates()
    }

    /// Receptive fields of each gaze value's model.
    pub fn receptive_fields(&self) -> [usize; 3] {
        [0, 1, 2].map(|k| self.models[k].receptive_fields())
    }

    /// Learns that the hand at arm joints `q` is fixated with gaze code `gaze` (rad).
    pub fn update(&mut self, q: &[f64], gaze: &[f64; 3]) -> Result<(), LwprError> {
        for (model, &value) in self.models.iter_mut().zip(gaze) {
            model.update(q, value)?;
        }
        Ok(())
    }

    /// f_arm(q) (rad), with the least activation of any model's nearest field (near 0 where the
    /// map has not learnt).
    pub fn predict(&self, q: &[f64]) -> Result<([f64; 3], f64), LwprError> {
        let mut gaze = [0.0; 3];
        let mut activation = f64::INFINITY;
        for (k, model) in self.models.iter().enumerate() {
            let p = model.predict(q)?;
            gaze[k] = p.value;
            activation = activation.min(p.max_activation);
        }
        Ok((gaze, activation))
    }

    /// The arm posture inside the joint box whose predicted gaze code is nearest `target`,
    /// from `start`, with the `redundancy` term; Nelder–Mead on the clamped posture plus a
    /// penalty outside the box, so the simplex stays near it.
    pub fn invert(&self, target: &[f64; 3], start: &[f64], redundancy: &Redundancy) -> Result<Inversion, LwprError> {
        if start.len() != self.lower.len() || redundancy.joint >= start.len() {
            return Err(LwprError::Input(format!(
                "an inversion needs {} start joints and a redundancy joint below that",
                self.lower.len()
            )));
        }
        let clamp = |q: &[f64]| -> Vec<f64> {
            q.iter().zip(self.lower.iter().zip(&self.upper)).map(|(v, (l, u))| v.clamp(*l, *u)).collect()
        };
        let objective = |q: &[f64]| -> f64 {
            let inside = clamp(q);
            let outside: f64 = q.iter().zip(&inside).map(|(a, b)| (a - b).powi(2)).sum();
            let Ok((gaze, _)) = self.predict(&inside) else { return f64::INFINITY };
            let error: f64 = gaze.iter().zip(target).map(|(g, t)| (g - t).powi(2)).sum();
            error + redundancy.weight * (inside[redundancy.joint] - redundancy.value).powi(2) + outside
        };
        let step: Vec<f64> = self.lower.iter().zip(&self.upper).map(|(l, u)| 0.1 * (u - l)).collect();
        let found = simplex::minimise(objective, &clamp(start), &step, 1e-12, 2000);
        let q = clamp(&found.x);
        let (gaze, _) = self.predict(&q)?;
        let gaze_error = gaze.iter().zip(target).map(|(g, t)| (g - t).powi(2)).sum::<f64>().sqrt();
        Ok(Inversion { q, gaze, gaze_error })
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::reach::setup::ReachSetup;

    /// Babbling samples of the bundled right arm: shoulder and elbow drawn in a box in front
    /// of the body, the hand fixated (the tracker's end, `control::gaze`'s test) within the
    /// arm's gaze box.
    fn babble(
        setup: &ReachSetup,
        lower: &[f64],
        upper: &[f64],
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<(Vec<f64>, [f64; 3])> {
        let variables = setup.arm.variables().to_vec();
        let mut samples = Vec::with_capacity(n);
        while samples.len() < n {
            let q_arm: Vec<f64> = (0..4).map(|k| rng.random_range(lower[k]..upper[k])).collect();
            let mut q = setup.rest.clone();
            for (k, v) in q_arm.iter().enumerate() {
                q[variables[k]] = *v;
            }
            let hand = setup.arm.hand(&q).expect("fk");
            let Ok(gaze) = setup.gaze.fixate(&q, &hand) else { continue };
            if (0..3).all(|k| gaze[k] >= setup.lower[k] && gaze[k] <= setup.upper[k]) {
                samples.push((q_arm, gaze));
            }
        }
        samples
    }

    #[test]
    fn the_forward_map_learns_the_gaze_of_the_hand_and_inverts_it() {
        let (robot, profile) = crate::bundled_for_tests();
        let setup = ReachSetup::new(&robot, &profile, "right").expect("setup");
        let rest: Vec<f64> = setup.arm.variables()[..4].iter().map(|&v| setup.rest[v]).collect();
        let lower: Vec<f64> = rest.iter().zip([0.6, 0.4, 0.6, 0.5]).map(|(r, h)| r - h).collect();
        let upper: Vec<f64> = rest.iter().zip([0.6, 0.4, 0.6, 0.5]).map(|(r, h)| r + h).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let train = babble(&setup, &lower, &upper, 2168, &mut rng);
        let test = babble(&setup, &lower, &upper, 725, &mut rng);
        let scale = [0, 1, 2].map(|k| setup.upper[k] - setup.lower[k]);
        let mut map = ForwardMap::new(&lower, &upper, scale, &ForwardMapConfig::default()).expect("map");
        for _ in 0..PASSES {
            for (q, gaze) in &train {
                map.update(q, gaze).expect("update");
            }
        }
        let mut mse = [0.0; 3];
        for (q, gaze) in &test {
            let (predicted, _) = map.predict(q).expect("predict");
            for k in 0..3 {
                mse[k] += (predicted[k] - gaze[k]).to_degrees().powi(2) / test.len() as f64;
            }
        }
        assert!(mse.iter().all(|m| *m <= 5.7), "test MSE {mse:?} deg²");
        // Inverted for held-out gaze codes, the posture puts the true hand where the eyes
        // fixate, and the redundancy term holds the shoulder roll near its rest.
        let variables = setup.arm.variables().to_vec();
        let redundancy = Redundancy { joint: 1, value: rest[1], weight: 1e-3 };
        let mut misses = Vec::new();
        for (_, gaze) in test.iter().take(40) {
            let found = map.invert(gaze, &rest, &redundancy).expect("invert");
            let mut q = setup.rest.clone();
            for (k, v) in found.q.iter().enumerate() {
                q[variables[k]] = *v;
            }
            let hand = setup.arm.hand(&q).expect("fk");
            let target = setup.gaze.fixation(&setup.gaze.apply(&setup.rest, gaze)).expect("fk").expect("fixated");
            misses.push((hand - target).norm());
        }
        misses.sort_by(f64::total_cmp);
        assert!(misses[misses.len() / 2] < 0.03, "median open-loop miss {} m", misses[misses.len() / 2]);
    }

    const PASSES: usize = 1;
}
