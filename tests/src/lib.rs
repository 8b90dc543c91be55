//! Shared helpers of the workspace-level tests in `tests/`.

use std::path::PathBuf;

use bodyschema_calib::model::{LoadOptions, PackagePath, Robot};
use rand::SeedableRng;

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

pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}
