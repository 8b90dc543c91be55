//! The head and arms as the reachability experiments and the gRPC `Reachability` service
//! use them: the gaze, an arm's reaching model, the rest posture between attempts, the box
//! of gaze configurations the map covers, and the torso that carries the head.

use bodyschema_model::{ModelError, Robot, RobotProfile};
use nalgebra::Point3;
use rand::Rng;

use super::attempt::{ReachConfig, ReachModel, StereoEyes, attempt};
use super::lwpr::LwprError;
use super::map::{Attempt, ReachabilityMap};
use super::wholebody::{WholeBody, WholeBodyError};
use crate::control::gaze::{GazeError, GazeModel};

/// What stops a reach setup; each names the arm or the part of the robot at fault.
#[derive(Debug, thiserror::Error)]
pub enum ReachSetupError {
    /// The arm's reaching model cannot be made (a missing joint or link); `source` says why.
    #[error("the {arm} arm: {source}")]
    Arm {
        /// The arm's name.
        arm: String,
        /// The model's error.
        source: ModelError,
    },
    /// The robot cannot serve the setup (no gaze box or torso for it, or its eyes' axes do
    /// not meet); the message says why.
    #[error("{0}")]
    Robot(String),
    /// The robot model failed (an unknown joint, link or camera).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The gaze model could not be made.
    #[error(transparent)]
    Gaze(#[from] GazeError),
    /// The whole-body model could not be made.
    #[error(transparent)]
    WholeBody(#[from] WholeBodyError),
    /// The map could not learn an attempt.
    #[error(transparent)]
    Map(#[from] LwprError),
}

/// The attempt machinery for the head and one arm.
#[derive(Debug, Clone)]
pub struct ReachSetup {
    /// The robot.
    pub robot: Robot,
    /// The arm's name, as the profile gives it.
    pub arm_name: String,
    /// The gaze of the head's two eyes, in the root frame.
    pub gaze: GazeModel,
    /// The arm's reaching kinematics from the root frame to the hand.
    pub arm: ReachModel,
    /// The eyes the visual loop sees through.
    pub eyes: StereoEyes,
    /// The rest posture between attempts, every robot variable (radians).
    pub rest: Vec<f64>,
    /// The box q_gaze is drawn from (radians).
    pub lower: [f64; 3],
    /// The box's upper corner (radians).
    pub upper: [f64; 3],
    /// The torso joints that carry the head (yaw, pitch, roll).
    pub torso: Vec<String>,
}

impl ReachSetup {
    /// The setup of `robot`'s head (the profile's `[gaze]`) and the arm named `arm` (the
    /// first when empty); the gaze box is the profile's for that arm, within the gaze's limits.
    pub fn new(robot: &Robot, profile: &RobotProfile, arm: &str) -> Result<ReachSetup, ReachSetupError> {
        let robot = robot.clone();
        let gaze = GazeModel::from_profile(&robot, profile)?;
        let spec = profile.arm(arm)?;
        let base = &profile.base;
        let arm_model = ReachModel::new(&robot, base, &spec.hand, &spec.joints)
            .map_err(|source| ReachSetupError::Arm { arm: spec.name.clone(), source })?;
        let eyes = StereoEyes::new(&robot, &profile.cameras, base)?;
        let mut rest = robot.home_positions();
        // Every arm rests in its rest posture, the idle ones out of the way.
        for other in &profile.arms {
            for (joint, value) in other.joints.iter().zip(&other.rest) {
                rest[robot.variable_index(joint)?] = *value;
            }
        }
        let (box_lower, box_upper) = profile.gaze()?.boxes.get(&spec.name).copied().ok_or_else(|| {
            ReachSetupError::Robot(format!(
                "the profile's [gaze] has no box for the {} arm ([gaze.box.{}])",
                spec.name, spec.name
            ))
        })?;
        let (lo, hi) = gaze.limits();
        let lower = [0, 1, 2].map(|k| box_lower[k].max(lo[k]));
        let upper = [0, 1, 2].map(|k| box_upper[k].min(hi[k]));
        if (0..3).any(|k| !(lower[k] < upper[k])) {
            return Err(ReachSetupError::Robot(format!(
                "the {} arm's gaze box lies outside the gaze's limits ({lo:?} to {hi:?} rad)",
                spec.name
            )));
        }
        let torso = profile.torso.clone();
        Ok(ReachSetup { robot, arm_name: spec.name.clone(), gaze, arm: arm_model, eyes, rest, lower, upper, torso })
    }

    /// A gaze configuration drawn uniformly from the box (radians).
    pub fn draw(&self, rng: &mut impl Rng) -> [f64; 3] {
        [0, 1, 2].map(|k| rng.random_range(self.lower[k]..self.upper[k]))
    }

    /// The rest posture with the gaze at the box's centre.
    pub fn start(&self) -> Vec<f64> {
        self.gaze.apply(&self.rest, &[0, 1, 2].map(|k| 0.5 * (self.lower[k] + self.upper[k])))
    }

    /// One attempt at the point fixated with `g` from the rest posture, or `None` when the
    /// eyes' axes do not meet there.
    pub fn attempt(&self, g: &[f64; 3]) -> Result<Option<Attempt>, ReachSetupError> {
        let q = self.gaze.apply(&self.rest, g);
        let Some(target) = self.gaze.fixation(&q)? else { return Ok(None) };
        let outcome = attempt(&self.arm, &self.eyes, &q, &target, &ReachConfig::default())?;
        Ok(Some(Attempt { gaze: *g, r: outcome.r, reached: outcome.reached }))
    }

    /// A map learnt from `trials` attempts at gaze configurations drawn from the box with
    /// `rng`; `after_each` sees the map after every attempt with the time the map's update
    /// took (for checkpoints, progress and timing).
    pub fn learn_map<E: From<ReachSetupError>>(
        &self,
        trials: usize,
        rng: &mut impl Rng,
        mut after_each: impl FnMut(&ReachabilityMap, std::time::Duration) -> Result<(), E>,
    ) -> Result<ReachabilityMap, E> {
        let mut map = ReachabilityMap::new(&self.arm_name, self.lower, self.upper).map_err(ReachSetupError::from)?;
        while map.attempts().len() < trials {
            let Some(attempt) = self.attempt(&self.draw(rng))? else { continue };
            let start = std::time::Instant::now();
            map.update(attempt).map_err(ReachSetupError::from)?;
            after_each(&map, start.elapsed())?;
        }
        Ok(map)
    }

    /// A target some torso posture makes comfortably reachable but the head alone, torso at
    /// rest, fixates with R < 0.5 or not at all (the targets of `reach wholebody`): fixated
    /// from a random torso posture where `map` says R > 0.8 and an attempt reaches it.
    /// `None` after `tries` draws.
    pub fn draw_torso_target(
        &self,
        map: &ReachabilityMap,
        rng: &mut impl Rng,
        tries: usize,
    ) -> Result<Option<Point3<f64>>, ReachSetupError> {
        let start = self.start();
        let torso: Vec<usize> =
            self.torso.iter().map(|name| self.robot.variable_index(name)).collect::<Result<_, _>>()?;
        for _ in 0..tries {
            let g = self.draw(rng);
            if map.r(&g)? < 0.8 {
                continue;
            }
            let mut q = self.gaze.apply(&self.rest, &g);
            let posture = [rng.random_range(-0.6..0.6), rng.random_range(-0.1..0.5), rng.random_range(-0.2..0.2)];
            for (&v, value) in torso.iter().zip(posture) {
                q[v] = value;
            }
            let Some(target) = self.gaze.fixation(&q)? else { continue };
            let head_alone = match self.gaze.fixate(&self.rest, &target) {
                Ok(g0) => Some(map.r(&g0)?),
                Err(_) => None,
            };
            if head_alone.is_some_and(|r| r >= 0.5) || self.gaze.stereo_error(&start, &target)?.is_none() {
                continue;
            }
            if attempt(&self.arm, &self.eyes, &q, &target, &ReachConfig::default())?.reached {
                return Ok(Some(target));
            }
        }
        Ok(None)
    }

    /// The torso carrying the gaze, K_bh taken at the rest posture fixating the box's centre.
    pub fn whole_body(&self) -> Result<WholeBody, ReachSetupError> {
        let start = self.start();
        let reference = self
            .gaze
            .fixation(&start)?
            .ok_or_else(|| ReachSetupError::Robot("the eyes' axes do not meet at the gaze box's centre".into()))?;
        let torso: [&str; 3] = match self.torso.as_slice() {
            [yaw, pitch, roll] => [yaw, pitch, roll],
            other => {
                return Err(ReachSetupError::Robot(format!(
                    "whole-body preparation needs three torso joints (yaw, pitch, roll) in the profile's `torso`, got {}",
                    other.len()
                )));
            }
        };
        Ok(WholeBody::new(&self.robot, self.gaze.clone(), torso, &self.rest, &reference)?)
    }
}
