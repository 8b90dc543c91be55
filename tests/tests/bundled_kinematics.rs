//! The bundled iCub-like robot against iCub's published kinematics (iKin DH tables, v2),
//! written out here independently of the generator that made the URDF.

use bodyschema_model::{Chain, Robot, express_in};
use bodyschema_tests::{bundled_robot, rng};
use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Vector3};
use rayon::prelude::*;

/// One DH row: a [m], d [m], alpha [deg], offset [deg].
type Row = (f64, f64, f64, f64);

const TORSO: [Row; 2] = [(0.032, 0.0, 90.0, 0.0), (0.0, -0.0055, 90.0, -90.0)];
const RIGHT_ARM: [Row; 8] = [
    (-0.0233647, -0.1433, 90.0, -105.0),
    (0.0, -0.10774, 90.0, -90.0),
    (0.0, 0.0, -90.0, -90.0),
    (-0.015, -0.15228, -90.0, -105.0),
    (0.015, 0.0, 90.0, 0.0),
    (0.0, -0.1413, 90.0, -90.0),
    (0.0, 0.0, 90.0, 90.0),
    (0.0625, 0.02598, 0.0, 180.0),
];
const LEFT_ARM: [Row; 8] = [
    (0.0233647, -0.1433, -90.0, 105.0),
    (0.0, 0.10774, -90.0, 90.0),
    (0.0, 0.0, 90.0, -90.0),
    (0.015, 0.15228, -90.0, 75.0),
    (-0.015, 0.0, 90.0, 0.0),
    (0.0, 0.1413, 90.0, -90.0),
    (0.0, 0.0, 90.0, 90.0),
    (0.0625, -0.02598, 0.0, 0.0),
];
fn eye_rows(tilt_d: f64) -> [Row; 6] {
    [
        (0.0, -0.2233, -90.0, -90.0),
        (0.0095, 0.0, 90.0, 90.0),
        (0.0, 0.0, -90.0, -90.0),
        (-0.0509, 0.08205, -90.0, 90.0),
        (0.0, tilt_d, -90.0, 0.0),
        (0.0, 0.0, 90.0, -90.0),
    ]
}

/// H0 · Π Rz(q + offset)·Tz(d)·Tx(a)·Rx(alpha), as plain 4×4 matrices.
fn dh_product(rows: &[Row], q: &[f64]) -> Matrix4<f64> {
    let h0 = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0);
    let mut t = Matrix4::identity();
    t.fixed_view_mut::<3, 3>(0, 0).copy_from(&h0);
    for (&(a, d, alpha, offset), &qi) in rows.iter().zip(q) {
        let (st, ct) = (qi + offset.to_radians()).sin_cos();
        let (sa, ca) = alpha.to_radians().sin_cos();
        #[rustfmt::skip]
        let link = Matrix4::new(
            ct, -st * ca,  st * sa, a * ct,
            st,  ct * ca, -ct * sa, a * st,
            0.0,      sa,       ca,      d,
            0.0,     0.0,      0.0,    1.0,
        );
        t *= link;
    }
    t
}

fn variables(robot: &Robot, names: &[&str]) -> Vec<usize> {
    names.iter().map(|n| robot.variable_index(n).unwrap_or_else(|e| panic!("{e}"))).collect()
}

fn side_joints(side: &str) -> Vec<String> {
    ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_prosup", "wrist_pitch", "wrist_yaw"]
        .iter()
        .map(|j| format!("{side}_{j}"))
        .collect()
}

fn assert_matches_dh(robot: &Robot, end: &str, rows: &[Row], joint_names: &[&str], seed: u64) {
    let chain = Chain::new(robot, "root_link", end).expect("chain");
    assert_eq!(chain.len(), joint_names.len(), "{end}: joints on the chain");
    let vars = variables(robot, joint_names);
    let mut rng = rng(seed);
    for _ in 0..500 {
        let q = robot.random_positions(&mut rng);
        let dh_q: Vec<f64> = vars.iter().map(|&v| q[v]).collect();
        let expected = dh_product(rows, &dh_q);
        let actual = chain.forward(&q).expect("fk").to_homogeneous();
        let position_error = (actual.fixed_view::<3, 1>(0, 3) - expected.fixed_view::<3, 1>(0, 3)).norm();
        let rotation_error = (actual.fixed_view::<3, 3>(0, 0) - expected.fixed_view::<3, 3>(0, 0)).norm();
        assert!(position_error < 1e-9, "{end}: position differs from the DH product by {position_error} m");
        assert!(rotation_error < 1e-9, "{end}: rotation differs from the DH product by {rotation_error}");
    }
}

#[test]
fn arm_chains_equal_the_ikin_dh_product() {
    let robot = bundled_robot(false);
    for (side, rows, seed) in [("r", RIGHT_ARM, 1), ("l", LEFT_ARM, 2)] {
        let all: Vec<Row> = TORSO.iter().chain(rows.iter()).copied().collect();
        let arm = side_joints(side);
        let mut names = vec!["torso_pitch", "torso_roll", "torso_yaw"];
        names.extend(arm.iter().map(String::as_str));
        assert_matches_dh(&robot, &format!("{side}_hand"), &all, &names, seed);
    }
}

#[test]
fn eye_chains_equal_the_ikin_dh_product() {
    let robot = bundled_robot(false);
    for (side, tilt_d, seed) in [("l", -0.034, 3), ("r", 0.034, 4)] {
        let all: Vec<Row> = TORSO.iter().chain(eye_rows(tilt_d).iter()).copied().collect();
        let pan = format!("{side}_eye_pan");
        let names =
            ["torso_pitch", "torso_roll", "torso_yaw", "neck_pitch", "neck_roll", "neck_yaw", "eyes_tilt", &pan];
        assert_matches_dh(&robot, &format!("{side}_eye_camera"), &all, &names, seed);
    }
}

#[test]
fn eyes_at_zero_sit_where_icub_has_them_68_mm_apart() {
    let robot = bundled_robot(false);
    let q = vec![0.0; robot.dof()];
    let eye =
        |name: &str| Chain::new(&robot, "root_link", name).and_then(|c| c.forward(&q)).expect("fk").translation.vector;
    let (left, right) = (eye("l_eye_camera"), eye("r_eye_camera"));
    assert!(((left - right).norm() - 0.068).abs() < 1e-9, "baseline {}", (left - right).norm());
    for (p, y) in [(left, -0.034), (right, 0.034)] {
        assert!((p - Vector3::new(-0.0564, y, 0.3468)).norm() < 1e-3, "eye at {p:?}");
    }
    // OpenCV axes: z forward (−x of the root), x right (+y), y down (−z).
    let rotation = Chain::new(&robot, "root_link", "l_eye_camera").and_then(|c| c.forward(&q)).expect("fk").rotation;
    assert!((rotation * Vector3::z() - Vector3::new(-1.0, 0.0, 0.0)).norm() < 1e-9);
    assert!((rotation * Vector3::x() - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-9);
}

#[test]
fn left_arm_mirrors_the_right_arm_for_equal_joint_angles() {
    let robot = bundled_robot(false);
    let mut rng = rng(5);
    let right = Chain::new(&robot, "root_link", "r_hand").expect("chain");
    let left = Chain::new(&robot, "root_link", "l_hand").expect("chain");
    let (r_vars, l_vars) = (
        variables(&robot, &side_joints("r").iter().map(String::as_str).collect::<Vec<_>>()),
        variables(&robot, &side_joints("l").iter().map(String::as_str).collect::<Vec<_>>()),
    );
    let torso = variables(&robot, &["torso_pitch", "torso_roll", "torso_yaw"]);
    for _ in 0..200 {
        let mut q = robot.random_positions(&mut rng);
        for &t in &torso {
            q[t] = 0.0; // torso roll and yaw are not mirror-symmetric
        }
        for (&r, &l) in r_vars.iter().zip(&l_vars) {
            q[l] = q[r];
        }
        let (pr, pl) =
            (right.forward(&q).expect("fk").translation.vector, left.forward(&q).expect("fk").translation.vector);
        assert!((pl - Vector3::new(pr.x, -pr.y, pr.z)).norm() < 1e-9, "right {pr:?} left {pl:?}");
    }
}

/// Central finite differences of a chain's pose: [v; ω] per joint, in the base frame.
fn numeric_jacobian(chain: &Chain, q: &[f64]) -> Vec<[f64; 6]> {
    let h = 1e-6;
    chain
        .variables()
        .map(|v| {
            let at = |delta: f64| {
                let mut q = q.to_vec();
                q[v] += delta;
                chain.forward(&q).expect("fk")
            };
            let (plus, minus): (Isometry3<f64>, Isometry3<f64>) = (at(h), at(-h));
            let linear = (plus.translation.vector - minus.translation.vector) / (2.0 * h);
            let angular = (plus.rotation * minus.rotation.inverse()).scaled_axis() / (2.0 * h);
            [linear.x, linear.y, linear.z, angular.x, angular.y, angular.z]
        })
        .collect()
}

fn assert_jacobian_close(analytic: &nalgebra::Matrix6xX<f64>, numeric: &[[f64; 6]], what: &str) {
    for (k, column) in numeric.iter().enumerate() {
        for r in 0..6 {
            let error = (analytic[(r, k)] - column[r]).abs();
            assert!(
                error < 1e-6,
                "{what}: J[{r},{k}] = {} but finite differences give {}",
                analytic[(r, k)],
                column[r]
            );
        }
    }
}

#[test]
fn jacobians_equal_central_differences_in_the_base_and_camera_frames() {
    let robot = bundled_robot(false);
    let profile = bodyschema_tests::bundled_profile(&robot);
    let camera = profile.camera("left").expect("left camera");
    let root_to_hand = Chain::new(&robot, "root_link", "r_hand").expect("chain");
    // From the camera through neck and torso to the hand: joints run backwards on the way up.
    let camera_to_hand = Chain::from_camera(&robot, camera, "r_hand").expect("chain");
    let root_to_camera = Chain::from_camera(&robot, camera, "root_link").expect("chain");
    assert!(camera_to_hand.len() > root_to_hand.len() - 3, "the camera chain runs through the neck");
    let mut rng = rng(6);
    for _ in 0..100 {
        let q = robot.random_positions(&mut rng);
        assert_jacobian_close(
            &root_to_hand.jacobian(&q).expect("J"),
            &numeric_jacobian(&root_to_hand, &q),
            "root -> r_hand",
        );
        assert_jacobian_close(
            &camera_to_hand.jacobian(&q).expect("J"),
            &numeric_jacobian(&camera_to_hand, &q),
            "camera -> r_hand",
        );

        // The root-based Jacobian re-expressed in the camera frame gives the camera-frame
        // velocity of the hand due to the arm joints (the camera does not move with them).
        let camera_from_root: Rotation3<f64> = root_to_camera.forward(&q).expect("fk").rotation.to_rotation_matrix();
        let mut in_camera = root_to_hand.jacobian(&q).expect("J");
        express_in(&mut in_camera, &camera_from_root);
        let numeric_in_camera: Vec<[f64; 6]> = numeric_jacobian(&root_to_hand, &q)
            .iter()
            .map(|c| {
                let l = camera_from_root * Vector3::new(c[0], c[1], c[2]);
                let a = camera_from_root * Vector3::new(c[3], c[4], c[5]);
                [l.x, l.y, l.z, a.x, a.y, a.z]
            })
            .collect();
        assert_jacobian_close(&in_camera, &numeric_in_camera, "root -> r_hand in the camera frame");
        // The camera chain's arm columns are the same velocities: the arm joints do not move the camera.
        let camera_jacobian = camera_to_hand.jacobian(&q).expect("J");
        let arm_columns: Vec<usize> = root_to_hand.variables().collect();
        for (k, v) in camera_to_hand.variables().enumerate() {
            if let Some(c) = arm_columns.iter().position(|&a| a == v) {
                for r in 0..6 {
                    assert!((camera_jacobian[(r, k)] - in_camera[(r, c)]).abs() < 1e-9, "column of joint {v}");
                }
            }
        }
    }
}

#[test]
fn chains_agree_with_whole_tree_poses_and_evaluate_in_parallel() {
    let robot = bundled_robot(false);
    let chain = Chain::new(&robot, "l_eye_camera", "r_index_tip").expect("chain");
    let configurations: Vec<Vec<f64>> = {
        let mut rng = rng(8);
        (0..256).map(|_| robot.random_positions(&mut rng)).collect()
    };
    let (eye, tip) = (robot.link_index("l_eye_camera").expect("link"), robot.link_index("r_index_tip").expect("link"));
    let mut bodies = vec![Isometry3::identity(); robot.body_count()];
    let serial: Vec<Isometry3<f64>> = configurations.iter().map(|q| chain.forward(q).expect("fk")).collect();
    for (q, pose) in configurations.iter().zip(&serial) {
        robot.body_poses(q, &mut bodies).expect("tree");
        let expected = robot.link_pose(eye, &bodies).inverse() * robot.link_pose(tip, &bodies);
        assert!((expected.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-12);
    }
    let parallel: Vec<Isometry3<f64>> = configurations.par_iter().map(|q| chain.forward(q).expect("fk")).collect();
    assert_eq!(serial, parallel, "same inputs give bit-identical poses on any thread");
}

#[test]
fn forward_kinematics_agree_with_the_k_crate() {
    let urdf = bodyschema_tests::workspace_root().join(bodyschema_model::BUNDLED_URDF);
    let oracle: k::Chain<f64> = k::Chain::from_urdf_file(&urdf).expect("k loads the bundled URDF");
    let robot = bundled_robot(false);
    let chain = Chain::new(&robot, "root_link", "r_index_tip").expect("chain");
    let oracle_names: Vec<String> = oracle.iter_joints().filter(|j| j.is_movable()).map(|j| j.name.clone()).collect();
    let mut rng = rng(9);
    for _ in 0..50 {
        let q = robot.random_positions(&mut rng);
        let oracle_q: Vec<f64> = oracle_names.iter().map(|n| q[robot.variable_index(n).expect("joint")]).collect();
        oracle.set_joint_positions_clamped(&oracle_q);
        oracle.update_transforms();
        let node = oracle.find_link("r_index_tip").expect("k has the fingertip");
        let world = node.world_transform().expect("updated");
        let ours = chain.forward(&q).expect("fk").translation.vector;
        let theirs = world.translation.vector;
        let error = ((ours.x - theirs.x).powi(2) + (ours.y - theirs.y).powi(2) + (ours.z - theirs.z).powi(2)).sqrt();
        assert!(error < 1e-6, "fingertip differs from the k crate by {error} m");
    }
}
