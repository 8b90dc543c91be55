//! Reaching outcomes for the gaze-coded reachability map (Jamone et al., RAS 2014): for a
//! fixated target, arm inverse kinematics in two stages (reach the point within ε, then the
//! most comfortable such configuration, all inside the joint box), then a visually closed
//! loop on the simulated stereo projection of the hand, and the attempt's label
//! R = (1 + opt_arm)/2 when reached, (1 − e_cl)/2 when not.

use nalgebra::{DMatrix, DVector, Point3};
use serde::{Deserialize, Serialize};

use bodyschema_model::{Camera, Chain, ModelError, Robot};

use crate::control::limits::{JointSubset, hold_at_limits};

/// The arm's position kinematics from the root frame, with its joint box.
#[derive(Debug, Clone)]
pub struct ReachModel {
    chain: Chain,
    joints: JointSubset,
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
    /// Steps at most in each IK stage and in the visual loop.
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
    /// The visual loop brought the hand within `reached_px` of the target.
    pub reached: bool,
    /// The label R in [0, 1].
    pub r: f64,
    /// M(q) of the final arm configuration (0 at the range centres, 1 at the limits).
    pub joint_cost: f64,
    /// Final distance of the hand to the target (m) and the final visual error (pixels).
    pub distance_m: f64,
    /// The final visual error (pixels, mean of both eyes; infinite when an eye lost sight).
    pub visual_error_px: f64,
    /// The final positions of the arm's joints, in the model's joint order (radians).
    pub q_arm: Vec<f64>,
}

impl ReachModel {
    /// The chain from `root` to `hand`, moving the named joints.
    pub fn new<S: AsRef<str>>(robot: &Robot, root: &str, hand: &str, joints: &[S]) -> Result<ReachModel, ModelError> {
        let chain = Chain::new(robot, root, hand)?;
        let joints = JointSubset::new(robot, &chain, joints, &format!("'{hand}' from '{root}'"))?;
        Ok(ReachModel { chain, joints })
    }

    /// The names of the arm's joints, in the model's joint order.
    pub fn joint_names(&self) -> &[String] {
        self.joints.names()
    }

    /// The variable indices of the arm's joints, in the model's joint order.
    pub fn variables(&self) -> &[usize] {
        self.joints.variables()
    }

    /// The hand's position in the root frame at `q` (metres).
    pub fn hand(&self, q: &[f64]) -> Result<Point3<f64>, ModelError> {
        Ok(Point3::from(self.chain.forward(q)?.translation.vector))
    }

    /// The 3 × joints position Jacobian.
    fn jacobian(&self, q: &[f64]) -> Result<DMatrix<f64>, ModelError> {
        Ok(self.joints.gather(&self.chain.jacobian(q)?, 3))
    }

    fn clamp(&self, q: &mut [f64]) {
        self.joints.clamp(q);
    }

    /// M(q) of the arm's joints and its gradient ([`bodyschema_model::joint_range_cost`]).
    pub fn joint_cost(&self, q: &[f64]) -> (f64, Vec<f64>) {
        self.joints.range_cost(q)
    }

    /// The damped pseudo-inverse of `jacobian` for the task step `pinv·e`, with the columns
    /// of joints that rest on a limit and that the step would push past it zeroed
    /// ([`hold_at_limits`]); returns the reduced Jacobian, its pseudo-inverse and the step.
    fn free_pseudo_inverse(
        &self,
        q: &[f64],
        jacobian: DMatrix<f64>,
        e: &DVector<f64>,
        damping2: f64,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>, DVector<f64>)> {
        let rows = jacobian.nrows();
        let solve = |held: &[bool]| {
            let mut jacobian = jacobian.clone();
            for (k, h) in held.iter().enumerate() {
                if *h {
                    jacobian.column_mut(k).fill(0.0);
                }
            }
            let jjt = &jacobian * jacobian.transpose() + DMatrix::identity(rows, rows) * damping2;
            let pinv = jacobian.transpose() * jjt.try_inverse()?;
            let dq = &pinv * e;
            Some((jacobian, pinv, dq))
        };
        let (lower, upper) = (self.joints.lower(), self.joints.upper());
        let pushes_out = |(_, _, dq): &(DMatrix<f64>, DMatrix<f64>, DVector<f64>), k: usize| {
            let v = self.joints.variables()[k];
            (q[v] <= lower[k] && dq[k] < 0.0) || (q[v] >= upper[k] && dq[k] > 0.0)
        };
        hold_at_limits(self.joints.len(), solve, pushes_out).map(|(step, _)| step)
    }

    /// Two-stage IK inside the joint box: damped least squares towards `target` (stage 1),
    /// then descent on M(q) in the position task's null space with the position held
    /// (stage 2), joints on a limit that a step pushes outwards held there. Returns the
    /// configuration and its distance to the target.
    pub fn solve(&self, q0: &[f64], target: &Point3<f64>, config: &ReachConfig) -> Result<(Vec<f64>, f64), ModelError> {
        let mut q = q0.to_vec();
        self.clamp(&mut q);
        let n = self.joints.len();
        let damping2 = 1e-4;
        let step = |q: &mut Vec<f64>, comfort: f64| -> Result<f64, ModelError> {
            let error = target - self.hand(q)?;
            let e = DVector::from_column_slice(error.as_slice());
            let Some((j, pinv, mut dq)) = self.free_pseudo_inverse(q, self.jacobian(q)?, &e, damping2) else {
                return Ok(error.norm());
            };
            if comfort > 0.0 {
                let (_, gradient) = self.joint_cost(q);
                let null = DMatrix::identity(n, n) - &pinv * &j;
                dq -= null * DVector::from_vec(gradient) * comfort;
            }
            let scale = (dq.amax() / 0.1).max(1.0);
            for (k, &v) in self.joints.variables().iter().enumerate() {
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
    /// The eyes `cameras`, each with its chain to the frame `root` points are given in.
    pub fn new(robot: &Robot, cameras: &[Camera], root: &str) -> Result<StereoEyes, ModelError> {
        Ok(StereoEyes {
            cameras: cameras
                .iter()
                .map(|c| Ok((c.clone(), Chain::from_camera(robot, c, root)?)))
                .collect::<Result<_, ModelError>>()?,
        })
    }
}

/// How many times the visual loop halves a step that does not lower the error before it
/// stops.
const VISUAL_STEP_HALVINGS: usize = 6;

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
    let pixel_error = |e: &DVector<f64>| (0..2).map(|c| e.fixed_rows::<2>(2 * c).norm()).sum::<f64>() / 2.0;
    let Some(mut e) = visual(&q)? else { return Ok(label(model, &q, target, f64::INFINITY, config)) };
    let mut error_px = pixel_error(&e);
    for _ in 0..config.iterations {
        if error_px <= config.reached_px * 0.5 {
            break;
        }
        let mut jacobian = DMatrix::zeros(4, n);
        for (k, &v) in model.joints.variables().iter().enumerate() {
            let mut qk = q.clone();
            qk[v] += 1e-5;
            let Some(ek) = visual(&qk)? else { return Ok(label(model, &q, target, error_px, config)) };
            jacobian.set_column(k, &((ek - &e) / 1e-5));
        }
        let Some((jacobian, pinv, task)) = model.free_pseudo_inverse(&q, jacobian, &(-&e), 1e-2) else { break };
        let (_, gradient) = model.joint_cost(&q);
        let null = DMatrix::identity(n, n) - &pinv * &jacobian;
        let dq = task * 0.5 - null * DVector::from_vec(gradient) * 0.02;
        // The step is halved until the visual error falls; where none of them lowers it the
        // loop has settled. At the edge of the workspace, where the linearisation fails and
        // joints clamp, a full step can walk the hand away from a target it has come near,
        // and the label would record the worse error.
        let mut fraction = 1.0 / (dq.amax() / 0.05).max(1.0);
        let mut improved = None;
        for _ in 0..VISUAL_STEP_HALVINGS {
            let mut trial = q.clone();
            for (k, &v) in model.joints.variables().iter().enumerate() {
                trial[v] += dq[k] * fraction;
            }
            model.clamp(&mut trial);
            if let Some(trial_e) = visual(&trial)? {
                let trial_px = pixel_error(&trial_e);
                if trial_px < error_px {
                    improved = Some((trial, trial_e, trial_px));
                    break;
                }
            }
            fraction *= 0.5;
        }
        let Some((next_q, next_e, next_px)) = improved else { break };
        (q, e, error_px) = (next_q, next_e, next_px);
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
        q_arm: model.joints.variables().iter().map(|&v| q[v]).collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::gaze::GazeModel;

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
        for (k, &v) in model.joints.variables().iter().enumerate() {
            q[v] = 0.5 * (model.joints.lower()[k] + model.joints.upper()[k]);
        }
        assert!(model.joint_cost(&q).0.abs() < 1e-12);
        let target = model.hand(&q).expect("fk");
        let config = ReachConfig::default();
        let reached = label(&model, &q, &target, 1.0, &config);
        assert!(reached.reached && (reached.r - 1.0).abs() < 1e-12, "(1 + opt_arm)/2 with opt_arm = 1");
        let missed = label(&model, &q, &target, 20.0, &config);
        assert!(!missed.reached && (missed.r - (1.0 - 20.0 / 80.0) / 2.0).abs() < 1e-12, "(1 − e_cl)/2");
        assert_eq!(label(&model, &q, &target, 500.0, &config).r, 0.0, "e_cl saturates at 1");
        for (k, &v) in model.joints.variables().iter().enumerate() {
            q[v] = model.joints.upper()[k];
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
            assert!(
                *v >= model.joints.lower()[k] - 1e-12 && *v <= model.joints.upper()[k] + 1e-12,
                "joint {k} inside its limits"
            );
        }
        // Far out in front: not reached, R below one half.
        let far = Point3::new(target.x - 0.35, target.y + 0.1, target.z + 0.05);
        let g = gaze.fixate(&home, &far).expect("fixate");
        let outcome = attempt(&model, &eyes, &gaze.apply(&home, &g), &far, &ReachConfig::default()).expect("attempt");
        assert!(!outcome.reached && outcome.r < 0.5, "{outcome:?}");
    }

    /// The rest posture `reach learn` starts its attempts from.
    fn rest(robot: &Robot) -> Vec<f64> {
        let mut q = robot.home_positions();
        for (name, deg) in ARM.iter().zip([-30.0, 30.0, 0.0, 45.0, 0.0, 0.0, 0.0]) {
            q[robot.variable_index(name).expect("joint")] = f64::to_radians(deg);
        }
        q
    }

    #[test]
    fn the_ik_meets_epsilon_where_the_solution_has_a_joint_on_its_limit() {
        let (robot, model, _, _) = setup();
        let start = rest(&robot);
        let config = ReachConfig::default();
        // Hands put where the arm reaches across towards the body, shoulder roll on its lower
        // limit: plain clamping stalled 6–7 mm short of each of these.
        let mut worst: f64 = 0.0;
        for (pitch, yaw) in [(-95.5, 80.0), (-95.5, 85.0), (-90.0, 80.0), (-90.0, 85.0), (-80.0, 80.0), (-80.0, 85.0)] {
            let mut q = start.clone();
            for (name, deg) in ARM.iter().zip([pitch, 0.0, yaw, 20.0, 5.0, -22.0, 7.0]) {
                q[robot.variable_index(name).expect("joint")] = f64::to_radians(deg);
            }
            model.clamp(&mut q);
            let target = model.hand(&q).expect("fk");
            let (solution, distance) = model.solve(&start, &target, &config).expect("ik");
            worst = worst.max(distance);
            for (k, &v) in model.joints.variables().iter().enumerate() {
                assert!(
                    solution[v] >= model.joints.lower()[k] && solution[v] <= model.joints.upper()[k],
                    "joint {k} inside its limits"
                );
            }
        }
        assert!(worst <= config.epsilon_m, "worst distance {worst} m");
    }

    #[test]
    fn the_visual_loop_never_ends_farther_than_it_started() {
        let (robot, model, eyes, gaze) = setup();
        let start = rest(&robot);
        let config = ReachConfig::default();
        // Just out of reach across the body, where steps of the loop used to walk the hand
        // away, and far out in front.
        for target in
            [Point3::new(-0.328, -0.061, 0.236), Point3::new(-0.338, -0.040, 0.232), Point3::new(-0.6, 0.1, 0.3)]
        {
            let g = gaze.fixate(&start, &target).expect("fixate");
            let head = gaze.apply(&start, &g);
            let (after_ik, _) = model.solve(&head, &target, &config).expect("ik");
            let px = |q: &[f64]| -> f64 {
                let hand =
                    stereo_pixels(&eyes.cameras, q, &model.hand(q).expect("fk")).expect("project").expect("seen");
                let goal = stereo_pixels(&eyes.cameras, q, &target).expect("project").expect("seen");
                (0..2).map(|c| (hand[2 * c] - goal[2 * c]).hypot(hand[2 * c + 1] - goal[2 * c + 1])).sum::<f64>() / 2.0
            };
            let outcome = attempt(&model, &eyes, &head, &target, &config).expect("attempt");
            assert!(
                outcome.visual_error_px <= px(&after_ik) + 1e-9,
                "{target:?}: {} px after the IK, {outcome:?}",
                px(&after_ik)
            );
            let mut end = head.clone();
            for (&v, value) in model.joints.variables().iter().zip(&outcome.q_arm) {
                end[v] = *value;
            }
            assert!(
                (outcome.visual_error_px - px(&end)).abs() < 1e-9,
                "the label's error is the final configuration's"
            );
        }
    }
}
