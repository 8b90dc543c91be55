//! The head and arms as the reachability experiments and the gRPC `Reachability` service
//! use them: the gaze, an arm's reaching model, the rest posture between attempts, the box
//! of gaze configurations the map covers, and the torso that carries the head.

use bodyschema_model::{ModelError, Robot, RobotProfile};
use rand::Rng;

use super::attempt::{ReachConfig, ReachModel, StereoEyes, attempt};
use super::map::Attempt;
use super::wholebody::{WholeBody, WholeBodyError};
use crate::control::gaze::{GazeError, GazeModel};

/// What stops a reach setup; each names the arm or the part of the robot at fault.
#[derive(Debug, thiserror::Error)]
pub enum ReachSetupError {
    /// An arm name other than `right` or `left`.
    #[error("arm '{0}' is neither 'right' nor 'left'")]
    UnknownArm(String),
    /// The arm's reaching model cannot be made (a missing joint or link); `source` says why.
    #[error("the {arm} arm: {source}")]
    Arm {
        /// The arm, `right` or `left`.
        arm: &'static str,
        /// The model's error.
        source: ModelError,
    },
    /// The robot's head cannot serve the setup (its eyes' axes do not meet); the message says why.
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
}

const ARM_JOINTS: [&str; 7] =
    ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_prosup", "wrist_pitch", "wrist_yaw"];
/// The arms' rest posture between attempts (degrees, in `ARM_JOINTS` order).
const ARM_REST_DEG: [f64; 7] = [-30.0, 30.0, 0.0, 45.0, 0.0, 0.0, 0.0];
/// The torso joints that carry the head, yaw, pitch and roll.
pub const TORSO: [&str; 3] = ["torso_yaw", "torso_pitch", "torso_roll"];

/// One of the robot's two arms.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arm {
    /// The right arm (`r_` joints and links).
    Right,
    /// The left arm (`l_` joints and links).
    Left,
}

impl Arm {
    /// "right" or "left".
    pub fn name(self) -> &'static str {
        match self {
            Arm::Right => "right",
            Arm::Left => "left",
        }
    }

    /// "right" or "left" (as in map files and the gRPC `MapRef.arm`).
    pub fn parse(name: &str) -> Result<Arm, ReachSetupError> {
        match name {
            "right" => Ok(Arm::Right),
            "left" => Ok(Arm::Left),
            other => Err(ReachSetupError::UnknownArm(other.to_owned())),
        }
    }

    fn prefix(self) -> &'static str {
        match self {
            Arm::Right => "r_",
            Arm::Left => "l_",
        }
    }
}

/// The attempt machinery for the head and one arm.
#[derive(Debug, Clone)]
pub struct ReachSetup {
    /// The robot.
    pub robot: Robot,
    /// The arm's name, "right" or "left".
    pub arm_name: &'static str,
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
}

impl ReachSetup {
    /// The setup of `robot`'s head (cameras `left` and `right` of `profile`) and the arm `arm_side`.
    pub fn new(robot: &Robot, profile: &RobotProfile, arm_side: Arm) -> Result<ReachSetup, ReachSetupError> {
        let robot = robot.clone();
        let (left, right) = (profile.camera("left")?, profile.camera("right")?);
        let gaze =
            GazeModel::new(&robot, "root_link", left, right, ["neck_yaw", "neck_pitch", "l_eye_pan", "r_eye_pan"])?;
        let prefix = arm_side.prefix();
        let joints: Vec<String> = ARM_JOINTS.iter().map(|j| format!("{prefix}{j}")).collect();
        let arm = ReachModel::new(&robot, "root_link", &format!("{prefix}hand"), &joints)
            .map_err(|source| ReachSetupError::Arm { arm: arm_side.name(), source })?;
        let eyes = StereoEyes::new(&robot, &profile.cameras, "root_link")?;
        let mut rest = robot.home_positions();
        // Both arms rest in the same posture, the idle one out of the way.
        for side in ["r_", "l_"] {
            for (joint, deg) in ARM_JOINTS.iter().zip(ARM_REST_DEG) {
                rest[robot.variable_index(&format!("{side}{joint}"))?] = deg.to_radians();
            }
        }
        // Yaw over the arm's half of the view and a little past the middle, pitch from level
        // to looking down, vergence for 0.2 to 0.45 m: about 60 % of it reachable, as in the
        // paper's experiment (docs/RESULTS.md#reachability-map).
        let (lo, hi) = gaze.limits();
        let (yaw_lo, yaw_hi) = match arm_side {
            Arm::Right => (-0.6, 0.2),
            Arm::Left => (-0.2, 0.6),
        };
        let lower = [f64::max(yaw_lo, lo[0]), (-0.7f64).max(lo[1]), 0.15f64.max(lo[2])];
        let upper = [f64::min(yaw_hi, hi[0]), 0.1f64.min(hi[1]), 0.34f64.min(hi[2])];
        Ok(ReachSetup { robot, arm_name: arm_side.name(), gaze, arm, eyes, rest, lower, upper })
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

    /// The torso carrying the gaze, K_bh taken at the rest posture fixating the box's centre.
    pub fn whole_body(&self) -> Result<WholeBody, ReachSetupError> {
        let start = self.start();
        let reference = self.gaze.fixation(&start)?.ok_or_else(|| {
            ReachSetupError::Robot("the eyes' axes do not meet at the gaze box's centre".into())
        })?;
        Ok(WholeBody::new(&self.robot, self.gaze.clone(), TORSO, &self.rest, &reference)?)
    }
}
