//! `bodyschema profile init` and `bodyschema profile check`: draft a robot profile from a
//! URDF by iCub's and ROS's usual names, and check a profile against its robot.
//!
//! `init` writes what it finds and marks every guess (`# guess: ...`) and every key it could
//! not fill (`# TODO: ...`). `check` prints each problem on its own line as `KEY: problem`,
//! gathering as many as it can, and fails when there is one.

use anyhow::Result;

use super::profile_check::CheckArgs;
use super::profile_init::InitArgs;

#[derive(Debug, clap::Subcommand)]
pub enum ProfileCommand {
    /// Draft a profile from a URDF: base, cameras, arms, gaze, torso and iCub's ports
    Init(InitArgs),
    /// Check a profile against its URDF; prints each problem as `KEY: problem`
    Check(CheckArgs),
}

pub(super) fn run(command: ProfileCommand) -> Result<()> {
    match command {
        ProfileCommand::Init(args) => super::profile_init::init(args),
        ProfileCommand::Check(args) => super::profile_check::check(args),
    }
}
