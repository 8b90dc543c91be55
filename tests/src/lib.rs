//! Shared helpers of the workspace-level tests in `tests/`.

use std::path::PathBuf;

use bodyschema_calib::model::{LoadOptions, PackagePath, Robot};
use rand::{Rng, SeedableRng};

/// The repository root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The bundled iCub-like robot, kinematics only or with meshes.
pub fn bundled_robot(meshes: bool) -> Robot {
    let urdf = workspace_root().join(bodyschema_calib::model::BUNDLED_URDF);
    let options = LoadOptions { package_path: PackagePath::default(), meshes };
    Robot::load(&urdf, &options).unwrap_or_else(|e| panic!("the bundled robot must load: {e}"))
}

/// Uniformly random joint positions inside each joint's limits (±π when unlimited).
pub fn random_positions(robot: &Robot, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
    (0..robot.dof())
        .map(|v| {
            let l = robot.variable_joint(v).limits;
            let (lo, hi) = (l.lower.max(-std::f64::consts::PI), l.upper.min(std::f64::consts::PI));
            if lo < hi { rng.random_range(lo..hi) } else { lo }
        })
        .collect()
}

pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}
