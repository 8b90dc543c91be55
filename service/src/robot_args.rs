//! The options every command that loads a robot shares, and the loading itself.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_model::{
    AttachSpec, BUNDLED_URDF, CameraSpec, Intrinsics, JointKind, LoadOptions, ModelError, PackagePath, ProfileSpec,
    Robot, RobotProfile,
};

use crate::loaded_robot::LoadedRobot;

#[derive(Debug, Clone, clap::Args)]
pub struct RobotArgs {
    /// The robot's URDF [default: the bundled iCub-like robot]
    #[arg(value_name = "URDF")]
    pub urdf: Option<PathBuf>,
    /// Folders holding ROS packages for `package://` meshes, `:`-separated; searched before
    /// BODYSCHEMA_PACKAGE_PATH (or ROS_PACKAGE_PATH when that is unset)
    #[arg(long, value_name = "DIR[:DIR...]")]
    pub package_path: Vec<String>,
    /// Robot profile (cameras, encoder ports) [default: profile.toml beside the URDF]
    #[arg(long, value_name = "FILE")]
    pub profile: Option<PathBuf>,
    /// A camera fixed to a link, for descriptions without camera links:
    /// NAME=LINK or NAME=LINK@x,y,z,roll,pitch,yaw (metres, degrees; OpenCV axes)
    #[arg(long, value_name = "NAME=LINK[@POSE]")]
    pub camera: Vec<String>,
    /// Intrinsics of the cameras given with --camera: WIDTH,HEIGHT,FX,FY,CX,CY
    #[arg(long, value_name = "W,H,FX,FY,CX,CY", default_value = DEFAULT_INTRINSICS)]
    pub intrinsics: String,
}

/// The bundled robot's eyes.
const DEFAULT_INTRINSICS: &str = "320,240,257.34,257.34,160,120";

/// A joint configuration given on the command line.
#[derive(Debug, Clone, clap::Args)]
pub struct ConfigurationArgs {
    /// Joint position in degrees (metres for prismatic), repeatable; others stay at home
    #[arg(long = "joint", value_name = "NAME=VALUE")]
    pub joints: Vec<String>,
    /// Encoder readings of one port in degrees, repeatable: PORT=v1,v2,...
    #[arg(long = "encoders", value_name = "PORT=VALUES")]
    pub encoders: Vec<String>,
}

/// Home positions, then encoder readings, then single joints, in that order.
impl ConfigurationArgs {
    pub fn positions(&self, loaded: &LoadedRobot) -> Result<Vec<f64>> {
        let robot = &loaded.robot;
        let mut q = robot.home_positions();
        for reading in &self.encoders {
            let (port, values) = reading.split_once('=').context("--encoders expects PORT=v1,v2,...")?;
            let values: Vec<f64> = values
                .split(',')
                .map(|v| v.trim().parse().with_context(|| format!("--encoders {port}: '{v}' is not a number")))
                .collect::<Result<_>>()?;
            loaded.profile.encoders.apply(port, &values, &mut q)?;
        }
        for assignment in &self.joints {
            let (name, value) = assignment.split_once('=').context("--joint expects NAME=VALUE")?;
            let value: f64 =
                value.trim().parse().with_context(|| format!("--joint {name}: '{value}' is not a number"))?;
            let v = robot.variable_index(name)?;
            let joint = robot.variable_joint(v);
            q[v] = if joint.kind == JointKind::Prismatic { value } else { value.to_radians() };
            let limits = joint.limits;
            if !(limits.lower..=limits.upper).contains(&q[v]) {
                tracing::warn!("--joint {name}={value} is outside the joint's limits");
            }
        }
        robot.check_positions(&q)?;
        Ok(q)
    }
}

impl RobotArgs {
    /// The bundled robot with its own profile.
    pub fn bundled() -> RobotArgs {
        RobotArgs {
            urdf: None,
            package_path: Vec::new(),
            profile: None,
            camera: Vec::new(),
            intrinsics: DEFAULT_INTRINSICS.to_owned(),
        }
    }

    /// The URDF to load: the one given, or the bundled robot (looked up from the current
    /// folder, then from where this binary was built).
    pub fn urdf_path(&self) -> Result<PathBuf> {
        if let Some(path) = &self.urdf {
            return Ok(path.clone());
        }
        let here = PathBuf::from(BUNDLED_URDF);
        if here.is_file() {
            return Ok(here);
        }
        let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(BUNDLED_URDF);
        if built.is_file() {
            return Ok(built);
        }
        bail!("no URDF given and the bundled robot ({BUNDLED_URDF}) is not found; pass the URDF path")
    }

    pub fn load(&self, meshes: bool) -> Result<LoadedRobot> {
        let urdf = self.urdf_path()?;
        let dirs: Vec<PathBuf> = self.package_path.iter().flat_map(|list| PackagePath::parse_list(list)).collect();
        // The profile first: its [[attach]] links and joints are part of the robot.
        let profile_path = self.profile.clone().or_else(|| RobotProfile::beside(&urdf));
        let spec = profile_path.as_deref().map(ProfileSpec::load).transpose()?;
        let attachments = spec.as_ref().map(ProfileSpec::attachments).unwrap_or_default();
        let options = LoadOptions { package_path: PackagePath::from_cli_and_env(&dirs), meshes, attachments };
        let robot = Robot::load(&urdf, &options)?;
        let mut profile = match (&spec, &profile_path) {
            (Some(spec), Some(path)) => RobotProfile::from_spec(spec, &robot, Some(path))?,
            _ => RobotProfile::empty(&robot),
        };
        let intrinsics = parse_intrinsics(&self.intrinsics)?;
        for spec in &self.camera {
            let camera = parse_camera(spec, intrinsics).with_context(|| format!("--camera {spec}"))?;
            profile.add_camera(&camera, &robot).with_context(|| format!("--camera {spec}"))?;
        }
        Ok(LoadedRobot { robot, profile })
    }
}

/// The robot's kinematics with a profile's `[[attach]]` links and joints, without meshes.
pub fn load_kinematics(
    urdf: &Path,
    package_path: &[String],
    attachments: Vec<AttachSpec>,
) -> Result<Robot, ModelError> {
    let dirs: Vec<PathBuf> = package_path.iter().flat_map(|list| PackagePath::parse_list(list)).collect();
    let options = LoadOptions { package_path: PackagePath::from_cli_and_env(&dirs), meshes: false, attachments };
    Robot::load(urdf, &options)
}

fn parse_numbers(text: &str, count: usize, what: &str) -> Result<Vec<f64>> {
    let values: Vec<f64> = text
        .split(',')
        .map(|v| v.trim().parse::<f64>().with_context(|| format!("{what}: '{v}' is not a number")))
        .collect::<Result<_>>()?;
    if values.len() != count {
        bail!("{what}: expected {count} comma-separated numbers, got {}", values.len());
    }
    if let Some(v) = values.iter().find(|v| !v.is_finite()) {
        bail!("{what}: {v} is not finite");
    }
    Ok(values)
}

fn parse_intrinsics(text: &str) -> Result<Intrinsics> {
    let v = parse_numbers(text, 6, "--intrinsics")?;
    if v[0] < 1.0 || v[1] < 1.0 || v[0].fract() != 0.0 || v[1].fract() != 0.0 || v[0] > 65535.0 || v[1] > 65535.0 {
        bail!("--intrinsics: width and height must be whole numbers of pixels between 1 and 65535");
    }
    Ok(Intrinsics { width: v[0] as u32, height: v[1] as u32, fx: v[2], fy: v[3], cx: v[4], cy: v[5] })
}

/// `NAME=LINK` or `NAME=LINK@x,y,z,roll,pitch,yaw`.
fn parse_camera(text: &str, intrinsics: Intrinsics) -> Result<CameraSpec> {
    let (name, rest) = text.split_once('=').context("expected NAME=LINK[@x,y,z,roll,pitch,yaw]")?;
    let (link, pose) = match rest.split_once('@') {
        Some((link, pose)) => (link, Some(parse_numbers(pose, 6, "camera pose")?)),
        None => (rest, None),
    };
    if name.is_empty() || link.is_empty() {
        bail!("expected NAME=LINK[@x,y,z,roll,pitch,yaw]");
    }
    Ok(CameraSpec {
        name: name.to_owned(),
        link: link.to_owned(),
        xyz: pose.as_ref().map(|p| [p[0], p[1], p[2]]),
        rpy_deg: pose.as_ref().map(|p| [p[3], p[4], p[5]]),
        width: intrinsics.width,
        height: intrinsics.height,
        fx: intrinsics.fx,
        fy: intrinsics.fy,
        cx: intrinsics.cx,
        cy: intrinsics.cy,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_flags_parse_and_reject_bad_input() {
        let k = Intrinsics::ICUB_320X240;
        let c = parse_camera("left=head@0.1,0,0.05,0,0,90", k).expect("valid");
        assert_eq!((c.name.as_str(), c.link.as_str()), ("left", "head"));
        assert_eq!(c.xyz, Some([0.1, 0.0, 0.05]));
        assert_eq!(c.rpy_deg, Some([0.0, 0.0, 90.0]));
        assert!(parse_camera("left=head", k).expect("valid").xyz.is_none());
        for bad in ["left", "=head", "left=", "left=head@1,2", "left=head@1,2,3,4,5,x", "left=head@nan,0,0,0,0,0"] {
            assert!(parse_camera(bad, k).is_err(), "{bad} should be rejected");
        }
        assert!(parse_intrinsics("320,240,257,257,160,120").is_ok());
        assert!(parse_intrinsics("0,240,257,257,160,120").is_err());
        assert!(parse_intrinsics("320.5,240,257,257,160,120").is_err());
    }
}
