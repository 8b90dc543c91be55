//! The `Robot` service: what a loaded robot is made of, and a debug render of it.

use std::sync::Arc;

use bodyschema_model::{Camera, PartSet};
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::robot_server::Robot;
use bodyschema_renderer::{BatchRenderer, Gpu, RendererOptions};
use tonic::{Request, Response, Status};

use super::convert::positions;
use super::jobs::Jobs;
use super::robots::{RobotEntry, Robots};
use crate::loaded_robot::joint_limits_deg;

#[derive(Debug, Clone)]
pub(crate) struct RobotService {
    pub(crate) robots: Arc<Robots>,
    pub(crate) jobs: Arc<Jobs>,
    pub(crate) gpu: Arc<Gpu>,
}

pub(crate) fn describe(entry: &RobotEntry) -> pb::RobotDescription {
    let (robot, profile) = (&entry.loaded.robot, &entry.loaded.profile);
    pb::RobotDescription {
        name: profile.name.clone(),
        links: robot.links().iter().map(|l| l.name.clone()).collect(),
        joints: robot
            .joints()
            .iter()
            .filter(|j| j.variable.is_some())
            .map(|j| {
                let (lower_deg, upper_deg) = joint_limits_deg(j);
                pb::JointDescription {
                    name: j.name.clone(),
                    r#type: j.kind.as_str().into(),
                    lower_deg,
                    upper_deg,
                    velocity_deg_s: j.limits.velocity.to_degrees(),
                }
            })
            .collect(),
        cameras: profile
            .cameras
            .iter()
            .map(|c| {
                let k = c.intrinsics;
                pb::CameraDescription {
                    name: c.name.clone(),
                    link: robot.links()[c.link].name.clone(),
                    width: k.width,
                    height: k.height,
                    fx: k.fx,
                    fy: k.fy,
                    cx: k.cx,
                    cy: k.cy,
                }
            })
            .collect(),
        meshes: robot.meshes().len() as u32,
        triangles: robot.meshes().iter().map(|m| m.mesh.triangles.len() as u64).sum(),
    }
}

#[tonic::async_trait]
impl Robot for RobotService {
    async fn describe(&self, request: Request<pb::DescribeRequest>) -> Result<Response<pb::RobotDescription>, Status> {
        let entry = self.robots.get(&request.get_ref().robot, "robot")?;
        Ok(Response::new(describe(&entry)))
    }

    async fn render(&self, request: Request<pb::RenderRequest>) -> Result<Response<pb::RenderResponse>, Status> {
        let request = request.into_inner();
        let entry = self.robots.get(&request.robot, "robot")?;
        let q = positions(&entry.loaded, request.encoders.as_ref(), "encoders")?;
        let profile = &entry.loaded.profile;
        let camera = if request.camera.is_empty() {
            profile.cameras.first().cloned().ok_or_else(|| Status::failed_precondition("the robot has no cameras"))?
        } else {
            profile.camera(&request.camera).cloned().map_err(|e| Status::not_found(format!("camera: {e}")))?
        };
        let gpu = self.gpu.clone();
        let worker = entry.clone();
        let (width, height) = (camera.intrinsics.width, camera.intrinsics.height);
        let png = self
            .jobs
            .on_gpu("rendering", move || {
                render_png(&worker, gpu, camera, &q).map_err(|e| {
                    tracing::error!("Render: {e:#}");
                    Status::internal("rendering failed (see the server's log)")
                })
            })
            .await?;
        Ok(Response::new(pb::RenderResponse { png, width, height }))
    }
}

/// The whole robot as `camera` sees it at `q` (every link with a mesh), shaded, as a PNG: a
/// renderer of one view, made for the call and freed after it.
fn render_png(entry: &RobotEntry, gpu: Arc<Gpu>, camera: Camera, q: &[f64]) -> anyhow::Result<Vec<u8>> {
    let root = entry.loaded.robot.links().first().ok_or_else(|| anyhow::anyhow!("the robot has no links"))?;
    let roots = [root.name.as_str()];
    let parts = PartSet::below(&entry.loaded.robot, std::slice::from_ref(&camera), &roots)?;
    let options = RendererOptions { max_views_per_submission: 1, ..RendererOptions::default() };
    let mut renderer = BatchRenderer::new(gpu, &parts.meshes, &[camera.intrinsics], options)?;
    let mut poses = Vec::new();
    parts.push_hypothesis(q, &mut poses)?;
    let views = renderer.render_images(&poses, true)?;
    let view = views.first().ok_or_else(|| anyhow::anyhow!("the renderer returned no view"))?;
    crate::png_out::encode(view.width, view.height, png::ColorType::Grayscale, view.shaded())
}
