//! Eye-to-hand position-based visual servoing on the calibrated kinematics (Vicente,
//! Jamone, Bernardino, "Towards markerless visual servoing of grasping tasks for humanoid
//! robots", ICRA 2017; Chaumette & Hutchinson's PBVS). The hand pose T_h = K(q + β̂) and the
//! desired pose T_d are both in the left-eye frame; the error is e = [t, θu] of
//! ᵈT_h = T_d⁻¹·T_h and the law is q̇ = −J_s⁺·Λ·e.
//!
//! The interaction matrix is derived in one frame, the desired one: ᵈt_h = ᵈR_l·(ˡt_h − ˡt_d)
//! moves with ᵈR_l·ˡv, and ᵈR_h = ᵈR_l·ˡR_h turns with ᵈω = ᵈR_l·ˡω acting from the left, for
//! which d(θu)/dt = L_θu·ᵈω with L_θu = I − (θ/2)\[u\]ₓ + (1 − sinc θ / sinc²(θ/2))\[u\]ₓ². So
//! J_s = diag(ᵈR_l, L_θu·ᵈR_l)·ˡJ_h, ˡJ_h the geometric Jacobian of the hand in the eye
//! frame; a test holds it against central differences of e(q).
//!
//! Everything here is a pure function of the model, the joint positions and the goal, so a
//! server can run one step per request.

use nalgebra::{DMatrix, DVector, Isometry3, Matrix3, Matrix6xX, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

use bodyschema_model::{Camera, Chain, ModelError, Robot};

use super::limits::{JointSubset, hold_at_limits};
use crate::settings::{first_negative, first_not_positive};

/// An error of the servo controller: settings that cannot work, or a model error.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    /// The settings cannot work (or no joints were given to move); the message names the setting.
    #[error("servo settings: {0}")]
    Config(String),
    /// The robot model failed (an unknown joint or link, wrong joint positions).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The joints or the goal give an error or a Jacobian that is not finite, or J_s's SVD did
    /// not converge within its iteration cap.
    #[error("servo numbers: {0}")]
    Numeric(String),
}

/// The gain Λ: one value for all six error components, or one per component
/// (translation x, y, z, then θu x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Gain {
    /// One gain for all six components (1/s).
    Scalar(f64),
    /// One gain per component, translation x, y, z then θu x, y, z (1/s).
    PerComponent([f64; 6]),
}

impl Gain {
    fn diagonal(&self) -> [f64; 6] {
        match *self {
            Gain::Scalar(g) => [g; 6],
            Gain::PerComponent(g) => g,
        }
    }
}

/// Settings of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ServoConfig {
    /// Λ (1/s).
    pub gain: Gain,
    /// The control period (s): a command must not carry a joint past a limit within it.
    pub period_s: f64,
    /// Joint speeds are scaled down together so that none exceeds this fraction of its URDF
    /// velocity limit.
    pub velocity_fraction: f64,
    /// Joints stay this far inside their position limits (radians).
    pub limit_margin_rad: f64,
    /// Damped least squares near singularities: damping grows from 0 to `damping` as the
    /// smallest singular value of J_s falls below `singular_threshold`.
    pub damping: f64,
    /// The smallest singular value of J_s below which damping starts.
    pub singular_threshold: f64,
    /// Null-space motion away from the joint limits, −k·∇M(q) projected on the task's null
    /// space (0: none).
    pub null_space_gain: f64,
    /// The goal is reached when ‖t‖ and θ fall below these (metres, radians).
    pub stop_translation_m: f64,
    /// The rotation θ below which the goal counts as reached (radians).
    pub stop_rotation_rad: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        ServoConfig {
            gain: Gain::Scalar(1.0),
            period_s: 0.05,
            velocity_fraction: 0.3,
            limit_margin_rad: 0.5f64.to_radians(),
            damping: 0.05,
            singular_threshold: 0.04,
            null_space_gain: 0.0,
            stop_translation_m: 0.001,
            stop_rotation_rad: 1f64.to_radians(),
        }
    }
}

impl ServoConfig {
    /// Fails with the name of the first setting that cannot work.
    pub fn check(&self) -> Result<(), ServoError> {
        let gains = self.gain.diagonal();
        let gain = gains.iter().copied().find(|g| !(g.is_finite() && *g > 0.0)).unwrap_or(gains[0]);
        let positive = [
            ("gain", gain),
            ("period_s", self.period_s),
            ("velocity_fraction", self.velocity_fraction),
            ("stop_translation_m", self.stop_translation_m),
            ("stop_rotation_rad", self.stop_rotation_rad),
        ];
        let non_negative = [
            ("limit_margin_rad", self.limit_margin_rad),
            ("damping", self.damping),
            ("singular_threshold", self.singular_threshold),
            ("null_space_gain", self.null_space_gain),
        ];
        match first_not_positive(&positive).or_else(|| first_negative(&non_negative)) {
            Some(problem) => Err(ServoError::Config(problem)),
            None => Ok(()),
        }
    }
}

/// The kinematics the controller needs: the chain from the eye to the hand and the joints
/// it may move, with their limits.
#[derive(Debug, Clone)]
pub struct ServoModel {
    chain: Chain,
    joints: JointSubset,
    max_velocity: Vec<f64>,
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

/// e = [t, θu] of ᵈT_h = T_d⁻¹·T_h, θ in [0, π] (robust near π through the quaternion).
pub fn pose_error(camera_from_desired: &Isometry3<f64>, camera_from_hand: &Isometry3<f64>) -> Vector6<f64> {
    let desired_from_hand = camera_from_desired.inverse() * camera_from_hand;
    let t = desired_from_hand.translation.vector;
    let theta_u = UnitQuaternion::from_rotation_matrix(&desired_from_hand.rotation.to_rotation_matrix()).scaled_axis();
    Vector6::new(t.x, t.y, t.z, theta_u.x, theta_u.y, theta_u.z)
}

/// sin(x)/x, with its series near 0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 { 1.0 - x * x / 6.0 } else { x.sin() / x }
}

/// L_θu = I − (θ/2)\[u\]ₓ + (1 − sinc θ / sinc²(θ/2))\[u\]ₓ²: d(θu)/dt for an angular velocity
/// expressed in the desired frame (acting on ᵈR_h from the left). Written with θu itself, so
/// θ = 0 needs no axis: (θ/2)\[u\]ₓ = \[θu/2\]ₓ and the last term is c(θ)/θ²·\[θu\]ₓ², whose
/// factor tends to 1/12.
pub fn l_theta_u(theta_u: &Vector3<f64>) -> Matrix3<f64> {
    let theta = theta_u.norm();
    let skew = theta_u.cross_matrix();
    let factor = if theta < 1e-4 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        (1.0 - sinc(theta) / sinc(theta / 2.0).powi(2)) / (theta * theta)
    };
    Matrix3::identity() - skew * 0.5 + skew * skew * factor
}

/// M(q) of the controlled joints and its gradient ([`bodyschema_model::joint_range_cost`]).
pub fn joint_limit_cost(model: &ServoModel, q: &[f64]) -> (f64, Vec<f64>) {
    model.joints.range_cost(q)
}

/// One control step's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoCommand {
    /// Joint velocities (rad/s), one per controlled joint in [`ServoModel::joint_names`] order.
    pub velocities: Vec<f64>,
    /// e = [t (m), θu (rad)] before the step.
    pub error: [f64; 6],
    /// The goal is reached: the velocities are zero.
    pub converged: bool,
    /// Joints held still this step because moving would have carried them past a limit.
    pub held_at_limit: Vec<bool>,
    /// The smallest singular value of J_s (a singularity shows as a value near 0).
    pub smallest_singular_value: f64,
}

/// Sweeps J_s's SVD may take: far more than a 6 × n matrix needs, so that only a matrix it
/// cannot decompose (never a finite one in practice) runs into it.
const SVD_MAX_ITERATIONS: usize = 1000;

/// J⁺ by damped least squares: σ/(σ² + μ²) with μ² = damping²·(1 − (σ_min/threshold)²) when
/// σ_min falls below the threshold (Nakamura), plain pseudo-inverse otherwise. `None` when
/// the SVD does not converge within [`SVD_MAX_ITERATIONS`].
fn damped_pinv(j: &DMatrix<f64>, damping: f64, threshold: f64) -> Option<(DMatrix<f64>, f64)> {
    let svd = j.clone().try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS)?;
    let sigma_min = svd.singular_values.iter().copied().fold(f64::INFINITY, f64::min);
    let mu2 = if threshold > 0.0 && sigma_min < threshold {
        damping * damping * (1.0 - (sigma_min / threshold).powi(2))
    } else {
        0.0
    };
    let (Some(u), Some(v_t)) = (svd.u.clone(), svd.v_t.clone()) else {
        return Some((DMatrix::zeros(j.ncols(), j.nrows()), sigma_min));
    };
    let mut inverse = DMatrix::zeros(j.ncols(), j.nrows());
    for (k, &s) in svd.singular_values.iter().enumerate() {
        let factor = if mu2 > 0.0 {
            s / (s * s + mu2)
        } else if s > 1e-12 {
            1.0 / s
        } else {
            0.0
        };
        inverse += v_t.row(k).transpose() * u.column(k).transpose() * factor;
    }
    Some((inverse, sigma_min))
}

/// One step of the law at real joint positions `q` (measured + β̂, all robot variables):
/// q̇ = −J_s⁺·Λ·e (+ null-space joint-limit avoidance), scaled to the velocity limits, with
/// joints that would pass a position limit within the period held still and the rest
/// recomputed without them.
pub fn servo_step(
    model: &ServoModel,
    q: &[f64],
    camera_from_desired: &Isometry3<f64>,
    config: &ServoConfig,
) -> Result<ServoCommand, ServoError> {
    config.check()?;
    if let Some(v) = model.joints.variables().iter().find(|&&v| !q.get(v).is_some_and(|x| x.is_finite())) {
        return Err(ServoError::Numeric(format!("joint position {v} is missing or not finite")));
    }
    let (e, js) = model.error_and_jacobian(q, camera_from_desired)?;
    if !e.iter().chain(js.iter()).all(|v| v.is_finite()) {
        return Err(ServoError::Numeric("the pose error or its Jacobian is not finite".into()));
    }
    let n = model.joints.len();
    let theta = Vector3::new(e[3], e[4], e[5]).norm();
    let translation = Vector3::new(e[0], e[1], e[2]).norm();
    let mut command = ServoCommand {
        velocities: vec![0.0; n],
        error: [e[0], e[1], e[2], e[3], e[4], e[5]],
        converged: false,
        held_at_limit: vec![false; n],
        smallest_singular_value: 0.0,
    };
    if translation < config.stop_translation_m && theta < config.stop_rotation_rad {
        command.converged = true;
        return Ok(command);
    }
    let gains = config.gain.diagonal();
    let scaled_error = DVector::from_iterator(6, e.iter().zip(gains).map(|(v, g)| v * g));
    let (_, gradient) = joint_limit_cost(model, q);
    let (lower, upper) = (model.joints.lower(), model.joints.upper());
    let solve = |held: &[bool]| {
        let mut j = DMatrix::from_iterator(6, n, js.iter().copied());
        for (k, h) in held.iter().enumerate() {
            if *h {
                j.column_mut(k).fill(0.0);
            }
        }
        let (pinv, sigma_min) = damped_pinv(&j, config.damping, config.singular_threshold)?;
        let mut qdot = -(&pinv * &scaled_error);
        if config.null_space_gain > 0.0 {
            let away = DVector::from_iterator(
                n,
                gradient.iter().zip(held).map(|(g, h)| if *h { 0.0 } else { -config.null_space_gain * g }),
            );
            let projector = DMatrix::identity(n, n) - &pinv * &j;
            qdot += projector * away;
        }
        for (k, h) in held.iter().enumerate() {
            if *h {
                qdot[k] = 0.0;
            }
        }
        // Scale all joints together to the velocity limits: the direction is kept.
        let ratio =
            (0..n).map(|k| qdot[k].abs() / (config.velocity_fraction * model.max_velocity[k])).fold(0.0, f64::max);
        if ratio > 1.0 {
            qdot /= ratio;
        }
        Some((qdot, sigma_min))
    };
    // A joint is held when the command would carry it past its limit (less the margin) within the period.
    let pushes_out = |(qdot, _): &(DVector<f64>, f64), k: usize| {
        let next = q[model.joints.variables()[k]] + qdot[k] * config.period_s;
        let (lo, hi) = (lower[k] + config.limit_margin_rad, upper[k] - config.limit_margin_rad);
        (next > hi && qdot[k] > 0.0) || (next < lo && qdot[k] < 0.0)
    };
    let ((qdot, sigma_min), held) = hold_at_limits(n, solve, pushes_out)
        .ok_or_else(|| ServoError::Numeric(format!("J_s's SVD did not converge in {SVD_MAX_ITERATIONS} sweeps")))?;
    command.velocities = qdot.iter().copied().collect();
    command.smallest_singular_value = sigma_min;
    command.held_at_limit = held;
    Ok(command)
}

/// How a run of the controller ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    /// The goal was reached.
    Converged,
    /// The error stopped shrinking before the goal: the goal is out of reach (or blocked by
    /// joint limits); `closest` is the nearest hand pose reached and `error` its e.
    Unreachable {
        /// The nearest hand pose reached, in the eye frame.
        closest: Isometry3<f64>,
        /// e = [t (m), θu (rad)] at that pose.
        error: [f64; 6],
    },
    /// Still improving when the step budget ran out.
    StepLimit {
        /// e = [t (m), θu (rad)] when the budget ran out.
        error: [f64; 6],
    },
}

/// Watches the error norm of successive steps and calls a goal unreachable when it has not
/// improved by `min_improvement` (relative) over `patience` steps.
#[derive(Debug, Clone)]
pub struct Progress {
    patience: usize,
    min_improvement: f64,
    best: f64,
    since_best: usize,
}

impl Progress {
    /// A watch that stalls after `patience` steps (at least 1) without `min_improvement` (relative).
    pub fn new(patience: usize, min_improvement: f64) -> Progress {
        Progress { patience: patience.max(1), min_improvement, best: f64::INFINITY, since_best: 0 }
    }

    /// Feeds one step's error; true when the run has stalled.
    pub fn stalled(&mut self, error: &[f64; 6]) -> bool {
        // Metres and radians weighed so that 1 cm counts like about 6°.
        let norm = (error[..3].iter().map(|v| v * v).sum::<f64>()
            + 0.01 * error[3..].iter().map(|v| v * v).sum::<f64>())
        .sqrt();
        if norm < self.best * (1.0 - self.min_improvement) {
            self.best = norm;
            self.since_best = 0;
        } else {
            self.since_best += 1;
        }
        self.since_best >= self.patience
    }
}

/// One sample of a run, for plots.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunSample {
    /// Time since the start of the run (seconds).
    pub time_s: f64,
    /// e = [t (m), θu (rad)] before the step.
    pub error: [f64; 6],
    /// The commanded joint velocities (rad/s), in [`ServoModel::joint_names`] order.
    pub velocities: Vec<f64>,
}

/// A run of the controller on the model itself (the robot moves exactly as commanded and
/// the model is the truth): what open-loop motion with a kinematic model does, and the
/// test bench of the law.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The joint positions at the end (the closest ones when unreachable), every robot variable.
    pub q: Vec<f64>,
    /// How the run ended.
    pub status: RunStatus,
    /// Number of control steps run.
    pub steps: usize,
    /// One sample per step.
    pub samples: Vec<RunSample>,
}

/// Runs [`servo_step`] from `q` until the goal is reached, the error stalls (`patience`
/// steps without 0.1 % improvement) or `max_steps`; the last two end as unreachable.
pub fn run_on_model(
    model: &ServoModel,
    q: &[f64],
    camera_from_desired: &Isometry3<f64>,
    config: &ServoConfig,
    max_steps: usize,
    patience: usize,
) -> Result<Run, ServoError> {
    let mut q = q.to_vec();
    let mut progress = Progress::new(patience, 1e-3);
    let mut samples = Vec::new();
    let (mut closest_q, mut closest_norm) = (q.clone(), f64::INFINITY);
    let mut stalled = false;
    for step in 0..max_steps {
        let command = servo_step(model, &q, camera_from_desired, config)?;
        samples.push(RunSample {
            time_s: step as f64 * config.period_s,
            error: command.error,
            velocities: command.velocities.clone(),
        });
        if command.converged {
            return Ok(Run { q, status: RunStatus::Converged, steps: step, samples });
        }
        let norm = command.error.iter().map(|v| v * v).sum::<f64>();
        if norm < closest_norm {
            (closest_q, closest_norm) = (q.clone(), norm);
        }
        if progress.stalled(&command.error) {
            stalled = true;
            break;
        }
        for (k, &v) in model.joint_variables().iter().enumerate() {
            q[v] += command.velocities[k] * config.period_s;
        }
    }
    let steps = samples.len();
    if !stalled {
        let e = pose_error(camera_from_desired, &model.camera_from_hand(&q)?);
        return Ok(Run {
            q,
            status: RunStatus::StepLimit { error: [e[0], e[1], e[2], e[3], e[4], e[5]] },
            steps,
            samples,
        });
    }
    let closest = model.camera_from_hand(&closest_q)?;
    let e = pose_error(camera_from_desired, &closest);
    Ok(Run {
        q: closest_q,
        status: RunStatus::Unreachable { closest, error: [e[0], e[1], e[2], e[3], e[4], e[5]] },
        steps,
        samples,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion};

    use crate::RIGHT_ARM as ARM;

    fn bundled() -> (Robot, Camera) {
        let (robot, profile) = crate::bundled_for_tests();
        let camera = profile.camera("left").expect("left eye").clone();
        (robot, camera)
    }

    /// The reach pose of the simulator: the hand in front of both eyes.
    fn reach(robot: &Robot) -> Vec<f64> {
        let mut q = robot.home_positions();
        for (name, deg) in ARM.iter().zip([-50.0, 25.0, 30.0, 70.0, -20.0, -10.0, 0.0]) {
            q[robot.variable_index(name).expect("joint")] = f64::to_radians(deg);
        }
        for (name, deg) in [("neck_pitch", -25.0), ("neck_yaw", -20.0)] {
            q[robot.variable_index(name).expect("joint")] = f64::to_radians(deg);
        }
        q
    }

    fn model() -> (Robot, ServoModel) {
        let (robot, camera) = bundled();
        let model = ServoModel::new(&robot, &camera, "r_hand", &ARM).expect("model");
        (robot, model)
    }

    /// A goal a few centimetres and degrees from the hand at `q`.
    fn nearby_goal(model: &ServoModel, q: &[f64]) -> Isometry3<f64> {
        let hand = model.camera_from_hand(q).expect("fk");
        hand * Isometry3::from_parts(
            Translation3::new(0.02, -0.015, 0.01),
            UnitQuaternion::from_scaled_axis(Vector3::new(0.1, -0.15, 0.08)),
        )
    }

    #[test]
    fn l_theta_u_on_hand_computed_cases() {
        assert!((l_theta_u(&Vector3::zeros()) - Matrix3::identity()).norm() < 1e-15, "θ = 0: identity");
        // θ = π/2 about z: sinc(π/2) = 2/π, sinc(π/4) = 2√2/π, so the [u]ₓ² factor is
        // 1 − (2/π)/(8/π²) = 1 − π/4, and [z]ₓ² = diag(−1, −1, 0).
        let l = l_theta_u(&Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        let c = 1.0 - std::f64::consts::FRAC_PI_4;
        let q = std::f64::consts::FRAC_PI_4;
        let expected = Matrix3::new(1.0 - c, q, 0.0, -q, 1.0 - c, 0.0, 0.0, 0.0, 1.0);
        assert!((l - expected).norm() < 1e-12, "{l} vs {expected}");
        // Small θ: I − [θu/2]ₓ + [θu]ₓ²/12 to second order.
        let small = Vector3::new(1e-5, -2e-5, 3e-5);
        let s = small.cross_matrix();
        assert!((l_theta_u(&small) - (Matrix3::identity() - s * 0.5 + s * s / 12.0)).norm() < 1e-14);
        // Continuous across the series' switch.
        let a = l_theta_u(&Vector3::new(0.0, 0.99e-4, 0.0));
        let b = l_theta_u(&Vector3::new(0.0, 1.01e-4, 0.0));
        assert!((a - b).norm() < 1e-5);
    }

    #[test]
    fn the_control_law_on_a_hand_computed_case() {
        // A pure translation error along the desired x: θu = 0, so e = [t, 0] and one step of
        // an unconstrained, undamped law moves the hand by −λ·t·dt (to first order).
        let (robot, model) = model();
        let q = reach(&robot);
        let hand = model.camera_from_hand(&q).expect("fk");
        let goal = hand * Isometry3::translation(-0.01, 0.0, 0.0);
        let e = pose_error(&goal, &hand);
        assert!((e - Vector6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0)).norm() < 1e-12, "{e}");
        let config =
            ServoConfig { gain: Gain::Scalar(2.0), velocity_fraction: 10.0, period_s: 0.001, ..Default::default() };
        let command = servo_step(&model, &q, &goal, &config).expect("step");
        let (_, js) = model.error_and_jacobian(&q, &goal).expect("jacobian");
        let rate = js * DVector::from_vec(command.velocities.clone());
        let expected = Vector6::new(-0.02, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert!((Vector6::from_iterator(rate.iter().copied()) - expected).norm() < 1e-9, "ė = {rate}");
    }

    #[test]
    fn the_interaction_matrix_matches_finite_differences_of_the_error() {
        let (robot, model) = model();
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(4);
        for trial in 0..20 {
            let mut q = reach(&robot);
            for name in ARM {
                q[robot.variable_index(name).expect("joint")] += rand::Rng::random_range(&mut rng, -0.3..0.3);
            }
            // Goals at small, middle and large rotations (up to 170°).
            let angle = [0.05, 1.2, 2.97][trial % 3];
            let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
            let goal = model.camera_from_hand(&q).expect("fk")
                * Isometry3::from_parts(
                    Translation3::new(0.03, 0.01, -0.02),
                    UnitQuaternion::from_scaled_axis(axis * angle),
                );
            let (_, js) = model.error_and_jacobian(&q, &goal).expect("jacobian");
            let h = 1e-6;
            for (k, &v) in model.joint_variables().iter().enumerate() {
                let (mut plus, mut minus) = (q.clone(), q.clone());
                plus[v] += h;
                minus[v] -= h;
                let e = |q: &[f64]| pose_error(&goal, &model.camera_from_hand(q).expect("fk"));
                let numeric = (e(&plus) - e(&minus)) / (2.0 * h);
                let analytic = js.column(k);
                assert!((numeric - analytic).norm() < 1e-6, "trial {trial} joint {k}: {numeric} vs {analytic}");
            }
        }
    }

    #[test]
    fn with_the_exact_model_the_error_decays_exponentially_at_rate_lambda() {
        let (robot, model) = model();
        let q0 = reach(&robot);
        let goal = nearby_goal(&model, &q0);
        let lambda = 1.5;
        // Fast enough joints that neither speed nor position limits interfere.
        let config = ServoConfig {
            gain: Gain::Scalar(lambda),
            period_s: 0.002,
            velocity_fraction: 10.0,
            stop_translation_m: 1e-5,
            stop_rotation_rad: 1e-5,
            ..Default::default()
        };
        let run = run_on_model(&model, &q0, &goal, &config, 5000, 200).expect("run");
        assert_eq!(run.status, RunStatus::Converged);
        let norm = |s: &RunSample| s.error.iter().map(|v| v * v).sum::<f64>().sqrt();
        let e0 = norm(&run.samples[0]);
        for sample in run.samples.iter().step_by(50).skip(1) {
            let expected = e0 * (-lambda * sample.time_s).exp();
            let ratio = norm(sample) / expected;
            assert!(
                (ratio - 1.0).abs() < 0.05,
                "t = {:.2} s: ‖e‖ = {:.3e}, e₀·exp(−λt) = {expected:.3e}",
                sample.time_s,
                norm(sample)
            );
        }
    }

    #[test]
    fn velocity_and_position_limits_are_never_exceeded() {
        let (robot, model) = model();
        // The wrist yaw near its upper limit and a goal where it would be 0.3 rad past it,
        // with the shoulder moved too: the yaw is driven onto its limit. Null-space avoidance on.
        let mut q0 = reach(&robot);
        let yaw = robot.variable_index("r_wrist_yaw").expect("joint");
        let upper = robot.variable_joint(yaw).limits.upper;
        q0[yaw] = upper - 0.05;
        let mut beyond = q0.clone();
        beyond[yaw] = upper + 0.3;
        beyond[robot.variable_index("r_shoulder_yaw").expect("joint")] += 0.3;
        let goal = model.camera_from_hand(&beyond).expect("fk");
        let config = ServoConfig {
            gain: Gain::PerComponent([3.0, 3.0, 3.0, 1.0, 1.0, 1.0]),
            null_space_gain: 0.2,
            ..Default::default()
        };
        let mut q = q0.clone();
        let mut held_any = false;
        for _ in 0..600 {
            let command = servo_step(&model, &q, &goal, &config).expect("step");
            for (k, &v) in model.joint_variables().iter().enumerate() {
                let speed = command.velocities[k].abs();
                assert!(
                    speed <= config.velocity_fraction * model.max_velocity(k) + 1e-12,
                    "joint {k} at {speed} rad/s"
                );
                q[v] += command.velocities[k] * config.period_s;
                let (lo, hi) = model.limits(k);
                assert!(
                    q[v] >= lo - 1e-12 && q[v] <= hi + 1e-12,
                    "joint {k} at {:.4} outside [{lo:.4}, {hi:.4}]",
                    q[v]
                );
            }
            held_any |= command.held_at_limit.iter().any(|h| *h);
            if command.converged {
                break;
            }
        }
        assert!(held_any, "this goal pushes some joint onto its limit, so the test exercises the hold");
    }

    #[test]
    fn a_goal_out_of_reach_ends_unreachable_with_the_closest_pose() {
        let (robot, model) = model();
        let q0 = reach(&robot);
        // One metre further away from the eye than the hand: beyond the arm's length.
        let hand = model.camera_from_hand(&q0).expect("fk");
        let goal = Isometry3::from_parts(
            Translation3::from(hand.translation.vector + Vector3::new(0.0, 0.0, 1.0)),
            hand.rotation,
        );
        let run = run_on_model(&model, &q0, &goal, &ServoConfig::default(), 4000, 100).expect("run");
        let RunStatus::Unreachable { closest, error } = &run.status else { panic!("{:?}", run.status) };
        assert!(run.steps < 4000, "it stops by itself, not at the step budget");
        let start_distance = (goal.translation.vector - hand.translation.vector).norm();
        let closest_distance = (goal.translation.vector - closest.translation.vector).norm();
        assert!(closest_distance < start_distance - 0.05, "the closest pose got nearer: {closest_distance:.3} m");
        assert!((Vector3::new(error[0], error[1], error[2]).norm() - closest_distance).abs() < 1e-9);
    }

    #[test]
    fn near_a_singularity_the_command_stays_bounded() {
        let (robot, model) = model();
        let mut q = reach(&robot);
        // The elbow near straight: shoulder and wrist axes line up.
        q[robot.variable_index("r_elbow").expect("joint")] = 0.0972;
        q[robot.variable_index("r_wrist_pitch").expect("joint")] = 0.0;
        let goal = nearby_goal(&model, &q);
        let config = ServoConfig { velocity_fraction: 1e6, limit_margin_rad: 0.0, ..Default::default() };
        let command = servo_step(&model, &q, &goal, &config).expect("step");
        assert!(command.velocities.iter().all(|v| v.is_finite() && v.abs() < 50.0), "{:?}", command.velocities);
    }

    #[test]
    fn bad_settings_and_joints_are_named() {
        let (robot, camera) = bundled();
        let error = ServoModel::new(&robot, &camera, "r_hand", &["l_elbow"]).expect_err("off the chain").to_string();
        assert!(error.contains("l_elbow"), "{error}");
        let error = ServoModel::new(&robot, &camera, "r_hand", &["r_elbw"]).expect_err("unknown").to_string();
        assert!(error.contains("r_elbw"), "{error}");
        let config = ServoConfig { gain: Gain::Scalar(f64::NAN), ..Default::default() };
        assert!(config.check().expect_err("NaN gain").to_string().contains("gain"));
    }
}
