//! The visual feature of PBVS: the pose error e = [t, θu] of ᵈT_h = T_d⁻¹·T_h and the
//! interaction matrix L_θu of its rotation part (ViSP's `vpFeatureTranslation` and
//! `vpFeatureThetaU`).

use nalgebra::{Isometry3, Matrix3, UnitQuaternion, Vector3, Vector6};

/// e = [t, θu] of ᵈT_h = T_d⁻¹·T_h, θ in [0, π] (robust near π through the quaternion).
pub fn pose_error(camera_from_desired: &Isometry3<f64>, camera_from_hand: &Isometry3<f64>) -> Vector6<f64> {
    let desired_from_hand = camera_from_desired.inverse() * camera_from_hand;
    let t = desired_from_hand.translation.vector;
    let theta_u = UnitQuaternion::from_rotation_matrix(&desired_from_hand.rotation.to_rotation_matrix()).scaled_axis();
    Vector6::new(t.x, t.y, t.z, theta_u.x, theta_u.y, theta_u.z)
}

/// sin(x)/x, with its series near 0.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 { 1.0 - x * x / 6.0 } else { x.sin() / x }
}

/// L_θu = I − (θ/2)\[u\]ₓ + (1 − sinc θ / sinc²(θ/2))\[u\]ₓ²: d(θu)/dt for an angular velocity
/// expressed in the desired frame (acting on ᵈR_h from the left). Written with θu itself, so
/// θ = 0 needs no axis: (θ/2)\[u\]ₓ = \[θu/2\]ₓ and the last term is c(θ)/θ²·\[θu\]ₓ², whose
/// factor tends to 1/12.
pub fn l_theta_u(theta_u: &Vector3<f64>) -> Matrix3<f64> {
    let theta = theta_u.norm();
    let skew = theta_u.cross_matrix();
    let factor = if theta < 1e-4 {
        1.0 / 12.0 + theta * theta / 720.0
    } else {
        (1.0 - sinc(theta) / sinc(theta / 2.0).powi(2)) / (theta * theta)
    };
    Matrix3::identity() - skew * 0.5 + skew * skew * factor
}
