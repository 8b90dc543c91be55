//! The whole kinematic tree, derived from the DH tables.
//!
//! DH → URDF: the link after revolute joint i is DH frame i−1 turned by Rz(q_i), so every
//! revolute joint turns about its own z, its origin is F of the previous row (H0 for the
//! first joint), and a fixed joint with origin F(last row) leads to a chain's end frame.

use nalgebra::{IsometryMatrix3, Vector3};

use crate::dh::{self, DhRow};
use crate::hand;
use crate::robot::Robot;

pub(crate) const ROOT: &str = "root_link";

/// One arm: the prefix of its names, the sign of the thumb side in its palm frame, and its rows.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Side {
    pub(crate) prefix: &'static str,
    pub(crate) thumb_sign: f64,
    torso_yaw: DhRow,
    arm: [DhRow; 7],
}

pub(crate) const RIGHT: Side =
    Side { prefix: "r", thumb_sign: -1.0, torso_yaw: dh::TORSO_YAW_RIGHT_ARM, arm: dh::RIGHT_ARM };
pub(crate) const LEFT: Side =
    Side { prefix: "l", thumb_sign: 1.0, torso_yaw: dh::TORSO_YAW_LEFT_ARM, arm: dh::LEFT_ARM };

/// The arm's joints and the links they move, in DH order (without the side prefix).
pub(crate) const ARM_JOINTS: [&str; 7] =
    ["shoulder_pitch", "shoulder_roll", "shoulder_yaw", "elbow", "wrist_prosup", "wrist_pitch", "wrist_yaw"];
pub(crate) const ARM_LINKS: [&str; 7] =
    ["shoulder_1", "shoulder_2", "upper_arm", "elbow_1", "forearm", "wrist_1", "wrist_2"];

/// Builds the tree: torso, both arms with hands, neck, head and eyes.
pub(crate) fn robot() -> Robot {
    let mut robot = Robot::new(ROOT);
    // Torso yaw's constant part differs per chain; the chest is the frame it turns, so the
    // yaw row passed here only lends its limits (the same in all three chains).
    dh_chain(
        &mut robot,
        ROOT,
        dh::h0(),
        &[
            ("torso_pitch", "torso_1", dh::TORSO_PITCH),
            ("torso_roll", "torso_2", dh::TORSO_ROLL),
            ("torso_yaw", "chest", dh::TORSO_YAW_EYES),
        ],
    );

    for side in [RIGHT, LEFT] {
        let p = side.prefix;
        let names: Vec<(String, String, DhRow)> =
            (0..7).map(|i| (format!("{p}_{}", ARM_JOINTS[i]), format!("{p}_{}", ARM_LINKS[i]), side.arm[i])).collect();
        let rows: Vec<(&str, &str, DhRow)> = names.iter().map(|(j, l, r)| (j.as_str(), l.as_str(), *r)).collect();
        let (wrist, hand_origin) = dh_chain(&mut robot, "chest", side.torso_yaw.fixed_part(), &rows);
        robot.fixed(&format!("{p}_hand_joint"), &wrist, &format!("{p}_hand"), hand_origin);
        hand::add_hand(&mut robot, p, side.thumb_sign);
    }

    let (head, tilt_origin) = dh_chain(
        &mut robot,
        "chest",
        dh::TORSO_YAW_EYES.fixed_part(),
        &[
            ("neck_pitch", "neck_1", dh::NECK[0]),
            ("neck_roll", "neck_2", dh::NECK[1]),
            ("neck_yaw", "head", dh::NECK[2]),
        ],
    );
    // The tilt turns both eyes; only its constant part (which eye) differs.
    robot.revolute("eyes_tilt", &head, "eyes_tilt_link", tilt_origin, Vector3::z(), dh::RIGHT_EYE_TILT.limits_rad());
    for (p, tilt, pan) in [("l", dh::LEFT_EYE_TILT, dh::LEFT_EYE_PAN), ("r", dh::RIGHT_EYE_TILT, dh::RIGHT_EYE_PAN)] {
        let eye = format!("{p}_eye");
        let (eye, camera_origin) =
            dh_chain(&mut robot, "eyes_tilt_link", tilt.fixed_part(), &[(&format!("{p}_eye_pan"), &eye, pan)]);
        robot.fixed(&format!("{p}_eye_camera_joint"), &eye, &format!("{p}_eye_camera"), camera_origin);
    }
    robot
}

/// Adds the revolute joints `(joint, child link, row)` of a DH chain below `parent`, the first
/// at `first_origin`. Returns the last link and F of the last row (the chain's end frame in it).
fn dh_chain(
    robot: &mut Robot,
    parent: &str,
    first_origin: IsometryMatrix3<f64>,
    rows: &[(&str, &str, DhRow)],
) -> (String, IsometryMatrix3<f64>) {
    let mut parent = parent.to_owned();
    let mut origin = first_origin;
    for (joint, link, row) in rows {
        robot.revolute(joint, &parent, link, origin, Vector3::z(), row.limits_rad());
        origin = row.fixed_part();
        parent = (*link).to_owned();
    }
    (parent, origin)
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use nalgebra::{Rotation3, Translation3, Vector3};

    use super::*;

    /// A tiny deterministic generator: tests need varied angles, not statistics.
    fn angles(seed: u64, n: usize) -> Vec<f64> {
        let mut state = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 3.0
            })
            .collect()
    }

    /// H0 · Π Rz(q_i) · F_i, the iKin forward kinematics.
    fn dh_product(rows: &[DhRow], q: &[f64]) -> IsometryMatrix3<f64> {
        rows.iter().zip(q).fold(dh::h0(), |pose, (row, qi)| {
            pose * IsometryMatrix3::from_parts(
                Translation3::identity(),
                Rotation3::from_axis_angle(&Vector3::z_axis(), *qi),
            ) * row.fixed_part()
        })
    }

    fn close(a: &IsometryMatrix3<f64>, b: &IsometryMatrix3<f64>) -> bool {
        (a.translation.vector - b.translation.vector).norm() < 1e-12
            && (a.rotation.matrix() - b.rotation.matrix()).norm() < 1e-12
    }

    #[test]
    fn urdf_tree_reproduces_the_dh_chains() {
        let robot = robot();
        for seed in 0..20 {
            let q = angles(seed, 12);
            let named: BTreeMap<&str, f64> = [
                "torso_pitch",
                "torso_roll",
                "torso_yaw",
                "neck_pitch",
                "neck_roll",
                "neck_yaw",
                "eyes_tilt",
                "l_eye_pan",
                "r_eye_pan",
            ]
            .into_iter()
            .zip(q.iter().copied())
            .collect();
            let arm_q = angles(seed + 100, 7);
            let poses = robot.root_from_links(|joint| {
                if let Some(v) = named.get(joint) {
                    return *v;
                }
                ARM_JOINTS.iter().position(|j| joint.ends_with(j)).map_or(0.0, |i| arm_q[i])
            });
            let torso = [named["torso_pitch"], named["torso_roll"], named["torso_yaw"]];
            for (side, hand) in [(RIGHT, "r_hand"), (LEFT, "l_hand")] {
                let rows: Vec<DhRow> =
                    [dh::TORSO_PITCH, dh::TORSO_ROLL, side.torso_yaw].into_iter().chain(side.arm).collect();
                let qs: Vec<f64> = torso.iter().copied().chain(arm_q.iter().copied()).collect();
                assert!(close(&poses[hand], &dh_product(&rows, &qs)), "{hand} seed {seed}");
            }
            for (tilt, pan, camera) in [
                (dh::LEFT_EYE_TILT, dh::LEFT_EYE_PAN, "l_eye_camera"),
                (dh::RIGHT_EYE_TILT, dh::RIGHT_EYE_PAN, "r_eye_camera"),
            ] {
                let rows = [
                    dh::TORSO_PITCH,
                    dh::TORSO_ROLL,
                    dh::TORSO_YAW_EYES,
                    dh::NECK[0],
                    dh::NECK[1],
                    dh::NECK[2],
                    tilt,
                    pan,
                ];
                let pan_q = named[&*format!("{}_pan", &camera[..5])];
                let qs = [
                    torso[0],
                    torso[1],
                    torso[2],
                    named["neck_pitch"],
                    named["neck_roll"],
                    named["neck_yaw"],
                    named["eyes_tilt"],
                    pan_q,
                ];
                assert!(close(&poses[camera], &dh_product(&rows, &qs)), "{camera} seed {seed}");
            }
        }
    }

    #[test]
    fn rest_pose_matches_the_icub_numbers() {
        let poses = robot().root_from_links(|_| 0.0);
        let at = |link: &str| poses[link].translation.vector;
        for (camera, y) in [("l_eye_camera", -0.034), ("r_eye_camera", 0.034)] {
            assert!((at(camera) - Vector3::new(-0.0564, y, 0.3468)).norm() < 1e-4, "{camera}");
            // OpenCV axes: x right (+y root), y down, z forward (−x root).
            let r = poses[camera].rotation;
            assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-12);
            assert!((r * Vector3::y() + Vector3::z()).norm() < 1e-12);
        }
        for (hand, y) in [("r_hand", 0.0841), ("l_hand", -0.0841)] {
            assert!((at(hand) - Vector3::new(-0.0108, y, -0.1808)).norm() < 1e-4, "{hand}");
            let r = poses[hand].rotation;
            assert!((r * Vector3::x() + Vector3::z()).norm() < 1e-12);
            assert!((r * Vector3::y() - Vector3::x()).norm() < 1e-12);
            assert!((r * Vector3::z() + Vector3::y()).norm() < 1e-12);
        }
    }

    #[test]
    fn palms_face_the_body_and_thumbs_point_forward_at_rest() {
        let robot = robot();
        let rest = robot.root_from_links(|_| 0.0);
        for p in ["r", "l"] {
            let palm = rest[&format!("{p}_palm")];
            let body_side = -palm.translation.vector.y.signum();
            // Fingers down, palm face towards the body.
            assert!((palm.rotation * Vector3::x() + Vector3::z()).norm() < 1e-12, "{p}");
            assert!((palm.rotation * Vector3::z() - body_side * Vector3::y()).norm() < 1e-12, "{p}");
            // The thumb tip lies forward (−x root) of the thumb base, and of the fingers.
            let thumb_base = rest[&format!("{p}_thumb_0")].translation.vector;
            let thumb_tip = rest[&format!("{p}_thumb_tip")].translation.vector;
            let index_tip = rest[&format!("{p}_index_tip")].translation.vector;
            assert!(thumb_tip.x < thumb_base.x - 0.03, "{p} thumb {thumb_tip:?} from {thumb_base:?}");
            assert!(thumb_tip.x < index_tip.x - 0.02, "{p}");
            // The index finger is on the thumb side of the little finger.
            let little_tip = rest[&format!("{p}_little_tip")].translation.vector;
            assert!(index_tip.x < little_tip.x - 0.03, "{p}");
            // Flexing curls the index tip towards the body; opposing swings the thumb tip there too.
            let flexed = robot.root_from_links(|j| {
                if j.starts_with(&format!("{p}_index_")) && !j.ends_with("abduction") { 0.8 } else { 0.0 }
            });
            let flexed_tip = flexed[&format!("{p}_index_tip")].translation.vector;
            assert!((flexed_tip.y - index_tip.y) * body_side > 0.01, "{p}");
            let opposed = robot.root_from_links(|j| if j == format!("{p}_thumb_oppose") { 1.2 } else { 0.0 });
            let opposed_tip = opposed[&format!("{p}_thumb_tip")].translation.vector;
            assert!((opposed_tip.y - thumb_tip.y) * body_side > 0.01, "{p}");
            // Positive abduction spreads the index towards the thumb (forward), the little away.
            let spread = robot.root_from_links(|j| if j.ends_with("_abduction") { 0.3 } else { 0.0 });
            assert!(spread[&format!("{p}_index_tip")].translation.x < index_tip.x - 0.005, "{p}");
            assert!(spread[&format!("{p}_little_tip")].translation.x > little_tip.x + 0.005, "{p}");
        }
    }
}
