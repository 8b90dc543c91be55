//! How an arm port's hand values (the iCub's 9 hand motors, in degrees) drive the URDF hand
//! joints. One table serves both the profile's `[[couplings]]` and the URDF joint limits, so the
//! two cannot disagree: a joint's range is its value's encoder range times the gain.

/// Hand values of an arm port, after the 7 arm joints, with their encoder limits (deg).
/// Names get the side prefix (`r_`, `l_`).
pub(crate) const HAND_VALUES: [(&str, f64, f64); 9] = [
    ("hand_finger", 0.0, 60.0),
    ("thumb_oppose", 10.0, 90.0),
    ("thumb_proximal", 0.0, 90.0),
    ("thumb_distal", 0.0, 180.0),
    ("index_proximal", 0.0, 90.0),
    ("index_distal", 0.0, 180.0),
    ("middle_proximal", 0.0, 90.0),
    ("middle_distal", 0.0, 180.0),
    ("pinky", 0.0, 250.0),
];

/// (URDF joint, hand value, gain): joint = gain · value. Where the joint and the value share a
/// name the profile needs no coupling (a value named like a joint drives it 1:1).
pub(crate) const HAND_COUPLINGS: [(&str, &str, f64); 19] = [
    ("index_abduction", "hand_finger", 1.0 / 3.0),
    ("ring_abduction", "hand_finger", 1.0 / 3.0),
    ("little_abduction", "hand_finger", 2.0 / 3.0),
    ("thumb_oppose", "thumb_oppose", 1.0),
    ("thumb_proximal", "thumb_proximal", 1.0),
    ("thumb_distal_1", "thumb_distal", 0.5),
    ("thumb_distal_2", "thumb_distal", 0.5),
    ("index_1", "index_proximal", 1.0),
    ("index_2", "index_distal", 0.5),
    ("index_3", "index_distal", 0.5),
    ("middle_1", "middle_proximal", 1.0),
    ("middle_2", "middle_distal", 0.5),
    ("middle_3", "middle_distal", 0.5),
    ("ring_1", "pinky", 1.0 / 3.0),
    ("ring_2", "pinky", 1.0 / 3.0),
    ("ring_3", "pinky", 1.0 / 3.0),
    ("little_1", "pinky", 1.0 / 3.0),
    ("little_2", "pinky", 1.0 / 3.0),
    ("little_3", "pinky", 1.0 / 3.0),
];

/// Limits (rad) of the URDF hand joint `joint` (no side prefix): its value's encoder limits
/// times the gain. `None` for a name that is not a hand joint.
pub(crate) fn hand_joint_limits(joint: &str) -> Option<(f64, f64)> {
    let &(_, value, gain) = HAND_COUPLINGS.iter().find(|(j, _, _)| *j == joint)?;
    let &(_, lo, hi) = HAND_VALUES.iter().find(|(v, _, _)| *v == value)?;
    // Every gain is positive, so the order of the limits is kept.
    Some(((lo * gain).to_radians(), (hi * gain).to_radians()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_hand_value_drives_some_joint_and_every_joint_is_listed_once() {
        for (value, _, _) in HAND_VALUES {
            assert!(HAND_COUPLINGS.iter().any(|(_, v, _)| *v == value), "{value} unused");
        }
        for (i, (joint, _, _)) in HAND_COUPLINGS.iter().enumerate() {
            assert!(!HAND_COUPLINGS[..i].iter().any(|(j, _, _)| j == joint), "{joint} twice");
        }
    }

    #[test]
    fn limits_are_encoder_limits_times_gain() {
        let deg = |r: f64| r.to_degrees();
        let (lo, hi) = hand_joint_limits("little_1").map(|(a, b)| (deg(a), deg(b))).unwrap_or_default();
        assert!(lo.abs() < 1e-12 && (hi - 250.0 / 3.0).abs() < 1e-9);
        let (lo, hi) = hand_joint_limits("thumb_oppose").map(|(a, b)| (deg(a), deg(b))).unwrap_or_default();
        assert!((lo - 10.0).abs() < 1e-9 && (hi - 90.0).abs() < 1e-9);
        assert!(hand_joint_limits("r_elbow").is_none());
    }
}
