use bodyschema_model::{Camera, Robot};
use nalgebra::{DVector, Isometry3, Matrix3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::*;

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
            assert!(speed <= config.velocity_fraction * model.max_velocity(k) + 1e-12, "joint {k} at {speed} rad/s");
            q[v] += command.velocities[k] * config.period_s;
            let (lo, hi) = model.limits(k);
            assert!(q[v] >= lo - 1e-12 && q[v] <= hi + 1e-12, "joint {k} at {:.4} outside [{lo:.4}, {hi:.4}]", q[v]);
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
    let goal =
        Isometry3::from_parts(Translation3::from(hand.translation.vector + Vector3::new(0.0, 0.0, 1.0)), hand.rotation);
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
