//! The `HandPose` and `Servo` services: the hand from raw and calibrated kinematics, and one
//! step of position-based visual servoing on the calibrated kinematics.

use std::sync::Arc;

use bodyschema_calib::model::JointOffsets;
use bodyschema_calib::servo::{Gain, ServoConfig, ServoModel, servo_step};
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::hand_pose_server::HandPose;
use bodyschema_proto::v1::servo_server::Servo;
use tonic::{Request, Response, Status};

use super::convert::{finite, invalid, isometry, pose, positions};
use super::state::{RobotEntry, ServerState, lock};
use crate::hand_geometry::{FINGERTIPS, HAND};

#[derive(Debug, Clone)]
pub(crate) struct HandService {
    pub(crate) state: Arc<ServerState>,
}

/// The robot, the measured and the calibrated joint positions, the joints the offsets are
/// for and the offsets applied (none without a session or before its first estimate).
struct Kinematics {
    robot: Arc<RobotEntry>,
    measured: Vec<f64>,
    calibrated: Vec<f64>,
    joints: JointOffsets,
    offsets: Vec<f64>,
}

impl HandService {
    fn kinematics(&self, session_id: &str, robot: &str, encoders: Option<&pb::Encoders>) -> Result<Kinematics, Status> {
        let (robot, joints, offsets) = if session_id.is_empty() {
            let robot = self.state.robot(robot, "robot")?;
            let joints = robot.loaded.profile.calibrated_joints.clone();
            (robot, joints, Vec::new())
        } else {
            let session = self.state.session(session_id, "session_id")?;
            let session = lock(&session)?;
            let robot = self.state.robot(&session.robot, "robot")?;
            let offsets = session.calibrator.estimate().map(|e| e.offsets.clone()).unwrap_or_default();
            (robot, session.calibrator.offsets().clone(), offsets)
        };
        let measured = positions(&robot.loaded, encoders, "encoders")?;
        let mut calibrated = measured.clone();
        if !offsets.is_empty() {
            joints.apply(&mut calibrated, &offsets).map_err(|e| Status::internal(e.to_string()))?;
        }
        Ok(Kinematics { robot, measured, calibrated, joints, offsets })
    }
}

fn camera_index(robot: &RobotEntry, name: &str) -> Result<usize, Status> {
    let cameras = &robot.loaded.profile.cameras;
    if cameras.is_empty() {
        return Err(Status::failed_precondition("the robot has no cameras"));
    }
    if name.is_empty() {
        return Ok(0);
    }
    cameras.iter().position(|c| c.name == name).ok_or_else(|| {
        let known: Vec<_> = cameras.iter().map(|c| c.name.as_str()).collect();
        Status::not_found(format!("camera: no camera '{name}' ({})", known.join(", ")))
    })
}

fn offsets_message(k: &Kinematics) -> Vec<pb::JointOffset> {
    k.joints
        .names()
        .iter()
        .zip(&k.offsets)
        .map(|(joint, o)| pb::JointOffset { joint: joint.clone(), offset_deg: o.to_degrees(), std_deg: 0.0 })
        .collect()
}

#[tonic::async_trait]
impl HandPose for HandService {
    async fn get(&self, request: Request<pb::HandPoseRequest>) -> Result<Response<pb::HandPoseResponse>, Status> {
        let request = request.into_inner();
        let k = self.kinematics(&request.session_id, &request.robot, request.encoders.as_ref())?;
        let camera = camera_index(&k.robot, &request.camera)?;
        let cameras = &k.robot.loaded.profile.cameras;
        let geometry = k.robot.hand.as_ref().ok_or_else(|| {
            Status::failed_precondition("the robot has no hand links seen from its cameras (see the server's log)")
        })?;
        let internal = |e: anyhow::Error| Status::internal(format!("{e:#}"));
        let (raw, calibrated) =
            (geometry.views(&k.measured).map_err(internal)?, geometry.views(&k.calibrated).map_err(internal)?);
        let point = |p: &Option<nalgebra::Point2<f64>>| p.map(|p| pb::Point2 { x: p.x, y: p.y });
        let mut fingertips = Vec::new();
        for ((c, before), after) in cameras.iter().zip(&raw).zip(&calibrated) {
            for (t, name) in FINGERTIPS.iter().enumerate() {
                fingertips.push(pb::Fingertip {
                    name: (*name).into(),
                    camera: c.name.clone(),
                    raw_px: point(&before.tips[t]),
                    calibrated_px: point(&after.tips[t]),
                });
            }
        }
        Ok(Response::new(pb::HandPoseResponse {
            camera: cameras[camera].name.clone(),
            raw: Some(pose(&raw[camera].camera_from_hand)),
            calibrated: Some(pose(&calibrated[camera].camera_from_hand)),
            fingertips,
            offsets: offsets_message(&k),
        }))
    }
}

#[tonic::async_trait]
impl Servo for HandService {
    async fn step(&self, request: Request<pb::ServoStepRequest>) -> Result<Response<pb::ServoStepResponse>, Status> {
        use pb::servo_step_response::Status as StepStatus;
        let request = request.into_inner();
        let k = self.kinematics(&request.session_id, &request.robot, request.encoders.as_ref())?;
        let camera = camera_index(&k.robot, &request.camera)?;
        let camera = &k.robot.loaded.profile.cameras[camera];
        let desired = isometry(request.desired.as_ref(), "desired")?;
        let config = ServoConfig {
            gain: Gain::Scalar(finite("gain", request.gain.unwrap_or(1.0))?),
            period_s: finite("period_s", request.period_s.unwrap_or(0.05))?,
            ..ServoConfig::default()
        };
        config.check().map_err(|e| invalid("gain/period_s", e))?;
        let model = ServoModel::new(&k.robot.loaded.robot, camera, HAND, k.joints.names())
            .map_err(|e| Status::failed_precondition(format!("the arm cannot be servoed: {e}")))?;
        let command = servo_step(&model, &k.calibrated, &desired, &config).map_err(|e| invalid("encoders", e))?;
        let names = model.joint_names();
        let held: Vec<String> =
            names.iter().zip(&command.held_at_limit).filter(|(_, h)| **h).map(|(n, _)| n.clone()).collect();
        let status = if command.converged {
            StepStatus::Converged
        } else if held.is_empty() {
            StepStatus::Moving
        } else {
            StepStatus::AtLimits
        };
        let e = command.error;
        Ok(Response::new(pb::ServoStepResponse {
            status: status as i32,
            joint_velocities_deg_s: names
                .iter()
                .cloned()
                .zip(command.velocities.iter().map(|v| v.to_degrees()))
                .collect(),
            translation_error_m: (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt(),
            rotation_error_deg: (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]).sqrt().to_degrees(),
            joints_held_at_limits: held,
        }))
    }
}
