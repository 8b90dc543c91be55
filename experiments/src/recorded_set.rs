//! A simulated recorded set: the arm babbles around its reach pose and every 15 frames
//! swings out of view, while the head fixates the real hand; each frame is the encoder
//! values the robot would report and the simulated cameras' images of the real robot
//! (measured joints + the true offsets).

use std::collections::BTreeMap;
use std::sync::Arc;

use bodyschema_model::{JointOffsets, Robot, RobotProfile};
use bodyschema_renderer::Gpu;

use super::{Babbling, CameraSimulator, HandTracking, ReachPose, SimError};
use bodyschema_calib::vision::Image8;

/// Every this many frames the arm swings out of view for two frames (when the profile gives
/// a swing).
const AWAY_EVERY: usize = 15;

/// How the head moves over a simulated set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum HeadMotion {
    /// It fixates the hand in every frame (the eyes and the neck follow it).
    #[default]
    Track,
    /// It holds the first frame's fixation: nothing in the head moves.
    Still,
    /// It fixates the hand with a slow sweep of the neck on top (yaw ±8° over 24 frames,
    /// pitch ±5° over 36): the hand crosses the images.
    Scan,
}

/// The neck sweep of [`HeadMotion::Scan`]: amplitude (degrees) and period (frames) of
/// the neck's yaw and pitch.
const SCAN_YAW: (f64, f64) = (8.0, 24.0);
const SCAN_PITCH: (f64, f64) = (5.0, 36.0);

/// The settings of a simulated set.
#[derive(Debug, Clone, PartialEq)]
pub struct SetSettings {
    /// The arm that babbles (a profile arm name; the first when empty).
    pub arm: String,
    /// The true offsets of the arm's joints (degrees).
    pub truth_deg: Vec<f64>,
    /// True offsets of head parameters (joints of the model, the cameras' rotation joints
    /// among them; degrees).
    pub head_truth_deg: Vec<(String, f64)>,
    /// How the head moves.
    pub head_motion: HeadMotion,
    /// Links rendered (these and below); the arm's `render_from` when empty.
    pub links_from: Vec<String>,
    /// Background clutter (0: a plain wall, 1: dense) and sensor noise (grey levels).
    pub clutter: f64,
    /// Gaussian sensor noise (grey levels).
    pub noise: f64,
    /// The seed of the babbling, the wall and the noise.
    pub seed: u64,
}

/// One simulated frame.
#[derive(Debug, Clone)]
pub struct SimulatedFrame {
    /// Encoder values per port (degrees), as the robot reports them.
    pub encoders: BTreeMap<String, Vec<f64>>,
    /// One image per camera of the profile, in the profile's order.
    pub images: Vec<Image8>,
}

/// Makes the frames of a set, one after the other.
#[derive(Debug)]
pub struct SetSimulator {
    pose: ReachPose,
    head_port: String,
    /// The arm's joints, then the head parameters of the truth.
    offsets: JointOffsets,
    truth: Vec<f64>,
    /// `truth` as given, in degrees (the ground truth file's numbers, unrounded).
    truth_deg: Vec<f64>,
    head_motion: HeadMotion,
    /// The head's values of the first frame (what `Still` holds).
    held_head: Option<Vec<f64>>,
    /// Where the neck's yaw and pitch are among the head port's values (for `Scan`).
    neck_slots: Option<(usize, usize)>,
    babbling: Babbling,
    in_view: Babbling,
    tracking: HandTracking,
    cameras: CameraSimulator,
    links_from: Vec<String>,
}

impl SetSimulator {
    /// The simulator of `robot` (with its meshes) and its profile.
    pub fn new(
        gpu: Arc<Gpu>,
        robot: &Robot,
        profile: &RobotProfile,
        settings: &SetSettings,
    ) -> Result<SetSimulator, SimError> {
        let pose = ReachPose::new(profile, &settings.arm)?;
        let n = pose.arm.joints.len();
        if settings.truth_deg.len() != n || settings.truth_deg.iter().any(|v| !v.is_finite()) {
            return Err(SimError::Settings(format!("truth_deg needs {n} finite offsets, one per joint of the arm")));
        }
        if let Some((name, v)) = settings.head_truth_deg.iter().find(|(_, v)| !v.is_finite()) {
            return Err(SimError::Settings(format!("head offset of '{name}': {v} is not finite")));
        }
        let head_port = profile.gaze()?.port.clone().ok_or_else(|| {
            SimError::Settings("the profile's [gaze] names no `port`: the head cannot be recorded".into())
        })?;
        if !pose.simulation.pose_deg.contains_key(&head_port) {
            return Err(SimError::Settings(format!(
                "the {} arm's simulation pose gives no values for the head's port '{head_port}'",
                pose.arm.name
            )));
        }
        let centre = pose.arm_deg();
        let babble = &pose.simulation.babble_deg;
        let (away, away_every) = match &pose.simulation.away_deg {
            Some(away) => (away.clone(), AWAY_EVERY),
            None => (vec![0.0; n], 0),
        };
        let links_from =
            if settings.links_from.is_empty() { pose.arm.render_from.clone() } else { settings.links_from.clone() };
        let cameras = CameraSimulator::new(
            gpu,
            robot,
            &profile.cameras,
            &links_from,
            settings.clutter,
            settings.noise,
            settings.seed,
        )?;
        let tracking = HandTracking::new(robot, profile, &pose.arm.name)?;
        let joints: Vec<String> =
            pose.arm.joints.iter().cloned().chain(settings.head_truth_deg.iter().map(|(j, _)| j.clone())).collect();
        let truth_deg: Vec<f64> =
            settings.truth_deg.iter().chain(settings.head_truth_deg.iter().map(|(_, v)| v)).copied().collect();
        let neck_slots = match settings.head_motion {
            HeadMotion::Scan => Some(neck_slots(profile, &head_port)?),
            _ => None,
        };
        Ok(SetSimulator {
            offsets: JointOffsets::new(robot, &joints)?,
            truth: truth_deg.iter().map(|d| d.to_radians()).collect(),
            truth_deg,
            head_motion: settings.head_motion,
            held_head: None,
            neck_slots,
            babbling: Babbling::new(&centre, babble, &away, away_every, settings.seed),
            in_view: Babbling::new(&centre, babble, &vec![0.0; n], 0, settings.seed),
            tracking,
            cameras,
            head_port,
            pose,
            links_from,
        })
    }

    /// The arm's joints (the set's calibrated joints).
    pub fn joints(&self) -> &[String] {
        &self.pose.arm.joints
    }

    /// Every joint of the ground truth and its true offset (degrees): the arm's, then the
    /// head parameters'.
    pub fn truth_deg(&self) -> Vec<(String, f64)> {
        self.offsets.names().iter().cloned().zip(self.truth_deg.iter().copied()).collect()
    }

    /// The links rendered (these and below).
    pub fn links_from(&self) -> &[String] {
        &self.links_from
    }

    /// The arm's name.
    pub fn arm(&self) -> &str {
        &self.pose.arm.name
    }

    /// The ports every frame reports.
    pub fn ports(&self) -> Vec<String> {
        self.pose.simulation.pose_deg.keys().cloned().collect()
    }

    /// Frame `t`.
    pub fn frame(&mut self, robot: &Robot, profile: &RobotProfile, t: usize) -> Result<SimulatedFrame, SimError> {
        // Where the head looks: at the real hand of the babbling pose without the swing away.
        let mut looking = self.pose.configuration(robot, profile, &self.in_view.at(t))?;
        self.offsets.apply(&mut looking, &self.truth)?;
        let tracked = self.tracking.look_at_hand(&looking)?;
        let mut head = profile.encoders.encode(&self.head_port, &tracked)?;
        match (self.head_motion, &self.held_head) {
            (HeadMotion::Still, Some(held)) => head = held.clone(),
            (HeadMotion::Still, None) => self.held_head = Some(head.clone()),
            (HeadMotion::Scan, _) => {
                if let Some((yaw, pitch)) = self.neck_slots {
                    let sweep = |(amplitude, period): (f64, f64)| {
                        amplitude * (2.0 * std::f64::consts::PI * t as f64 / period).sin()
                    };
                    head[yaw] += sweep(SCAN_YAW);
                    head[pitch] += sweep(SCAN_PITCH);
                }
            }
            (HeadMotion::Track, _) => {}
        }
        // Rounded to a micro-degree, as an encoder would report (no 1e-15 residues in the file).
        let head: Vec<f64> = head.iter().map(|v| (v * 1e6).round() / 1e6).collect();
        let arm = self.babbling.at(t);
        let mut encoders: BTreeMap<String, Vec<f64>> = self.pose.ports(&arm).into_iter().collect();
        encoders.insert(self.head_port.clone(), head);
        let mut measured = robot.home_positions();
        for (port, values) in &encoders {
            profile.encoders.apply(port, values, &mut measured)?;
        }
        let mut real = measured;
        self.offsets.apply(&mut real, &self.truth)?;
        Ok(SimulatedFrame { encoders, images: self.cameras.images(&real)? })
    }
}

/// Where the gaze's neck yaw and pitch joints are among the head port's values: the sweep
/// of [`HeadMotion::Scan`] moves them.
fn neck_slots(profile: &RobotProfile, head_port: &str) -> Result<(usize, usize), SimError> {
    let gaze = profile.gaze()?;
    let values = profile.encoders.port_values(head_port)?;
    let slot = |joint: &str| {
        values.iter().position(|v| v == joint).ok_or_else(|| {
            SimError::Settings(format!(
                "the head's port '{head_port}' reports no value named '{joint}' (the gaze's neck joint): \
                 the scan cannot sweep it"
            ))
        })
    };
    Ok((slot(&gaze.joints[0])?, slot(&gaze.joints[1])?))
}
