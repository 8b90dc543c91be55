//! Links and joints a profile adds to a URDF that lacks them (`[[attach]]`): for example
//! the eyes of a description without eye joints, placed where the robot's kinematics
//! documentation puts them.

use serde::Deserialize;

use crate::ModelError;

/// One link joined to the robot by one joint, as the profile file writes it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AttachSpec {
    /// The new link's name.
    pub link: String,
    /// The link it hangs from: a URDF link or one attached before it.
    pub parent: String,
    /// The name of the joint between them.
    pub joint: String,
    /// "revolute", "continuous", "prismatic" or "fixed".
    #[serde(rename = "type")]
    pub kind: String,
    /// The joint axis in the joint frame (unit length after normalising; z when omitted).
    pub axis: Option<[f64; 3]>,
    /// The joint frame's position in the parent link (metres).
    pub xyz: Option<[f64; 3]>,
    /// The joint frame's roll, pitch and yaw in the parent link (degrees, fixed axes x, y, z).
    pub rpy_deg: Option<[f64; 3]>,
    /// The joint's position limits (degrees; metres for a prismatic joint).
    pub limits: Option<[f64; 2]>,
    /// The joint's speed limit (degrees per second; metres per second for a prismatic joint).
    pub velocity: Option<f64>,
}

impl AttachSpec {
    /// The link and joint in URDF form; `index` names the entry (`attach[index]`) in errors.
    pub(crate) fn to_urdf(&self, index: usize) -> Result<(urdf_rs::Link, urdf_rs::Joint), ModelError> {
        let invalid =
            |field: &str, message: String| ModelError::Invalid { key: format!("attach[{index}].{field}"), message };
        let kind = match self.kind.as_str() {
            "revolute" => urdf_rs::JointType::Revolute,
            "continuous" => urdf_rs::JointType::Continuous,
            "prismatic" => urdf_rs::JointType::Prismatic,
            "fixed" => urdf_rs::JointType::Fixed,
            other => return Err(invalid("type", format!("'{other}' is not revolute, continuous, prismatic or fixed"))),
        };
        let linear = kind == urdf_rs::JointType::Prismatic;
        let unit = |v: f64| if linear { v } else { v.to_radians() };
        let finite = |field: &str, values: &[f64]| match values.iter().find(|v| !v.is_finite()) {
            Some(v) => Err(invalid(field, format!("{v} is not a finite number"))),
            None => Ok(()),
        };
        let xyz = self.xyz.unwrap_or([0.0; 3]);
        let rpy = self.rpy_deg.unwrap_or([0.0; 3]);
        let axis = self.axis.unwrap_or([0.0, 0.0, 1.0]);
        finite("xyz", &xyz)?;
        finite("rpy_deg", &rpy)?;
        finite("axis", &axis)?;
        let [lower, upper] = self.limits.unwrap_or([0.0, 0.0]);
        finite("limits", &[lower, upper])?;
        let moving = matches!(kind, urdf_rs::JointType::Revolute | urdf_rs::JointType::Prismatic);
        if moving && !(lower < upper) {
            return Err(invalid("limits", format!("a {} joint needs limits [low, high] with low < high", self.kind)));
        }
        let velocity = self.velocity.unwrap_or(if linear { 0.5 } else { 100.0 });
        finite("velocity", &[velocity])?;
        let link = urdf_rs::Link {
            name: self.link.clone(),
            inertial: Default::default(),
            visual: Vec::new(),
            collision: Vec::new(),
        };
        let joint = urdf_rs::Joint {
            name: self.joint.clone(),
            joint_type: kind,
            origin: urdf_rs::Pose { xyz: urdf_rs::Vec3(xyz), rpy: urdf_rs::Vec3(rpy.map(f64::to_radians)) },
            parent: urdf_rs::LinkName { link: self.parent.clone() },
            child: urdf_rs::LinkName { link: self.link.clone() },
            axis: urdf_rs::Axis { xyz: urdf_rs::Vec3(axis) },
            limit: urdf_rs::JointLimit {
                lower: unit(lower),
                upper: unit(upper),
                velocity: unit(velocity),
                ..Default::default()
            },
            calibration: None,
            dynamics: None,
            mimic: None,
            safety_controller: None,
        };
        Ok((link, joint))
    }
}
