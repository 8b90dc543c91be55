//! Where the bundled robot's simulated sets babble: the head's and the right arm's encoder
//! values of the reach pose, the babbling's amplitudes, and the true offsets a set has when
//! none are given.

/// The default true offsets of the bundled robot's right arm (degrees), in the order of
/// the profile's calibrated joints.
pub const DEFAULT_OFFSETS_DEG: [(&str, f64); 7] = [
    ("r_shoulder_pitch", -10.0),
    ("r_shoulder_roll", -10.0),
    ("r_shoulder_yaw", 6.0),
    ("r_elbow", -7.0),
    ("r_wrist_prosup", -1.0),
    ("r_wrist_pitch", -20.0),
    ("r_wrist_yaw", 7.0),
];

/// Where the head looks and the arm babbles: the right hand in front of both eyes. The
/// head's values are iCub's port order: neck pitch, roll, yaw, eyes' tilt, version, vergence.
pub const HEAD_PORT_DEG: [f64; 6] = [-25.0, 0.0, -20.0, -10.0, 0.0, 5.0];
/// The right arm's seven joints (shoulder pitch to wrist yaw) in the reach pose (degrees).
pub const ARM_DEG: [f64; 7] = [-50.0, 25.0, 30.0, 70.0, -20.0, -10.0, 0.0];
/// The rest of the right_arm port: the hand's nine values (degrees).
pub const HAND_PORT_DEG: [f64; 9] = [10.0, 30.0, 10.0, 20.0, 30.0, 20.0, 30.0, 20.0, 40.0];

/// The babbling's amplitude per arm joint (degrees, shoulder pitch to wrist yaw): the wrist
/// turns furthest, because a wrist offset shows only in how the hand turns.
pub const BABBLING_AMPLITUDE_DEG: [f64; 7] = [20.0, 15.0, 20.0, 20.0, 30.0, 20.0, 15.0];
