//! The predictors of a strategy's B: what an arm brings to the selection, the trait every
//! predictor implements, and the selector's own (the map where it is confident, the fast IK
//! on the calibrated model elsewhere).

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use super::{StrategyConfig, StrategyError};
use crate::reach::attempt::{ReachConfig, ReachModel};
use crate::reach::map::ReachabilityMap;
use crate::reach::wholebody::WholeBody;

/// What one arm brings to the selection.
#[derive(Debug, Clone, Copy)]
pub struct ArmView<'a> {
    /// The arm's name in the robot profile.
    pub name: &'a str,
    /// Its reaching kinematics (the fast predictor's IK).
    pub model: &'a ReachModel,
    /// The gaze and the torso that carries it.
    pub body: &'a WholeBody,
    /// The arm's reachability map.
    pub map: &'a ReachabilityMap,
}

/// Where a strategy's B came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The reachability map.
    Map,
    /// The fast predictor (IK on the calibrated model).
    Predictor,
    /// An attempt on the true model (the oracle).
    Attempt,
    /// The target cannot be fixated (or the preparation lost it): B = 0.
    Unfixated,
}

/// The predictor of one strategy: given the posture it would reach from, B and where it came
/// from. The selector's uses the map and the fast IK; the oracle's an attempt on the true model.
pub trait Reachability {
    /// (R, B, source) of reaching `target` with `arm` (the `index`th of the selection's
    /// arms) from `q` (gaze already fixating).
    fn predict(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        gaze: &[f64; 3],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError>;

    /// A closer look where the decision hinges on it: (R, B, source) from a finer predictor,
    /// or `None` when this one has none (its first answer stands).
    fn check(
        &mut self,
        _index: usize,
        _arm: &ArmView,
        _q: &[f64],
        _target: &Point3<f64>,
    ) -> Result<Option<(f64, f64, Source)>, StrategyError> {
        Ok(None)
    }
}

/// The selector's predictor: the map where it is confident, the fast IK elsewhere.
#[derive(Debug, Clone)]
pub struct MapPredictor<'a> {
    /// The selection's settings.
    pub config: &'a StrategyConfig,
    /// β̂ of each arm's joints (radians, the model's joint order; empty: none), added to the
    /// encoders before the IK.
    pub offsets: &'a [Vec<f64>],
}

impl Reachability for MapPredictor<'_> {
    fn predict(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        gaze: &[f64; 3],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError> {
        let estimate = arm.map.estimate(gaze)?;
        if estimate.inside && estimate.std.is_finite() && estimate.std <= self.config.predictor_above_std {
            return Ok((estimate.r, estimate.r - self.config.std_weight * estimate.std, Source::Map));
        }
        self.ik(index, arm, q, target)
    }

    fn check(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        target: &Point3<f64>,
    ) -> Result<Option<(f64, f64, Source)>, StrategyError> {
        self.ik(index, arm, q, target).map(Some)
    }
}

impl MapPredictor<'_> {
    /// The fast predictor: IK from `q` with β̂ added to the arm's joints, clipped to the joint
    /// box; its task error (from the ideal solution, the target itself) gives R by the labels
    /// of the attempts.
    pub(super) fn ik(
        &self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError> {
        let mut start = q.to_vec();
        if let Some(offsets) = self.offsets.get(index).filter(|o| !o.is_empty()) {
            if offsets.len() != arm.model.variables().len() {
                return Err(StrategyError::Input(format!(
                    "{} offsets for the {} arm's {} joints",
                    offsets.len(),
                    arm.name,
                    arm.model.variables().len()
                )));
            }
            for (&v, b) in arm.model.variables().iter().zip(offsets) {
                start[v] += b;
            }
        }
        let config = ReachConfig::default();
        let (q_ik, distance) = arm.model.solve(&start, target, &config)?;
        let r = if distance <= config.epsilon_m {
            (1.0 + (1.0 - arm.model.joint_cost(&q_ik).0).clamp(0.0, 1.0)) / 2.0
        } else {
            (1.0 - (distance / self.config.predictor_error_scale_m).min(1.0)) / 2.0
        };
        Ok((r, r, Source::Predictor))
    }
}
