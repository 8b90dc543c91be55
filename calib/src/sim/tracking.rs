//! The head keeping the hand in view, as iCub's gaze controller does when it tracks its hand.

use bodyschema_model::{Chain, ModelError, Robot, RobotProfile};
use nalgebra::Vector3;

use crate::control::gaze::{GazeError, GazeModel};

/// Each frame the head fixates the real hand's centre (halfway from the hand link to the
/// centroid of its fingertips) with neck yaw, neck pitch and vergence. While the arm swings
/// away, the head keeps looking where the babbling would have put the hand, so the hand
/// leaves the view.
#[derive(Debug, Clone)]
pub struct HandTracking {
    gaze: GazeModel,
    hand: Chain,
    fingertips: Vec<Chain>,
}

impl HandTracking {
    /// The profile's gaze tracking the hand of its arm `arm` (the first when empty).
    pub fn new(robot: &Robot, profile: &RobotProfile, arm: &str) -> Result<HandTracking, GazeError> {
        let gaze = GazeModel::from_profile(robot, profile)?;
        let arm = profile.arm(arm)?;
        let base = &profile.base;
        let fingertips =
            arm.fingertips.iter().map(|tip| Chain::new(robot, base, tip)).collect::<Result<Vec<_>, ModelError>>()?;
        Ok(HandTracking { gaze, hand: Chain::new(robot, base, &arm.hand)?, fingertips })
    }

    /// `q` with the gaze joints fixating the hand as it stands in `q`; `q` unchanged when the
    /// hand is out of the head's reach.
    pub fn look_at_hand(&self, q: &[f64]) -> Result<Vec<f64>, GazeError> {
        let hand = self.hand.forward(q)?.translation.vector;
        let mut tips = Vector3::zeros();
        for tip in &self.fingertips {
            tips += tip.forward(q)?.translation.vector;
        }
        let centre = if self.fingertips.is_empty() { hand } else { (hand + tips / self.fingertips.len() as f64) / 2.0 };
        Ok(match self.gaze.fixate(q, &centre.into()) {
            Ok(gaze) => self.gaze.apply(q, &gaze),
            Err(_) => q.to_vec(),
        })
    }
}
