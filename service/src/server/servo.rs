//! The `Servo` service: one step of position-based visual servoing on the calibrated
//! kinematics (encoders + desired hand pose + a session for β̂ → joint velocities).

use std::sync::Arc;

use bodyschema_calib::control::servo::{Gain, ServoConfig, ServoModel, servo_step};
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::servo_server::Servo;
use tonic::{Request, Response, Status};

use super::convert::isometry;
use super::jobs::Jobs;
use super::kinematics::{Kinematics, Postures, camera_index};
use super::status::{finite, invalid};
use crate::live_view::ViewerServer;

#[derive(Debug, Clone)]
pub(crate) struct ServoService {
    pub(crate) postures: Postures,
    pub(crate) jobs: Arc<Jobs>,
    /// `--viewer`: where each step is shown; `None`: off.
    pub(crate) viewer: Option<Arc<ViewerServer>>,
}

#[tonic::async_trait]
impl Servo for ServoService {
    async fn step(&self, request: Request<pb::ServoStepRequest>) -> Result<Response<pb::ServoStepResponse>, Status> {
        let request = request.into_inner();
        let (postures, viewer) = (self.postures.clone(), self.viewer.clone());
        let answer = self.jobs.on_cpu("the servo step", move || step(&postures, &request, viewer.as_deref())).await?;
        Ok(Response::new(answer))
    }
}

/// One servo step as the request asks; a step whose numbers are not finite is refused.
fn step(
    postures: &Postures,
    request: &pb::ServoStepRequest,
    viewer: Option<&ViewerServer>,
) -> Result<pb::ServoStepResponse, Status> {
    use pb::servo_step_response::Status as StepStatus;
    let k = Kinematics::of(postures, &request.session_id, &request.robot, &request.arm, request.encoders.as_ref())?;
    let camera = camera_index(&k.robot, &request.camera)?;
    let camera = &k.robot.loaded.profile.cameras[camera];
    let desired = isometry(request.desired.as_ref(), "desired")?;
    let config = ServoConfig {
        gain: Gain::Scalar(finite("gain", request.gain.unwrap_or(1.0))?),
        period_s: finite("period_s", request.period_s.unwrap_or(0.05))?,
        ..ServoConfig::default()
    };
    config.check().map_err(|e| invalid("gain/period_s", e))?;
    let hand = &k.robot.loaded.profile.arm(&k.arm).map_err(|e| Status::not_found(format!("arm: {e}")))?.hand;
    let model = ServoModel::new(&k.robot.loaded.robot, camera, hand, k.joints.names())
        .map_err(|e| Status::failed_precondition(format!("the arm cannot be servoed: {e}")))?;
    let command = servo_step(&model, &k.calibrated, &desired, &config).map_err(|e| invalid("encoders", e))?;
    if !command.velocities.iter().chain(&command.error).all(|v| v.is_finite()) {
        return Err(invalid("gain", "the step's velocities are not finite (gain, pose and encoders too large)"));
    }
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
    let translation_error_m = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
    let rotation_error_deg = (e[3] * e[3] + e[4] * e[4] + e[5] * e[5]).sqrt().to_degrees();
    if let Some(viewer) = viewer
        && let Ok(hand) = model.camera_from_hand(&k.calibrated)
    {
        let key = if request.session_id.is_empty() { "raw" } else { request.session_id.as_str() };
        let at = |v: &nalgebra::Vector3<f64>| [v.x, v.y, v.z];
        let (hand, goal) = (at(&hand.translation.vector), at(&desired.translation.vector));
        viewer.servo_step(key, hand, goal, (translation_error_m, rotation_error_deg));
    }
    Ok(pb::ServoStepResponse {
        status: status as i32,
        joint_velocities_deg_s: names.iter().cloned().zip(command.velocities.iter().map(|v| v.to_degrees())).collect(),
        translation_error_m,
        rotation_error_deg,
        joints_held_at_limits: held,
    })
}
