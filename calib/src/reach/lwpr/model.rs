//! The model: receptive fields created, updated and pruned sample by sample, and their
//! weighted prediction with its confidence.

use serde::{Deserialize, Serialize};

use super::receptive_field::{Field, Scratch};
use super::{LwprConfig, LwprError};

/// A trained model; serialises (versioned) and restores exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lwpr {
    pub(super) version: u32,
    pub(super) config: LwprConfig,
    pub(super) fields: Vec<Field>,
    pub(super) updates: u64,
    pruned: u64,
    #[serde(skip)]
    scratch: Scratch,
}

/// The model file format's version.
pub(super) const VERSION: u32 = 1;

/// A prediction and its predictive standard deviation (in output units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// The predicted output (output units).
    pub value: f64,
    /// Infinite where no field is active.
    pub std: f64,
    /// The largest activation of any field: near 0 means no field covers the input.
    pub max_activation: f64,
}

impl Lwpr {
    /// An empty model (no receptive fields) with checked settings.
    pub fn new(config: LwprConfig) -> Result<Lwpr, LwprError> {
        config.validate()?;
        Ok(Lwpr { version: VERSION, config, fields: Vec::new(), updates: 0, pruned: 0, scratch: Scratch::default() })
    }

    /// The model's settings.
    pub fn config(&self) -> &LwprConfig {
        &self.config
    }

    /// Number of inputs.
    pub fn inputs(&self) -> usize {
        self.config.norm_in.len()
    }

    /// Number of receptive fields.
    pub fn receptive_fields(&self) -> usize {
        self.fields.len()
    }

    /// Number of samples learnt.
    pub fn updates(&self) -> u64 {
        self.updates
    }

    fn normalised(&self, x: &[f64]) -> Result<Vec<f64>, LwprError> {
        if x.len() != self.inputs() {
            return Err(LwprError::Input(format!("{} inputs, the model has {}", x.len(), self.inputs())));
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(LwprError::Input(format!("non-finite input {x:?}")));
        }
        Ok(x.iter().zip(&self.config.norm_in).map(|(v, s)| v / s).collect())
    }

    /// Learns one sample; returns the prediction the model made for it while updating.
    pub fn update(&mut self, x: &[f64], y: f64) -> Result<f64, LwprError> {
        let xn = self.normalised(x)?;
        if !y.is_finite() {
            return Err(LwprError::Input(format!("non-finite output {y}")));
        }
        let yn = y / self.config.norm_out;
        self.updates += 1;
        if self.fields.is_empty() {
            self.fields.push(Field::new(&self.config, &xn, yn, None));
            return Ok(y);
        }
        // The two most activated fields (for creation and pruning).
        let (mut best, mut second) = ((0.0, usize::MAX), (0.0, usize::MAX));
        let (mut sum, mut sum_w) = (0.0, 0.0);
        let mut scratch = std::mem::take(&mut self.scratch);
        for (i, field) in self.fields.iter_mut().enumerate() {
            let w = field.activation(&xn);
            if w > best.0 {
                second = best;
                best = (w, i);
            } else if w > second.0 {
                second = (w, i);
            }
            if w > self.config.w_cutoff {
                let prediction = field.update(&self.config, &xn, yn, w, &mut scratch);
                if field.trustworthy {
                    sum += w * prediction;
                    sum_w += w;
                }
            }
        }
        if best.0 <= self.config.w_gen {
            let template =
                (best.0 > 0.1 * self.config.w_gen && best.1 != usize::MAX && self.fields[best.1].trustworthy)
                    .then(|| self.fields[best.1].clone());
            self.fields.push(Field::new(&self.config, &xn, yn, template.as_ref()));
        }
        if second.0 > self.config.w_prune && second.1 != usize::MAX {
            let narrower =
                if self.fields[second.1].trace_d() > self.fields[best.1].trace_d() { second.1 } else { best.1 };
            self.fields.remove(narrower);
            self.pruned += 1;
        }
        self.scratch = scratch;
        Ok(if sum_w > 0.0 { sum / sum_w * self.config.norm_out } else { 0.0 })
    }

    /// The prediction at `x` with its confidence; 0 with no field active there.
    ///
    /// The confidence is the fields' predictive variances, weighted as in the reference. The
    /// reference also adds the spread of the fields' predictions about their mean; we leave
    /// it out, since near the edge of the reachable space, where fields on either side of the
    /// cliff in R disagree, it makes the whole-body climb on R − κ·σ estimate R worse.
    /// Tuning: docs/RESULTS.md#lwpr-confidence.
    pub fn predict(&self, x: &[f64]) -> Result<Prediction, LwprError> {
        let xn = self.normalised(x)?;
        let mut scratch = Scratch::default();
        let (mut sum, mut sum_w, mut variance, mut max_w) = (0.0, 0.0, 0.0, 0.0f64);
        for field in &self.fields {
            let w = field.activation(&xn);
            max_w = max_w.max(w);
            if w > self.config.w_cutoff && field.trustworthy {
                let (y, k) = field.predict(&xn, &mut scratch);
                let s = &scratch.s;
                sum += w * y;
                sum_w += w;
                let sigma2 = field.sum_e_cv2[k] / (field.sum_w - field.ss_p).max(1e-10);
                let spread: f64 = s.iter().zip(&field.ss_s2).map(|(sk, ss)| sk * sk / ss).sum();
                variance += w * sigma2 * (1.0 + w * spread);
            }
        }
        if sum_w <= 0.0 {
            return Ok(Prediction { value: 0.0, std: f64::INFINITY, max_activation: max_w });
        }
        Ok(Prediction {
            value: sum / sum_w * self.config.norm_out,
            std: variance.sqrt() / sum_w * self.config.norm_out,
            max_activation: max_w,
        })
    }
}
