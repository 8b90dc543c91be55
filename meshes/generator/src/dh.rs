//! The iCub kinematics, as the standard-DH tables of iKin (iCub v2: `iCubArm`, `iCubEye` in
//! `iKin/src/iKinFwd.cpp` of icub-main). These numbers are facts about the robot, copied, not
//! designed: everything else in this crate is derived from them.
//!
//! A row is (a [m], d [m], alpha [deg], offset [deg], limits [deg]); the row's transform is
//! Rz(q + offset) · Tz(d) · Tx(a) · Rx(alpha). Every chain starts at the root frame (x back,
//! y right, z up) through the base rotation [`H0`].

use nalgebra::{IsometryMatrix3, Matrix3, Rotation3, Translation3, Vector3};

/// One standard-DH row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct DhRow {
    pub(crate) a: f64,
    pub(crate) d: f64,
    pub(crate) alpha_deg: f64,
    pub(crate) offset_deg: f64,
    pub(crate) min_deg: f64,
    pub(crate) max_deg: f64,
}

const fn row(a: f64, d: f64, alpha_deg: f64, offset_deg: f64, min_deg: f64, max_deg: f64) -> DhRow {
    DhRow { a, d, alpha_deg, offset_deg, min_deg, max_deg }
}

/// Torso pitch and roll, shared by every chain.
pub(crate) const TORSO_PITCH: DhRow = row(0.032, 0.0, 90.0, 0.0, -22.0, 84.0);
pub(crate) const TORSO_ROLL: DhRow = row(0.0, -0.0055, 90.0, -90.0, -39.0, 39.0);
/// Torso yaw is one physical joint; only its constant part differs per chain.
pub(crate) const TORSO_YAW_RIGHT_ARM: DhRow = row(-0.0233647, -0.1433, 90.0, -105.0, -59.0, 59.0);
pub(crate) const TORSO_YAW_LEFT_ARM: DhRow = row(0.0233647, -0.1433, -90.0, 105.0, -59.0, 59.0);
pub(crate) const TORSO_YAW_EYES: DhRow = row(0.0, -0.2233, -90.0, -90.0, -59.0, 59.0);

/// Shoulder pitch, roll, yaw, elbow, wrist prosup, pitch, yaw.
pub(crate) const RIGHT_ARM: [DhRow; 7] = [
    row(0.0, -0.10774, 90.0, -90.0, -95.5, 5.0),
    row(0.0, 0.0, -90.0, -90.0, 0.0, 160.8),
    row(-0.015, -0.15228, -90.0, -105.0, -37.0, 100.0),
    row(0.015, 0.0, 90.0, 0.0, 5.5, 106.0),
    row(0.0, -0.1413, 90.0, -90.0, -50.0, 50.0),
    row(0.0, 0.0, 90.0, 90.0, -65.0, 10.0),
    row(0.0625, 0.02598, 0.0, 180.0, -25.0, 25.0),
];
pub(crate) const LEFT_ARM: [DhRow; 7] = [
    row(0.0, 0.10774, -90.0, 90.0, -95.5, 5.0),
    row(0.0, 0.0, 90.0, -90.0, 0.0, 160.8),
    row(0.015, 0.15228, -90.0, 75.0, -37.0, 100.0),
    row(-0.015, 0.0, 90.0, 0.0, 5.5, 106.0),
    row(0.0, 0.1413, 90.0, -90.0, -50.0, 50.0),
    row(0.0, 0.0, 90.0, 90.0, -65.0, 10.0),
    row(0.0625, -0.02598, 0.0, 0.0, -25.0, 25.0),
];

/// Neck pitch, roll, yaw.
pub(crate) const NECK: [DhRow; 3] = [
    row(0.0095, 0.0, 90.0, 90.0, -30.0, 22.0),
    row(0.0, 0.0, -90.0, -90.0, -20.0, 20.0),
    row(-0.0509, 0.08205, -90.0, 90.0, -45.0, 45.0),
];
/// Eye tilt; `d` is +0.034 for the right eye, −0.034 for the left.
pub(crate) const RIGHT_EYE_TILT: DhRow = row(0.0, 0.034, -90.0, 0.0, -30.0, 30.0);
pub(crate) const LEFT_EYE_TILT: DhRow = row(0.0, -0.034, -90.0, 0.0, -30.0, 30.0);
/// Eye pan. iKin gives each eye's pan from version and vergence (left = version + vergence/2,
/// right = version − vergence/2), so the limits follow from version −30..30, vergence 0..45.
pub(crate) const LEFT_EYE_PAN: DhRow = row(0.0, 0.0, 90.0, -90.0, -30.0, 52.5);
pub(crate) const RIGHT_EYE_PAN: DhRow = row(0.0, 0.0, 90.0, -90.0, -52.5, 30.0);

/// The base rotation from the root frame to the first DH frame (zero translation).
pub(crate) fn h0() -> IsometryMatrix3<f64> {
    let m = Matrix3::new(0.0, -1.0, 0.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0);
    IsometryMatrix3::from_parts(Translation3::identity(), Rotation3::from_matrix_unchecked(m))
}

impl DhRow {
    /// The q-independent part F = Rz(offset)·Tz(d)·Tx(a)·Rx(alpha), so the row is Rz(q)·F.
    pub(crate) fn fixed_part(&self) -> IsometryMatrix3<f64> {
        let rz = rot_z_deg(self.offset_deg);
        let rotation = rz * rot_x_deg(self.alpha_deg);
        let translation = rz * Vector3::new(self.a, 0.0, self.d);
        IsometryMatrix3::from_parts(Translation3::from(translation.map(no_negative_zero)), rotation)
    }

    pub(crate) fn limits_rad(&self) -> (f64, f64) {
        (self.min_deg.to_radians(), self.max_deg.to_radians())
    }
}

/// `(cos, sin)` of an angle in degrees, exact (up to correctly rounded square roots) for
/// multiples of 15°, which covers every DH angle above. This keeps printed origins free of
/// 6e-17 noise and identical across platforms' libm.
pub(crate) fn cos_sin_deg(deg: f64) -> (f64, f64) {
    let steps = deg / 15.0;
    if steps.fract() != 0.0 {
        let rad = deg.to_radians();
        return (rad.cos(), rad.sin());
    }
    let (s6, s2, s3) = (6f64.sqrt(), 2f64.sqrt(), 3f64.sqrt());
    // cos and sin of 0°, 15°, ..., 75°.
    let first_quadrant = [
        (1.0, 0.0),
        ((s6 + s2) / 4.0, (s6 - s2) / 4.0),
        (s3 / 2.0, 0.5),
        (s2 / 2.0, s2 / 2.0),
        (0.5, s3 / 2.0),
        ((s6 - s2) / 4.0, (s6 + s2) / 4.0),
    ];
    let k = (steps as i64).rem_euclid(24);
    let (mut c, mut s) = first_quadrant[(k % 6) as usize];
    for _ in 0..k / 6 {
        (c, s) = (-s, c); // another 90°
    }
    (c + 0.0, s + 0.0)
}

pub(crate) fn rot_z_deg(deg: f64) -> Rotation3<f64> {
    let (c, s) = cos_sin_deg(deg);
    Rotation3::from_matrix_unchecked(Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0))
}

pub(crate) fn rot_x_deg(deg: f64) -> Rotation3<f64> {
    let (c, s) = cos_sin_deg(deg);
    Rotation3::from_matrix_unchecked(Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c))
}

/// Turns −0.0 into 0.0 so that printed numbers never read "-0".
pub(crate) fn no_negative_zero(x: f64) -> f64 {
    x + 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exact_trig_agrees_with_libm() {
        for k in -30..30 {
            let deg = 15.0 * k as f64;
            let (c, s) = cos_sin_deg(deg);
            assert!((c - deg.to_radians().cos()).abs() < 1e-15, "{deg}");
            assert!((s - deg.to_radians().sin()).abs() < 1e-15, "{deg}");
        }
    }
}
