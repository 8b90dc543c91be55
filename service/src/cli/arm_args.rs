//! The flags of the experiments that reach with one arm of a robot.

use anyhow::{Context, Result};
use bodyschema_calib::reach::ReachSetup;

use crate::robot_args::RobotArgs;

/// The robot and the arm that reaches.
#[derive(Debug, clap::Args)]
pub(super) struct ArmArgs {
    #[command(flatten)]
    pub(super) robot: RobotArgs,
    /// The arm that reaches (a profile arm) [default: the profile's first]
    #[arg(long, default_value = "")]
    pub(super) arm: String,
}

impl ArmArgs {
    pub(super) fn setup(&self) -> Result<ReachSetup> {
        let loaded = self.robot.load(false)?;
        ReachSetup::new(&loaded.robot, &loaded.profile, &self.arm).context("--arm")
    }
}
