//! The head of a robot profile: the joints that move the gaze, the two cameras that fixate,
//! the head's encoder port, and the box of gaze configurations each arm's reachability map
//! covers.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::arms::at;
use crate::{EncoderMap, ModelError, Robot};

/// `[gaze]` as the profile file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeSpec {
    /// The neck's yaw and pitch joints.
    pub neck_yaw: String,
    /// The neck's pitch joint.
    pub neck_pitch: String,
    /// The left and right eyes' pan joints (vergence is left pan − right pan).
    pub left_eye_pan: String,
    /// The right eye's pan joint.
    pub right_eye_pan: String,
    /// The eyes' common tilt joint, if the head has one: the gaze controller of the learned
    /// reaching tracks vertically with it and the neck pitch follows.
    pub eyes_tilt: Option<String>,
    /// The cameras that fixate (profile camera names; "left" and "right" when omitted).
    #[serde(default = "left")]
    pub left_camera: String,
    /// The right fixating camera.
    #[serde(default = "right")]
    pub right_camera: String,
    /// The encoder port that reports the head (the simulator records it).
    pub port: Option<String>,
    /// The gaze box of each arm's reachability map, by arm name.
    #[serde(default, rename = "box")]
    pub boxes: BTreeMap<String, GazeBoxSpec>,
}

fn left() -> String {
    "left".into()
}

fn right() -> String {
    "right".into()
}

/// A box of gaze configurations (degrees): each a [low, high] range.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GazeBoxSpec {
    /// The neck yaw range.
    pub yaw_deg: [f64; 2],
    /// The neck pitch range.
    pub pitch_deg: [f64; 2],
    /// The vergence range.
    pub vergence_deg: [f64; 2],
}

/// `[gaze]` checked against its robot.
#[derive(Debug, Clone, PartialEq)]
pub struct GazeProfile {
    /// Neck yaw, neck pitch, left eye pan, right eye pan.
    pub joints: [String; 4],
    /// The eyes' tilt joint, if any.
    pub eyes_tilt: Option<String>,
    /// The fixating cameras' names.
    pub left_camera: String,
    /// The right fixating camera's name.
    pub right_camera: String,
    /// The head's encoder port, if the profile names one.
    pub port: Option<String>,
    /// Each arm's gaze box (radians): the lower and upper corners of [yaw, pitch, vergence].
    pub boxes: BTreeMap<String, ([f64; 3], [f64; 3])>,
}

impl GazeProfile {
    pub(crate) fn from_spec(spec: &GazeSpec, robot: &Robot, encoders: &EncoderMap) -> Result<GazeProfile, ModelError> {
        let joints = [&spec.neck_yaw, &spec.neck_pitch, &spec.left_eye_pan, &spec.right_eye_pan];
        for (key, joint) in
            ["gaze.neck_yaw", "gaze.neck_pitch", "gaze.left_eye_pan", "gaze.right_eye_pan"].iter().zip(joints)
        {
            robot.variable_index(joint).map_err(at(key))?;
        }
        if let Some(tilt) = &spec.eyes_tilt {
            robot.variable_index(tilt).map_err(at("gaze.eyes_tilt"))?;
        }
        if let Some(port) = &spec.port {
            encoders.port_values(port).map_err(at("gaze.port"))?;
        }
        let mut boxes = BTreeMap::new();
        for (arm, b) in &spec.boxes {
            let key = format!("gaze.box.{arm}");
            let ranges = [b.yaw_deg, b.pitch_deg, b.vergence_deg];
            if let Some((name, r)) = ["yaw_deg", "pitch_deg", "vergence_deg"]
                .iter()
                .zip(ranges)
                .find(|(_, r)| !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]))
            {
                return Err(ModelError::Invalid {
                    key: format!("{key}.{name}"),
                    message: format!("{r:?} is not a finite range [low, high] with low < high"),
                });
            }
            boxes.insert(arm.clone(), (ranges.map(|r| r[0].to_radians()), ranges.map(|r| r[1].to_radians())));
        }
        Ok(GazeProfile {
            joints: joints.map(|j| j.clone()),
            eyes_tilt: spec.eyes_tilt.clone(),
            left_camera: spec.left_camera.clone(),
            right_camera: spec.right_camera.clone(),
            port: spec.port.clone(),
            boxes,
        })
    }
}
