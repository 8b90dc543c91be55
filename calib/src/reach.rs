//! Reaching outcomes for the gaze-coded reachability map (Jamone et al., RAS 2014): for a
//! fixated target, arm inverse kinematics in two stages (reach the point within ε, then the
//! most comfortable such configuration, all inside the joint box), then a visually closed
//! loop on the simulated stereo projection of the hand, and the attempt's label
//! R = (1 + opt_arm)/2 when reached, (1 − e_cl)/2 when not.

use nalgebra::{DMatrix, DVector, Point3};
use serde::{Deserialize, Serialize};

use crate::model::{Camera, Chain, ModelError, Robot};

/// The arm's position kinematics from the root frame, with its joint box.
#[derive(Debug, Clone)]
pub struct ReachModel {
    chain: Chain,
    /// For each chain column, the controlled joint it belongs to.
    column_joint: Vec<Option<usize>>,
    joints: Vec<usize>,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

/// Settings of an attempt.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ReachConfig {
    /// The IK's position tolerance ε (m).
    pub epsilon_m: f64,
    /// The visual loop counts the target reached within this many pixels (mean of both eyes).
    pub reached_px: f64,
    /// e_cl = min(1, final visual error / this) (pixels).
    pub visual_error_scale_px: f64,
    pub iterations: usize,
}

impl Default for ReachConfig {
    fn default() -> Self {
        ReachConfig { epsilon_m: 0.005, reached_px: 3.0, visual_error_scale_px: 80.0, iterations: 150 }
    }
}

/// How an attempt ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachOutcome {
    pub reached: bool,
    /// The label R in [0, 1].
    pub r: f64,
    /// M(q) of the final arm configuration (0 at the range centres, 1 at the limits).
    pub joint_cost: f64,
    /// Final distance of the hand to the target (m) and the final visual error (pixels).
    pub distance_m: f64,
    pub visual_error_px: f64,
    pub q_arm: Vec<f64>,
}

impl ReachModel {
    /// The chain from `root` to `hand`, moving the named joints.
    pub fn new<S: AsRef<str>>(robot: &Robot, root: &str, hand: &str, joints: &[S]) -> Result<ReachModel, ModelError> {
        let chain = Chain::new(robot, root, hand)?;
        let indices: Vec<usize> = joints.iter().map(|j| robot.variable_index(j.as_ref())).collect::<Result<_, _>>()?;
        let column_joint = chain.variables().map(|v| indices.iter().position(|i| *i == v)).collect();
        let limits: Vec<_> = indices.iter().map(|&v| robot.variable_joint(v).limits).collect();
        Ok(ReachModel {
            chain,
            column_joint,
            joints: indices,
            lower: limits.iter().map(|l| l.lower).collect(),
            upper: limits.iter().map(|l| l.upper).collect(),
        })
    }

    pub fn hand(&self, q: &[f64]) -> Result<Point3<f64>, ModelError> {
        Ok(Point3::from(self.chain.forward(q)?.translation.vector))
    }

    /// The 3 × joints position Jacobian.
    fn jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, ModelError> {
        let full = self.chain.jacobian(q)?;
        let mut j = DMatrix::zeros(3, self.joints.len());
        for (column, joint) in self.column_joint.iter().enumerate() {
            if let Some(k) = joint {
                for r in 0..3 {
                    j[(r, *k)] += full[(r, column)];
                }
            }
        }
        Ok(j)
    }

    fn clamp(&self, q: &mut [f64]) {
        for (k, &v) in self.joints.iter().enumerate() {
            q[v] = q[v].clamp(self.lower[k], self.upper[k]);
        }
    }

    /// M(q) of the arm's joints and its gradient ([`crate::model::joint_range_cost`]).
    pub fn joint_cost(&self, q: &[f64]) -> (f64, Vec<f64>) {
        crate::model::joint_range_cost(&self.joints, &self.lower, &self.upper, q)
    }

    /// Two-stage IK inside the joint box: damped least squares towards `target` (stage 1),
    /// then descent on M(q) in the position task's null space with the position held
    /// (stage 2). Returns the configuration and its distance to the target.
    pub fn solve(&self, q0: &[f64], target: &Point3<f64>, config: &ReachConfig) -> Result<(Vec<f64>, f64), ModelError> {
        let mut q = q0.to_vec();
        self.clamp(&mut q);
        let n = self.joints.len();
        let damping2 = 1e-4;
        let step = |q: &mut Vec<f64>, comfort: f64| -> Result<f64, ModelError> {
            let error = target - self.hand(q)?;
            let j = self.jacobian(q)?;
            let jjt = &j * j.transpose() + DMatrix::identity(3, 3) * damping2;
            let Some(inverse) = jjt.try_inverse() else { return Ok(error.norm()) };
            let pinv = j.transpose() * inverse;
            let e = DVector::from_column_slice(error.as_slice());
            let mut dq = &pinv * e;
            if comfort > 0.0 {
                let (_, gradient) = self.joint_cost(q);
                let null = DMatrix::identity(n, n) - &pinv * &j;
                dq -= null * DVector::from_vec(gradient) * comfort;
            }
            let scale = (dq.amax() / 0.1).max(1.0);
            for (k, &v) in self.joints.iter().enumerate() {
                q[v] += dq[k] / scale;
            }
            self.clamp(q);
            Ok(error.norm())
        };
        for _ in 0..config.iterations {
            if step(&mut q, 0.0)? <= config.epsilon_m * 0.2 {
                break;
            }
        }
        let reached_stage_1 = (target - self.hand(&q)?).norm() <= config.epsilon_m;
        if reached_stage_1 {
            let mut best = q.clone();
            for _ in 0..config.iterations {
                step(&mut q, 0.05)?;
                if (target - self.hand(&q)?).norm() <= config.epsilon_m
                    && self.joint_cost(&q).0 < self.joint_cost(&best).0
                {
                    best = q.clone();
                }
            }
            q = best;
        }
        let distance = (target - self.hand(&q)?).norm();
        Ok((q, distance))
    }
}

/// The stereo projection of a point (root frame) in both eyes at `q`: pixels, or `None` when
/// an eye does not see it.
fn stereo_pixels(cameras: &[(Camera, Chain)], q: &[f64], p: &Point3<f64>) -> Result<Option<Vec<f64>>, ModelError> {
    let mut out = Vec::with_capacity(4);
    for (camera, camera_from_root) in cameras {
        let pc = camera_from_root.forward(q)? * p;
        match camera.intrinsics.project(&pc) {
            Some(px) => out.extend([px.x, px.y]),
            None => return Ok(None),
        }
    }
    Ok(Some(out))
}

/// The eyes as the visual loop sees through them: each camera and its camera → root chain.
#[derive(Debug, Clone)]
pub struct StereoEyes {
    cameras: Vec<(Camera, Chain)>,
}

impl StereoEyes {
    pub fn new(robot: &Robot, cameras: &[Camera], root: &str) -> Result<StereoEyes, ModelError> {
        Ok(StereoEyes {
            cameras: cameras
                .iter()
                .map(|c| Ok((c.clone(), Chain::from_camera(robot, c, root)?)))
                .collect::<Result<_, ModelError>>()?,
        })
    }
}

/// One attempt: IK from `q` (head already fixating `target`), then the visual loop on the
/// stereo pixel error between hand and target with the numerical visuo-arm Jacobian and
/// null-space limit avoidance, then the label.
pub fn attempt(
    model: &ReachModel,
    eyes: &StereoEyes,
    q: &[f64],
    target: &Point3<f64>,
    config: &ReachConfig,
) -> Result<ReachOutcome, ModelError> {
    let (mut q, _) = model.solve(q, target, config)?;
    let n = model.joints.len();
    let Some(goal) = stereo_pixels(&eyes.cameras, &q, target)? else {
        return Ok(label(model, &q, target, f64::INFINITY, config));
    };
    let visual = |q: &[f64]| -> Result<Option<DVector<f64>>, ModelError> {
        Ok(stereo_pixels(&eyes.cameras, q, &model.hand(q)?)?
            .map(|px| DVector::from_iterator(4, px.iter().zip(&goal).map(|(a, b)| a - b))))
    };
    let mut error_px = f64::INFINITY;
    for _ in 0..config.iterations {
        let Some(e) = visual(&q)? else { break };
        error_px = (0..2).map(|c| (e[2 * c].powi(2) + e[2 * c + 1].powi(2)).sqrt()).sum::<f64>() / 2.0;
        if error_px <= config.reached_px * 0.5 {
            break;
        }
        let mut jacobian = DMatrix::zeros(4, n);
        for (k, &v) in model.joints.iter().enumerate() {
            let mut qk = q.clone();
            qk[v] += 1e-5;
            let Some(ek) = visual(&qk)? else { return Ok(label(model, &q, target, error_px, config)) };
            jacobian.set_column(k, &((ek - &e) / 1e-5));
        }
        let jjt = &jacobian * jacobian.transpose() + DMatrix::identity(4, 4) * 1e-2;
        let Some(inverse) = jjt.try_inverse() else { break };
        let pinv = jacobian.transpose() * inverse;
        let (_, gradient) = model.joint_cost(&q);
        let null = DMatrix::identity(n, n) - &pinv * &jacobian;
        let dq = -(&pinv * &e) * 0.5 - null * DVector::from_vec(gradient) * 0.02;
        let scale = (dq.amax() / 0.05).max(1.0);
        for (k, &v) in model.joints.iter().enumerate() {
            q[v] += dq[k] / scale;
        }
        model.clamp(&mut q);
    }
    Ok(label(model, &q, target, error_px, config))
}

fn label(model: &ReachModel, q: &[f64], target: &Point3<f64>, error_px: f64, config: &ReachConfig) -> ReachOutcome {
    let (joint_cost, _) = model.joint_cost(q);
    let distance_m = model.hand(q).map(|h| (target - h).norm()).unwrap_or(f64::INFINITY);
    let reached = error_px <= config.reached_px;
    let r = if reached {
        (1.0 + (1.0 - joint_cost).clamp(0.0, 1.0)) / 2.0
    } else {
        let e_cl = (error_px / config.visual_error_scale_px).min(1.0);
        (1.0 - e_cl) / 2.0
    };
    ReachOutcome {
        reached,
        r,
        joint_cost,
        distance_m,
        visual_error_px: error_px,
        q_arm: model.joints.iter().map(|&v| q[v]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gaze::GazeModel;

    use crate::RIGHT_ARM as ARM;

    fn setup() -> (Robot, ReachModel, StereoEyes, GazeModel) {
        let (robot, profile, gaze) = crate::bundled_gaze_for_tests();
        let model = ReachModel::new(&robot, "root_link", "r_hand", &ARM).expect("model");
        let eyes = StereoEyes::new(&robot, &profile.cameras, "root_link").expect("eyes");
        (robot, model, eyes, gaze)
    }

    #[test]
    fn labels_follow_the_two_formulas() {
        let (robot, model, _, _) = setup();
        let mut q = robot.home_positions();
        // Every arm joint at its range's centre: M = 0; at its upper limit: M = 1.
        for (k, &v) in model.joints.iter().enumerate() {
            q[v] = 0.5 * (model.lower[k] + model.upper[k]);
        }
        assert!(model.joint_cost(&q).0.abs() < 1e-12);
        let target = model.hand(&q).expect("fk");
        let config = ReachConfig::default();
        let reached = label(&model, &q, &target, 1.0, &config);
        assert!(reached.reached && (reached.r - 1.0).abs() < 1e-12, "(1 + opt_arm)/2 with opt_arm = 1");
        let missed = label(&model, &q, &target, 20.0, &config);
        assert!(!missed.reached && (missed.r - (1.0 - 20.0 / 80.0) / 2.0).abs() < 1e-12, "(1 − e_cl)/2");
        assert_eq!(label(&model, &q, &target, 500.0, &config).r, 0.0, "e_cl saturates at 1");
        for (k, &v) in model.joints.iter().enumerate() {
            q[v] = model.upper[k];
        }
        assert!((model.joint_cost(&q).0 - 1.0).abs() < 1e-12);
        let at_limits = label(&model, &q, &target, 1.0, &config);
        assert!((at_limits.r - 0.5).abs() < 1e-12, "reached at the limits: R = 1/2");
    }

    #[test]
    fn a_reachable_target_is_reached_comfortably_and_a_far_one_is_not() {
        let (robot, model, eyes, gaze) = setup();
        let home = robot.home_positions();
        // A target where a configuration inside the box puts the hand, high enough to fixate.
        let mut q = home.clone();
        for (name, deg) in ARM.iter().zip([-75.0, 30.0, 20.0, 60.0, -20.0, -10.0, 0.0]) {
            q[robot.variable_index(name).expect("joint")] = f64::to_radians(deg);
        }
        let target = model.hand(&q).expect("fk");
        let g = gaze.fixate(&home, &target).expect("fixate");
        let head = gaze.apply(&home, &g);
        let outcome = attempt(&model, &eyes, &head, &target, &ReachConfig::default()).expect("attempt");
        assert!(outcome.reached, "{outcome:?}");
        assert!(outcome.r >= 0.5 && outcome.r <= 1.0 && outcome.distance_m < 0.01, "{outcome:?}");
        // The comfortable solution is no worse than the configuration that made the target.
        assert!(
            outcome.joint_cost <= model.joint_cost(&q).0 + 1e-9,
            "{} vs {}",
            outcome.joint_cost,
            model.joint_cost(&q).0
        );
        for (k, v) in outcome.q_arm.iter().enumerate() {
            assert!(*v >= model.lower[k] - 1e-12 && *v <= model.upper[k] + 1e-12, "joint {k} inside its limits");
        }
        // Far out in front: not reached, R below one half.
        let far = Point3::new(target.x - 0.35, target.y + 0.1, target.z + 0.05);
        let g = gaze.fixate(&home, &far).expect("fixate");
        let outcome = attempt(&model, &eyes, &gaze.apply(&home, &g), &far, &ReachConfig::default()).expect("attempt");
        assert!(!outcome.reached && outcome.r < 0.5, "{outcome:?}");
    }
}
