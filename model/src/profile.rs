//! The robot profile: what a URDF does not say — the cameras and their intrinsics, the
//! encoder ports and how their values drive (possibly coupled) URDF joints, and the default
//! set of joints to calibrate. A TOML file, by default `profile.toml` beside the URDF.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Deserialize;

use crate::error::ensure_finite;
use crate::{Camera, EncoderMap, Intrinsics, JointOffsets, ModelError, Robot};

/// The profile file as written.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProfileSpec {
    /// The profile's name; the URDF's robot name when omitted.
    pub name: Option<String>,
    /// The joints calibrated when none are named.
    #[serde(default)]
    pub calibrated_joints: Vec<String>,
    /// The robot's cameras.
    #[serde(default)]
    pub cameras: Vec<CameraSpec>,
    /// The encoder ports.
    #[serde(default)]
    pub ports: Vec<PortSpec>,
    /// The joints driven by combinations of port values.
    #[serde(default)]
    pub couplings: Vec<CouplingSpec>,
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

/// One encoder port: the names of the values it reports, in order. A name equal to a URDF
/// joint drives that joint one to one; other names feed couplings; `_` ignores a slot.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PortSpec {
    /// The port's name.
    pub name: String,
    /// The names of the port's values, in wire order.
    pub values: Vec<String>,
}

/// A joint driven by a linear combination of port values: `joint = Σ gain · value`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CouplingSpec {
    /// The URDF joint the coupling drives.
    pub joint: String,
    /// The gain of each port value in the sum, by value name.
    pub terms: BTreeMap<String, f64>,
}

impl ProfileSpec {
    /// Reads a profile file without checking it against a robot.
    pub fn load(path: &Path) -> Result<ProfileSpec, ModelError> {
        let text = std::fs::read_to_string(path).map_err(|source| ModelError::Io { path: path.to_owned(), source })?;
        toml::from_str(&text).map_err(|e| ModelError::Profile { path: path.to_owned(), message: e.to_string() })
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

    /// A profile with no cameras, ports or calibrated joints, for a bare URDF.
    pub fn empty(robot: &Robot) -> RobotProfile {
        RobotProfile {
            name: robot.name().to_owned(),
            source: None,
            cameras: Vec::new(),
            encoders: EncoderMap::default(),
            calibrated_joints: JointOffsets::none(robot),
        }
    }

    /// Checks a profile as written against `robot`; `source` names it in errors.
    pub fn from_spec(spec: &ProfileSpec, robot: &Robot, source: Option<&Path>) -> Result<RobotProfile, ModelError> {
        let path = source.map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("<profile>"));
        let in_profile = |e: ModelError| ModelError::Profile { path: path.clone(), message: e.to_string() };
        let mut profile = RobotProfile {
            name: spec.name.clone().unwrap_or_else(|| robot.name().to_owned()),
            source: source.map(Path::to_path_buf),
            cameras: Vec::new(),
            encoders: EncoderMap::new(robot, &spec.ports, &spec.couplings).map_err(in_profile)?,
            calibrated_joints: JointOffsets::new(robot, &spec.calibrated_joints).map_err(in_profile)?,
        };
        for camera in &spec.cameras {
            profile.add_camera(camera, robot).map_err(in_profile)?;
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
