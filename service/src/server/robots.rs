//! A loaded robot as the services hold it: its arms, each with the hand's chains from the
//! cameras, its reachability map and whole-body model, and its learnt reaching maps.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, RwLock};
use std::time::Instant;

use bodyschema_calib::learn::maps::LearnedMaps;
use bodyschema_calib::reach::attempt::ReachModel;
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_calib::reach::wholebody::WholeBody;
use bodyschema_model::HandGeometry;
use tonic::Status;

use super::status::clip;
use crate::loaded_robot::LoadedRobot;

/// The robots the server serves, by profile name.
#[derive(Debug)]
pub(crate) struct Robots {
    by_name: HashMap<String, Arc<RobotEntry>>,
    /// The robot a request that names none gets.
    default: String,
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
    pub(crate) learned: Option<ArmLearning>,
}

/// One arm's learnt maps as the server holds them.
#[derive(Debug)]
pub(crate) struct ArmLearning {
    /// The learnt joints' names, the order of every `arm_deg`.
    pub(crate) joints: Vec<String>,
    /// Taken only on blocking threads.
    pub(crate) maps: RwLock<LearnedMaps>,
    /// When the maps were last stored, and whether they changed since.
    pub(crate) stored: Mutex<StoreMark>,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct StoreMark {
    pub(crate) at: Instant,
    pub(crate) dirty: bool,
}

impl ArmLearning {
    pub(crate) fn new(joints: Vec<String>, maps: LearnedMaps) -> ArmLearning {
        ArmLearning {
            joints,
            maps: RwLock::new(maps),
            stored: Mutex::new(StoreMark { at: Instant::now(), dirty: false }),
        }
    }
}

impl Robots {
    /// The server's one robot, served also to requests that name none.
    pub(crate) fn one(entry: RobotEntry) -> Robots {
        let name = entry.loaded.profile.name.clone();
        Robots { by_name: HashMap::from([(name.clone(), Arc::new(entry))]), default: name }
    }

    /// The robot `name` (the default one when empty); `field` names the request's field.
    pub(crate) fn get(&self, name: &str, field: &str) -> Result<Arc<RobotEntry>, Status> {
        let name = if name.is_empty() { self.default.as_str() } else { name };
        self.by_name.get(name).cloned().ok_or_else(|| {
            let known: Vec<_> = self.by_name.keys().map(String::as_str).collect();
            Status::not_found(format!("{field}: no robot '{}' (loaded: {})", clip(name), known.join(", ")))
        })
    }

    /// Every robot, in no order.
    pub(crate) fn all(&self) -> impl Iterator<Item = &Arc<RobotEntry>> {
        self.by_name.values()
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
