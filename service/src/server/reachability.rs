//! The `Reachability` service: the maps of the robot's arms, queried and taught by clients.

use std::sync::Arc;

use bodyschema_calib::reach::map::{Attempt, ReachabilityMap};
use bodyschema_calib::reach::wholebody::PrepareConfig;
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::reachability_server::Reachability;
use tonic::{Request, Response, Status};

use super::convert::{finite, gaze, gaze_deg, invalid};
use super::state::{ArmEntry, RobotEntry, ServerState, lock};

/// Most gaze configurations one `Query` may ask about.
const MAX_QUERIES: usize = 100_000;

#[derive(Debug, Clone)]
pub(crate) struct ReachabilityService {
    pub(crate) state: Arc<ServerState>,
}

impl ReachabilityService {
    /// The robot and the name of the arm a request's map names, checked to have a map.
    fn entry(&self, map: Option<&pb::MapRef>) -> Result<(Arc<RobotEntry>, String), Status> {
        let map = map.cloned().unwrap_or_default();
        let robot = self.state.robot(&map.robot, "map.robot")?;
        let name = robot.arm_reach(&map.arm, "map.arm")?.0.name.clone();
        Ok((robot, name))
    }
}

fn info(robot: &RobotEntry, arm: &ArmEntry, map: &ReachabilityMap) -> pb::MapInfo {
    pb::MapInfo {
        map: Some(pb::MapRef { robot: robot.loaded.profile.name.clone(), arm: arm.name.clone() }),
        attempts: map.attempts().len() as u64,
        reached: map.attempts().iter().filter(|a| a.reached).count() as u64,
        receptive_fields: map.receptive_fields() as u32,
        lower: Some(gaze_deg(&map.lower)),
        upper: Some(gaze_deg(&map.upper)),
    }
}

/// Writes the map to the database (under its lock, so stored revisions follow updates).
fn store_map(state: &ServerState, robot: &RobotEntry, arm: &ArmEntry, map: &ReachabilityMap) -> Result<(), Status> {
    lock(&state.store)?
        .put_map(&robot.loaded.profile.name, &arm.name, &map.to_json().map_err(|e| Status::internal(e.to_string()))?)
        .map_err(|e| Status::internal(format!("cannot store the map: {e:#}")))
}

fn per_degree(gradient: &[f64; 3]) -> pb::Gaze {
    let k = std::f64::consts::PI / 180.0;
    pb::Gaze { yaw_deg: gradient[0] * k, pitch_deg: gradient[1] * k, vergence_deg: gradient[2] * k }
}

fn map_error(field: &str, e: impl std::fmt::Display) -> Status {
    invalid(field, e)
}

#[tonic::async_trait]
impl Reachability for ReachabilityService {
    async fn query(&self, request: Request<pb::QueryRequest>) -> Result<Response<pb::QueryResponse>, Status> {
        let request = request.into_inner();
        if request.gaze.len() > MAX_QUERIES {
            return Err(invalid(
                "gaze",
                format!("{} configurations: at most {MAX_QUERIES} per query", request.gaze.len()),
            ));
        }
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let gazes: Vec<[f64; 3]> = request
            .gaze
            .iter()
            .enumerate()
            .map(|(k, g)| gaze(Some(g), &format!("gaze[{k}]")))
            .collect::<Result<_, _>>()?;
        let map = lock(&robot.arm_reach(&arm, "map.arm")?.1.map)?;
        let results = gazes
            .iter()
            .enumerate()
            .map(|(k, g)| {
                let e = map.estimate(g).map_err(|e| map_error(&format!("gaze[{k}]"), e))?;
                Ok(pb::ReachabilityEstimate {
                    r: e.r,
                    gradient_per_deg: Some(per_degree(&e.gradient)),
                    confidence: e.std,
                    inside: e.inside,
                })
            })
            .collect::<Result<_, Status>>()?;
        Ok(Response::new(pb::QueryResponse { results }))
    }

    async fn report_outcome(
        &self,
        request: Request<pb::ReportOutcomeRequest>,
    ) -> Result<Response<pb::ReportOutcomeResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let g = gaze(request.gaze.as_ref(), "gaze")?;
        let r = finite("r", request.r)?;
        let state = Arc::clone(&self.state);
        // Off the async workers: an update that lands on a refit (the attempts doubled)
        // relearns the whole map, and the map is written to the store.
        tokio::task::spawn_blocking(move || {
            let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
            let mut map = lock(&reach.map)?;
            map.update(Attempt { gaze: g, r, reached: request.reached }).map_err(|e| map_error("r", e))?;
            store_map(&state, &robot, entry, &map)?;
            let r_after = map.r(&g).map_err(|e| map_error("gaze", e))?;
            Ok(Response::new(pb::ReportOutcomeResponse { map: Some(info(&robot, entry, &map)), r_after }))
        })
        .await
        .map_err(|e| Status::internal(format!("the map update failed: {e}")))?
    }

    async fn suggest(&self, request: Request<pb::SuggestRequest>) -> Result<Response<pb::SuggestResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let g = gaze(request.gaze.as_ref(), "gaze")?;
        let defaults = PrepareConfig::default();
        let confidence_weight = finite("confidence_weight", request.confidence_weight.unwrap_or(defaults.std_weight))?;
        if confidence_weight < 0.0 {
            return Err(invalid("confidence_weight", format!("{confidence_weight} is negative")));
        }
        let config = PrepareConfig {
            r_max: finite("r_max", request.r_max.unwrap_or(1.0))?,
            std_weight: confidence_weight,
            ..defaults
        };
        let (_, reach) = robot.arm_reach(&arm, "map.arm")?;
        let map = lock(&reach.map)?;
        let estimate = map.estimate(&g).map_err(|e| map_error("gaze", e))?;
        let (gaze_velocity, torso) = reach.body.preparatory_motion(&map, &g, &estimate, &config);
        Ok(Response::new(pb::SuggestResponse {
            r: estimate.r,
            gaze_velocity_deg_s: Some(gaze_deg(&[gaze_velocity[0], gaze_velocity[1], gaze_velocity[2]])),
            torso_yaw_deg_s: torso[0].to_degrees(),
            torso_pitch_deg_s: torso[1].to_degrees(),
            torso_roll_deg_s: torso[2].to_degrees(),
        }))
    }

    async fn export_slice(
        &self,
        request: Request<pb::ExportSliceRequest>,
    ) -> Result<Response<pb::ExportSliceResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let pitch = finite("pitch_deg", request.pitch_deg)?;
        let tolerance = finite("tolerance_deg", request.tolerance_deg.unwrap_or(4.0))?;
        let map = lock(&robot.arm_reach(&arm, "map.arm")?.1.map)?.clone();
        let (png, _) = tokio::task::spawn_blocking(move || crate::map_slice::slice_png(&map, pitch, tolerance))
            .await
            .map_err(|e| Status::internal(format!("drawing the slice failed: {e}")))?
            .map_err(|e| invalid("pitch_deg", format!("{e:#}")))?;
        Ok(Response::new(pb::ExportSliceResponse { png }))
    }

    async fn save_map(&self, request: Request<pb::MapRef>) -> Result<Response<pb::MapBlob>, Status> {
        let (robot, arm) = self.entry(Some(request.get_ref()))?;
        let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
        let json = lock(&reach.map)?.to_json().map_err(|e| Status::internal(e.to_string()))?.into_bytes();
        let map = Some(pb::MapRef { robot: robot.loaded.profile.name.clone(), arm: entry.name.clone() });
        Ok(Response::new(pb::MapBlob { map, json }))
    }

    async fn load_map(&self, request: Request<pb::MapBlob>) -> Result<Response<pb::MapInfo>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
        let text = std::str::from_utf8(&request.json).map_err(|e| invalid("json", e))?;
        let map = ReachabilityMap::from_json(text).map_err(|e| invalid("json", e))?;
        if map.arm != entry.name {
            return Err(invalid("json", format!("the map is for the {} arm, not the {} arm", map.arm, entry.name)));
        }
        let answer = info(&robot, entry, &map);
        let mut held = lock(&reach.map)?;
        store_map(&self.state, &robot, entry, &map)?;
        *held = map;
        Ok(Response::new(answer))
    }

    async fn describe_map(&self, request: Request<pb::MapRef>) -> Result<Response<pb::MapInfo>, Status> {
        let (robot, arm) = self.entry(Some(request.get_ref()))?;
        let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
        let map = lock(&reach.map)?;
        Ok(Response::new(info(&robot, entry, &map)))
    }
}
