//! The `Reaching` service: each arm's learnt reaching maps (forward map, Ĵ⁺, SOM), taught by
//! the robot's reports and asked for open-loop postures and blended commands. The maps are
//! written to the database at most every [`STORE_EVERY`] while observations stream in (each
//! frame would otherwise rewrite them), at once after perturbations and loads, and when the
//! server stops.

use std::sync::Arc;
use std::time::{Duration, Instant};

use bodyschema_calib::learn::maps::{LearnedMaps, LearnedMapsError, OpenLoop, OpenLoopSource};
use bodyschema_calib::learn::som::StepGains;
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::reaching_server::Reaching;
use tonic::{Request, Response, Status};

use super::convert::{gaze, gaze_deg};
use super::database::Database;
use super::jobs::Jobs;
use super::robots::{ArmEntry, ArmLearning, RobotEntry, Robots, StoreMark};
use super::status::{clip, finite, invalid, lock, poisoned};

/// Observations change the maps a little each; they are stored at most this often.
pub(crate) const STORE_EVERY: Duration = Duration::from_secs(5);

/// Most perturbations one report may hold.
const MAX_PERTURBATIONS: usize = 1000;

#[derive(Debug, Clone)]
pub(crate) struct ReachingService {
    pub(crate) state: Arc<ReachingState>,
}

/// What the Reaching service needs: the robots (with their learnt maps) and the database.
#[derive(Debug)]
pub(crate) struct ReachingState {
    pub(crate) robots: Arc<Robots>,
    pub(crate) jobs: Arc<Jobs>,
    pub(crate) database: Arc<Database>,
}

fn status(field: &str, e: LearnedMapsError) -> Status {
    match e {
        LearnedMapsError::NotLearnt(m) => Status::failed_precondition(m),
        LearnedMapsError::Input(m) => invalid(field, m),
        LearnedMapsError::Format(m) => invalid(field, m),
    }
}

/// The robot and the arm a request names, checked to have learnt maps.
fn arm_of(state: &ReachingState, map: Option<&pb::MapRef>) -> Result<(Arc<RobotEntry>, String), Status> {
    let map = map.cloned().unwrap_or_default();
    let robot = state.robots.get(&map.robot, "map.robot")?;
    let name = learning(&robot, &map.arm)?.0.name.clone();
    Ok((robot, name))
}

fn learning<'r>(robot: &'r RobotEntry, arm: &str) -> Result<(&'r ArmEntry, &'r ArmLearning), Status> {
    let (entry, reach) = robot.arm_reach(arm, "map.arm")?;
    let learnt = reach.learned.as_ref().ok_or_else(|| {
        Status::not_found(format!(
            "map.arm: the {} arm has no learnt reaching maps (fewer than four joints)",
            entry.name
        ))
    })?;
    Ok((entry, learnt))
}

/// The learnt joints in radians from the request's degrees; empty gives `default`.
fn joints_rad(values: &[f64], n: usize, field: &str, default: Option<&[f64]>) -> Result<Vec<f64>, Status> {
    if values.is_empty()
        && let Some(default) = default
    {
        return Ok(default.to_vec());
    }
    if values.len() != n {
        return Err(invalid(field, format!("{} values; the learnt joints are {n}", values.len())));
    }
    values
        .iter()
        .enumerate()
        .map(|(k, &v)| {
            let field = format!("{field}[{k}]");
            if finite(&field, v)?.abs() > 720.0 {
                return Err(invalid(&field, format!("{v}° is beyond ±720°")));
            }
            Ok(v.to_radians())
        })
        .collect()
}

fn pixels(p: &pb::StereoPixels, field: &str) -> Result<[f64; 3], Status> {
    Ok([
        finite(&format!("{field}.u_right"), p.u_right)?,
        finite(&format!("{field}.u_left"), p.u_left)?,
        finite(&format!("{field}.v_left"), p.v_left)?,
    ])
}

fn source(value: i32) -> Result<Option<OpenLoopSource>, Status> {
    match pb::OpenLoopSource::try_from(value) {
        Ok(pb::OpenLoopSource::Auto) => Ok(None),
        Ok(pb::OpenLoopSource::ForwardMap) => Ok(Some(OpenLoopSource::ForwardMap)),
        Ok(pb::OpenLoopSource::Som) => Ok(Some(OpenLoopSource::Som)),
        Err(_) => Err(invalid("source", format!("{value} is not an OpenLoopSource"))),
    }
}

fn degrees(values: &[f64]) -> Vec<f64> {
    values.iter().map(|v| v.to_degrees()).collect()
}

fn posture(open: &OpenLoop) -> pb::OpenLoopPostureResponse {
    pb::OpenLoopPostureResponse {
        arm_deg: degrees(&open.q),
        source: match open.source {
            OpenLoopSource::ForwardMap => pb::OpenLoopSource::ForwardMap,
            OpenLoopSource::Som => pb::OpenLoopSource::Som,
        } as i32,
        predicted: open.predicted_gaze.as_ref().map(gaze_deg),
        activation: open.activation,
    }
}

fn info(robot: &RobotEntry, arm: &ArmEntry, learnt: &ArmLearning, maps: &LearnedMaps) -> pb::LearnedMapsInfo {
    let forward = maps.forward_map();
    pb::LearnedMapsInfo {
        map: Some(pb::MapRef { robot: robot.loaded.profile.name.clone(), arm: arm.name.clone() }),
        joints: learnt.joints.clone(),
        forward_map_samples: forward.updates(),
        forward_map_receptive_fields: forward.receptive_fields().iter().map(|&n| n as u32).collect(),
        jacobian_postures: maps.inverse_jacobian().map_or(0, |m| m.updates()),
        som_samples: maps.som().samples(),
        som_units: maps.som().units().len() as u32,
        rest_deg: degrees(maps.rest()),
        lower_deg: degrees(forward.joint_box().0),
        upper_deg: degrees(forward.joint_box().1),
    }
}

/// Writes `maps` to the database and marks them stored.
fn store(
    state: &ReachingState,
    robot: &RobotEntry,
    arm: &ArmEntry,
    learnt: &ArmLearning,
    maps: &LearnedMaps,
) -> Result<(), Status> {
    let json = maps.to_json().map_err(|e| Status::internal(e.to_string()))?;
    state.database.lock()?.put_learned_maps(&robot.loaded.profile.name, &arm.name, &json).map_err(|e| {
        tracing::error!(arm = %arm.name, "cannot store the learnt reaching maps: {e:#}");
        Status::internal("cannot store the learnt maps (see the server's log)")
    })?;
    *lock(&learnt.stored)? = StoreMark { at: Instant::now(), dirty: false };
    Ok(())
}

/// Stores every arm's maps that changed since they were last stored (the server stopping).
pub(crate) fn store_changed(state: &ReachingState) {
    for robot in state.robots.all() {
        for arm in &robot.arms {
            let Some(learnt) = arm.reach.as_ref().and_then(|r| r.learned.as_ref()) else { continue };
            let dirty = learnt.stored.lock().is_ok_and(|m| m.dirty);
            let Ok(maps) = learnt.maps.read() else { continue };
            if dirty && let Err(e) = store(state, robot, arm, learnt, &maps) {
                tracing::error!(arm = %arm.name, "the learnt maps' last changes are lost: {}", e.message());
            }
        }
    }
}

fn gains(request: &pb::BlendedStepRequest) -> Result<StepGains, Status> {
    let positive = |field: &str, value: Option<f64>, default: f64, max: f64| -> Result<f64, Status> {
        let v = finite(field, value.unwrap_or(default))?;
        if !(v > 0.0 && v <= max) {
            return Err(invalid(field, format!("{v} is not in (0, {max}]")));
        }
        Ok(v)
    };
    Ok(StepGains {
        closed: positive("closed_gain", request.closed_gain, 5.0, 1000.0)?,
        open: positive("open_gain", request.open_gain, 4.0, 1000.0)?,
        max_speed: positive("max_speed_deg_s", request.max_speed_deg_s, 1.5_f64.to_degrees(), 3600.0)?.to_radians(),
    })
}

#[tonic::async_trait]
impl Reaching for ReachingService {
    async fn report_observation(
        &self,
        request: Request<pb::ReportObservationRequest>,
    ) -> Result<Response<pb::ReportObservationResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = arm_of(&self.state, request.map.as_ref())?;
        let g = gaze(request.gaze.as_ref(), "gaze")?;
        let hand = request.hand_offset_px.as_ref().map(|p| pixels(p, "hand_offset_px")).transpose()?;
        let state = Arc::clone(&self.state);
        let answer = self
            .state
            .jobs
            .on_cpu("the observation", move || {
                let (entry, learnt) = learning(&robot, &arm)?;
                let q = joints_rad(&request.arm_deg, learnt.joints.len(), "arm_deg", None)?;
                let mut maps = learnt.maps.write().map_err(|_| poisoned())?;
                // On a copy: a refused observation leaves the maps as they were.
                let mut next = maps.clone();
                let learned = next.observe(&q, &g, hand).map_err(|e| status("arm_deg", e))?;
                *maps = next;
                let changed = learned.forward_map || learned.som_rate > 0.0;
                let due = {
                    let mut mark = lock(&learnt.stored)?;
                    mark.dirty |= changed;
                    mark.dirty && mark.at.elapsed() >= STORE_EVERY
                };
                if due {
                    store(&state, &robot, entry, learnt, &maps)?;
                }
                Ok(pb::ReportObservationResponse {
                    maps: Some(info(&robot, entry, learnt, &maps)),
                    forward_map_learnt: learned.forward_map,
                    som_rate: learned.som_rate,
                    stored: due,
                })
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn report_perturbations(
        &self,
        request: Request<pb::ReportPerturbationsRequest>,
    ) -> Result<Response<pb::ReportPerturbationsResponse>, Status> {
        let request = request.into_inner();
        if request.perturbations.len() > MAX_PERTURBATIONS {
            return Err(invalid(
                "perturbations",
                format!("{}: at most {MAX_PERTURBATIONS} per report", request.perturbations.len()),
            ));
        }
        let (robot, arm) = arm_of(&self.state, request.map.as_ref())?;
        let state = Arc::clone(&self.state);
        let answer = self
            .state
            .jobs
            .on_cpu("the perturbations", move || {
                let (entry, learnt) = learning(&robot, &arm)?;
                let n = learnt.joints.len();
                let q = joints_rad(&request.arm_deg, n, "arm_deg", None)?;
                let perturbations = request
                    .perturbations
                    .iter()
                    .enumerate()
                    .map(|(k, p)| {
                        let field = format!("perturbations[{k}]");
                        let dq = joints_rad(&p.delta_arm_deg, n, &format!("{field}.delta_arm_deg"), None)?;
                        let du = p.delta_px.as_ref().ok_or_else(|| invalid(&format!("{field}.delta_px"), "missing"))?;
                        Ok((dq, pixels(du, &format!("{field}.delta_px"))?))
                    })
                    .collect::<Result<Vec<_>, Status>>()?;
                let mut maps = learnt.maps.write().map_err(|_| poisoned())?;
                let mut next = maps.clone();
                let singular = next.perturbed(&q, &perturbations).map_err(|e| status("perturbations", e))?;
                store(&state, &robot, entry, learnt, &next)?;
                *maps = next;
                let per_degree = std::f64::consts::PI / 180.0;
                Ok(pb::ReportPerturbationsResponse {
                    maps: Some(info(&robot, entry, learnt, &maps)),
                    jacobian_singular_values_px_per_deg: singular.iter().map(|s| s * per_degree).collect(),
                })
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn open_loop_posture(
        &self,
        request: Request<pb::OpenLoopPostureRequest>,
    ) -> Result<Response<pb::OpenLoopPostureResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = arm_of(&self.state, request.map.as_ref())?;
        let target = gaze(request.target.as_ref(), "target")?;
        let source = source(request.source)?;
        let answer = self
            .state
            .jobs
            .on_cpu("the open-loop posture", move || {
                let (_, learnt) = learning(&robot, &arm)?;
                let maps = learnt.maps.read().map_err(|_| poisoned())?;
                let q = joints_rad(&request.arm_deg, learnt.joints.len(), "arm_deg", Some(maps.rest()))?;
                let open = maps.open_loop(&target, &q, source).map_err(|e| status("target", e))?;
                Ok(posture(&open))
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn blended_step(
        &self,
        request: Request<pb::BlendedStepRequest>,
    ) -> Result<Response<pb::BlendedStepResponse>, Status> {
        let request = request.into_inner();
        let (robot, arm) = arm_of(&self.state, request.map.as_ref())?;
        let target = gaze(request.target.as_ref(), "target")?;
        let source = source(request.source)?;
        let gains = gains(&request)?;
        let hand = request.hand_error_px.as_ref().map(|p| pixels(p, "hand_error_px")).transpose()?;
        let seen_for = finite("hand_seen_for_s", request.hand_seen_for_s)?;
        if seen_for < 0.0 {
            return Err(invalid("hand_seen_for_s", format!("{seen_for} is negative")));
        }
        let answer = self
            .state
            .jobs
            .on_cpu("the blended step", move || {
                let (_, learnt) = learning(&robot, &arm)?;
                let q = joints_rad(&request.arm_deg, learnt.joints.len(), "arm_deg", None)?;
                let maps = learnt.maps.read().map_err(|_| poisoned())?;
                let step = maps.step(&q, &target, hand, seen_for, source, &gains).map_err(|e| status("arm_deg", e))?;
                Ok(pb::BlendedStepResponse {
                    velocity_deg_s: degrees(&step.velocity),
                    confidence: step.confidence,
                    closed_deg_s: degrees(&step.closed),
                    open: Some(posture(&step.open)),
                })
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn save_maps(&self, request: Request<pb::MapRef>) -> Result<Response<pb::LearnedMapsBlob>, Status> {
        let (robot, arm) = arm_of(&self.state, Some(request.get_ref()))?;
        let answer = self
            .state
            .jobs
            .on_cpu("saving the learnt maps", move || {
                let (entry, learnt) = learning(&robot, &arm)?;
                let json = learnt
                    .maps
                    .read()
                    .map_err(|_| poisoned())?
                    .to_json()
                    .map_err(|e| Status::internal(e.to_string()))?;
                let map = Some(pb::MapRef { robot: robot.loaded.profile.name.clone(), arm: entry.name.clone() });
                Ok(pb::LearnedMapsBlob { map, json: json.into_bytes() })
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn load_maps(&self, request: Request<pb::LearnedMapsBlob>) -> Result<Response<pb::LearnedMapsInfo>, Status> {
        let request = request.into_inner();
        let (robot, arm) = arm_of(&self.state, request.map.as_ref())?;
        let state = Arc::clone(&self.state);
        let answer = self
            .state
            .jobs
            .on_cpu("loading the learnt maps", move || {
                let (entry, learnt) = learning(&robot, &arm)?;
                let text = std::str::from_utf8(&request.json).map_err(|_| invalid("json", "not UTF-8 text"))?;
                let maps = LearnedMaps::from_json(text).map_err(|e| invalid("json", e))?;
                if maps.arm != entry.name {
                    return Err(invalid(
                        "json",
                        format!("the maps are for the {} arm, not the {} arm", clip(&maps.arm), entry.name),
                    ));
                }
                if maps.joints() != learnt.joints.len() {
                    return Err(invalid(
                        "json",
                        format!(
                            "the maps have {} joints, the arm's learnt joints are {}",
                            maps.joints(),
                            learnt.joints.len()
                        ),
                    ));
                }
                let mut held = learnt.maps.write().map_err(|_| poisoned())?;
                store(&state, &robot, entry, learnt, &maps)?;
                *held = maps;
                Ok(info(&robot, entry, learnt, &held))
            })
            .await?;
        Ok(Response::new(answer))
    }

    async fn describe_maps(&self, request: Request<pb::MapRef>) -> Result<Response<pb::LearnedMapsInfo>, Status> {
        let (robot, arm) = arm_of(&self.state, Some(request.get_ref()))?;
        let answer = self
            .state
            .jobs
            .on_cpu("describing the learnt maps", move || {
                let (entry, learnt) = learning(&robot, &arm)?;
                let maps = learnt.maps.read().map_err(|_| poisoned())?;
                Ok(info(&robot, entry, learnt, &maps))
            })
            .await?;
        Ok(Response::new(answer))
    }
}
