//! A robot as the commands and the server hold it once loaded: its model and its profile.

use bodyschema_model::{Joint, JointKind, Robot, RobotProfile};

/// A loaded robot with its profile.
#[derive(Debug)]
pub struct LoadedRobot {
    pub robot: Robot,
    pub profile: RobotProfile,
}

/// A joint's limits at the edge: degrees (metres for prismatic joints); `None` where the
/// joint has no limit (continuous joints).
pub fn joint_limits_deg(joint: &Joint) -> (Option<f64>, Option<f64>) {
    let scale = if joint.kind == JointKind::Prismatic { 1.0 } else { 180.0 / std::f64::consts::PI };
    let finite = |v: f64| v.is_finite().then_some(v * scale);
    (finite(joint.limits.lower), finite(joint.limits.upper))
}
