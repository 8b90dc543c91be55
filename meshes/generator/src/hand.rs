//! The hand below `{side}_hand`: a palm frame and five digits, dimensioned after the iCub hand.
//!
//! Palm frame: x towards the fingers, z out of the palm face (palmar), y = z × x. `s` is the
//! sign of y on the thumb side: −1 for the right hand, +1 for the left, so that the two hands
//! are mirror images about the palm's x-z plane with the same joint angles.

use nalgebra::{IsometryMatrix3, Rotation3, Translation3, Vector3};

use crate::couplings::hand_joint_limits;
use crate::dh::{rot_x_deg, rot_z_deg};
use crate::robot::Robot;

/// One digit's three phalanges and how thick it is.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Digit {
    pub(crate) name: &'static str,
    /// Joint names (without side prefix) of the proximal, middle and distal flexions.
    pub(crate) flexions: [&'static str; 3],
    /// Phalanx lengths (m), knuckle to knuckle, the last to the very tip.
    pub(crate) phalanges: [f64; 3],
    /// Half-width at the knuckle; the digit tapers to 3/4 of it at the tip.
    pub(crate) base_radius: f64,
}

/// A finger: where it leaves the palm and whether it spreads.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Finger {
    pub(crate) digit: Digit,
    /// Knuckle in the palm frame, with y measured towards the thumb (palm y = s · knuckle[1]).
    pub(crate) knuckle: [f64; 3],
    /// +1: positive abduction turns the finger towards the thumb, −1: away from it;
    /// `None`: the middle finger, which does not spread.
    pub(crate) abduction: Option<f64>,
}

/// The knuckles sit mid-thickness of the palm, at its distal edge.
const KNUCKLE_Z: f64 = -0.012;

pub(crate) const FINGERS: [Finger; 4] = [
    Finger {
        digit: Digit {
            name: "index",
            flexions: ["index_1", "index_2", "index_3"],
            phalanges: [0.026, 0.020, 0.017],
            base_radius: 0.008,
        },
        knuckle: [0.025, 0.019, KNUCKLE_Z],
        abduction: Some(1.0),
    },
    Finger {
        digit: Digit {
            name: "middle",
            flexions: ["middle_1", "middle_2", "middle_3"],
            phalanges: [0.028, 0.022, 0.018],
            base_radius: 0.008,
        },
        knuckle: [0.026, 0.0, KNUCKLE_Z],
        abduction: None,
    },
    Finger {
        digit: Digit {
            name: "ring",
            flexions: ["ring_1", "ring_2", "ring_3"],
            phalanges: [0.026, 0.020, 0.017],
            base_radius: 0.008,
        },
        knuckle: [0.025, -0.017, KNUCKLE_Z],
        abduction: Some(-1.0),
    },
    Finger {
        digit: Digit {
            name: "little",
            flexions: ["little_1", "little_2", "little_3"],
            phalanges: [0.021, 0.016, 0.015],
            base_radius: 0.0072,
        },
        knuckle: [0.022, -0.032, KNUCKLE_Z],
        abduction: Some(-1.0),
    },
];

pub(crate) const THUMB: Digit = Digit {
    name: "thumb",
    flexions: ["thumb_proximal", "thumb_distal_1", "thumb_distal_2"],
    phalanges: [0.026, 0.022, 0.020],
    base_radius: 0.0085,
};
/// The opposition axis (along palm x) passes here, y towards the thumb, near the heel of the palm.
pub(crate) const THUMB_BASE: [f64; 3] = [-0.025, 0.028, -0.008];
/// From the opposition axis out to the proximal flexion, towards the thumb side.
pub(crate) const THUMB_METACARPAL: f64 = 0.010;
/// The thumb leaves the palm this far from +x towards the thumb side (deg).
const THUMB_SPLAY_DEG: f64 = 50.0;

/// Radii (width, thickness) of a digit `fraction` of the way from knuckle to tip.
pub(crate) fn digit_radii(digit: &Digit, fraction: f64) -> (f64, f64) {
    let width = digit.base_radius * (1.0 - 0.25 * fraction);
    (width, 0.85 * width)
}

/// The fingertip frame in the distal phalanx: the centre of the pad, on the palmar surface
/// under the centre of the rounded tip (to the micrometre, so the URDF prints it cleanly).
pub(crate) fn tip_point(digit: &Digit) -> Vector3<f64> {
    let (width, thickness) = digit_radii(digit, 1.0);
    Vector3::new(digit.phalanges[2] - width, 0.0, thickness).map(|c| (c * 1e6).round() / 1e6)
}

fn translation(x: f64, y: f64, z: f64) -> IsometryMatrix3<f64> {
    IsometryMatrix3::from_parts(Translation3::new(x, y, z), Rotation3::identity())
}

/// Adds `{p}_palm` and the digits below the existing link `{p}_hand`.
pub(crate) fn add_hand(robot: &mut Robot, p: &str, s: f64) {
    let hand = format!("{p}_hand");
    let palm = format!("{p}_palm");
    // iKin's right hand frame already is the palm frame. The left one mirrors the arm but keeps
    // the right-handed DH frame, so its z leaves the back of the hand: turn it about x.
    let hand_from_palm = if s < 0.0 {
        IsometryMatrix3::identity()
    } else {
        IsometryMatrix3::from_parts(Translation3::identity(), rot_x_deg(180.0))
    };
    robot.fixed(&format!("{p}_palm_joint"), &hand, &palm, hand_from_palm);

    for finger in &FINGERS {
        let [x, y, z] = finger.knuckle;
        let knuckle = translation(x, s * y, z);
        let name = finger.digit.name;
        match finger.abduction {
            Some(towards_thumb) => {
                let spread = format!("{p}_{name}_0");
                let axis = Vector3::new(0.0, 0.0, s * towards_thumb);
                robot.revolute(
                    &format!("{p}_{name}_abduction"),
                    &palm,
                    &spread,
                    knuckle,
                    axis,
                    limits(&format!("{name}_abduction")),
                );
                add_phalanges(robot, p, &finger.digit, &spread, IsometryMatrix3::identity());
            }
            None => add_phalanges(robot, p, &finger.digit, &palm, knuckle),
        }
    }

    let [x, y, z] = THUMB_BASE;
    let opposed = format!("{p}_thumb_0");
    // Axis s·x: opposition lifts the thumb out of the palm plane towards the palm side.
    robot.revolute(
        &format!("{p}_thumb_oppose"),
        &palm,
        &opposed,
        translation(x, s * y, z),
        Vector3::new(s, 0.0, 0.0),
        limits("thumb_oppose"),
    );
    let splay =
        IsometryMatrix3::from_parts(Translation3::new(0.0, s * THUMB_METACARPAL, 0.0), rot_z_deg(s * THUMB_SPLAY_DEG));
    add_phalanges(robot, p, &THUMB, &opposed, splay);
}

/// The three flexion joints of a digit, each about −y so that positive flexion curls the tip
/// towards +z (the palm side), then the fixed fingertip.
fn add_phalanges(robot: &mut Robot, p: &str, digit: &Digit, parent: &str, first_origin: IsometryMatrix3<f64>) {
    let mut parent = parent.to_owned();
    let mut origin = first_origin;
    for (k, (joint, length)) in digit.flexions.iter().zip(digit.phalanges).enumerate() {
        let link = format!("{p}_{}_{}", digit.name, k + 1);
        robot.revolute(&format!("{p}_{joint}"), &parent, &link, origin, -Vector3::y(), limits(joint));
        origin = translation(length, 0.0, 0.0);
        parent = link;
    }
    let tip = tip_point(digit);
    robot.fixed(
        &format!("{p}_{}_tip_joint", digit.name),
        &parent,
        &format!("{p}_{}_tip", digit.name),
        translation(tip.x, tip.y, tip.z),
    );
}

fn limits(joint: &str) -> (f64, f64) {
    hand_joint_limits(joint).expect("every hand joint is in the coupling table")
}
