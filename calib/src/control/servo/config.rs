//! The controller's settings: the gain Λ, the period, the speed fraction and the margin
//! to the position limits, damping near singularities, null-space limit avoidance and
//! when to stop.

use serde::{Deserialize, Serialize};

use super::ServoError;
use crate::settings::{first_negative, first_not_positive};

/// The gain Λ: one value for all six error components, or one per component
/// (translation x, y, z, then θu x, y, z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Gain {
    /// One gain for all six components (1/s).
    Scalar(f64),
    /// One gain per component, translation x, y, z then θu x, y, z (1/s).
    PerComponent([f64; 6]),
}

impl Gain {
    pub(super) fn diagonal(&self) -> [f64; 6] {
        match *self {
            Gain::Scalar(g) => [g; 6],
            Gain::PerComponent(g) => g,
        }
    }
}

/// Settings of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ServoConfig {
    /// Λ (1/s).
    pub gain: Gain,
    /// The control period (s): a command must not carry a joint past a limit within it.
    pub period_s: f64,
    /// Joint speeds are scaled down together so that none exceeds this fraction of its URDF
    /// velocity limit.
    pub velocity_fraction: f64,
    /// Joints stay this far inside their position limits (radians).
    pub limit_margin_rad: f64,
    /// Damped least squares near singularities: damping grows from 0 to `damping` as the
    /// smallest singular value of J_s falls below `singular_threshold`.
    pub damping: f64,
    /// The smallest singular value of J_s below which damping starts.
    pub singular_threshold: f64,
    /// Null-space motion away from the joint limits, −k·∇M(q) projected on the task's null
    /// space (0: none).
    pub null_space_gain: f64,
    /// The goal is reached when ‖t‖ and θ fall below these (metres, radians).
    pub stop_translation_m: f64,
    /// The rotation θ below which the goal counts as reached (radians).
    pub stop_rotation_rad: f64,
}

impl Default for ServoConfig {
    fn default() -> Self {
        ServoConfig {
            gain: Gain::Scalar(1.0),
            period_s: 0.05,
            velocity_fraction: 0.3,
            limit_margin_rad: 0.5f64.to_radians(),
            damping: 0.05,
            singular_threshold: 0.04,
            null_space_gain: 0.0,
            stop_translation_m: 0.001,
            stop_rotation_rad: 1f64.to_radians(),
        }
    }
}

impl ServoConfig {
    /// Fails with the name of the first setting that cannot work.
    pub fn check(&self) -> Result<(), ServoError> {
        let gains = self.gain.diagonal();
        let gain = gains.iter().copied().find(|g| !(g.is_finite() && *g > 0.0)).unwrap_or(gains[0]);
        let positive = [
            ("gain", gain),
            ("period_s", self.period_s),
            ("velocity_fraction", self.velocity_fraction),
            ("stop_translation_m", self.stop_translation_m),
            ("stop_rotation_rad", self.stop_rotation_rad),
        ];
        let non_negative = [
            ("limit_margin_rad", self.limit_margin_rad),
            ("damping", self.damping),
            ("singular_threshold", self.singular_threshold),
            ("null_space_gain", self.null_space_gain),
        ];
        match first_not_positive(&positive).or_else(|| first_negative(&non_negative)) {
            Some(problem) => Err(ServoError::Config(problem)),
            None => Ok(()),
        }
    }
}
