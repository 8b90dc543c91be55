#![doc = include_str!("../README.md")]
#![warn(missing_docs)]

pub mod control;
pub mod decide;
pub mod estimation;
pub mod learn;
pub mod random;
pub mod reach;
mod settings;
pub mod vision;

/// The bundled robot's right-arm joints, for the unit tests.
#[cfg(test)]
pub(crate) const RIGHT_ARM: [&str; 7] = [
    "r_shoulder_pitch",
    "r_shoulder_roll",
    "r_shoulder_yaw",
    "r_elbow",
    "r_wrist_prosup",
    "r_wrist_pitch",
    "r_wrist_yaw",
];

/// The bundled robot for the unit tests, kinematics only, with its profile.
#[cfg(test)]
pub(crate) fn bundled_for_tests() -> (bodyschema_model::Robot, bodyschema_model::RobotProfile) {
    use bodyschema_model::{BUNDLED_URDF, LoadOptions, PackagePath, ProfileSpec, Robot, RobotProfile};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let spec = ProfileSpec::load(&root.join("meshes/icub-like/profile.toml")).expect("its profile");
    let options = LoadOptions { package_path: PackagePath::default(), meshes: false, attachments: spec.attachments() };
    let robot = Robot::load(&root.join(BUNDLED_URDF), &options).expect("the bundled robot loads");
    let profile = RobotProfile::load(&root.join("meshes/icub-like/profile.toml"), &robot).expect("its profile");
    (robot, profile)
}

/// The bundled robot with the gaze of its head (the profile's `[gaze]`).
#[cfg(test)]
pub(crate) fn bundled_gaze_for_tests()
-> (bodyschema_model::Robot, bodyschema_model::RobotProfile, control::gaze::GazeModel) {
    let (robot, profile) = bundled_for_tests();
    let gaze = control::gaze::GazeModel::from_profile(&robot, &profile).expect("gaze");
    (robot, profile, gaze)
}
