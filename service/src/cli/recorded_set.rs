//! How the commands that read a recorded set open it: its layout flags, the robot it was
//! recorded with (with the set's cameras, calibrated joints and rendered links), and each
//! frame's measured joint positions.

use std::path::Path;

use anyhow::{Context, Result};
use bodyschema_model::{Camera, JointOffsets};

use crate::recording::{FrameRecord, Recording, SetFormat};
use crate::robot_args::{LoadedRobot, RobotArgs};

/// How to read a recorded set.
#[derive(Debug, Clone, clap::Args)]
pub(super) struct SetArgs {
    /// The set's layout
    #[arg(long, value_enum, default_value_t = SetFormat::Auto)]
    format: SetFormat,
    /// For a yarpdatadumper dump: a TOML file naming its folders (left, right, [encoders]) and
    /// the pairing tolerance_s [default: iCub folder names, 0.05 s]
    #[arg(long, value_name = "FILE")]
    layout: Option<std::path::PathBuf>,
}

impl SetArgs {
    pub(super) fn open(&self, dir: &Path, robot: &RobotArgs) -> Result<Recording> {
        let own = self.format == SetFormat::Bodyschema
            || (self.format == SetFormat::Auto && dir.join("manifest.json").is_file());
        if own {
            // The set names its own robot; the robot flags apply later.
            return Recording::open(dir);
        }
        let profile = robot.load(false)?.profile;
        Recording::open_as(dir, self.format, self.layout.as_deref(), &profile)
    }
}

/// The robot of a recorded set (the URDF given, else the manifest's, else the bundled
/// one) with the set's cameras, and the set's calibrated joints and rendered links.
pub(super) struct SetRobot {
    pub(super) loaded: LoadedRobot,
    pub(super) cameras: Vec<Camera>,
    pub(super) offsets: JointOffsets,
}

pub(super) fn set_robot(recording: &Recording, robot: &RobotArgs, meshes: bool) -> Result<SetRobot> {
    let mut robot = robot.clone();
    if robot.urdf.is_none() {
        robot.urdf = recording.manifest.urdf.as_ref().map(|u| recording.dir.join(u));
    }
    let loaded = robot.load(meshes)?;
    let cameras = recording
        .manifest
        .cameras
        .iter()
        .map(|entry| {
            let mut camera = loaded.profile.camera(&entry.name).with_context(|| "manifest.json: cameras")?.clone();
            camera.intrinsics = entry.intrinsics;
            Ok(camera)
        })
        .collect::<Result<Vec<_>>>()?;
    let offsets = JointOffsets::new(&loaded.robot, &recording.manifest.joints).context("manifest.json: joints")?;
    Ok(SetRobot { loaded, cameras, offsets })
}

/// The measured joint positions of a frame, from its encoder ports.
pub(super) fn measured_positions(loaded: &LoadedRobot, frame: &FrameRecord) -> Result<Vec<f64>> {
    let mut q = loaded.robot.home_positions();
    for (port, values) in &frame.encoders {
        loaded
            .profile
            .encoders
            .apply(port, values, &mut q)
            .with_context(|| format!("frame {}: encoders", frame.index))?;
    }
    Ok(q)
}

