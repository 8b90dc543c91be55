//! What the server holds: its robots, the one GPU device every session renders on, the
//! calibration sessions, the reachability maps, and the limits that keep one client from
//! starving the rest. Every piece of CPU or GPU work runs on a blocking thread through
//! [`ServerState::on_cpu`] or [`ServerState::on_gpu`], which hold their permit until the work
//! ends, also when the request that asked for it is cancelled.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};

use bodyschema_calib::estimation::Calibrator;
use bodyschema_calib::reach::attempt::ReachModel;
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_calib::reach::wholebody::WholeBody;
use bodyschema_model::{HandGeometry, JointOffsets};
use bodyschema_proto::v1 as pb;
use bodyschema_renderer::Gpu;
use tokio::sync::{OwnedSemaphorePermit, Semaphore};
use tonic::Status;

use super::renderer_cache::RendererCache;
use super::sessions::SessionTable;
use crate::robot_args::LoadedRobot;
use crate::set_files::SetFiles;

/// Limits a client cannot exceed; each error says which one (by its flag).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    pub(crate) max_sessions: usize,
    pub(crate) max_particles: usize,
    pub(crate) max_image_pixels: u64,
    pub(crate) max_message_bytes: usize,
    /// particles × cameras × window, the views one frame renders.
    pub(crate) max_views_per_frame: usize,
    /// (window − 1) × window_spacing, the frames a session keeps for its window.
    pub(crate) max_window_frames: usize,
    /// Frames of one session waiting or in work.
    pub(crate) max_session_queue: usize,
    /// Entries of one History answer.
    pub(crate) max_history: usize,
    /// Attempts one reachability map holds.
    pub(crate) max_map_attempts: usize,
}

/// A robot the server has loaded, with what the reachability services need per arm.
#[derive(Debug)]
pub(crate) struct RobotEntry {
    pub(crate) loaded: LoadedRobot,
    /// The profile's arms, in its order.
    pub(crate) arms: Vec<ArmEntry>,
}

/// One arm of a robot, as the services use it.
#[derive(Debug)]
pub(crate) struct ArmEntry {
    pub(crate) name: String,
    /// The hand's chains from every camera; `None` when the cameras do not see the hand's links.
    pub(crate) hand: Option<HandGeometry>,
    /// The arm's reachability map and whole-body model; `None` without a gaze box for it.
    pub(crate) reach: Option<ArmReach>,
}

/// What the reachability services need of an arm.
#[derive(Debug)]
pub(crate) struct ArmReach {
    pub(crate) body: WholeBody,
    /// The arm's reaching kinematics (the strategy selection's fast predictor and IK).
    pub(crate) model: ReachModel,
    /// Taken only on blocking threads (a refit holds it for seconds).
    pub(crate) map: RwLock<ReachabilityMap>,
    /// The learnt reaching maps (the `Reaching` service); `None` for an arm with too few joints.
    pub(crate) learned: Option<super::reaching::ArmLearning>,
}

/// What a calibration session works on: taken (asynchronously) for a whole frame.
#[derive(Debug)]
pub(crate) struct Session {
    pub(crate) calibrator: Calibrator,
    /// Frames seen and used are the filter's own counts; these are not in the filter.
    pub(crate) last_frame_used: bool,
    pub(crate) last_timestamp_s: f64,
    /// The filter as last stored: what a frame whose saving fails goes back to.
    pub(crate) stored_snapshot: Option<String>,
}

/// What the session last published: read without waiting for a frame in work.
#[derive(Debug, Clone)]
pub(crate) struct Published {
    pub(crate) estimate: pb::CalibrationEstimate,
    /// The estimate's offsets (radians or metres), empty before the first.
    pub(crate) offsets: Vec<f64>,
}

/// One calibration session: what never changes, what it last published, and its work.
#[derive(Debug)]
pub(crate) struct SessionHandle {
    pub(crate) info: pb::Session,
    pub(crate) joints: JointOffsets,
    pub(crate) published: Mutex<Published>,
    pub(crate) work: Arc<tokio::sync::Mutex<Session>>,
    /// Frames of this session waiting or in work ([`Limits::max_session_queue`]).
    pub(crate) queue: Arc<Semaphore>,
}

#[derive(Debug)]
pub(crate) struct ServerState {
    pub(crate) robots: HashMap<String, Arc<RobotEntry>>,
    pub(crate) default_robot: String,
    pub(crate) gpu: Arc<Gpu>,
    pub(crate) sessions: Mutex<SessionTable>,
    /// GPU jobs run one frame at a time each, first come first served, at most this many at
    /// once: a client streaming fast queues behind the others rather than ahead of them.
    pub(crate) gpu_jobs: Arc<Semaphore>,
    /// CPU jobs (decoding, kinematics, maps) run at once.
    pub(crate) cpu_jobs: Arc<Semaphore>,
    /// Frames held by the server (read from a client or a set, waiting or in work).
    pub(crate) frame_queue: Arc<Semaphore>,
    pub(crate) limits: Limits,
    /// Taken only on blocking threads.
    pub(crate) store: Mutex<super::store::Store>,
    /// One set of renderers per robot, arm, camera list and window, shared by the sessions
    /// that have them (each frame takes them in turn).
    pub(crate) renderers: Mutex<RendererCache>,
    /// Where Replay may read recorded sets; `None`: Replay is off.
    pub(crate) sets: Option<SetFiles>,
    /// The Reach service's named deciders ([`super::reach::Deciders`]).
    pub(crate) deciders: Mutex<super::reach::Deciders>,
    /// Becomes true when the server starts shutting down.
    pub(crate) shutdown: tokio::sync::watch::Receiver<bool>,
}

/// A poisoned lock means a panic mid-update; the state may be half-written, so say so.
pub(crate) fn lock<T>(mutex: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>, Status> {
    mutex.lock().map_err(|_| Status::internal("a previous request failed mid-update; restart the server"))
}

/// The status of a call refused because the server is stopping.
pub(crate) fn shutting_down() -> Status {
    Status::unavailable("the server is shutting down")
}

/// Runs `job` on a blocking thread holding `permit` until it returns.
async fn blocking<T: Send + 'static>(
    permit: OwnedSemaphorePermit,
    what: &'static str,
    job: impl FnOnce() -> Result<T, Status> + Send + 'static,
) -> Result<T, Status> {
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        job()
    })
    .await
    .map_err(|e| {
        tracing::error!("{what} failed: {e}");
        Status::internal(format!("{what} failed (see the server's log)"))
    })?
}

impl ServerState {
    /// CPU work, at most `--cpu-jobs` at once, off the async workers.
    pub(crate) async fn on_cpu<T: Send + 'static>(
        &self,
        what: &'static str,
        job: impl FnOnce() -> Result<T, Status> + Send + 'static,
    ) -> Result<T, Status> {
        let permit = self.cpu_jobs.clone().acquire_owned().await.map_err(|_| shutting_down())?;
        blocking(permit, what, job).await
    }

    /// GPU work, at most `--gpu-jobs` at once in arrival order, off the async workers.
    pub(crate) async fn on_gpu<T: Send + 'static>(
        &self,
        what: &'static str,
        job: impl FnOnce() -> Result<T, Status> + Send + 'static,
    ) -> Result<T, Status> {
        let permit = self.gpu_jobs.clone().acquire_owned().await.map_err(|_| shutting_down())?;
        blocking(permit, what, job).await
    }

    /// Database work on a blocking thread (short; no permit).
    pub(crate) async fn with_store<T: Send + 'static>(
        self: &Arc<Self>,
        job: impl FnOnce(&mut super::store::Store) -> anyhow::Result<T> + Send + 'static,
    ) -> Result<T, Status> {
        let state = self.clone();
        tokio::task::spawn_blocking(move || {
            let mut store = lock(&state.store)?;
            job(&mut store).map_err(|e| {
                tracing::error!("the database: {e:#}");
                Status::internal("the server could not read or write its database (see its log)")
            })
        })
        .await
        .map_err(|e| Status::internal(format!("the database worker failed: {e}")))?
    }

    pub(crate) fn robot(&self, name: &str, field: &str) -> Result<Arc<RobotEntry>, Status> {
        let name = if name.is_empty() { self.default_robot.as_str() } else { name };
        self.robots.get(name).cloned().ok_or_else(|| {
            let known: Vec<_> = self.robots.keys().map(String::as_str).collect();
            Status::not_found(format!("{field}: no robot '{}' (loaded: {})", clip(name), known.join(", ")))
        })
    }

    pub(crate) fn session(&self, id: &str, field: &str) -> Result<Arc<SessionHandle>, Status> {
        if id.is_empty() {
            return Err(super::convert::invalid(field, "empty session id"));
        }
        lock(&self.sessions)?.get(id).ok_or_else(|| Status::not_found(format!("{field}: no session '{}'", clip(id))))
    }
}

/// A client's name cut to 64 characters for a message (an unknown name can be megabytes).
pub(crate) fn clip(name: &str) -> String {
    if name.chars().count() <= 64 {
        name.to_owned()
    } else {
        format!("{}…", name.chars().take(64).collect::<String>())
    }
}

impl RobotEntry {
    /// The named arm (the profile's first when empty).
    pub(crate) fn arm(&self, name: &str, field: &str) -> Result<&ArmEntry, Status> {
        let found = if name.is_empty() { self.arms.first() } else { self.arms.iter().find(|a| a.name == name) };
        found.ok_or_else(|| {
            let known: Vec<&str> = self.arms.iter().map(|a| a.name.as_str()).collect();
            Status::not_found(format!(
                "{field}: the robot has no arm '{}' (its arms: {})",
                clip(name),
                known.join(", ")
            ))
        })
    }

    /// The named arm's reachability map and whole-body model (the first arm's when empty).
    pub(crate) fn arm_reach(&self, name: &str, field: &str) -> Result<(&ArmEntry, &ArmReach), Status> {
        let arm = self.arm(name, field)?;
        let reach = arm
            .reach
            .as_ref()
            .ok_or_else(|| Status::not_found(format!("{field}: the {} arm has no reachability map", arm.name)))?;
        Ok((arm, reach))
    }
}
