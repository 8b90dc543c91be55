//! The law q̇ = −J_s⁺·Λ·e of one control step: damped least squares near singularities,
//! null-space motion away from the joint limits, speeds scaled to the velocity limits and
//! joints held that a step would carry past a position limit.

use nalgebra::{DMatrix, DVector, Isometry3, Vector3};
use serde::{Deserialize, Serialize};

use super::{ServoConfig, ServoError, ServoModel, joint_limit_cost};
use crate::control::limits::hold_at_limits;

/// One control step's result.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoCommand {
    /// Joint velocities (rad/s), one per controlled joint in [`ServoModel::joint_names`] order.
    pub velocities: Vec<f64>,
    /// e = [t (m), θu (rad)] before the step.
    pub error: [f64; 6],
    /// The goal is reached: the velocities are zero.
    pub converged: bool,
    /// Joints held still this step because moving would have carried them past a limit.
    pub held_at_limit: Vec<bool>,
    /// The smallest singular value of J_s (a singularity shows as a value near 0).
    pub smallest_singular_value: f64,
}

/// Sweeps J_s's SVD may take: far more than a 6 × n matrix needs, so that only a matrix it
/// cannot decompose (never a finite one in practice) runs into it.
const SVD_MAX_ITERATIONS: usize = 1000;

/// J⁺ by damped least squares: σ/(σ² + μ²) with μ² = damping²·(1 − (σ_min/threshold)²) when
/// σ_min falls below the threshold (Nakamura), plain pseudo-inverse otherwise. `None` when
/// the SVD does not converge within [`SVD_MAX_ITERATIONS`].
fn damped_pinv(j: &DMatrix<f64>, damping: f64, threshold: f64) -> Option<(DMatrix<f64>, f64)> {
    let svd = j.clone().try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS)?;
    let sigma_min = svd.singular_values.iter().copied().fold(f64::INFINITY, f64::min);
    let mu2 = if threshold > 0.0 && sigma_min < threshold {
        damping * damping * (1.0 - (sigma_min / threshold).powi(2))
    } else {
        0.0
    };
    let (Some(u), Some(v_t)) = (svd.u.clone(), svd.v_t.clone()) else {
        return Some((DMatrix::zeros(j.ncols(), j.nrows()), sigma_min));
    };
    let mut inverse = DMatrix::zeros(j.ncols(), j.nrows());
    for (k, &s) in svd.singular_values.iter().enumerate() {
        let factor = if mu2 > 0.0 {
            s / (s * s + mu2)
        } else if s > 1e-12 {
            1.0 / s
        } else {
            0.0
        };
        inverse += v_t.row(k).transpose() * u.column(k).transpose() * factor;
    }
    Some((inverse, sigma_min))
}

/// One step of the law at real joint positions `q` (measured + β̂, all robot variables):
/// q̇ = −J_s⁺·Λ·e (+ null-space joint-limit avoidance), scaled to the velocity limits, with
/// joints that would pass a position limit within the period held still and the rest
/// recomputed without them.
pub fn servo_step(
    model: &ServoModel,
    q: &[f64],
    camera_from_desired: &Isometry3<f64>,
    config: &ServoConfig,
) -> Result<ServoCommand, ServoError> {
    config.check()?;
    if let Some(v) = model.joints.variables().iter().find(|&&v| !q.get(v).is_some_and(|x| x.is_finite())) {
        return Err(ServoError::Numeric(format!("joint position {v} is missing or not finite")));
    }
    let (e, js) = model.error_and_jacobian(q, camera_from_desired)?;
    if !e.iter().chain(js.iter()).all(|v| v.is_finite()) {
        return Err(ServoError::Numeric("the pose error or its Jacobian is not finite".into()));
    }
    let n = model.joints.len();
    let theta = Vector3::new(e[3], e[4], e[5]).norm();
    let translation = Vector3::new(e[0], e[1], e[2]).norm();
    let mut command = ServoCommand {
        velocities: vec![0.0; n],
        error: [e[0], e[1], e[2], e[3], e[4], e[5]],
        converged: false,
        held_at_limit: vec![false; n],
        smallest_singular_value: 0.0,
    };
    if translation < config.stop_translation_m && theta < config.stop_rotation_rad {
        command.converged = true;
        return Ok(command);
    }
    let gains = config.gain.diagonal();
    let scaled_error = DVector::from_iterator(6, e.iter().zip(gains).map(|(v, g)| v * g));
    let (_, gradient) = joint_limit_cost(model, q);
    let (lower, upper) = (model.joints.lower(), model.joints.upper());
    let solve = |held: &[bool]| {
        let mut j = DMatrix::from_iterator(6, n, js.iter().copied());
        for (k, h) in held.iter().enumerate() {
            if *h {
                j.column_mut(k).fill(0.0);
            }
        }
        let (pinv, sigma_min) = damped_pinv(&j, config.damping, config.singular_threshold)?;
        let mut qdot = -(&pinv * &scaled_error);
        if config.null_space_gain > 0.0 {
            let away = DVector::from_iterator(
                n,
                gradient.iter().zip(held).map(|(g, h)| if *h { 0.0 } else { -config.null_space_gain * g }),
            );
            let projector = DMatrix::identity(n, n) - &pinv * &j;
            qdot += projector * away;
        }
        for (k, h) in held.iter().enumerate() {
            if *h {
                qdot[k] = 0.0;
            }
        }
        // Scale all joints together to the velocity limits: the direction is kept.
        let ratio =
            (0..n).map(|k| qdot[k].abs() / (config.velocity_fraction * model.max_velocity[k])).fold(0.0, f64::max);
        if ratio > 1.0 {
            qdot /= ratio;
        }
        Some((qdot, sigma_min))
    };
    // A joint is held when the command would carry it past its limit (less the margin) within the period.
    let pushes_out = |(qdot, _): &(DVector<f64>, f64), k: usize| {
        let next = q[model.joints.variables()[k]] + qdot[k] * config.period_s;
        let (lo, hi) = (lower[k] + config.limit_margin_rad, upper[k] - config.limit_margin_rad);
        (next > hi && qdot[k] > 0.0) || (next < lo && qdot[k] < 0.0)
    };
    let ((qdot, sigma_min), held) = hold_at_limits(n, solve, pushes_out)
        .ok_or_else(|| ServoError::Numeric(format!("J_s's SVD did not converge in {SVD_MAX_ITERATIONS} sweeps")))?;
    command.velocities = qdot.iter().copied().collect();
    command.smallest_singular_value = sigma_min;
    command.held_at_limit = held;
    Ok(command)
}
