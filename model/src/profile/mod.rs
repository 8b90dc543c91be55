//! The robot profile: what a URDF does not say — the frame everything is expressed in, the
//! arms (joints, hand, fingertips, rendered links, how the simulator poses them), the head's
//! gaze joints and the reachability maps' gaze boxes, the torso, the cameras and their
//! intrinsics, the encoder ports and how their values drive (possibly coupled) URDF joints,
//! links and joints the URDF lacks, and the default set of joints to calibrate. A TOML
//! file, by default `profile.toml` beside the URDF. Every robot-specific name the product
//! uses comes from here.

/// The triangle budget of one arm's scoring meshes (all its rendered links together) when
/// the profile sets none: a software rasteriser scores a few hundred views a second at this
/// size, and a 320×240 outline shows no more detail.
pub const DEFAULT_SCORING_TRIANGLES: usize = 3000;

mod arms;
mod attach;
pub mod draft;
mod gaze;
mod head;

pub use arms::{ArmProfile, ArmSimulation, ArmSpec, REFERENCE_OFFSETS_DEG, SimulationSpec};
pub use attach::AttachSpec;
pub use gaze::{GazeBoxSpec, GazeProfile, GazeSpec};
pub use head::{HeadCalibration, HeadCalibrationSpec, camera_rotation_joints};

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Deserialize;

use crate::error::ensure_finite;
use crate::{Camera, CouplingSpec, EncoderMap, Intrinsics, JointOffsets, ModelError, PortSpec, Robot};

/// The profile file as written.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileSpec {
    /// The profile's name; the URDF's robot name when omitted.
    pub name: Option<String>,
    /// The frame of forward kinematics, the gaze code and the reach map; the URDF's root
    /// link when omitted.
    pub base: Option<String>,
    /// The joints calibrated when none are named; the first arm's joints when omitted.
    #[serde(default)]
    pub calibrated_joints: Vec<String>,
    /// The arms.
    #[serde(default)]
    pub arms: Vec<ArmSpec>,
    /// The head's gaze.
    pub gaze: Option<GazeSpec>,
    /// The torso joints that carry the head (yaw, pitch, roll), for whole-body preparation.
    #[serde(default)]
    pub torso: Vec<String>,
    /// Links and joints added to the URDF, in order.
    #[serde(default)]
    pub attach: Vec<AttachSpec>,
    /// Triangles at most of the scoring meshes of one arm (all rendered links together).
    pub scoring_triangles: Option<usize>,
    /// Triangles at most of the particle filter's meshes of one arm (it renders at reduced
    /// resolution); unset: `scoring_triangles` divided by the filter's downscale.
    pub filter_triangles: Option<usize>,
    /// The robot's cameras.
    #[serde(default)]
    pub cameras: Vec<CameraSpec>,
    /// The encoder ports.
    #[serde(default)]
    pub ports: Vec<PortSpec>,
    /// The joints driven by combinations of port values.
    #[serde(default)]
    pub couplings: Vec<CouplingSpec>,
    /// The head parameters `--calibrate-head` estimates with an arm's offsets.
    pub head_calibration: Option<HeadCalibrationSpec>,
}

/// A camera on `link`; `xyz` (m) and `rpy_deg` place its optical frame in the link
/// (identity when omitted, for URDFs whose camera links already use OpenCV axes).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// The camera's name.
    pub name: String,
    /// The link the camera is attached to.
    pub link: String,
    /// The optical frame's position in the link (metres).
    pub xyz: Option<[f64; 3]>,
    /// The optical frame's roll, pitch and yaw in the link (degrees, fixed axes x, y, z).
    pub rpy_deg: Option<[f64; 3]>,
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point's x coordinate (pixels).
    pub cx: f64,
    /// Principal point's y coordinate (pixels).
    pub cy: f64,
}

impl ProfileSpec {
    /// Reads a profile file without checking it against a robot.
    pub fn load(path: &Path) -> Result<ProfileSpec, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.to_owned(), source })?;
        toml::from_str(&text).map_err(|e| ModelError::Profile { path: path.to_owned(), message: e.to_string() })
    }

    /// Whether the profile adds a rotation joint triple to each camera.
    pub fn rotates_cameras(&self) -> bool {
        self.head_calibration.as_ref().is_some_and(|h| h.camera_rotations)
    }

    /// The links and joints to load the robot with: `[[attach]]`, then, when
    /// `[head_calibration]` estimates the cameras' rotations, each camera's rotation joints.
    pub fn attachments(&self) -> Vec<AttachSpec> {
        let mut attachments = self.attach.clone();
        if self.rotates_cameras() {
            attachments.extend(head::camera_mounts(&self.cameras));
        }
        attachments
    }
}

/// A profile checked against its robot: every link, joint and value name resolved.
#[derive(Debug, Clone)]
pub struct RobotProfile {
    /// The profile's name (the URDF's robot name when the file gives none).
    pub name: String,
    /// The profile file it was read from; `None` for a profile built in code.
    pub source: Option<PathBuf>,
    /// The robot's cameras, resolved to links.
    pub cameras: Vec<Camera>,
    /// The encoder ports and couplings, resolved to joints.
    pub encoders: EncoderMap,
    /// The joints calibrated when none are named (may be empty).
    pub calibrated_joints: JointOffsets,
    /// The link everything is expressed in.
    pub base: String,
    /// The arms, in the file's order.
    pub arms: Vec<ArmProfile>,
    /// The head's gaze, if the profile has one.
    pub gaze: Option<GazeProfile>,
    /// The torso joints that carry the head.
    pub torso: Vec<String>,
    /// Triangles at most of one arm's scoring meshes, if the profile sets a budget.
    pub scoring_triangles: Option<usize>,
    /// Triangles at most of one arm's meshes for the particle filter, if the profile sets
    /// a budget.
    pub filter_triangles: Option<usize>,
    /// The head parameters `--calibrate-head` estimates, if the profile names any.
    pub head_calibration: Option<HeadCalibration>,
}

impl RobotProfile {
    /// `profile.toml` in the URDF's folder, if there is one.
    pub fn beside(urdf: &Path) -> Option<PathBuf> {
        let candidate = urdf.parent()?.join("profile.toml");
        candidate.is_file().then_some(candidate)
    }

    /// Reads and checks a profile file.
    pub fn load(path: &Path, robot: &Robot) -> Result<RobotProfile, ModelError> {
        let spec = ProfileSpec::load(path)?;
        Self::from_spec(&spec, robot, Some(path))
    }

    /// A profile with no cameras, ports, arms or calibrated joints, for a bare URDF.
    pub fn empty(robot: &Robot) -> RobotProfile {
        RobotProfile {
            name: robot.name().to_owned(),
            source: None,
            cameras: Vec::new(),
            encoders: EncoderMap::default(),
            calibrated_joints: JointOffsets::none(robot),
            base: robot.links()[robot.root_link()].name.clone(),
            arms: Vec::new(),
            gaze: None,
            torso: Vec::new(),
            scoring_triangles: None,
            filter_triangles: None,
            head_calibration: None,
        }
    }

    /// The triangle budget of one arm's scoring meshes: the profile's, else
    /// [`DEFAULT_SCORING_TRIANGLES`].
    pub fn scoring_triangles(&self) -> usize {
        self.scoring_triangles.unwrap_or(DEFAULT_SCORING_TRIANGLES)
    }

    /// The arm named `name`, or the first arm when `name` is empty.
    pub fn arm(&self, name: &str) -> Result<&ArmProfile, ModelError> {
        let found = if name.is_empty() { self.arms.first() } else { self.arms.iter().find(|a| a.name == name) };
        found.ok_or_else(|| {
            let known: Vec<&str> = self.arms.iter().map(|a| a.name.as_str()).collect();
            ModelError::UnknownArm {
                name: if name.is_empty() { "(the first)".into() } else { name.to_owned() },
                known: if known.is_empty() { "none: the profile has no [[arms]]".into() } else { known.join(", ") },
            }
        })
    }

    /// The gaze, or an error saying the profile has no `[gaze]`.
    pub fn gaze(&self) -> Result<&GazeProfile, ModelError> {
        self.gaze.as_ref().ok_or_else(|| ModelError::Invalid {
            key: "gaze".into(),
            message: "the robot profile has no [gaze] (neck_yaw, neck_pitch, left_eye_pan, right_eye_pan)".into(),
        })
    }

    /// Checks a profile as written against `robot`; `source` names it in errors.
    pub fn from_spec(spec: &ProfileSpec, robot: &Robot, source: Option<&Path>) -> Result<RobotProfile, ModelError> {
        let path = source.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("<profile>"));
        let in_profile = |e: ModelError| ModelError::Profile { path: path.clone(), message: e.to_string() };
        let encoders = EncoderMap::new(robot, &spec.ports, &spec.couplings).map_err(in_profile)?;
        let base = match &spec.base {
            Some(base) => {
                robot.link_index(base).map_err(arms::at("base")).map_err(in_profile)?;
                base.clone()
            }
            None => robot.links()[robot.root_link()].name.clone(),
        };
        let mut arms = Vec::new();
        for (index, arm) in spec.arms.iter().enumerate() {
            if spec.arms[..index].iter().any(|a| a.name == arm.name) {
                let key = format!("arms[{index}].name");
                return Err(in_profile(ModelError::Invalid {
                    key,
                    message: format!("arm '{}' is named twice", arm.name),
                }));
            }
            arms.push(ArmProfile::from_spec(arm, index, robot, &encoders).map_err(in_profile)?);
        }
        let gaze = match &spec.gaze {
            Some(g) => Some(GazeProfile::from_spec(g, robot, &encoders).map_err(in_profile)?),
            None => None,
        };
        for (key, budget) in
            [("scoring_triangles", spec.scoring_triangles), ("filter_triangles", spec.filter_triangles)]
        {
            if budget == Some(0) {
                let message = "a triangle budget must be at least 1".into();
                return Err(in_profile(ModelError::Invalid { key: key.into(), message }));
            }
        }
        for (k, joint) in spec.torso.iter().enumerate() {
            robot.variable_index(joint).map_err(arms::at(&format!("torso[{k}]"))).map_err(in_profile)?;
        }
        let calibrated: Vec<String> = match (spec.calibrated_joints.is_empty(), arms.first()) {
            (true, Some(arm)) => arm.joints.clone(),
            _ => spec.calibrated_joints.clone(),
        };
        let mut profile = RobotProfile {
            name: spec.name.clone().unwrap_or_else(|| robot.name().to_owned()),
            source: source.map(Path::to_path_buf),
            cameras: Vec::new(),
            encoders,
            calibrated_joints: JointOffsets::new(robot, &calibrated)
                .map_err(arms::at("calibrated_joints"))
                .map_err(in_profile)?,
            base,
            arms,
            gaze,
            torso: spec.torso.clone(),
            scoring_triangles: spec.scoring_triangles,
            filter_triangles: spec.filter_triangles,
            head_calibration: None,
        };
        if let Some(head) = &spec.head_calibration {
            let checked = HeadCalibration::from_spec(head, robot, &spec.cameras).map_err(in_profile)?;
            profile.head_calibration = Some(checked);
        }
        for (k, camera) in spec.cameras.iter().enumerate() {
            // A rotated camera hangs from the last of its rotation joints.
            let camera = if spec.rotates_cameras() { head::mounted(camera) } else { camera.clone() };
            profile.add_camera(&camera, robot).map_err(arms::at(&format!("cameras[{k}]"))).map_err(in_profile)?;
        }
        if let Some(gaze) = &profile.gaze {
            for (key, name) in [("gaze.left_camera", &gaze.left_camera), ("gaze.right_camera", &gaze.right_camera)] {
                profile.camera(name).map_err(arms::at(key)).map_err(in_profile)?;
            }
        }
        Ok(profile)
    }

    /// Adds a camera, or replaces the one of the same name (a command-line override).
    pub fn add_camera(&mut self, spec: &CameraSpec, robot: &Robot) -> Result<(), ModelError> {
        let camera = camera_from_spec(spec, robot)?;
        match self.cameras.iter_mut().find(|c| c.name == camera.name) {
            Some(existing) => *existing = camera,
            None => self.cameras.push(camera),
        }
        Ok(())
    }

    /// The camera named `name`.
    pub fn camera(&self, name: &str) -> Result<&Camera, ModelError> {
        self.cameras.iter().find(|c| c.name == name).ok_or_else(|| ModelError::UnknownCamera {
            name: name.to_owned(),
            known: self.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", "),
        })
    }
}

fn camera_from_spec(spec: &CameraSpec, robot: &Robot) -> Result<Camera, ModelError> {
    let field = |f: &str| format!("camera '{}' {f}", spec.name);
    let link = robot.link_index(&spec.link)?;
    if spec.width == 0 || spec.height == 0 {
        return Err(ModelError::NotFinite { field: field("size (width and height must be > 0)"), value: 0.0 });
    }
    for (name, v) in [("fx", spec.fx), ("fy", spec.fy), ("cx", spec.cx), ("cy", spec.cy)] {
        ensure_finite(|| field(name), v)?;
    }
    if spec.fx <= 0.0 || spec.fy <= 0.0 {
        return Err(ModelError::NotFinite {
            field: field("focal length (fx and fy must be > 0)"),
            value: spec.fx.min(spec.fy),
        });
    }
    let [x, y, z] = spec.xyz.unwrap_or([0.0; 3]);
    let [r, p, w] = spec.rpy_deg.unwrap_or([0.0; 3]);
    for (name, v) in [("xyz", x), ("xyz", y), ("xyz", z), ("rpy_deg", r), ("rpy_deg", p), ("rpy_deg", w)] {
        ensure_finite(|| field(name), v)?;
    }
    Ok(Camera {
        name: spec.name.clone(),
        link,
        link_from_camera: Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r.to_radians(), p.to_radians(), w.to_radians()),
        ),
        intrinsics: Intrinsics {
            width: spec.width,
            height: spec.height,
            fx: spec.fx,
            fy: spec.fy,
            cx: spec.cx,
            cy: spec.cy,
        },
    })
}
