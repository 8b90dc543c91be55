//! What the `HandPose` and `Servo` services share: a request's measured and calibrated
//! joint positions, and the camera it names.

use std::sync::{Arc, Mutex};

use bodyschema_model::JointOffsets;
use bodyschema_proto::v1 as pb;
use tonic::Status;

use super::convert::positions;
use super::robots::{RobotEntry, Robots};
use super::sessions::{SessionTable, find_session};
use super::status::{clip, invalid, lock};

/// Where a request's posture comes from: the robots, and the sessions whose estimates
/// correct their encoders.
#[derive(Debug, Clone)]
pub(crate) struct Postures {
    pub(crate) robots: Arc<Robots>,
    pub(crate) sessions: Arc<Mutex<SessionTable>>,
}

/// The robot, the measured and the calibrated joint positions, the joints the offsets are
/// for and the offsets applied (none without a session or before its first estimate).
pub(crate) struct Kinematics {
    pub(crate) robot: Arc<RobotEntry>,
    /// The arm asked about (the session's, else the request's, else the first).
    pub(crate) arm: String,
    pub(crate) measured: Vec<f64>,
    pub(crate) calibrated: Vec<f64>,
    pub(crate) joints: JointOffsets,
    pub(crate) offsets: Vec<f64>,
}

impl Kinematics {
    /// From the raw encoders, with the offsets of session `session_id` (none when empty), for
    /// the arm `arm` (empty: the session's, or the profile's first).
    pub(crate) fn of(
        state: &Postures,
        session_id: &str,
        robot: &str,
        arm: &str,
        encoders: Option<&pb::Encoders>,
    ) -> Result<Kinematics, Status> {
        let (robot, arm, joints, offsets) = if session_id.is_empty() {
            let robot = state.robots.get(robot, "robot")?;
            let arm = robot.loaded.profile.arm(arm).map_err(|e| Status::not_found(format!("arm: {e}")))?;
            let joints =
                JointOffsets::new(&robot.loaded.robot, &arm.joints).map_err(|e| Status::internal(e.to_string()))?;
            let name = arm.name.clone();
            (robot, name, joints, Vec::new())
        } else {
            // The session's last published estimate: never waits for a frame in work.
            let session = find_session(&state.sessions, session_id, "session_id")?;
            let info = &session.info;
            if !arm.is_empty() && arm != info.arm {
                return Err(invalid(
                    "arm",
                    format!("the session calibrates the {} arm, not '{}'", info.arm, clip(arm)),
                ));
            }
            let robot = state.robots.get(&info.robot, "robot")?;
            let offsets = lock(&session.published)?.offsets.clone();
            (robot, info.arm.clone(), session.joints.clone(), offsets)
        };
        let measured = positions(&robot.loaded, encoders, "encoders")?;
        let mut calibrated = measured.clone();
        if !offsets.is_empty() {
            joints.apply(&mut calibrated, &offsets).map_err(|e| Status::internal(e.to_string()))?;
        }
        Ok(Kinematics { robot, arm, measured, calibrated, joints, offsets })
    }
}

pub(crate) fn camera_index(robot: &RobotEntry, name: &str) -> Result<usize, Status> {
    let cameras = &robot.loaded.profile.cameras;
    if cameras.is_empty() {
        return Err(Status::failed_precondition("the robot has no cameras"));
    }
    if name.is_empty() {
        return Ok(0);
    }
    cameras.iter().position(|c| c.name == name).ok_or_else(|| {
        let known: Vec<_> = cameras.iter().map(|c| c.name.as_str()).collect();
        Status::not_found(format!("camera: no camera '{}' ({})", clip(name), known.join(", ")))
    })
}

pub(crate) fn offsets_message(k: &Kinematics) -> Vec<pb::JointOffset> {
    k.joints
        .names()
        .iter()
        .zip(&k.offsets)
        .map(|(joint, o)| pb::JointOffset { joint: joint.clone(), offset_deg: o.to_degrees(), std_deg: 0.0 })
        .collect()
}
