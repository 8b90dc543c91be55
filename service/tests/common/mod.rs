//! What the CLI tests share: the binary as a user runs it.

use std::process::{Command, Output};

/// Runs `bodyschema` with `args` from the service's folder, without package paths set.
pub(crate) fn bodyschema(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bodyschema"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("BODYSCHEMA_PACKAGE_PATH")
        .env_remove("ROS_PACKAGE_PATH")
        .output()
        .expect("the binary runs")
}

/// What a run wrote to stderr.
pub(crate) fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}
