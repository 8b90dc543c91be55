//! The `Reach` service: strategy selection over the arms and the torso for the objects a
//! client observes (`Select`, one cycle of a named decider), and a control loop on a stream
//! (`Step`) that also returns the next gaze, torso and arm velocities.

use std::collections::HashMap;
use std::pin::Pin;
use std::sync::{Arc, Mutex, RwLockReadGuard};
use std::time::Instant;

use bodyschema_calib::decide::arbiter::{Arbiter, InhibitionOfReturn, SEARCH};
use bodyschema_calib::decide::memory::{Blob, MemoryConfig, ObjectCriteria, Prediction, ShortTermMemory};
use bodyschema_calib::decide::strategy::{ArmView, Decision, Selector, Source, StrategyConfig};
use bodyschema_calib::reach::attempt::ReachConfig;
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_proto::v1 as pb;
use bodyschema_proto::v1::reach_server::Reach;
use nalgebra::{Point3, Vector3};
use tokio_stream::{Stream, StreamExt};
use tonic::{Request, Response, Status, Streaming};

use super::convert::{gaze_deg, positions};
use super::jobs::Jobs;
use super::kinematics::{Kinematics, Postures};
use super::robots::{ArmReach, RobotEntry};
use super::status::{clip, finite, invalid, lock, shutting_down};

/// Named deciders at most; the least recently used one is forgotten to make room.
const MAX_DECIDERS: usize = 64;
/// Observations one cycle may carry.
const MAX_OBSERVATIONS: usize = 256;
/// A search fixation counts as one visit of its cell after this dwell (s), as in the
/// `reach strategy` experiment.
const SEARCH_DWELL_S: f64 = 0.4;
/// Gains of the Step velocities: the gaze's λ (1/s) as the whole-body preparation's, the
/// arm's proportional gain towards its IK solution (1/s), and the speed limits (rad/s).
const GAZE_RATE: f64 = 4.0;
const ARM_GAIN: f64 = 2.0;
const MAX_ARM_SPEED: f64 = 0.5;

/// One decider: its memory, hysteresis, head arbiter and search map.
#[derive(Debug)]
pub(crate) struct Decider {
    memory: ShortTermMemory,
    selector: Selector,
    arbiter: Arbiter,
    search: InhibitionOfReturn,
    last_time_s: Option<f64>,
    target: Option<u64>,
    used: Instant,
}

/// The named deciders of `Select`.
#[derive(Debug, Default)]
pub(crate) struct Deciders {
    by_name: HashMap<String, Decider>,
}

impl Decider {
    fn new(robot: &RobotEntry) -> Result<Decider, Status> {
        let body = &first_reach(robot)?.body;
        let (lower, upper) = body.gaze.limits();
        Ok(Decider {
            memory: ShortTermMemory::new(MemoryConfig::default()),
            selector: Selector::new(StrategyConfig::default()),
            arbiter: Arbiter::head(),
            // Seeded by nothing the client sends, so the same requests give the same answers.
            search: InhibitionOfReturn::new([lower[0], upper[0]], [lower[1], upper[1]], 1),
            last_time_s: None,
            target: None,
            used: Instant::now(),
        })
    }
}

fn first_reach(robot: &RobotEntry) -> Result<&ArmReach, Status> {
    robot
        .arms
        .iter()
        .find_map(|a| a.reach.as_ref())
        .ok_or_else(|| Status::failed_precondition("the robot has no arm with a reachability map (no gaze boxes)"))
}

#[derive(Debug, Clone)]
pub(crate) struct ReachService {
    pub(crate) state: Arc<ReachState>,
}

/// What the Reach service needs: the robots and the sessions that correct postures, and its
/// named deciders.
#[derive(Debug)]
pub(crate) struct ReachState {
    pub(crate) postures: Postures,
    pub(crate) jobs: Arc<Jobs>,
    pub(crate) deciders: Mutex<Deciders>,
}

fn blob(k: usize, o: &pb::Observation) -> Result<Blob, Status> {
    let field = |name: &str| format!("observations[{k}].{name}");
    let value = |name: &str, v: f64| finite(&field(name), v);
    let position = Point3::new(value("x_m", o.x_m)?, value("y_m", o.y_m)?, value("z_m", o.z_m)?);
    if position.coords.norm() > 100.0 {
        return Err(invalid(&field("x_m"), "the observation is more than 100 m from the base frame"));
    }
    let axis = Vector3::new(value("axis_x", o.axis_x)?, value("axis_y", o.axis_y)?, value("axis_z", o.axis_z)?);
    let (s1, s2) = (value("sigma1_m", o.sigma1_m)?, value("sigma2_m", o.sigma2_m)?);
    if !(0.0..=10.0).contains(&s1) || !(0.0..=10.0).contains(&s2) {
        return Err(invalid(&field("sigma1_m"), "spreads must lie in [0, 10] m"));
    }
    Ok(Blob { time_s: value("time_s", o.time_s)?, position, axis, spread: [s1, s2], accurate: o.accurate })
}

/// The posture of a request: the encoders, corrected by the session's estimate when one is named.
fn posture(state: &ReachState, robot: &RobotEntry, request: &pb::SelectRequest) -> Result<Vec<f64>, Status> {
    if request.session_id.is_empty() {
        positions(&robot.loaded, request.encoders.as_ref(), "encoders")
    } else {
        let k = Kinematics::of(&state.postures, &request.session_id, &request.robot, "", request.encoders.as_ref())?;
        if k.robot.loaded.profile.name != robot.loaded.profile.name {
            return Err(invalid("session_id", "the session is for another robot"));
        }
        Ok(k.calibrated)
    }
}

/// What one cycle decided, with what Step needs to turn it into velocities.
struct Cycle {
    response: pb::SelectResponse,
    decision: Decision,
    target: Option<Prediction>,
    searching: Option<[f64; 2]>,
    q: Vec<f64>,
}

fn source_name(source: Source) -> &'static str {
    match source {
        Source::Map => "map",
        Source::Predictor => "predictor",
        Source::Attempt => "attempt",
        Source::Unfixated => "unfixated",
    }
}

/// One cycle of `decider`: observations into its memory, the head's behaviour, the strategy.
fn cycle(
    state: &ReachState,
    robot: &RobotEntry,
    decider: &mut Decider,
    request: &pb::SelectRequest,
) -> Result<Cycle, Status> {
    if request.observations.len() > MAX_OBSERVATIONS {
        return Err(invalid(
            "observations",
            format!("{} observations: at most {MAX_OBSERVATIONS} per cycle", request.observations.len()),
        ));
    }
    let now = finite("time_s", request.time_s)?;
    if let Some(last) = decider.last_time_s
        && now < last - 1e-9
    {
        return Err(invalid("time_s", format!("{now} s is before the decider's previous cycle at {last} s")));
    }
    let blobs: Vec<Blob> =
        request.observations.iter().enumerate().map(|(k, o)| blob(k, o)).collect::<Result<_, _>>()?;
    let q = posture(state, robot, request)?;
    // Every check is done: from here the decider changes.
    let dt = decider.last_time_s.map_or(0.0, |last| (now - last).clamp(0.0, 1.0));
    decider.last_time_s = Some(now);
    for (k, b) in blobs.into_iter().enumerate() {
        decider.memory.observe(b).map_err(|e| invalid(&format!("observations[{k}]"), e))?;
    }
    decider.memory.prune(now);
    let target = decider.memory.target(decider.target, &ObjectCriteria::default(), now);
    decider.target = target.map(|t| t.id);
    let body = &first_reach(robot)?.body;
    decider.search.relax(dt);
    let behaviour = decider.arbiter.step(&[if target.is_some() { 1.0 } else { 0.0 }, 1.0], dt);
    let searching = (behaviour == SEARCH).then(|| {
        let gaze = body.gaze.gaze_of(&q);
        // The cell the head is in gathers one visit per dwell spent there.
        decider.search.dwell(gaze[0], gaze[1], dt / SEARCH_DWELL_S);
        decider.search.next()
    });
    // The maps are read for the whole cycle: a ReportOutcome waits for it (milliseconds).
    let reaches: Vec<(&str, &ArmReach)> =
        robot.arms.iter().filter_map(|a| a.reach.as_ref().map(|r| (a.name.as_str(), r))).collect();
    let guards: Vec<RwLockReadGuard<'_, ReachabilityMap>> = reaches
        .iter()
        .map(|(_, r)| r.map.read())
        .collect::<Result<_, _>>()
        .map_err(|_| Status::internal("a previous request failed mid-update; restart the server"))?;
    let views: Vec<ArmView> = reaches
        .iter()
        .zip(&guards)
        .map(|((name, r), map)| ArmView { name, model: &r.model, body: &r.body, map })
        .collect();
    let decision = match &target {
        Some(t) => decider.selector.select(&views, &q, &t.position, &[]).map_err(|e| invalid("encoders", e))?,
        None => decider.selector.choose(Vec::new()),
    };
    let chosen = decision.strategy();
    let response = pb::SelectResponse {
        strategy: decision.name().to_owned(),
        arm: chosen.map(|c| views[c.arm].name.to_owned()).unwrap_or_default(),
        torso: chosen.is_some_and(|c| c.torso),
        committed: decision.committed,
        costs: decision
            .costs
            .iter()
            .map(|c| pb::StrategyCost {
                name: c.name.clone(),
                arm: views[c.arm].name.to_owned(),
                torso: c.torso,
                cost: c.cost,
                r: c.r,
                bound: c.bound,
                source: source_name(c.source).to_owned(),
                discomfort: c.discomfort,
                laziness: c.laziness,
                time_to_target_s: c.time_to_target_s,
                reachable: c.reachable,
                gaze: Some(gaze_deg(&c.gaze)),
                torso_deg: c.torso_joints.iter().map(|v| v.to_degrees()).collect(),
            })
            .collect(),
        target: target.map(|t| pb::TargetState {
            id: t.id,
            x_m: t.position.x,
            y_m: t.position.y,
            z_m: t.position.z,
            memorised: t.memorised,
            last_seen_s: t.last_seen_s,
            observations: t.observations as u32,
            gaze: body.gaze.fixate(&q, &t.position).ok().map(|g| gaze_deg(&g)),
        }),
        behaviour: if searching.is_some() { "search" } else { "track" }.to_owned(),
        search_fixation: searching.map(|[yaw, pitch]| gaze_deg(&[yaw, pitch, body.gaze.gaze_of(&q)[2]])),
    };
    drop(views);
    drop(guards);
    Ok(Cycle { response, decision, target, searching, q })
}

/// The next velocities after `cycle`: the gaze onto the target (or the search fixation), the
/// torso towards the chosen torso strategy's posture, the arm towards its IK solution.
fn velocities(robot: &RobotEntry, cycle: Cycle, period_s: f64) -> Result<pb::StepResponse, Status> {
    let reach = first_reach(robot)?;
    let gaze_model = &reach.body.gaze;
    let q = &cycle.q;
    let gaze = gaze_model.gaze_of(q);
    let mut gaze_velocity = Vector3::zeros();
    if let Some(target) = &cycle.target {
        if let (Some(x), Some(j)) = (
            gaze_model.stereo_error(q, &target.position).map_err(|e| invalid("encoders", e))?,
            gaze_model.stereo_jacobian(q, &gaze, &target.position).map_err(|e| invalid("encoders", e))?,
        ) && let Some(inverse) = j.try_inverse()
        {
            gaze_velocity = -(inverse * x) * GAZE_RATE;
        }
    } else if let Some([yaw, pitch]) = cycle.searching {
        gaze_velocity = Vector3::new(yaw - gaze[0], pitch - gaze[1], 0.0) * GAZE_RATE;
    }
    let max_gaze = StrategyConfig::default().prepare.max_gaze_speed;
    let gaze_velocity = gaze_velocity.map(|v| v.clamp(-max_gaze, max_gaze));
    let mut torso_velocity = [0.0; 3];
    let mut arm_velocity = HashMap::new();
    if let (Some(chosen), Some(target)) = (cycle.decision.strategy(), &cycle.target) {
        let arm = robot.arms.iter().filter_map(|a| a.reach.as_ref()).nth(chosen.arm).unwrap_or(reach);
        if chosen.torso {
            let max_body = StrategyConfig::default().prepare.max_body_speed;
            let now = arm.body.torso(q);
            torso_velocity =
                [0, 1, 2].map(|k| ((chosen.torso_joints[k] - now[k]) / period_s).clamp(-max_body, max_body));
        }
        let (solution, _) =
            arm.model.solve(q, &target.position, &ReachConfig::default()).map_err(|e| invalid("encoders", e))?;
        for (name, &v) in arm.model.joint_names().iter().zip(arm.model.variables()) {
            let speed = ((solution[v] - q[v]) * ARM_GAIN).clamp(-MAX_ARM_SPEED, MAX_ARM_SPEED);
            arm_velocity.insert(name.clone(), speed.to_degrees());
        }
    }
    let all_finite = gaze_velocity.iter().chain(&torso_velocity).chain(arm_velocity.values()).all(|v| v.is_finite());
    if !all_finite {
        return Err(invalid("encoders", "the velocities are not finite there"));
    }
    Ok(pb::StepResponse {
        decision: Some(cycle.response),
        gaze_velocity_deg_s: Some(gaze_deg(&[gaze_velocity[0], gaze_velocity[1], gaze_velocity[2]])),
        torso_velocity_deg_s: torso_velocity.iter().map(|v| v.to_degrees()).collect(),
        arm_velocity_deg_s: arm_velocity,
    })
}

type StepStream = Pin<Box<dyn Stream<Item = Result<pb::StepResponse, Status>> + Send>>;

#[tonic::async_trait]
impl Reach for ReachService {
    async fn select(&self, request: Request<pb::SelectRequest>) -> Result<Response<pb::SelectResponse>, Status> {
        let request = request.into_inner();
        if request.decider.is_empty() || request.decider.len() > 128 {
            return Err(invalid("decider", "name the decider (1 to 128 bytes)"));
        }
        let state = self.state.clone();
        let answer = self
            .state
            .jobs
            .on_cpu("the selection", move || {
                let robot = state.postures.robots.get(&request.robot, "robot")?;
                let mut deciders = lock(&state.deciders)?;
                let key = format!("{}\u{0}{}", robot.loaded.profile.name, request.decider);
                if !deciders.by_name.contains_key(&key) && deciders.by_name.len() >= MAX_DECIDERS {
                    let oldest = deciders.by_name.iter().min_by_key(|(_, d)| d.used).map(|(k, _)| k.clone());
                    if let Some(oldest) = oldest {
                        tracing::info!(decider = %clip(&oldest), "forgetting the least recently used decider");
                        deciders.by_name.remove(&oldest);
                    }
                }
                if !deciders.by_name.contains_key(&key) {
                    deciders.by_name.insert(key.clone(), Decider::new(&robot)?);
                }
                let decider = deciders.by_name.get_mut(&key).ok_or_else(|| Status::internal("decider lost"))?;
                decider.used = Instant::now();
                Ok(cycle(&state, &robot, decider, &request)?.response)
            })
            .await?;
        Ok(Response::new(answer))
    }

    type StepStream = StepStream;

    async fn step(&self, request: Request<Streaming<pb::SelectRequest>>) -> Result<Response<Self::StepStream>, Status> {
        let mut inbound = request.into_inner();
        let state = self.state.clone();
        let (sender, receiver) = tokio::sync::mpsc::channel(1);
        tokio::spawn(async move {
            let mut shutdown = state.jobs.shutdown.clone();
            let mut decider: Option<(Arc<RobotEntry>, Decider)> = None;
            loop {
                let next = tokio::select! {
                    biased;
                    _ = shutdown.wait_for(|stop| *stop) => Some(Err(shutting_down())),
                    _ = sender.closed() => return,
                    next = inbound.next() => next,
                };
                let Some(next) = next else { return };
                let answer = match next {
                    Ok(request) => {
                        let held = decider.take();
                        let state = state.clone();
                        let result = state
                            .clone()
                            .jobs
                            .on_cpu("the reach step", move || {
                                let (robot, mut d) = match held {
                                    Some((robot, d)) => (robot, d),
                                    None => {
                                        let robot = state.postures.robots.get(&request.robot, "robot")?;
                                        let d = Decider::new(&robot)?;
                                        (robot, d)
                                    }
                                };
                                let period =
                                    d.last_time_s.map_or(0.05, |last| (request.time_s - last).clamp(0.01, 1.0));
                                let answer =
                                    cycle(&state, &robot, &mut d, &request).and_then(|c| velocities(&robot, c, period));
                                Ok((robot, d, answer))
                            })
                            .await;
                        match result {
                            Ok((robot, d, answer)) => {
                                decider = Some((robot, d));
                                answer
                            }
                            Err(status) => Err(status),
                        }
                    }
                    Err(status) => Err(status),
                };
                let failed = answer.is_err();
                if sender.send(answer).await.is_err() || failed {
                    return;
                }
            }
        });
        Ok(Response::new(Box::pin(tokio_stream::wrappers::ReceiverStream::new(receiver))))
    }
}
