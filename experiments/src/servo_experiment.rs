//! The reach-to-grasp experiment of Vicente et al. (ICRA 2017, Table I) in simulation. The
//! simulated robot's real joints are measured + β*; a box the size of the YCB pudding box
//! stands at six places in front of it, and the hand must reach a grasp pose with thumb and
//! index on either side of it. Open loop moves the arm with the uncalibrated kinematics
//! K(q); closed loop starts from the same configuration, calibrates online on rendered
//! stereo frames while it moves and servos with the current β̂. Errors are the real
//! fingertips against the desired ones.

use std::sync::Arc;

use bodyschema_model::{Camera, Chain, JointOffsets, ModelError, Robot, RobotProfile};
use bodyschema_renderer::Gpu;
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use super::{Babbling, CameraSimulator, HandTracking, ReachPose, SimError};
use bodyschema_calib::control::gaze::GazeError;
use bodyschema_calib::control::servo::{self, Gain, RunStatus, ServoConfig, ServoError, ServoModel};
use bodyschema_calib::estimation::{Calibrator, CalibratorError, CalibratorSettings, FilterConfig};

/// The pudding box (m): width between the fingers, depth, height.
pub const BOX_SIZE_M: [f64; 3] = [0.089, 0.035, 0.11];

/// Where the six objects stand: arm configurations (degrees, added to the reach pose's arm
/// joints, shoulder to wrist) whose real hand poses are the grasp poses, spread over the
/// workspace in view of a 7-joint arm.
pub const PLACES_DEG: [[f64; 7]; 6] = [
    [8.0, -6.0, -8.0, 10.0, 10.0, 8.0, 5.0],
    [-8.0, 8.0, 10.0, -6.0, -10.0, -5.0, -5.0],
    [6.0, 10.0, 4.0, 18.0, 15.0, 0.0, 8.0],
    [-2.0, -4.0, -12.0, 14.0, 0.0, 10.0, -8.0],
    [4.0, -6.0, 4.0, -2.0, -15.0, -8.0, 3.0],
    [6.0, 4.0, -4.0, 6.0, 5.0, 6.0, -3.0],
];

/// The start of every reach (degrees, added to the reach pose).
const START_DEG: [f64; 7] = [14.0, -10.0, 0.0, -18.0, 0.0, 6.0, 0.0];

/// What stops the experiment; each names the setting, place or part at fault.
#[derive(Debug, thiserror::Error)]
pub enum ServoExperimentError {
    /// The settings cannot work; the message names the setting.
    #[error("servo experiment settings: {0}")]
    Settings(String),
    /// An object place's grasp pose is not well inside a camera's image.
    #[error("object place {place}: the grasp pose ({pixel}) is not in view of camera '{camera}'")]
    PlaceOutOfView {
        /// The place's number (from 1).
        place: usize,
        /// Where the hand's origin projects in the camera, as text (`None` behind it).
        pixel: String,
        /// The camera's name.
        camera: String,
    },
    /// The robot model or profile failed (an unknown joint, link, camera or port).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The servo controller failed.
    #[error(transparent)]
    Servo(#[from] ServoError),
    /// The gaze geometry failed.
    #[error(transparent)]
    Gaze(#[from] GazeError),
    /// The camera simulator failed.
    #[error(transparent)]
    Sim(#[from] SimError),
    /// The calibrator failed.
    #[error(transparent)]
    Calibrator(#[from] CalibratorError),
}

/// The experiment's settings (the `servo-sim` flags).
#[derive(Debug, Clone, PartialEq)]
pub struct ServoExperimentSettings {
    /// Seed of the grasp poses' jitter, the simulated cameras, the babbling and the filter.
    pub seed: u64,
    /// The arm that reaches and is calibrated (a profile arm name; the first when empty).
    pub arm: String,
    /// The true offsets β* (radians), one per joint of the arm.
    pub truth: Vec<f64>,
    /// How many of the six object places to reach (1 to 6).
    pub places: usize,
    /// Which place's closed-loop reach is traced (1-based).
    pub trace_place: usize,
    /// Particles of the calibrator's filter.
    pub particles: usize,
    /// Babbling frames the calibrator sees before the first reach.
    pub warmup_frames: usize,
    /// Control steps per reach at most.
    pub max_steps: usize,
    /// How cluttered the simulated wall behind the arm is (0: plain grey, 1: dense; at most 10).
    pub clutter: f64,
}

/// One reach's fingertip errors (mm) and how it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachResult {
    /// The real thumb tip's distance from the desired one (mm).
    pub thumb_mm: f64,
    /// The real index tip's distance from the desired one (mm).
    pub index_mm: f64,
    /// Control steps taken.
    pub steps: usize,
    /// Whether the servo reached its goal on the kinematics it believed.
    pub converged: bool,
}

impl ReachResult {
    /// The mean of the two fingertips' errors (mm).
    pub fn mean_mm(&self) -> f64 {
        0.5 * (self.thumb_mm + self.index_mm)
    }
}

/// One sample of the traced closed-loop reach.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TraceSample {
    /// Time since the start of the reach (seconds).
    pub time_s: f64,
    /// The servo error e = [t (m), θu (rad)] on the believed kinematics.
    pub error: [f64; 6],
    /// The real hand's distance from the grasp pose (m).
    pub true_translation_m: f64,
    /// The commanded joint velocities (rad/s), in [`ServoExperiment::joints`] order.
    pub velocities: Vec<f64>,
    /// In the camera's frame (m): the real hand, the hand where the calibrated kinematics
    /// put it, and the grasp pose's position.
    pub real_hand_m: [f64; 3],
    pub believed_hand_m: [f64; 3],
    pub goal_m: [f64; 3],
}

/// What the experiment found.
#[derive(Debug, Clone, PartialEq)]
pub struct ServoExperiment {
    /// The open-loop reaches, one per place.
    pub open_loop: Vec<ReachResult>,
    /// The closed-loop reaches, one per place.
    pub closed_loop: Vec<ReachResult>,
    /// The traced closed-loop reach, one sample per control step.
    pub trace: Vec<TraceSample>,
    /// The controlled joints (the calibrated ones), in command order.
    pub joints: Vec<String>,
    /// The offsets the closed loop ended with (radians).
    pub final_offsets: Vec<f64>,
    /// The graphics adapter the calibrator rendered on.
    pub adapter: String,
}

/// The simulated world: the true offsets and the fingertips in the eye's view.
struct World {
    truth: Vec<f64>,
    offsets: JointOffsets,
    thumb: Chain,
    index: Chain,
}

impl World {
    fn real(&self, measured: &[f64]) -> Result<Vec<f64>, ModelError> {
        let mut q = measured.to_vec();
        self.offsets.apply(&mut q, &self.truth)?;
        Ok(q)
    }

    /// The thumb and index tips in the eye frame at real positions `q`.
    fn tips(&self, q: &[f64]) -> Result<[Vector3<f64>; 2], ModelError> {
        Ok([self.thumb.forward(q)?.translation.vector, self.index.forward(q)?.translation.vector])
    }

    fn result(
        &self,
        measured: &[f64],
        desired: &[Vector3<f64>; 2],
        steps: usize,
        converged: bool,
    ) -> Result<ReachResult, ModelError> {
        let [thumb, index] = self.tips(&self.real(measured)?)?;
        Ok(ReachResult {
            thumb_mm: (thumb - desired[0]).norm() * 1000.0,
            index_mm: (index - desired[1]).norm() * 1000.0,
            steps,
            converged,
        })
    }
}

/// A grasp: the hand pose in the left eye and where the two grasping fingertips are then.
type GraspGoal = (Isometry3<f64>, [Vector3<f64>; 2]);

/// The grasp poses: the hand pose in the left eye and the two fingertips, at each place
/// (jittered by ±2° per joint from `seed`); each must be in view of every camera.
fn grasp_poses(
    robot: &Robot,
    profile: &RobotProfile,
    pose: &ReachPose,
    model: &ServoModel,
    world: &World,
    settings: &ServoExperimentSettings,
) -> Result<Vec<GraspGoal>, ServoExperimentError> {
    let mut jitter = rand_chacha::ChaCha8Rng::seed_from_u64(settings.seed ^ 0x0b1ec7);
    let mut goals = Vec::new();
    let centre = pose.arm_deg();
    for (k, place) in PLACES_DEG[..settings.places].iter().enumerate() {
        let arm: Vec<f64> = centre.iter().zip(place).map(|(a, p)| a + p + jitter.random_range(-2.0..2.0)).collect();
        let real = world.real(&pose.configuration(robot, profile, &arm)?)?;
        let hand = model.camera_from_hand(&real)?;
        for camera in &profile.cameras {
            check_in_view(robot, camera, &pose.arm.hand, &real, k + 1)?;
        }
        goals.push((hand, world.tips(&real)?));
    }
    Ok(goals)
}

/// The hand's origin at least 15 px inside `camera`'s image, so the fingers show too.
fn check_in_view(
    robot: &Robot,
    camera: &Camera,
    hand: &str,
    real: &[f64],
    place: usize,
) -> Result<(), ServoExperimentError> {
    let p = Chain::from_camera(robot, camera, hand)?.forward(real)?.translation.vector;
    let pixel = camera.intrinsics.project(&p.into());
    let (w, h) = (camera.intrinsics.width as f64, camera.intrinsics.height as f64);
    if pixel.is_none_or(|px| px.x < 15.0 || px.y < 15.0 || px.x > w - 15.0 || px.y > h - 15.0) {
        return Err(ServoExperimentError::PlaceOutOfView {
            place,
            pixel: format!("{pixel:?}"),
            camera: camera.name.clone(),
        });
    }
    Ok(())
}

/// Runs the experiment on `robot` (with its meshes) and its profile; `progress` is told of
/// every simulated frame (babbling, then control steps, a reach's unused steps at its end).
pub fn run(
    gpu: Arc<Gpu>,
    robot: &Robot,
    profile: &RobotProfile,
    settings: &ServoExperimentSettings,
    progress: &mut dyn FnMut(u64),
) -> Result<ServoExperiment, ServoExperimentError> {
    let s = settings;
    if s.places == 0 || s.places > PLACES_DEG.len() {
        return Err(ServoExperimentError::Settings(format!("places must be between 1 and {}", PLACES_DEG.len())));
    }
    if s.trace_place == 0 || s.trace_place > s.places {
        return Err(ServoExperimentError::Settings(format!("trace_place must be between 1 and places ({})", s.places)));
    }
    if s.max_steps == 0 {
        return Err(ServoExperimentError::Settings("max_steps must be at least 1".into()));
    }
    let pose = ReachPose::new(profile, &s.arm)?;
    let joints = pose.arm.joints.clone();
    if s.truth.len() != joints.len() || s.truth.iter().any(|v| !v.is_finite()) {
        return Err(ServoExperimentError::Settings(format!("truth needs {} finite offsets", joints.len())));
    }
    if joints.len() != START_DEG.len() {
        return Err(ServoExperimentError::Settings(format!(
            "the object places are for a {}-joint arm; the {} arm has {}",
            START_DEG.len(),
            pose.arm.name,
            joints.len()
        )));
    }
    let [thumb, index] = match pose.arm.fingertips.as_slice() {
        [thumb, index, ..] => [thumb, index],
        _ => {
            return Err(ServoExperimentError::Settings(format!(
                "the {} arm needs two fingertips (the grasp's) in the profile",
                pose.arm.name
            )));
        }
    };
    // The servo's eye: the first camera that fixates (the left).
    let eye = profile.camera(&profile.gaze()?.left_camera)?.clone();
    let model = ServoModel::new(robot, &eye, &pose.arm.hand, &joints)?;
    let world = World {
        truth: s.truth.clone(),
        offsets: bodyschema_model::JointOffsets::new(robot, &joints)?,
        thumb: Chain::from_camera(robot, &eye, thumb)?,
        index: Chain::from_camera(robot, &eye, index)?,
    };
    // Every reach starts from one configuration with the hand in view, away from all places.
    let start_arm: Vec<f64> = pose.arm_deg().iter().zip(START_DEG).map(|(a, d)| a + d).collect();
    let start = pose.configuration(robot, profile, &start_arm)?;
    let goals = grasp_poses(robot, profile, &pose, &model, &world, s)?;
    let config = ServoConfig { gain: Gain::Scalar(1.5), period_s: 0.1, null_space_gain: 0.1, ..Default::default() };

    // Open loop: servo on the uncalibrated model (β̂ = 0) with no visual feedback.
    let mut open_loop = Vec::new();
    for (goal, desired) in &goals {
        let run = servo::run_on_model(&model, &start, goal, &config, 400, 40)?;
        open_loop.push(world.result(&run.q, desired, run.steps, run.status == RunStatus::Converged)?);
    }

    // Closed loop: calibrate online while babbling, then reach each object in turn.
    let mut cameras =
        CameraSimulator::new(gpu.clone(), robot, &profile.cameras, &pose.arm.render_from, s.clutter, 3.0, s.seed)?;
    let calibrator_settings = CalibratorSettings {
        filter: FilterConfig { particles: s.particles, cycles: 1, seed: s.seed, ..Default::default() },
        // As `bodyschema calibrate` keeps them: every used frame, at most 40 spread over the run.
        keep_every: 1,
        ..Default::default()
    };
    let mut calibrator = Calibrator::new(
        gpu,
        cameras.parts().clone().within_triangle_budget(profile.scoring_triangles()),
        profile.cameras.clone(),
        world.offsets.clone(),
        calibrator_settings.with_scoring_budget(profile.scoring_triangles(), profile.filter_triangles),
    )?;
    warm_up(robot, profile, &pose, &world, &mut cameras, &mut calibrator, s, progress)?;
    // The servo uses the offsets the calibrator publishes after each frame: the estimate once
    // the validation gate passed it, the prior (zeros) before.
    let in_force = calibrator.published().offsets;
    let mut beta = if in_force.is_empty() { vec![0.0; joints.len()] } else { in_force };
    let mut closed_loop = Vec::new();
    let mut trace = Vec::new();
    // β̂ as the servo sees it follows the calibrator's at most this fast, so a new estimate
    // bends the motion instead of kicking it.
    let mut beta_servo = beta.clone();
    for (k, (goal, desired)) in goals.iter().enumerate() {
        let mut reach = ClosedLoopReach {
            model: &model,
            world: &world,
            config: &config,
            cameras: &mut cameras,
            calibrator: &mut calibrator,
            beta: &mut beta,
            beta_servo: &mut beta_servo,
            trace: (k + 1 == s.trace_place).then_some(&mut trace),
        };
        let (measured, steps, converged) = reach.run(&start, goal, s, progress)?;
        progress((s.max_steps - steps) as u64);
        closed_loop.push(world.result(&measured, desired, steps, converged)?);
    }
    Ok(ServoExperiment {
        open_loop,
        closed_loop,
        trace,
        joints: model.joint_names().to_vec(),
        final_offsets: beta,
        adapter: calibrator.adapter().to_string(),
    })
}

/// The warm-up: the arm babbles as `simulate` does, with the head tracking the hand.
#[allow(clippy::too_many_arguments)]
fn warm_up(
    robot: &Robot,
    profile: &RobotProfile,
    pose: &ReachPose,
    world: &World,
    cameras: &mut CameraSimulator,
    calibrator: &mut Calibrator,
    s: &ServoExperimentSettings,
    progress: &mut dyn FnMut(u64),
) -> Result<(), ServoExperimentError> {
    let babbling =
        Babbling::new(&pose.arm_deg(), &pose.simulation.babble_deg, &vec![0.0; pose.arm.joints.len()], 0, s.seed);
    let tracking = HandTracking::new(robot, profile, &pose.arm.name)?;
    for t in 0..s.warmup_frames {
        let still_head = pose.configuration(robot, profile, &babbling.at(t))?;
        let real_still = world.real(&still_head)?;
        let real = tracking.look_at_hand(&real_still)?;
        // Only the gaze joints moved: the encoders read the head's motion as it is.
        let measured: Vec<f64> =
            still_head.iter().zip(real.iter().zip(&real_still)).map(|(m, (r, s))| m + (r - s)).collect();
        let frame = calibrator.frame_edges(&cameras.images(&real)?)?;
        calibrator.observe(measured, frame)?;
        progress(1);
    }
    Ok(())
}

/// One closed-loop reach: calibrate on each frame, re-refine every few, servo with β̂.
struct ClosedLoopReach<'a> {
    model: &'a ServoModel,
    world: &'a World,
    config: &'a ServoConfig,
    cameras: &'a mut CameraSimulator,
    calibrator: &'a mut Calibrator,
    beta: &'a mut Vec<f64>,
    beta_servo: &'a mut Vec<f64>,
    trace: Option<&'a mut Vec<TraceSample>>,
}

impl ClosedLoopReach<'_> {
    /// Returns the measured configuration it ended at, the steps taken and whether it converged.
    fn run(
        &mut self,
        start: &[f64],
        goal: &Isometry3<f64>,
        s: &ServoExperimentSettings,
        progress: &mut dyn FnMut(u64),
    ) -> Result<(Vec<f64>, usize, bool), ServoExperimentError> {
        let max_beta_step = 0.25f64.to_radians();
        let mut measured = start.to_vec();
        let mut steps = 0;
        while steps < s.max_steps {
            let frame = self.calibrator.frame_edges(&self.cameras.images(&self.world.real(&measured)?)?)?;
            self.calibrator.observe(measured.clone(), frame)?;
            progress(1);
            steps += 1;
            let in_force = self.calibrator.published().offsets;
            if in_force.len() == self.beta.len() {
                self.beta.copy_from_slice(&in_force);
            }
            for (b_servo, b) in self.beta_servo.iter_mut().zip(self.beta.iter()) {
                *b_servo += (b - *b_servo).clamp(-max_beta_step, max_beta_step);
            }
            let mut believed = measured.clone();
            self.world.offsets.apply(&mut believed, self.beta_servo)?;
            let command = servo::servo_step(self.model, &believed, goal, self.config)?;
            if let Some(trace) = self.trace.as_deref_mut() {
                let real_hand = self.model.camera_from_hand(&self.world.real(&measured)?)?;
                let believed_hand = self.model.camera_from_hand(&believed)?;
                let at = |pose: &Isometry3<f64>| pose.translation.vector.into();
                trace.push(TraceSample {
                    time_s: (steps - 1) as f64 * self.config.period_s,
                    error: command.error,
                    true_translation_m: servo::pose_error(goal, &real_hand).fixed_rows::<3>(0).norm(),
                    velocities: command.velocities.clone(),
                    real_hand_m: at(&real_hand),
                    believed_hand_m: at(&believed_hand),
                    goal_m: at(goal),
                });
            }
            let settled = self.beta_servo.iter().zip(self.beta.iter()).all(|(a, b)| (a - b).abs() < 1e-9);
            if command.converged && settled {
                return Ok((measured, steps, true));
            }
            for (j, &v) in self.model.joint_variables().iter().enumerate() {
                measured[v] += command.velocities[j] * self.config.period_s;
            }
        }
        Ok((measured, steps, false))
    }
}
