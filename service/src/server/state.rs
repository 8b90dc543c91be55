//! What the server holds: its robots, the one GPU device every session renders on, the
//! calibration sessions, the reachability maps, and the limits that keep one client from
//! starving the rest.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use bodyschema_calib::estimation::{Calibrator, CalibratorRenderers};
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_calib::reach::wholebody::WholeBody;
use bodyschema_model::HandGeometry;
use bodyschema_renderer::Gpu;
use tokio::sync::Semaphore;
use tonic::Status;

use crate::robot_args::LoadedRobot;

/// Limits a client cannot exceed; each error says which one.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Limits {
    pub(crate) max_sessions: usize,
    pub(crate) max_particles: usize,
    pub(crate) max_image_pixels: u64,
    pub(crate) max_message_bytes: usize,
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
    pub(crate) map: Mutex<ReachabilityMap>,
}

/// One calibration session.
#[derive(Debug)]
pub(crate) struct Session {
    pub(crate) id: String,
    pub(crate) robot: String,
    /// The arm whose links are rendered and scored.
    pub(crate) arm: String,
    pub(crate) cameras: Vec<String>,
    pub(crate) filter: bodyschema_proto::v1::FilterParameters,
    pub(crate) calibrator: Calibrator,
    /// Frames seen and used are the filter's own counts; these are not in the filter.
    pub(crate) last_frame_used: bool,
    pub(crate) last_timestamp_s: f64,
}

/// What a renderer is made for: the robot, the arm, the cameras (in order) and the window length.
pub(crate) type RendererKey = (String, String, Vec<String>, usize);

#[derive(Debug)]
pub(crate) struct ServerState {
    pub(crate) robots: HashMap<String, Arc<RobotEntry>>,
    pub(crate) default_robot: String,
    pub(crate) gpu: Arc<Gpu>,
    pub(crate) sessions: Mutex<HashMap<String, Arc<Mutex<Session>>>>,
    /// GPU jobs run one frame at a time each, first come first served, at most this many at
    /// once: a client streaming fast queues behind the others rather than ahead of them.
    pub(crate) gpu_jobs: Semaphore,
    pub(crate) limits: Limits,
    pub(crate) store: Mutex<super::store::Store>,
    /// One renderer per robot, camera list and window, shared by the sessions that have
    /// them (each frame takes it in turn).
    pub(crate) renderers: Mutex<HashMap<RendererKey, CalibratorRenderers>>,
}

/// A poisoned lock means a panic mid-update; the state may be half-written, so say so.
pub(crate) fn lock<T>(mutex: &Mutex<T>) -> Result<std::sync::MutexGuard<'_, T>, Status> {
    mutex.lock().map_err(|_| Status::internal("a previous request failed mid-update; restart the server"))
}

impl ServerState {
    pub(crate) fn robot(&self, name: &str, field: &str) -> Result<Arc<RobotEntry>, Status> {
        let name = if name.is_empty() { self.default_robot.as_str() } else { name };
        self.robots.get(name).cloned().ok_or_else(|| {
            let known: Vec<_> = self.robots.keys().map(String::as_str).collect();
            Status::not_found(format!("{field}: no robot '{name}' (loaded: {})", known.join(", ")))
        })
    }

    pub(crate) fn session(&self, id: &str, field: &str) -> Result<Arc<Mutex<Session>>, Status> {
        if id.is_empty() {
            return Err(super::convert::invalid(field, "empty session id"));
        }
        lock(&self.sessions)?.get(id).cloned().ok_or_else(|| Status::not_found(format!("{field}: no session '{id}'")))
    }
}

impl RobotEntry {
    /// The named arm (the profile's first when empty).
    pub(crate) fn arm(&self, name: &str, field: &str) -> Result<&ArmEntry, Status> {
        let found = if name.is_empty() { self.arms.first() } else { self.arms.iter().find(|a| a.name == name) };
        found.ok_or_else(|| {
            let known: Vec<&str> = self.arms.iter().map(|a| a.name.as_str()).collect();
            Status::not_found(format!("{field}: the robot has no arm '{name}' (its arms: {})", known.join(", ")))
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
