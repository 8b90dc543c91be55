//! The head parameters a profile lets the calibration estimate with an arm's offsets
//! (`[head_calibration]`): offsets of head joints (the eyes' tilt and pans) and a small fixed
//! rotation of each camera in its link.
//!
//! A camera's mounting rotation becomes three joints of the robot model, so that everything
//! that poses a camera through the kinematics (scoring, the hand's pose, servoing, overlays)
//! sees it without a code path of its own: `CAMERA_camera_rx`, `_ry` and `_rz`, revolute
//! about the camera's own x (right), y (down) and z (forward, the optical axis) axes, at its
//! optical centre, in that order (camera_from_rotated = Rx·Ry·Rz). No encoder reports them,
//! so their measured value is 0 and their offset is the rotation.

use serde::Deserialize;

use super::CameraSpec;
use super::arms::at;
use super::attach::AttachSpec;
use crate::{ModelError, Robot};

/// The bound of head offsets when the profile sets none (degrees): eye encoders are zeroed
/// by hand at start-up to about a degree, and a camera sits in its eyeball to about as much.
const DEFAULT_HEAD_MAX_OFFSET_DEG: f64 = 5.0;

/// The limits of the camera-rotation joints (degrees): wider than any bound an estimate uses.
const CAMERA_JOINT_LIMIT_DEG: f64 = 20.0;

/// `[head_calibration]` as the profile file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadCalibrationSpec {
    /// Head joints whose encoder offsets are estimated (URDF joints, e.g. the eyes' tilt and
    /// the two eye pans, which the version and vergence values drive).
    #[serde(default)]
    pub joints: Vec<String>,
    /// Estimate each camera's rotation in its link (three angles per camera).
    #[serde(default)]
    pub camera_rotations: bool,
    /// Head offsets are kept within ± this (degrees).
    pub max_offset_deg: Option<f64>,
}

/// `[head_calibration]` checked against its robot.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadCalibration {
    /// The head joints whose offsets are estimated.
    pub joints: Vec<String>,
    /// The cameras whose rotations are among `joints`.
    pub rotated_cameras: Vec<String>,
    /// Head offsets are kept within ± this (degrees).
    pub max_offset_deg: f64,
}

/// The three rotation joints of camera `camera`: about its x, y and z axes.
pub fn camera_rotation_joints(camera: &str) -> [String; 3] {
    ["rx", "ry", "rz"].map(|axis| format!("{camera}_camera_{axis}"))
}

/// The link the camera hangs from once its rotation joints are added.
fn mount_link(camera: &str) -> String {
    format!("{camera}_camera_mount")
}

/// The links and joints that carry each camera's rotation: three revolute joints at the
/// camera's optical centre in its link, the last link being where the camera then sits.
pub(crate) fn camera_mounts(cameras: &[CameraSpec]) -> Vec<AttachSpec> {
    let mut attachments = Vec::new();
    for camera in cameras {
        let joints = camera_rotation_joints(&camera.name);
        let links = [format!("{}_camera_rx_link", camera.name), format!("{}_camera_ry_link", camera.name)];
        let parents = [camera.link.clone(), links[0].clone(), links[1].clone()];
        let children = [links[0].clone(), links[1].clone(), mount_link(&camera.name)];
        for (k, ((joint, parent), link)) in joints.into_iter().zip(parents).zip(children).enumerate() {
            let mut axis = [0.0; 3];
            axis[k] = 1.0;
            let first = k == 0;
            attachments.push(AttachSpec {
                link,
                parent,
                joint,
                kind: "revolute".into(),
                axis: Some(axis),
                xyz: if first { camera.xyz } else { None },
                rpy_deg: if first { camera.rpy_deg } else { None },
                limits: Some([-CAMERA_JOINT_LIMIT_DEG, CAMERA_JOINT_LIMIT_DEG]),
                velocity: None,
            });
        }
    }
    attachments
}

/// The camera as it hangs from its mount: on the mount link, at its origin.
pub(crate) fn mounted(camera: &CameraSpec) -> CameraSpec {
    CameraSpec { link: mount_link(&camera.name), xyz: None, rpy_deg: None, ..camera.clone() }
}

impl HeadCalibration {
    /// Every head parameter as a joint of the model: the head joints, then each rotated
    /// camera's three rotation joints.
    pub fn parameters(&self) -> Vec<String> {
        let cameras = self.rotated_cameras.iter().flat_map(|c| camera_rotation_joints(c));
        self.joints.iter().cloned().chain(cameras).collect()
    }

    /// Checks `spec` against `robot` (loaded with the profile's attachments, the camera
    /// mounts among them) and the profile's cameras.
    pub(crate) fn from_spec(
        spec: &HeadCalibrationSpec,
        robot: &Robot,
        cameras: &[CameraSpec],
    ) -> Result<HeadCalibration, ModelError> {
        let max_offset_deg = spec.max_offset_deg.unwrap_or(DEFAULT_HEAD_MAX_OFFSET_DEG);
        if !(max_offset_deg > 0.0 && max_offset_deg <= CAMERA_JOINT_LIMIT_DEG) {
            return Err(ModelError::Invalid {
                key: "head_calibration.max_offset_deg".into(),
                message: format!("must be in (0, {CAMERA_JOINT_LIMIT_DEG}] degrees, got {max_offset_deg}"),
            });
        }
        let mut joints = Vec::new();
        for (k, joint) in spec.joints.iter().enumerate() {
            robot.variable_index(joint).map_err(at(&format!("head_calibration.joints[{k}]")))?;
            if joints.contains(joint) {
                return Err(ModelError::DuplicateJoint { name: joint.clone() });
            }
            joints.push(joint.clone());
        }
        let mut rotated_cameras = Vec::new();
        if spec.camera_rotations {
            if cameras.is_empty() {
                return Err(ModelError::Invalid {
                    key: "head_calibration.camera_rotations".into(),
                    message: "the profile has no [[cameras]] to rotate".into(),
                });
            }
            for camera in cameras {
                for joint in camera_rotation_joints(&camera.name) {
                    robot.variable_index(&joint).map_err(|_| ModelError::Invalid {
                        key: "head_calibration.camera_rotations".into(),
                        message: format!(
                            "the robot has no joint '{joint}': load it with the profile's attachments \
                             (ProfileSpec::attachments), which add the cameras' rotation joints"
                        ),
                    })?;
                }
                rotated_cameras.push(camera.name.clone());
            }
        }
        Ok(HeadCalibration { joints, rotated_cameras, max_offset_deg })
    }
}
