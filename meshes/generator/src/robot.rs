//! The kinematic tree as URDF sees it: links, and joints with fixed origins and axes.

use std::collections::BTreeMap;

use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Unit, Vector3};

/// Every revolute joint gets this velocity limit (rad/s); nothing in bodyschema uses it, but
/// URDF requires one.
pub(crate) const VELOCITY_LIMIT: f64 = 1.75;

#[derive(Debug, Clone, PartialEq)]
pub(crate) enum Motion {
    Fixed,
    /// Rotation about `axis` (unit, in the child frame, which at q = 0 equals the joint frame);
    /// limits in radians.
    Revolute {
        axis: Vector3<f64>,
        lower: f64,
        upper: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Joint {
    pub(crate) name: String,
    pub(crate) parent: String,
    pub(crate) child: String,
    /// Pose of the joint frame in the parent link.
    pub(crate) origin: IsometryMatrix3<f64>,
    pub(crate) motion: Motion,
}

/// Links in the order they were added (the root first), joints likewise; every joint's parent
/// is added before its child, so walking `joints` in order visits parents first.
#[derive(Debug, Clone, Default)]
pub(crate) struct Robot {
    pub(crate) links: Vec<String>,
    pub(crate) joints: Vec<Joint>,
}

impl Robot {
    pub(crate) fn new(root: &str) -> Robot {
        Robot { links: vec![root.to_owned()], joints: Vec::new() }
    }

    pub(crate) fn revolute(
        &mut self,
        name: &str,
        parent: &str,
        child: &str,
        origin: IsometryMatrix3<f64>,
        axis: Vector3<f64>,
        (lower, upper): (f64, f64),
    ) {
        self.add(name, parent, child, origin, Motion::Revolute { axis, lower, upper });
    }

    pub(crate) fn fixed(&mut self, name: &str, parent: &str, child: &str, origin: IsometryMatrix3<f64>) {
        self.add(name, parent, child, origin, Motion::Fixed);
    }

    fn add(&mut self, name: &str, parent: &str, child: &str, origin: IsometryMatrix3<f64>, motion: Motion) {
        debug_assert!(self.links.iter().any(|l| l == parent), "parent {parent} added first");
        debug_assert!(!self.links.iter().any(|l| l == child), "link {child} added twice");
        self.links.push(child.to_owned());
        self.joints.push(Joint {
            name: name.to_owned(),
            parent: parent.to_owned(),
            child: child.to_owned(),
            origin,
            motion,
        });
    }

    /// The pose of every link in the root frame, revolute joints at `q(joint name)` radians.
    pub(crate) fn root_from_links(&self, q: impl Fn(&str) -> f64) -> BTreeMap<String, IsometryMatrix3<f64>> {
        let mut poses = BTreeMap::new();
        poses.insert(self.links[0].clone(), IsometryMatrix3::identity());
        for joint in &self.joints {
            let parent = poses.get(&joint.parent).copied().unwrap_or_else(IsometryMatrix3::identity);
            let motion = match &joint.motion {
                Motion::Fixed => IsometryMatrix3::identity(),
                Motion::Revolute { axis, .. } => IsometryMatrix3::from_parts(
                    Translation3::identity(),
                    Rotation3::from_axis_angle(&Unit::new_normalize(*axis), q(&joint.name)),
                ),
            };
            poses.insert(joint.child.clone(), parent * joint.origin * motion);
        }
        poses
    }

    /// `root` and every link below it, in tree order.
    pub(crate) fn subtree(&self, root: &str) -> Vec<String> {
        let mut inside = vec![root.to_owned()];
        for joint in &self.joints {
            if inside.contains(&joint.parent) {
                inside.push(joint.child.clone());
            }
        }
        inside
    }
}
