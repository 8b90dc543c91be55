//! A strategy's cost c = (1 − B) + w_d·D + λ·[torso] + w_t·T with its terms, the discomfort
//! D, and the outcome of a selection cycle.

use serde::{Deserialize, Serialize};

use super::Source;
use crate::reach::wholebody::WholeBody;

/// One strategy's prediction and cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrategyCost {
    /// "right", "left+torso", … (arm name, "+torso" for the torso strategies).
    pub name: String,
    /// Index of the arm in the selection's arms.
    pub arm: usize,
    /// Whether the torso moves.
    pub torso: bool,
    /// Predicted R (the map's mean, the predictor's label, or the attempt's).
    pub r: f64,
    /// B, the bound the decision uses.
    pub bound: f64,
    /// Where B came from.
    pub source: Source,
    /// D of torso and neck at the predicted posture.
    pub discomfort: f64,
    /// λ when the torso moves, else 0.
    pub laziness: f64,
    /// T (s).
    pub time_to_target_s: f64,
    /// The hysteresis' verdict (for the oracle: the attempt reached).
    pub reachable: bool,
    /// c.
    pub cost: f64,
    /// The gaze that fixates the target at the predicted posture (radians).
    pub gaze: [f64; 3],
    /// The torso joints [yaw, pitch, roll] at the predicted posture (radians).
    pub torso_joints: [f64; 3],
}

/// The outcome of one selection cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Index of the chosen strategy in `costs`; `None`: no reach.
    pub chosen: Option<usize>,
    /// Every strategy's cost, in the order arm 0, arm 0 + torso, arm 1, …
    pub costs: Vec<StrategyCost>,
    /// Whether the choice is held by the commit-until-done rule.
    pub committed: bool,
}

impl Decision {
    /// The chosen strategy's name, "none" when none is chosen.
    pub fn name(&self) -> &str {
        self.chosen.map_or("none", |k| self.costs[k].name.as_str())
    }

    /// The chosen strategy, if any.
    pub fn strategy(&self) -> Option<&StrategyCost> {
        self.chosen.map(|k| &self.costs[k])
    }
}

/// Normalised squared distance of the torso and the neck from their range centres.
pub(super) fn discomfort(body: &WholeBody, q: &[f64]) -> f64 {
    let torso = body.torso(q);
    let (torso_lower, torso_upper) = body.torso_limits();
    let gaze = body.gaze.gaze_of(q);
    let (gaze_lower, gaze_upper) = body.gaze.limits();
    let term = |v: f64, lo: f64, hi: f64| {
        if hi > lo { ((v - 0.5 * (lo + hi)) / (0.5 * (hi - lo))).powi(2) } else { 0.0 }
    };
    let mut sum = 0.0;
    for k in 0..3 {
        sum += term(torso[k], torso_lower[k], torso_upper[k]);
    }
    for k in 0..2 {
        sum += term(gaze[k], gaze_lower[k], gaze_upper[k]);
    }
    sum / 5.0
}
