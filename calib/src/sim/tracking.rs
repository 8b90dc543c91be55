//! The head keeping the hand in view, as iCub's gaze controller does when it tracks its hand.

use bodyschema_model::{Camera, Chain, Robot};

use crate::control::gaze::{GazeError, GazeModel};

/// Each frame the head fixates the real hand's centre (halfway from the wrist to the middle
/// fingertip) with neck yaw, neck pitch and vergence. While the arm swings away, the head
/// keeps looking where the babbling would have put the hand, so the hand leaves the view.
#[derive(Debug, Clone)]
pub struct HandTracking {
    gaze: GazeModel,
    wrist: Chain,
    fingertip: Chain,
}

impl HandTracking {
    /// The gaze of the cameras named `left` and `right`, tracking the right hand.
    pub fn new(robot: &Robot, cameras: &[Camera]) -> Result<HandTracking, GazeError> {
        let camera = |name: &str| {
            cameras.iter().find(|c| c.name == name).ok_or_else(|| bodyschema_model::ModelError::UnknownCamera {
                name: name.to_owned(),
                known: cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
            })
        };
        let gaze = GazeModel::new(
            robot,
            "root_link",
            camera("left")?,
            camera("right")?,
            ["neck_yaw", "neck_pitch", "l_eye_pan", "r_eye_pan"],
        )?;
        Ok(HandTracking {
            gaze,
            wrist: Chain::new(robot, "root_link", "r_hand")?,
            fingertip: Chain::new(robot, "root_link", "r_middle_tip")?,
        })
    }

    /// `q` with the gaze joints fixating the hand as it stands in `q`; `q` unchanged when the
    /// hand is out of the head's reach.
    pub fn look_at_hand(&self, q: &[f64]) -> Result<Vec<f64>, GazeError> {
        let centre = (self.wrist.forward(q)?.translation.vector + self.fingertip.forward(q)?.translation.vector) / 2.0;
        Ok(match self.gaze.fixate(q, &centre.into()) {
            Ok(gaze) => self.gaze.apply(q, &gaze),
            Err(_) => q.to_vec(),
        })
    }
}
