//! The `HandPose` service: the hand in a camera and the fingertips in every camera, from the
//! raw encoders and with a session's offsets.

use std::sync::Arc;

use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::hand_pose_server::HandPose;
use tonic::{Request, Response, Status};

use super::convert::finite_pose;
use super::jobs::Jobs;
use super::kinematics::{Kinematics, Postures, camera_index, offsets_message};

#[derive(Debug, Clone)]
pub(crate) struct HandPoseService {
    pub(crate) postures: Postures,
    pub(crate) jobs: Arc<Jobs>,
}

#[tonic::async_trait]
impl HandPose for HandPoseService {
    async fn get(&self, request: Request<pb::HandPoseRequest>) -> Result<Response<pb::HandPoseResponse>, Status> {
        let request = request.into_inner();
        let postures = self.postures.clone();
        let answer = self.jobs.on_cpu("the hand pose", move || hand_pose(&postures, &request)).await?;
        Ok(Response::new(answer))
    }
}

/// The hand pose and fingertips the request asks for; poses that are not finite are refused.
fn hand_pose(postures: &Postures, request: &pb::HandPoseRequest) -> Result<pb::HandPoseResponse, Status> {
    let k = Kinematics::of(postures, &request.session_id, &request.robot, &request.arm, request.encoders.as_ref())?;
    let camera = camera_index(&k.robot, &request.camera)?;
    let cameras = &k.robot.loaded.profile.cameras;
    let geometry = k.robot.arm(&k.arm, "arm")?.hand.as_ref().ok_or_else(|| {
        Status::failed_precondition(format!(
            "the {} arm's hand links are not seen from the robot's cameras (see the server's log)",
            k.arm
        ))
    })?;
    let internal = |e: bodyschema_model::ModelError| Status::internal(e.to_string());
    let (raw, calibrated) =
        (geometry.views(&k.measured).map_err(internal)?, geometry.views(&k.calibrated).map_err(internal)?);
    let point = |p: &Option<nalgebra::Point2<f64>>| {
        p.filter(|p| p.x.is_finite() && p.y.is_finite()).map(|p| pb::Point2 { x: p.x, y: p.y })
    };
    let mut fingertips = Vec::new();
    for ((c, before), after) in cameras.iter().zip(&raw).zip(&calibrated) {
        for (t, name) in geometry.fingertips().iter().enumerate() {
            fingertips.push(pb::Fingertip {
                name: name.clone(),
                camera: c.name.clone(),
                raw_px: point(&before.tips[t]),
                calibrated_px: point(&after.tips[t]),
            });
        }
    }
    Ok(pb::HandPoseResponse {
        camera: cameras[camera].name.clone(),
        raw: Some(finite_pose(&raw[camera].camera_from_hand, "encoders")?),
        calibrated: Some(finite_pose(&calibrated[camera].camera_from_hand, "encoders")?),
        fingertips,
        offsets: offsets_message(&k),
    })
}
