//! LWPR's settings (the reference library's defaults and examples) and their checks.

use serde::{Deserialize, Serialize};

use super::LwprError;
use crate::settings::first_not_positive;

/// Settings; the defaults are the reference library's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LwprConfig {
    /// D of a new field (diagonal, on normalised inputs).
    pub init_d: f64,
    /// Learning rate of M.
    pub init_alpha: f64,
    /// A field is created when no field is activated more than this.
    pub w_gen: f64,
    /// When two fields are both activated more than this, the narrower one is pruned.
    pub w_prune: f64,
    /// Penalty on large D (the smoothness prior), divided by the input dimension.
    pub penalty: f64,
    /// Forgetting factor: start, end, and the annealing rate λ ← τ·λ + (1 − τ)·λ_final.
    pub init_lambda: f64,
    /// The forgetting factor's final value λ_final.
    pub final_lambda: f64,
    /// The annealing rate τ of the forgetting factor.
    pub tau_lambda: f64,
    /// A projection is added when the last one's leave-one-out error is below this fraction
    /// of the one before.
    pub add_threshold: f64,
    /// Fields activated less than this are not updated and do not predict.
    pub w_cutoff: f64,
    /// Whether D adapts.
    pub update_d: bool,
    /// Whether each M element's learning rate adapts (the reference's meta-learning, an
    /// incremental delta-bar-delta on log α), and its rate.
    pub meta: bool,
    /// The meta-learning rate (used when `meta` is on).
    pub meta_rate: f64,
    /// Input and output scales: the model learns on x / norm_in and y / norm_out.
    pub norm_in: Vec<f64>,
    /// The output's scale.
    pub norm_out: f64,
    /// RFWR mode (Schaal & Atkeson's receptive-field weighted regression, which LWPR grew
    /// from): every field regresses on all inputs from its start, as many projections as
    /// inputs and none added, i.e. LWPR without its dimensionality reduction.
    #[serde(default)]
    pub full_rank: bool,
}

/// The reference's meta_rate.
const DEFAULT_META_RATE: f64 = 250.0;

impl LwprConfig {
    /// The settings of the reference library's "cross" example (init_D = 50·I,
    /// init_alpha = 250, w_gen = 0.2; the rest the reference defaults, meta-learning off).
    /// On the same samples our model's nMSE matches a transcription of the reference's C
    /// code (docs/RESULTS.md#meta-learning).
    pub fn cross_example() -> LwprConfig {
        LwprConfig { init_d: 50.0, init_alpha: 250.0, w_gen: 0.2, ..LwprConfig::new(2) }
    }

    /// [`LwprConfig::cross_example`] with the reference's meta-learning at its default rate,
    /// which learns the cross function better with the same number of fields.
    /// Tuning: docs/RESULTS.md#meta-learning.
    pub fn cross_benchmark() -> LwprConfig {
        LwprConfig { meta: true, ..LwprConfig::cross_example() }
    }

    /// The reference defaults for `inputs` inputs, unit scales.
    pub fn new(inputs: usize) -> LwprConfig {
        LwprConfig {
            init_d: 25.0,
            init_alpha: 50.0,
            w_gen: 0.1,
            w_prune: 1.0,
            penalty: 1e-6,
            init_lambda: 0.999,
            final_lambda: 0.99999,
            tau_lambda: 0.9999,
            add_threshold: 0.5,
            w_cutoff: 0.001,
            update_d: true,
            meta: false,
            meta_rate: DEFAULT_META_RATE,
            norm_in: vec![1.0; inputs],
            norm_out: 1.0,
            full_rank: false,
        }
    }

    /// Refuses settings LWPR cannot learn with (also those read from a model file).
    pub(super) fn validate(&self) -> Result<(), LwprError> {
        let positive = [
            ("init_d", self.init_d),
            ("init_alpha", self.init_alpha),
            ("w_gen", self.w_gen),
            ("w_prune", self.w_prune),
            ("add_threshold", self.add_threshold),
            ("norm_out", self.norm_out),
        ];
        if let Some(problem) = first_not_positive(&positive) {
            return Err(LwprError::Config(problem));
        }
        for (name, v) in
            [("init_lambda", self.init_lambda), ("final_lambda", self.final_lambda), ("tau_lambda", self.tau_lambda)]
        {
            if !(v > 0.0 && v <= 1.0) {
                return Err(LwprError::Config(format!("{name} must be in (0, 1], got {v}")));
            }
        }
        if self.norm_in.is_empty() || self.norm_in.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
            return Err(LwprError::Config("norm_in needs one positive scale per input".into()));
        }
        if self.meta
            && let Some(problem) = first_not_positive(&[("meta_rate", self.meta_rate)])
        {
            return Err(LwprError::Config(problem));
        }
        if !(self.penalty >= 0.0 && self.w_cutoff >= 0.0) {
            return Err(LwprError::Config("penalty and w_cutoff must not be negative".into()));
        }
        Ok(())
    }
}
