//! The kinematics the controller needs, and J_s: the features' interaction matrices
//! combined with the hand's geometric Jacobian in the eye frame.

use nalgebra::{Isometry3, Matrix6xX, Vector3, Vector6};

use bodyschema_model::{Camera, Chain, Robot};

use super::ServoError;
use super::features::{l_theta_u, pose_error};
use crate::control::limits::JointSubset;

/// The kinematics the controller needs: the chain from the eye to the hand and the joints
/// it may move, with their limits.
#[derive(Debug, Clone)]
pub struct ServoModel {
    chain: Chain,
    pub(super) joints: JointSubset,
    pub(super) max_velocity: Vec<f64>,
}

impl ServoModel {
    /// The eye `camera` to link `hand`, moving the named joints (the arm by default; add the
    /// torso's to let it move too). Joints off the chain are an error naming them.
    pub fn new<S: AsRef<str>>(
        robot: &Robot,
        camera: &Camera,
        hand: &str,
        joints: &[S],
    ) -> Result<ServoModel, ServoError> {
        let chain = Chain::from_camera(robot, camera, hand)?;
        let joints = JointSubset::new(robot, &chain, joints, &format!("'{hand}' as seen from '{}'", camera.name))?;
        if joints.is_empty() {
            return Err(ServoError::Config("no joints to move".into()));
        }
        let max_velocity = joints
            .variables()
            .iter()
            .map(|&v| robot.variable_joint(v).limits.velocity)
            .map(|velocity| if velocity > 0.0 { velocity } else { 1.0 })
            .collect();
        Ok(ServoModel { chain, joints, max_velocity })
    }

    /// The controlled joints' names, in command order.
    pub fn joint_names(&self) -> &[String] {
        self.joints.names()
    }

    /// The robot variable index of each controlled joint, in command order.
    pub fn joint_variables(&self) -> &[usize] {
        self.joints.variables()
    }

    /// The position limits (lower, upper) of controlled joint `joint` (radians or metres).
    pub fn limits(&self, joint: usize) -> (f64, f64) {
        (self.joints.lower()[joint], self.joints.upper()[joint])
    }

    /// The URDF speed limit of controlled joint `joint` (rad/s or m/s; 1 where the URDF gives none).
    pub fn max_velocity(&self, joint: usize) -> f64 {
        self.max_velocity[joint]
    }

    /// The hand pose in the eye frame at (real) joint positions `q`.
    pub fn camera_from_hand(&self, q: &[f64]) -> Result<Isometry3<f64>, ServoError> {
        Ok(self.chain.forward(q)?)
    }

    /// e and J_s (6 × controlled joints) at real joint positions `q`.
    pub fn error_and_jacobian(
        &self,
        q: &[f64],
        camera_from_desired: &Isometry3<f64>,
    ) -> Result<(Vector6<f64>, Matrix6xX<f64>), ServoError> {
        let camera_from_hand = self.chain.forward(q)?;
        let e = pose_error(camera_from_desired, &camera_from_hand);
        let theta_u = Vector3::new(e[3], e[4], e[5]);
        let desired_from_camera = camera_from_desired.rotation.inverse().to_rotation_matrix();
        let rotate = desired_from_camera.matrix();
        let rotate_angular = l_theta_u(&theta_u) * rotate;
        let hand_jacobian = self.joints.gather(&self.chain.jacobian(q)?, 6);
        let mut js = Matrix6xX::zeros(self.joints.len());
        for (k, mut column) in js.column_iter_mut().enumerate() {
            column.fixed_rows_mut::<3>(0).copy_from(&(rotate * hand_jacobian.fixed_view::<3, 1>(0, k)));
            column.fixed_rows_mut::<3>(3).copy_from(&(rotate_angular * hand_jacobian.fixed_view::<3, 1>(3, k)));
        }
        Ok((e, js))
    }
}

/// M(q) of the controlled joints and its gradient ([`bodyschema_model::joint_range_cost`]).
pub fn joint_limit_cost(model: &ServoModel, q: &[f64]) -> (f64, Vec<f64>) {
    model.joints.range_cost(q)
}
