//! A robot as the commands and the server hold it once loaded: its model and its profile.

use bodyschema_model::{Joint, JointKind, JointOffsets, Robot, RobotProfile};

/// A loaded robot with its profile.
#[derive(Debug)]
pub struct LoadedRobot {
    pub robot: Robot,
    pub profile: RobotProfile,
}

impl LoadedRobot {
    /// The joints calibrated when the head is calibrated too: `arm` (the arm's joints), then
    /// the profile's head parameters ([head_calibration]), with each one's prior width as a
    /// fraction of the arm's (`arm_bound_deg`, the settings' bound of an offset): 1 for the
    /// arm's joints, the head's bound over the arm's for the head's; and the filter's, which
    /// leaves the head to the refinements (0).
    pub fn with_head(&self, arm: &[String], arm_bound_deg: f64) -> anyhow::Result<HeadPrior> {
        let head = self.profile.head_calibration.as_ref().ok_or_else(|| {
            anyhow::anyhow!(
                "the robot profile has no [head_calibration]: it names no head parameters to calibrate \
                 (see meshes/icub-like/profile.toml)"
            )
        })?;
        let parameters = head.parameters();
        if let Some(shared) = parameters.iter().find(|p| arm.contains(p)) {
            anyhow::bail!("[head_calibration] names '{shared}', which is one of the arm's joints");
        }
        let joints: Vec<String> = arm.iter().chain(&parameters).cloned().collect();
        let offsets = JointOffsets::new(&self.robot, &joints)?;
        let ratio = (head.max_offset_deg / arm_bound_deg).min(1.0);
        let scale = arm.iter().map(|_| 1.0).chain(parameters.iter().map(|_| ratio)).collect();
        let filter_scale = arm.iter().map(|_| 1.0).chain(parameters.iter().map(|_| 0.0)).collect();
        Ok(HeadPrior { offsets, scale, filter_scale })
    }
}

/// The offsets a head-calibrating run estimates and their priors' widths
/// ([`bodyschema_calib::estimation::Calibrator::with_prior_scale`]).
#[derive(Debug, Clone)]
pub struct HeadPrior {
    pub offsets: JointOffsets,
    pub scale: Vec<f64>,
    pub filter_scale: Vec<f64>,
}

/// A joint's limits at the edge: degrees (metres for prismatic joints); `None` where the
/// joint has no limit (continuous joints).
pub fn joint_limits_deg(joint: &Joint) -> (Option<f64>, Option<f64>) {
    let scale = if joint.kind == JointKind::Prismatic { 1.0 } else { 180.0 / std::f64::consts::PI };
    let finite = |v: f64| v.is_finite().then_some(v * scale);
    (finite(joint.limits.lower), finite(joint.limits.upper))
}
