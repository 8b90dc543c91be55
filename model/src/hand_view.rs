//! The hand as each camera sees it at a joint configuration: its pose in the camera and the
//! fingertips projected into the image (what `calibrate` reports per frame and the gRPC
//! `HandPose` service answers).

use nalgebra::{Isometry3, Point2, Point3};

use crate::{Camera, Chain, ModelError, Robot};

/// The hand and fingertip chains of every camera.
#[derive(Debug, Clone)]
pub struct HandGeometry {
    /// Per camera: the camera → hand chain and the camera → fingertip chains.
    cameras: Vec<(Camera, Chain, Vec<Chain>)>,
    fingertips: Vec<String>,
}

/// The hand pose and the projected fingertips of one camera at one configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct HandView {
    /// The pose of the hand link in the camera's optical frame.
    pub camera_from_hand: Isometry3<f64>,
    /// In the order of [`HandGeometry::fingertips`]; `None` behind the camera.
    pub tips: Vec<Option<Point2<f64>>>,
}

impl HandGeometry {
    /// The link `hand` and the links `fingertips`, seen from every camera.
    pub fn new<S: AsRef<str>>(
        robot: &Robot,
        cameras: &[Camera],
        hand: &str,
        fingertips: &[S],
    ) -> Result<HandGeometry, ModelError> {
        let cameras = cameras
            .iter()
            .map(|camera| {
                let hand = Chain::from_camera(robot, camera, hand)?;
                let tips = fingertips
                    .iter()
                    .map(|t| Chain::from_camera(robot, camera, t.as_ref()))
                    .collect::<Result<_, _>>()?;
                Ok((camera.clone(), hand, tips))
            })
            .collect::<Result<_, ModelError>>()?;
        Ok(HandGeometry { cameras, fingertips: fingertips.iter().map(|t| t.as_ref().to_owned()).collect() })
    }

    /// The fingertip links, in the order of [`HandView::tips`].
    pub fn fingertips(&self) -> &[String] {
        &self.fingertips
    }

    /// One view per camera, in the cameras' order.
    pub fn views(&self, q: &[f64]) -> Result<Vec<HandView>, ModelError> {
        self.cameras
            .iter()
            .map(|(camera, hand, tips)| {
                let tips = tips
                    .iter()
                    .map(|t| Ok(camera.intrinsics.project(&Point3::from(t.forward(q)?.translation.vector))))
                    .collect::<Result<_, ModelError>>()?;
                Ok(HandView { camera_from_hand: hand.forward(q)?, tips })
            })
            .collect()
    }
}
