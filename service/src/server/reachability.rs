//! The `Reachability` service: the maps of the robot's arms, queried and taught by clients.

use std::sync::Arc;

use bodyschema_calib::reach::map::{Attempt, ReachabilityMap};
use bodyschema_calib::reach::wholebody::PrepareConfig;
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::reachability_server::Reachability;
use tonic::{Request, Response, Status};

use super::convert::{gaze, gaze_deg};
use super::database::Database;
use super::jobs::Jobs;
use super::robots::{ArmEntry, RobotEntry, Robots};
use super::status::{clip, finite, invalid, poisoned};

/// Most gaze configurations one `Query` may ask about.
const MAX_QUERIES: usize = 10_000;

#[derive(Debug, Clone)]
pub(crate) struct ReachabilityService {
    pub(crate) state: Arc<ReachabilityState>,
}

/// What the Reachability service needs: the robots (with their maps) and the database.
#[derive(Debug)]
pub(crate) struct ReachabilityState {
    pub(crate) robots: Arc<Robots>,
    pub(crate) jobs: Arc<Jobs>,
    pub(crate) database: Arc<Database>,
    /// Attempts one reachability map holds (`--max-map-attempts`).
    pub(crate) max_map_attempts: usize,
}

impl ReachabilityService {
    /// The robot and the name of the arm a request's map names, checked to have a map.
    fn entry(&self, map: Option<&pb::MapRef>) -> Result<(Arc<RobotEntry>, String), Status> {
        let map = map.cloned().unwrap_or_default();
        let robot = self.state.robots.get(&map.robot, "map.robot")?;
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

/// The map as JSON after it has been read back: a map with a value that is not finite (JSON
/// null) or out of range is refused before it is stored or used.
fn checked_json(map: &ReachabilityMap, field: &str) -> Result<String, Status> {
    let json = map.to_json().map_err(|e| invalid(field, e))?;
    ReachabilityMap::from_json(&json).map_err(|e| invalid(field, format!("the map would not be valid: {e}")))?;
    Ok(json)
}

/// Writes the map to the database (under the map's lock, so stored revisions follow updates).
fn store_map(state: &ReachabilityState, robot: &RobotEntry, arm: &ArmEntry, json: &str) -> Result<(), Status> {
    state.database.lock()?.put_map(&robot.loaded.profile.name, &arm.name, json).map_err(|e| {
        tracing::error!(arm = %arm.name, "cannot store the map: {e:#}");
        Status::internal("cannot store the map (see the server's log); the map is as it was")
    })
}

/// Refuses a gaze outside the map's box, naming the axis.
fn inside_box(map: &ReachabilityMap, gaze: &[f64; 3], field: &str) -> Result<(), Status> {
    for (k, name) in ["yaw_deg", "pitch_deg", "vergence_deg"].iter().enumerate() {
        let (lower, upper) = (map.lower[k], map.upper[k]);
        // A gaze sent back in degrees as the box was given may be off by a rounding.
        if !(lower - 1e-9..=upper + 1e-9).contains(&gaze[k]) {
            return Err(invalid(
                &format!("{field}.{name}"),
                format!(
                    "{:.3}° is outside the map's box [{:.3}, {:.3}]°",
                    gaze[k].to_degrees(),
                    lower.to_degrees(),
                    upper.to_degrees()
                ),
            ));
        }
    }
    Ok(())
}

/// Learns one attempt on a copy of the map, checks and stores the copy, then keeps it: a
/// refused or failed update leaves the map as it was.
fn learn(
    state: &ReachabilityState,
    robot: &RobotEntry,
    arm: &str,
    attempt: Attempt,
) -> Result<pb::ReportOutcomeResponse, Status> {
    let (entry, reach) = robot.arm_reach(arm, "map.arm")?;
    let mut map = reach.map.write().map_err(|_| poisoned())?;
    inside_box(&map, &attempt.gaze, "gaze")?;
    let max = state.max_map_attempts;
    if map.attempts().len() >= max {
        return Err(Status::resource_exhausted(format!(
            "the {} arm's map holds the server's --max-map-attempts {max} attempts; save it, load a thinned one \
             or restart the server with a higher limit",
            entry.name
        )));
    }
    let mut next = map.clone();
    next.update(attempt).map_err(|e| map_error("r", e))?;
    let json = checked_json(&next, "r")?;
    let r_after = next.r(&attempt.gaze).map_err(|e| map_error("gaze", e))?;
    store_map(state, robot, entry, &json)?;
    *map = next;
    Ok(pb::ReportOutcomeResponse { map: Some(info(robot, entry, &map)), r_after })
}

fn per_degree(gradient: &[f64; 3]) -> pb::Gaze {
    let k = std::f64::consts::PI / 180.0;
    pb::Gaze { yaw_deg: gradient[0] * k, pitch_deg: gradient[1] * k, vergence_deg: gradient[2] * k }
}

fn map_error(field: &str, e: impl std::fmt::Display) -> Status {
    invalid(field, e)
}

/// R and its gradient at each gaze; an answer that is not finite is refused.
fn estimates(map: &ReachabilityMap, gazes: &[[f64; 3]]) -> Result<Vec<pb::ReachabilityEstimate>, Status> {
    gazes
        .iter()
        .enumerate()
        .map(|(k, g)| {
            let field = format!("gaze[{k}]");
            let e = map.estimate(g).map_err(|e| map_error(&field, e))?;
            if !(e.r.is_finite() && e.gradient.iter().all(|v| v.is_finite())) {
                return Err(invalid(&field, "the map's estimate there is not finite"));
            }
            Ok(pb::ReachabilityEstimate {
                r: e.r,
                gradient_per_deg: Some(per_degree(&e.gradient)),
                confidence: e.std,
                inside: e.inside,
            })
        })
        .collect()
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
        // Off the async workers: where no field is active the map scans its attempts per gaze.
        let results = self
            .state
            .jobs
            .on_cpu("the query", move || {
                let map = robot.arm_reach(&arm, "map.arm")?.1.map.read().map_err(|_| poisoned())?;
                estimates(&map, &gazes)
            })
            .await?;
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
        if !(0.0..=1.0).contains(&r) {
            return Err(invalid("r", format!("{r} is outside [0, 1]")));
        }
        let state = Arc::clone(&self.state);
        // Off the async workers: an update that lands on a refit (the attempts doubled)
        // relearns the whole map, and the map is written to the store.
        let attempt = Attempt { gaze: g, r, reached: request.reached };
        let answer = self.state.jobs.on_cpu("the map update", move || learn(&state, &robot, &arm, attempt)).await?;
        Ok(Response::new(answer))
    }

    async fn suggest(&self, request: Request<pb::SuggestRequest>) -> Result<Response<pb::SuggestResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let g = gaze(request.gaze.as_ref(), "gaze")?;
        let defaults = PrepareConfig::default();
        let confidence_weight = finite("confidence_weight", request.confidence_weight.unwrap_or(defaults.std_weight))?;
        if !(0.0..=1e6).contains(&confidence_weight) {
            return Err(invalid("confidence_weight", format!("{confidence_weight} is not in [0, 10⁶]")));
        }
        let r_max = finite("r_max", request.r_max.unwrap_or(1.0))?;
        if !(0.0..=1.0).contains(&r_max) {
            return Err(invalid("r_max", format!("{r_max} is outside [0, 1]")));
        }
        let config = PrepareConfig { r_max, std_weight: confidence_weight, ..defaults };
        let answer = self
            .state
            .jobs
            .on_cpu("the suggestion", move || {
                let (_, reach) = robot.arm_reach(&arm, "map.arm")?;
                let map = reach.map.read().map_err(|_| poisoned())?;
                let estimate = map.estimate(&g).map_err(|e| map_error("gaze", e))?;
                let (gaze_velocity, torso) = reach.body.preparatory_motion(&map, &g, &estimate, &config);
                if !gaze_velocity.iter().chain(torso.iter()).all(|v| v.is_finite()) {
                    return Err(invalid("gaze", "the map's slope there is not finite"));
                }
                Ok(pb::SuggestResponse {
                    r: estimate.r,
                    gaze_velocity_deg_s: Some(gaze_deg(&[gaze_velocity[0], gaze_velocity[1], gaze_velocity[2]])),
                    torso_yaw_deg_s: torso[0].to_degrees(),
                    torso_pitch_deg_s: torso[1].to_degrees(),
                    torso_roll_deg_s: torso[2].to_degrees(),
                })
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn export_slice(
        &self,
        request: Request<pb::ExportSliceRequest>,
    ) -> Result<Response<pb::ExportSliceResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let pitch = finite("pitch_deg", request.pitch_deg)?;
        let tolerance = finite("tolerance_deg", request.tolerance_deg.unwrap_or(4.0))?;
        if pitch.abs() > 360.0 || !(0.0..=360.0).contains(&tolerance) {
            return Err(invalid("pitch_deg", "pitch beyond ±360° or tolerance outside [0, 360]°"));
        }
        let png = self
            .state
            .jobs
            .on_cpu("drawing the slice", move || {
                let map = robot.arm_reach(&arm, "map.arm")?.1.map.read().map_err(|_| poisoned())?;
                crate::map_slice::slice_png(&map, pitch, tolerance)
                    .map(|(png, _)| png)
                    .map_err(|e| invalid("pitch_deg", format!("{e:#}")))
            })
            .await?;
        Ok(Response::new(pb::ExportSliceResponse { png }))
    }

    async fn save_map(&self, request: Request<pb::MapRef>) -> Result<Response<pb::MapBlob>, Status> {
        let (robot, arm) = self.entry(Some(request.get_ref()))?;
        let answer = self
            .state
            .jobs
            .on_cpu("saving the map", move || {
                let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
                let json =
                    reach.map.read().map_err(|_| poisoned())?.to_json().map_err(|e| Status::internal(e.to_string()))?;
                let map = Some(pb::MapRef { robot: robot.loaded.profile.name.clone(), arm: entry.name.clone() });
                Ok(pb::MapBlob { map, json: json.into_bytes() })
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn load_map(&self, request: Request<pb::MapBlob>) -> Result<Response<pb::MapInfo>, Status> {
        let request = request.into_inner();
        let (robot, arm) = self.entry(request.map.as_ref())?;
        let state = self.state.clone();
        let answer = self
            .state
            .jobs
            .on_cpu("loading the map", move || {
                let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
                let text = std::str::from_utf8(&request.json).map_err(|_| invalid("json", "not UTF-8 text"))?;
                let map = ReachabilityMap::from_json(text).map_err(|e| invalid("json", e))?;
                if map.arm != entry.name {
                    return Err(invalid(
                        "json",
                        format!("the map is for the {} arm, not the {} arm", clip(&map.arm), entry.name),
                    ));
                }
                if let Some(k) =
                    map.attempts().iter().position(|a| a.gaze.iter().any(|g| g.abs() > 2.0 * std::f64::consts::PI))
                {
                    return Err(invalid("json", format!("attempt {k} has a gaze beyond ±360°")));
                }
                let max = state.max_map_attempts;
                if map.attempts().len() > max {
                    return Err(invalid(
                        "json",
                        format!("{} attempts: the server's --max-map-attempts is {max}", map.attempts().len()),
                    ));
                }
                let json = checked_json(&map, "json")?;
                let mut held = reach.map.write().map_err(|_| poisoned())?;
                store_map(&state, &robot, entry, &json)?;
                *held = map;
                Ok(info(&robot, entry, &held))
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn describe_map(&self, request: Request<pb::MapRef>) -> Result<Response<pb::MapInfo>, Status> {
        let (robot, arm) = self.entry(Some(request.get_ref()))?;
        let answer = self
            .state
            .jobs
            .on_cpu("describing the map", move || {
                let (entry, reach) = robot.arm_reach(&arm, "map.arm")?;
                let map = reach.map.read().map_err(|_| poisoned())?;
                Ok(info(&robot, entry, &map))
            })
            .await?;
        Ok(Response::new(answer))
    }
}
