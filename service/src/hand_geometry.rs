//! The hand as each camera sees it at a joint configuration: its pose in the camera and the
//! fingertips projected into the image (what `calibrate` reports per frame and the gRPC
//! `HandPose` service answers).

use anyhow::Result;
use bodyschema_calib::model::{Camera, Chain, Robot};
use nalgebra::{Isometry3, Point2, Point3};

pub const HAND: &str = "r_hand";
pub const FINGERTIPS: [&str; 3] = ["r_thumb_tip", "r_index_tip", "r_middle_tip"];

/// The hand and fingertip chains of every camera.
#[derive(Debug, Clone)]
pub struct HandGeometry {
    /// Per camera: the camera → hand chain and the camera → fingertip chains.
    cameras: Vec<(Camera, Chain, Vec<Chain>)>,
}

/// The hand pose and the projected fingertips of one camera at one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct HandView {
    pub camera_from_hand: Isometry3<f64>,
    /// In `FINGERTIPS` order; `None` behind the camera.
    pub tips: Vec<Option<Point2<f64>>>,
}

impl HandGeometry {
    pub fn new(robot: &Robot, cameras: &[Camera]) -> Result<HandGeometry> {
        let cameras = cameras
            .iter()
            .map(|camera| {
                let hand = Chain::from_camera(robot, camera, HAND)?;
                let tips = FINGERTIPS.iter().map(|t| Chain::from_camera(robot, camera, t)).collect::<Result<_, _>>()?;
                Ok((camera.clone(), hand, tips))
            })
            .collect::<Result<_>>()?;
        Ok(HandGeometry { cameras })
    }

    /// One view per camera, in the cameras' order.
    pub fn views(&self, q: &[f64]) -> Result<Vec<HandView>> {
        self.cameras
            .iter()
            .map(|(camera, hand, tips)| {
                let tips = tips
                    .iter()
                    .map(|t| Ok(camera.intrinsics.project(&Point3::from(t.forward(q)?.translation.vector))))
                    .collect::<Result<_>>()?;
                Ok(HandView { camera_from_hand: hand.forward(q)?, tips })
            })
            .collect()
    }
}
