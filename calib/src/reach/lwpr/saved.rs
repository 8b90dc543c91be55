//! The model file: the model as versioned JSON, and the checks a model read from a file
//! passes before use (sizes consistent with its inputs, statistics in range).

use super::model::VERSION;
use super::receptive_field::Field;
use super::{Lwpr, LwprError};

/// The largest magnitude a field's statistic may have in a model read from a file: any
/// product of two stays finite.
const MAX_STATISTIC: f64 = 1e100;

impl Field {
    /// Every value finite and within ±[`MAX_STATISTIC`], the forgetting rate in (0, 1], the
    /// learning rates positive, and the weight sum and data counts at most one per update the
    /// model has had (each update adds a weight of at most 1): a file with 1e308 in them
    /// would overflow on the next update.
    fn in_range(&self, updates: u64) -> bool {
        let vectors = [
            &self.centre,
            &self.m,
            &self.alpha,
            &self.x0,
            &self.u,
            &self.p,
            &self.sx_res_y_res,
            &self.ss_x_res,
            &self.beta,
            &self.ss_s2,
            &self.ss_y_res,
            &self.sum_e_cv2,
            &self.n_data,
            &self.h,
            &self.r,
            &self.meta_b,
            &self.meta_h,
        ];
        let scalars = [self.beta0, self.sum_w, self.sum_e2, self.ss_p, self.lambda];
        let counted = updates as f64 + 1.0;
        let count = |v: f64| (0.0..=counted).contains(&v);
        vectors.iter().flat_map(|v| v.iter()).chain(&scalars).all(|v| v.is_finite() && v.abs() <= MAX_STATISTIC)
            && self.lambda > 0.0
            && self.lambda <= 1.0
            && self.alpha.iter().all(|a| *a > 0.0)
            && count(self.sum_w)
            && self.n_data.iter().all(|n| count(*n))
    }
}

impl Lwpr {
    /// The model as JSON (versioned).
    pub fn to_json(&self) -> Result<String, LwprError> {
        serde_json::to_string(self).map_err(|e| LwprError::Format(e.to_string()))
    }

    /// Restores a model written by [`Lwpr::to_json`].
    pub fn from_json(text: &str) -> Result<Lwpr, LwprError> {
        let model: Lwpr = serde_json::from_str(text).map_err(|e| LwprError::Format(e.to_string()))?;
        model.checked()
    }

    /// The model if its version and every field's sizes are consistent: a model read from a
    /// file (also one embedded in another file) goes through this before use.
    pub fn checked(self) -> Result<Lwpr, LwprError> {
        let model = self;
        if model.version != VERSION {
            return Err(LwprError::Format(format!("version {} is not {VERSION}", model.version)));
        }
        model.config.validate().map_err(|e| LwprError::Format(e.to_string()))?;
        let n = model.inputs();
        let consistent = |f: &Field| {
            let k = f.beta.len();
            k >= 1
                && k <= n
                && [f.centre.len(), f.m.len(), f.alpha.len(), f.x0.len()].iter().all(|&l| l == n)
                && [f.u.len(), f.p.len(), f.sx_res_y_res.len(), f.ss_x_res.len()].iter().all(|&l| l == k * n)
                && [f.ss_s2.len(), f.ss_y_res.len(), f.sum_e_cv2.len(), f.n_data.len(), f.h.len(), f.r.len()]
                    .iter()
                    .all(|&l| l == k)
                && [f.meta_b.len(), f.meta_h.len()].iter().all(|&l| l == if model.config.meta { n } else { 0 })
        };
        if !model.fields.iter().all(consistent) {
            return Err(LwprError::Format("a receptive field's sizes do not match the model's inputs".into()));
        }
        if let Some(k) = model.fields.iter().position(|f| !f.in_range(model.updates)) {
            return Err(LwprError::Format(format!(
                "receptive field {k} holds values that are not finite or out of range (its forgetting rate, \
                 weight sums and data counts, statistics beyond ±1e100)"
            )));
        }
        Ok(model)
    }
}
