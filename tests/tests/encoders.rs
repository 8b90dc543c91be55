//! The bundled robot's encoder mapping: iCub's head, torso and arm ports, with the coupled
//! eye pans (left = version + vergence/2, right = version − vergence/2) and hand tendons.

use bodyschema_model::RobotProfile;
use bodyschema_tests::{bundled_robot, workspace_root};

fn profile(robot: &bodyschema_model::Robot) -> RobotProfile {
    RobotProfile::load(&workspace_root().join("meshes/icub-like/profile.toml"), robot)
        .expect("the bundled profile loads")
}

#[test]
fn the_head_port_drives_coupled_eye_pans() {
    let robot = bundled_robot(false);
    let profile = profile(&robot);
    let mut q = robot.home_positions();
    // [neck_pitch, neck_roll, neck_yaw, eyes_tilt, eyes_version, eyes_vergence] in degrees.
    profile.encoders.apply("head", &[-10.0, 5.0, 20.0, 3.0, 12.0, 30.0], &mut q).expect("apply");
    let deg = |joint: &str| q[robot.variable_index(joint).expect("joint")].to_degrees();
    assert!((deg("l_eye_pan") - 27.0).abs() < 1e-9, "left pan {}", deg("l_eye_pan"));
    assert!((deg("r_eye_pan") + 3.0).abs() < 1e-9, "right pan {}", deg("r_eye_pan"));
    assert!((deg("neck_pitch") + 10.0).abs() < 1e-9 && (deg("neck_yaw") - 20.0).abs() < 1e-9);
    assert!((deg("eyes_tilt") - 3.0).abs() < 1e-9);

    // And back: the readings that produce this configuration.
    let readings = profile.encoders.encode("head", &q).expect("encode");
    for (got, want) in readings.iter().zip([-10.0, 5.0, 20.0, 3.0, 12.0, 30.0]) {
        assert!((got - want).abs() < 1e-9, "{readings:?}");
    }
}

#[test]
fn the_torso_and_arm_ports_follow_icub_order_and_the_hand_values_drive_the_fingers() {
    let robot = bundled_robot(false);
    let profile = profile(&robot);
    let mut q = robot.home_positions();
    profile.encoders.apply("torso", &[10.0, -5.0, 20.0], &mut q).expect("torso");
    let deg = |q: &[f64], joint: &str| q[robot.variable_index(joint).expect("joint")].to_degrees();
    assert!((deg(&q, "torso_yaw") - 10.0).abs() < 1e-9 && (deg(&q, "torso_pitch") - 20.0).abs() < 1e-9);

    let arm = [-30.0, 40.0, 10.0, 50.0, 0.0, -10.0, 5.0, 30.0, 40.0, 20.0, 60.0, 45.0, 90.0, 10.0, 20.0, 150.0];
    profile.encoders.apply("right_arm", &arm, &mut q).expect("arm");
    assert!((deg(&q, "r_shoulder_pitch") + 30.0).abs() < 1e-9 && (deg(&q, "r_elbow") - 50.0).abs() < 1e-9);
    assert!((deg(&q, "r_wrist_yaw") - 5.0).abs() < 1e-9);
    // Every hand joint moved by its coupling, and the readings round-trip.
    let left_alone = robot.home_positions();
    let hand_joints: Vec<&str> = robot
        .variable_names()
        .filter(|n| {
            n.starts_with("r_")
                && (n.contains("thumb")
                    || n.contains("index")
                    || n.contains("middle")
                    || n.contains("ring")
                    || n.contains("little"))
        })
        .collect();
    assert!(hand_joints.len() >= 12, "hand joints: {hand_joints:?}");
    for joint in &hand_joints {
        assert_ne!(deg(&q, joint), deg(&left_alone, joint), "{joint} did not follow the hand encoders");
    }
    let readings = profile.encoders.encode("right_arm", &q).expect("encode");
    for (got, want) in readings.iter().zip(arm) {
        assert!((got - want).abs() < 1e-6, "{readings:?}");
    }
}
