//! The head keeping the hand in view, as iCub's gaze controller does when it tracks its hand.

use bodyschema_model::{Chain, ModelError, Robot, RobotProfile};
use nalgebra::Vector3;

use bodyschema_calib::control::gaze::{GazeError, GazeModel};

/// Each frame the head fixates the real hand's centre (halfway from the hand link to the
/// centroid of its fingertips; for a hand without fingertip links, the centre of the hand
/// link's mesh) with neck yaw, neck pitch and vergence. While the arm swings
/// away, the head keeps looking where the babbling would have put the hand, so the hand
/// leaves the view.
#[derive(Debug, Clone)]
pub struct HandTracking {
    gaze: GazeModel,
    hand: Chain,
    fingertips: Vec<Chain>,
    /// Where the hand's centre lies in the hand link when no fingertips say (metres).
    hand_from_centre: Vector3<f64>,
}

impl HandTracking {
    /// The profile's gaze tracking the hand of its arm `arm` (the first when empty).
    pub fn new(robot: &Robot, profile: &RobotProfile, arm: &str) -> Result<HandTracking, GazeError> {
        let gaze = GazeModel::from_profile(robot, profile)?;
        let arm = profile.arm(arm)?;
        let base = &profile.base;
        let fingertips =
            arm.fingertips.iter().map(|tip| Chain::new(robot, base, tip)).collect::<Result<Vec<_>, ModelError>>()?;
        let hand_link = robot.link_index(&arm.hand)?;
        let hand_from_centre = robot
            .meshes_of(&[hand_link])
            .first()
            .and_then(|m| m.mesh.bounds())
            .map_or_else(Vector3::zeros, |(lo, hi)| Vector3::from([0, 1, 2].map(|k| 0.5 * f64::from(lo[k] + hi[k]))));
        Ok(HandTracking { gaze, hand: Chain::new(robot, base, &arm.hand)?, fingertips, hand_from_centre })
    }

    /// `q` with the gaze joints fixating the hand as it stands in `q`; `q` unchanged when the
    /// hand is out of the head's reach.
    pub fn look_at_hand(&self, q: &[f64]) -> Result<Vec<f64>, GazeError> {
        let base_from_hand = self.hand.forward(q)?;
        let centre = if self.fingertips.is_empty() {
            base_from_hand * nalgebra::Point3::from(self.hand_from_centre)
        } else {
            let mut tips = Vector3::zeros();
            for tip in &self.fingertips {
                tips += tip.forward(q)?.translation.vector;
            }
            nalgebra::Point3::from((base_from_hand.translation.vector + tips / self.fingertips.len() as f64) / 2.0)
        };
        Ok(match self.gaze.fixate(q, &centre) {
            Ok(gaze) => self.gaze.apply(q, &gaze),
            Err(_) => q.to_vec(),
        })
    }
}
