//! A kinematic chain between any two frames of the robot: forward kinematics and the
//! geometric Jacobian, evaluated without locks or allocation so that hundreds of particles
//! per frame can share one chain across threads.

use nalgebra::{Isometry3, Matrix6xX, Rotation3, Vector3};

use crate::{Camera, ModelError, Motion, Robot};

/// The path from a base frame to an end frame through the collapsed tree. Walking up the
/// tree (e.g. from a camera to the torso) runs joints backwards; walking down runs them
/// forwards. Either way the chain is `before₁·M₁(q)·before₂·M₂(q)·…·Mₙ(q)·tail`.
#[derive(Debug, Clone)]
pub struct Chain {
    base: String,
    end: String,
    steps: Vec<Step>,
    tail: Isometry3<f64>,
    dof: usize,
}

#[derive(Debug, Clone)]
struct Step {
    before: Isometry3<f64>,
    motion: Motion,
}

impl Chain {
    /// The chain from link `base` to link `end`: its pose is `base_from_end`.
    pub fn new(robot: &Robot, base: &str, end: &str) -> Result<Chain, ModelError> {
        let base_link = robot.link_index(base)?;
        let end_link = robot.link_index(end)?;
        Ok(Self::build(robot, base_link, Isometry3::identity(), end_link, Isometry3::identity(), base, end))
    }

    /// The chain from a camera's optical frame (OpenCV axes) to link `end`.
    pub fn from_camera(robot: &Robot, camera: &Camera, end: &str) -> Result<Chain, ModelError> {
        let end_link = robot.link_index(end)?;
        let base = format!("camera '{}'", camera.name);
        Ok(Self::build(robot, camera.link, camera.link_from_camera, end_link, Isometry3::identity(), &base, end))
    }

    fn build(
        robot: &Robot,
        base_link: usize,
        base_link_from_base: Isometry3<f64>,
        end_link: usize,
        end_link_from_end: Isometry3<f64>,
        base: &str,
        end: &str,
    ) -> Chain {
        let bodies = robot.bodies();
        let ancestors = |mut b: usize| {
            let mut path = vec![b];
            while let Some(p) = bodies[b].parent {
                path.push(p);
                b = p;
            }
            path
        };
        let (base_body, body_from_base_link) = robot.link_attachment(base_link);
        let (end_body, body_from_end_link) = robot.link_attachment(end_link);
        let up = ancestors(base_body);
        let down = ancestors(end_body);
        // Trim the shared part above the lowest common ancestor.
        let mut shared = 0;
        while shared < up.len().min(down.len()) && up[up.len() - 1 - shared] == down[down.len() - 1 - shared] {
            shared += 1;
        }
        let up = &up[..up.len() - shared];
        let down = &down[..down.len() - shared];

        let mut steps = Vec::new();
        let mut pending = (body_from_base_link * base_link_from_base).inverse();
        for &b in up {
            // Leaving body b towards its parent undoes its motion, then its fixed placement.
            if let Some(motion) = bodies[b].motion {
                steps.push(Step { before: pending, motion: motion.reversed() });
            }
            pending = bodies[b].parent_from_joint.inverse();
        }
        for &b in down.iter().rev() {
            pending *= bodies[b].parent_from_joint;
            if let Some(motion) = bodies[b].motion {
                steps.push(Step { before: pending, motion });
                pending = Isometry3::identity();
            }
        }
        let tail = pending * body_from_end_link * end_link_from_end;
        let dof = robot.dof();
        Chain { base: base.to_owned(), end: end.to_owned(), steps, tail, dof }
    }

    /// The name of the base frame: its link, or `camera 'NAME'` for a camera's optical frame.
    pub fn base(&self) -> &str {
        &self.base
    }

    /// The name of the end link.
    pub fn end(&self) -> &str {
        &self.end
    }

    /// Number of joints on the chain (columns of its Jacobian).
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// Whether no joint lies on the chain, so its pose does not depend on `q`.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The index in `q` of each joint on the chain, in Jacobian column order.
    pub fn variables(&self) -> impl ExactSizeIterator<Item = usize> + '_ {
        self.steps.iter().map(|s| s.motion.variable)
    }

    fn check(&self, q: &[f64]) -> Result<(), ModelError> {
        if q.len() == self.dof {
            Ok(())
        } else {
            Err(ModelError::Length { what: "joint positions".into(), expected: self.dof, got: q.len() })
        }
    }

    /// `base_from_end` at joint positions `q` (one entry per robot joint variable).
    ///
    /// ```
    /// use bodyschema_model::{BUNDLED_URDF, Chain, LoadOptions, PackagePath, Robot};
    ///
    /// let urdf = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(BUNDLED_URDF);
    /// let options = LoadOptions { package_path: PackagePath::default(), meshes: false, attachments: Vec::new() };
    /// let robot = Robot::load(&urdf, &options)?;
    /// let chain = Chain::new(&robot, "root_link", "r_hand")?;
    /// let mut q = robot.home_positions();
    /// let home = chain.forward(&q)?;
    /// q[robot.variable_index("r_elbow")?] += 0.3; // radians
    /// let bent = chain.forward(&q)?;
    /// assert!((bent.translation.vector - home.translation.vector).norm() > 0.01);
    /// # Ok::<(), bodyschema_model::ModelError>(())
    /// ```
    pub fn forward(&self, q: &[f64]) -> Result<Isometry3<f64>, ModelError> {
        self.check(q)?;
        let mut pose = Isometry3::identity();
        for step in &self.steps {
            pose = pose * step.before * step.motion.transform(q[step.motion.variable]);
        }
        Ok(pose * self.tail)
    }

    /// The geometric Jacobian: column k maps the velocity of joint k on the chain to
    /// `[v; ω]`, the linear velocity of the end frame's origin and the angular velocity,
    /// both expressed in the base frame. Writes into `out` (6 × [`Chain::len`]) without allocating.
    pub fn jacobian_into(&self, q: &[f64], out: &mut Matrix6xX<f64>) -> Result<(), ModelError> {
        self.check(q)?;
        if out.ncols() != self.steps.len() {
            return Err(ModelError::Length {
                what: "Jacobian columns".into(),
                expected: self.steps.len(),
                got: out.ncols(),
            });
        }
        let end = self.forward(q)?.translation.vector;
        let mut pose = Isometry3::identity();
        for (k, step) in self.steps.iter().enumerate() {
            pose *= step.before;
            let axis = pose.rotation * step.motion.axis.into_inner();
            let (linear, angular) = if step.motion.prismatic {
                (axis, Vector3::zeros())
            } else {
                (axis.cross(&(end - pose.translation.vector)), axis)
            };
            out.fixed_view_mut::<3, 1>(0, k).copy_from(&linear);
            out.fixed_view_mut::<3, 1>(3, k).copy_from(&angular);
            pose *= step.motion.transform(q[step.motion.variable]);
        }
        Ok(())
    }

    /// [`Chain::jacobian_into`], allocating the matrix.
    pub fn jacobian(&self, q: &[f64]) -> Result<Matrix6xX<f64>, ModelError> {
        let mut out = Matrix6xX::zeros(self.steps.len());
        self.jacobian_into(q, &mut out)?;
        Ok(out)
    }
}

/// Re-expresses a geometric Jacobian in another frame: both the linear and the angular
/// rows are rotated by `frame_from_base` (the velocity is still that of the same point).
pub fn express_in(jacobian: &mut Matrix6xX<f64>, frame_from_base: &Rotation3<f64>) {
    for mut column in jacobian.column_iter_mut() {
        let linear = frame_from_base * column.fixed_rows::<3>(0).into_owned();
        let angular = frame_from_base * column.fixed_rows::<3>(3).into_owned();
        column.fixed_rows_mut::<3>(0).copy_from(&linear);
        column.fixed_rows_mut::<3>(3).copy_from(&angular);
    }
}
