//! The robot model: a URDF with its meshes, folded into a kinematic tree of moving bodies
//! (fixed joints collapsed), chains between any two links with forward kinematics and
//! geometric Jacobians, joint offsets, cameras and the encoder mapping of a robot profile.
//!
//! Joint positions `q` are one `f64` per moving joint, in radians (metres for prismatic
//! joints), in the order of [`Robot::joints`]' moving joints ([`Robot::variable_names`]).

#![warn(missing_docs)]

mod camera;
mod chain;
mod encoders;
mod error;
mod hand_view;
mod link_poses;
pub mod mesh;
mod offsets;
mod package_path;
mod profile;
pub mod scoring_mesh;
mod urdf;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Translation3, Unit, UnitQuaternion, Vector3};

/// The largest joint value accepted from measured encoders (radians or metres), couplings
/// applied: far beyond any joint's range, small enough that kinematics and their Jacobians
/// stay finite.
pub const MAX_JOINT_VALUE: f64 = 1e4;

pub use camera::{Camera, Intrinsics};
pub use chain::{Chain, express_in};
pub use encoders::{CouplingSpec, EncoderMap, IGNORED_VALUE, PortSpec};
pub use error::ModelError;
pub use hand_view::{HandGeometry, HandView};
pub use link_poses::{LinkPoses, PartSet};
pub use mesh::TriMesh;
pub use offsets::JointOffsets;
pub use package_path::PackagePath;
pub use profile::draft as profile_draft;
pub use profile::{
    ArmProfile, ArmSimulation, ArmSpec, AttachSpec, CameraSpec, DEFAULT_SCORING_TRIANGLES, GazeBoxSpec, GazeProfile,
    GazeSpec, HeadCalibration, HeadCalibrationSpec, ProfileSpec, REFERENCE_OFFSETS_DEG, RobotProfile, SimulationSpec,
    camera_rotation_joints,
};
pub use urdf::LoadOptions;

/// The bundled iCub-like robot, relative to the workspace root.
pub const BUNDLED_URDF: &str = "meshes/icub-like/robot.urdf";

/// A robot description: links, joints, the collapsed kinematic tree and the link meshes.
#[derive(Debug, Clone)]
pub struct Robot {
    name: String,
    source: PathBuf,
    links: Vec<Link>,
    joints: Vec<Joint>,
    /// Joint index of each entry of `q`.
    variables: Vec<usize>,
    /// Moving bodies in an order where every parent precedes its children; body 0 is the root.
    bodies: Vec<Body>,
    meshes: Vec<LinkMesh>,
}

/// A URDF link: its name, the joint it hangs from, and the moving body it is attached to.
#[derive(Debug, Clone)]
pub struct Link {
    /// The link's name in the URDF.
    pub name: String,
    /// Index of the joint whose child this link is; `None` for the root link.
    pub parent_joint: Option<usize>,
    /// The moving body this link is rigidly attached to, and its pose in that body.
    body: usize,
    body_from_link: Isometry3<f64>,
}

/// The URDF joint types the model supports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Rotates about its axis between limits.
    Revolute,
    /// Rotates about its axis without limits.
    Continuous,
    /// Slides along its axis between limits (metres).
    Prismatic,
    /// Does not move; folded into the body above it.
    Fixed,
}

impl JointKind {
    /// The type's name as URDF spells it.
    pub fn as_str(self) -> &'static str {
        match self {
            JointKind::Revolute => "revolute",
            JointKind::Continuous => "continuous",
            JointKind::Prismatic => "prismatic",
            JointKind::Fixed => "fixed",
        }
    }
}

/// Position limits (radians or metres; infinite for continuous joints) and the speed limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    /// Lowest position (radians or metres).
    pub lower: f64,
    /// Highest position (radians or metres).
    pub upper: f64,
    /// Speed limit from the URDF (radians or metres per second).
    pub velocity: f64,
}

/// A URDF joint between a parent and a child link.
#[derive(Debug, Clone)]
pub struct Joint {
    /// The joint's name in the URDF.
    pub name: String,
    /// The joint's type.
    pub kind: JointKind,
    /// Index of the parent link.
    pub parent_link: usize,
    /// Index of the child link.
    pub child_link: usize,
    /// The joint frame in the parent link (URDF `<origin>`).
    pub parent_from_joint: Isometry3<f64>,
    /// The unit axis of rotation or translation, in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position and speed limits.
    pub limits: JointLimits,
    /// Index in `q`, for moving joints.
    pub variable: Option<usize>,
}

/// All visuals of one link merged into one mesh in the link frame.
#[derive(Debug, Clone)]
pub struct LinkMesh {
    /// Index of the link the mesh belongs to.
    pub link: usize,
    /// The link's visuals merged, in the link frame (metres).
    pub mesh: TriMesh,
    /// The RGBA colour of the link's first visual that names one, if any.
    pub color: Option<[f32; 4]>,
}

/// One moving joint of the collapsed tree and everything rigidly attached after it.
#[derive(Debug, Clone)]
pub(crate) struct Body {
    pub(crate) parent: Option<usize>,
    /// The joint frame in the parent body, with all fixed joints in between folded in.
    pub(crate) parent_from_joint: Isometry3<f64>,
    pub(crate) motion: Option<Motion>,
}

/// The motion of one joint variable about (or along) an axis of the joint frame.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Motion {
    pub(crate) variable: usize,
    pub(crate) prismatic: bool,
    pub(crate) axis: Unit<Vector3<f64>>,
}

impl Motion {
    #[inline]
    pub(crate) fn transform(&self, q: f64) -> Isometry3<f64> {
        if self.prismatic {
            Isometry3::from_parts(Translation3::from(self.axis.into_inner() * q), UnitQuaternion::identity())
        } else {
            Isometry3::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&self.axis, q))
        }
    }

    pub(crate) fn reversed(self) -> Motion {
        Motion { axis: -self.axis, ..self }
    }
}

impl Robot {
    /// Loads a URDF file and (unless disabled) its meshes.
    ///
    /// ```
    /// use bodyschema_model::{BUNDLED_URDF, LoadOptions, PackagePath, Robot};
    ///
    /// let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(BUNDLED_URDF);
    /// let options = LoadOptions { package_path: PackagePath::default(), meshes: true, attachments: Vec::new() };
    /// let robot = Robot::load(&urdf, &options)?;
    /// assert!(robot.variable_names().any(|joint| joint == "r_elbow"));
    /// assert!(!robot.meshes().is_empty());
    /// # Ok::<(), bodyschema_model::ModelError>(())
    /// ```
    pub fn load(urdf: &Path, options: &LoadOptions) -> Result<Robot, ModelError> {
        urdf::load(urdf, options)
    }

    /// Parses URDF text; `source` names it in errors and relative mesh paths start from its folder.
    pub fn from_urdf_str(xml: &str, source: &Path, options: &LoadOptions) -> Result<Robot, ModelError> {
        urdf::parse(xml, source, options)
    }

    /// The robot's name in the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The URDF file this robot was read from.
    pub fn source(&self) -> &Path {
        &self.source
    }

    /// All links, in URDF order.
    pub fn links(&self) -> &[Link] {
        &self.links
    }

    /// All joints, fixed ones included, in URDF order.
    pub fn joints(&self) -> &[Joint] {
        &self.joints
    }

    /// The meshes of the links with visual geometry (none when meshes were not loaded).
    pub fn meshes(&self) -> &[LinkMesh] {
        &self.meshes
    }

    /// Number of joint variables (moving joints), the length of `q`.
    pub fn dof(&self) -> usize {
        self.variables.len()
    }

    /// Number of moving bodies after collapsing fixed joints, the root included.
    pub fn body_count(&self) -> usize {
        self.bodies.len()
    }

    /// The joint driven by entry `variable` of `q`.
    pub fn variable_joint(&self, variable: usize) -> &Joint {
        &self.joints[self.variables[variable]]
    }

    /// The names of the moving joints, in the order of `q`.
    pub fn variable_names(&self) -> impl Iterator<Item = &str> {
        self.variables.iter().map(|&j| self.joints[j].name.as_str())
    }

    /// The index of the link named `name`.
    pub fn link_index(&self, name: &str) -> Result<usize, ModelError> {
        self.links.iter().position(|l| l.name == name).ok_or_else(|| ModelError::UnknownLink {
            name: name.to_owned(),
            count: self.links.len(),
            suggestion: error::closest(name, self.links.iter().map(|l| l.name.as_str())),
        })
    }

    /// The root link: the one link without a parent joint.
    pub fn root_link(&self) -> usize {
        self.links.iter().position(|l| l.parent_joint.is_none()).unwrap_or(0)
    }

    /// A link and every link below it, in URDF order.
    pub fn subtree_links(&self, link: usize) -> Vec<usize> {
        let mut inside = vec![false; self.links.len()];
        if let Some(flag) = inside.get_mut(link) {
            *flag = true;
        }
        // Parents precede children in a walk from the root, so repeat until nothing changes.
        let mut changed = true;
        while changed {
            changed = false;
            for joint in &self.joints {
                if inside[joint.parent_link] && !inside[joint.child_link] {
                    inside[joint.child_link] = true;
                    changed = true;
                }
            }
        }
        (0..self.links.len()).filter(|&l| inside[l]).collect()
    }

    /// The meshes of `links` (links without geometry are skipped), with their links.
    pub fn meshes_of(&self, links: &[usize]) -> Vec<&LinkMesh> {
        links.iter().filter_map(|&l| self.meshes.iter().find(|m| m.link == l)).collect()
    }

    /// The index in `q` of a moving joint.
    pub fn variable_index(&self, joint: &str) -> Result<usize, ModelError> {
        match self.joints.iter().find(|j| j.name == joint) {
            Some(Joint { variable: Some(v), .. }) => Ok(*v),
            Some(_) => Err(ModelError::FixedJoint { name: joint.to_owned() }),
            None => Err(ModelError::UnknownJoint {
                name: joint.to_owned(),
                suggestion: error::closest(joint, self.variable_names()),
            }),
        }
    }

    /// Joint positions at zero, clamped into each joint's limits.
    pub fn home_positions(&self) -> Vec<f64> {
        self.variables
            .iter()
            .map(|&j| {
                let l = self.joints[j].limits;
                0.0f64.clamp(l.lower, l.upper)
            })
            .collect()
    }

    /// Joint positions drawn uniformly inside each joint's limits (within ±π for joints
    /// without limits), for tests, benchmarks and simulators; seeded through `rng`.
    pub fn random_positions<R: rand::Rng>(&self, rng: &mut R) -> Vec<f64> {
        self.variables
            .iter()
            .map(|&j| {
                let l = self.joints[j].limits;
                let (lo, hi) = (l.lower.max(-std::f64::consts::PI), l.upper.min(std::f64::consts::PI));
                if lo < hi { rng.random_range(lo..hi) } else { lo }
            })
            .collect()
    }

    /// Refuses joint positions beyond ±[`MAX_JOINT_VALUE`] or not finite, naming the joint.
    pub fn check_joint_range(&self, q: &[f64]) -> Result<(), ModelError> {
        let Some(v) = q.iter().position(|v| !(v.is_finite() && v.abs() <= MAX_JOINT_VALUE)) else { return Ok(()) };
        let joint = self.joints().iter().find(|j| j.variable == Some(v)).map_or("?", |j| j.name.as_str());
        Err(ModelError::JointOutOfRange { joint: joint.to_owned(), value: q[v] })
    }

    /// Fails unless `q` has one finite entry per joint variable; names the bad joint.
    pub fn check_positions(&self, q: &[f64]) -> Result<(), ModelError> {
        if q.len() != self.dof() {
            return Err(ModelError::Length { what: "joint positions".into(), expected: self.dof(), got: q.len() });
        }
        for (value, name) in q.iter().zip(self.variable_names()) {
            error::ensure_finite(|| format!("position of joint '{name}'"), *value)?;
        }
        Ok(())
    }

    /// Writes the pose of every body in the root frame (`root_from_body`) into `out`, which
    /// must hold [`Robot::body_count`] entries. Allocation-free.
    pub fn body_poses(&self, q: &[f64], out: &mut [Isometry3<f64>]) -> Result<(), ModelError> {
        if q.len() != self.dof() {
            return Err(ModelError::Length { what: "joint positions".into(), expected: self.dof(), got: q.len() });
        }
        if out.len() != self.bodies.len() {
            return Err(ModelError::Length { what: "body poses".into(), expected: self.bodies.len(), got: out.len() });
        }
        for (i, body) in self.bodies.iter().enumerate() {
            let parent = body.parent.map_or_else(Isometry3::identity, |p| out[p]);
            let motion = body.motion.map_or_else(Isometry3::identity, |m| m.transform(q[m.variable]));
            out[i] = parent * body.parent_from_joint * motion;
        }
        Ok(())
    }

    /// The pose of a link in the root frame, from poses computed by [`Robot::body_poses`].
    pub fn link_pose(&self, link: usize, body_poses: &[Isometry3<f64>]) -> Isometry3<f64> {
        let l = &self.links[link];
        body_poses[l.body] * l.body_from_link
    }

    pub(crate) fn link_attachment(&self, link: usize) -> (usize, Isometry3<f64>) {
        (self.links[link].body, self.links[link].body_from_link)
    }

    pub(crate) fn bodies(&self) -> &[Body] {
        &self.bodies
    }
}

/// M(q) = (1/N)·Σ((q_i − a_i)/(a_i − q_max,i))² over the joints with variable indices
/// `variables` (a_i the centre of [lower_i, upper_i]): 0 with every joint at its range's
/// centre, 1 with every joint at a limit (Jamone et al. 2014). Returns M and ∂M/∂q_i;
/// joints without finite limits count 0.
pub fn joint_range_cost(variables: &[usize], lower: &[f64], upper: &[f64], q: &[f64]) -> (f64, Vec<f64>) {
    let n = variables.len().max(1) as f64;
    let mut cost = 0.0;
    let mut gradient = Vec::with_capacity(variables.len());
    for (k, &v) in variables.iter().enumerate() {
        let (lo, hi) = (lower[k], upper[k]);
        if !(lo.is_finite() && hi.is_finite() && hi > lo) {
            gradient.push(0.0);
            continue;
        }
        let centre = 0.5 * (lo + hi);
        let half = centre - hi;
        cost += ((q[v] - centre) / half).powi(2) / n;
        gradient.push(2.0 * (q[v] - centre) / (half * half) / n);
    }
    (cost, gradient)
}
