//! How the commands that read a recorded set open it: its layout flags, the robot it was
//! recorded with (with the set's cameras, calibrated joints and rendered links), and each
//! frame's measured joint positions.

use std::path::Path;

use anyhow::{Context, Result};
use bodyschema_model::{ArmProfile, Camera, JointOffsets};

use crate::frame_record::FrameRecord;
use crate::loaded_robot::LoadedRobot;
use crate::recording::{Recording, SetFormat};
use crate::robot_args::RobotArgs;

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
    /// The arm the set records (a profile arm): for a dump; a set of the project's format
    /// names its own [default: the set's, else the profile's first]
    #[arg(long, default_value = "")]
    pub(super) arm: String,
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
        let files = crate::set_files::SetFiles::anywhere();
        Recording::open_as(dir, self.format, self.layout.as_deref(), &profile, &self.arm, &files)
    }
}

/// The robot of a recorded set (the URDF and profile given, else the manifest's, else the
/// bundled one) with the set's cameras, its arm, and the set's calibrated joints.
pub(super) struct SetRobot {
    pub(super) loaded: LoadedRobot,
    pub(super) cameras: Vec<Camera>,
    pub(super) offsets: JointOffsets,
    pub(super) arm: ArmProfile,
}

/// The set's robot; `arm` (a flag) must agree with the set's arm when both are given.
pub(super) fn set_robot(recording: &Recording, robot: &RobotArgs, arm: &str, meshes: bool) -> Result<SetRobot> {
    let mut robot = robot.clone();
    if robot.urdf.is_none() {
        robot.urdf = recording.manifest.urdf.as_ref().map(|u| recording.dir.join(u));
        if robot.profile.is_none() {
            robot.profile = recording.manifest.profile.as_ref().map(|p| recording.dir.join(p));
        }
    }
    let loaded = robot.load(meshes)?;
    let set_arm = recording.manifest.arm.as_deref().unwrap_or("");
    if !arm.is_empty() && !set_arm.is_empty() && arm != set_arm {
        anyhow::bail!("--arm {arm}: the set records the {set_arm} arm");
    }
    let arm = loaded.profile.arm(if arm.is_empty() { set_arm } else { arm }).context("--arm")?.clone();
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
    Ok(SetRobot { loaded, cameras, offsets, arm })
}

/// The measured joint positions of a frame, from its encoder ports.
pub(super) fn measured_positions(loaded: &LoadedRobot, frame: &FrameRecord) -> Result<Vec<f64>> {
    let mut q = loaded.robot.home_positions();
    for (port, values) in &frame.encoders {
        loaded
            .profile
            .encoders
            .apply_measured(&loaded.robot, port, values, &mut q)
            .with_context(|| format!("frame {}: encoders", frame.index))?;
    }
    Ok(q)
}
