//! Locally Weighted Projection Regression (Vijayakumar, D'Souza & Schaal, Neural
//! Computation 2005; the reference library of Klanke, Vijayakumar & Schaal, JMLR 2008), for
//! one output: Gaussian receptive fields with a diagonal distance metric D = MᵀM, each
//! holding an incremental partial-least-squares regression around its weighted mean; a
//! projection is added when the last one cut the leave-one-out error enough, D follows the
//! stochastic gradient of the penalised leave-one-out cost, a field is created where no
//! field is active enough and one of two overlapping fields is pruned, and the forgetting
//! factor anneals towards one. Inputs and the output are normalised by given scales.
//! Optionally (`meta`, off by default as in the reference), each element of M learns its own
//! learning rate by the reference's second-order meta-learning.

// Index loops over fields, projections and inputs read like the equations they implement.
#![allow(clippy::needless_range_loop)]

use serde::{Deserialize, Serialize};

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
    fn validate(&self) -> Result<(), LwprError> {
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

/// An error of LWPR or of a model built on it: settings, input or a model file.
#[derive(Debug, thiserror::Error)]
pub enum LwprError {
    /// The settings cannot work; the message names the setting.
    #[error("LWPR settings: {0}")]
    Config(String),
    /// A sample or query cannot be learnt or predicted (wrong length, not finite, out of range).
    #[error("LWPR input: {0}")]
    Input(String),
    /// A model file cannot be written or read, or holds an invalid model; the message says why.
    #[error("LWPR model file: {0}")]
    Format(String),
}

/// One receptive field: its kernel, its mean, and its PLS regression (per projection r).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Field {
    centre: Vec<f64>,
    /// Diagonal of M (D = M²) and the learning rate of each.
    m: Vec<f64>,
    alpha: Vec<f64>,
    /// Weighted means of the input and output.
    x0: Vec<f64>,
    beta0: f64,
    /// Projections (n_in each, projection-major): directions U, input reductions P and
    /// their statistics Σ w·x_res·y_res and Σ w·s·x_res.
    u: Vec<f64>,
    p: Vec<f64>,
    sx_res_y_res: Vec<f64>,
    ss_x_res: Vec<f64>,
    /// Per projection: regression β, Σ w·s², Σ w·s·y_res, leave-one-out error, data count,
    /// the gradient memory traces H and r.
    beta: Vec<f64>,
    ss_s2: Vec<f64>,
    ss_y_res: Vec<f64>,
    sum_e_cv2: Vec<f64>,
    n_data: Vec<f64>,
    h: Vec<f64>,
    r: Vec<f64>,
    sum_w: f64,
    sum_e2: f64,
    ss_p: f64,
    lambda: f64,
    trustworthy: bool,
    /// With meta-learning, per M element: b = ln α and the memory trace of dM/db (empty
    /// without).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    meta_b: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    meta_h: Vec<f64>,
}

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

/// A trained model; serialises (versioned) and restores exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Lwpr {
    version: u32,
    config: LwprConfig,
    fields: Vec<Field>,
    updates: u64,
    pruned: u64,
    #[serde(skip)]
    scratch: Scratch,
}

/// The model file format's version.
const VERSION: u32 = 1;

/// Σ over the first `n` of a·b.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Field {
    fn new(config: &LwprConfig, x: &[f64], y: f64, template: Option<&Field>) -> Field {
        let n = x.len();
        let projections = if config.full_rank { n } else { n.min(2) };
        let (m, alpha) = match template {
            Some(t) => (t.m.clone(), t.alpha.clone()),
            None => (vec![config.init_d.sqrt(); n], vec![config.init_alpha; n]),
        };
        let (meta_b, meta_h) = if config.meta {
            (alpha.iter().map(|a| (a + 1e-10).ln()).collect(), vec![0.0; n])
        } else {
            (Vec::new(), Vec::new())
        };
        let mut u = vec![0.0; projections * n];
        let mut p = vec![0.0; projections * n];
        for r in 0..projections {
            u[r * n + r] = 1.0;
            p[r * n + r] = 1.0;
        }
        Field {
            centre: x.to_vec(),
            m,
            alpha,
            x0: x.to_vec(),
            beta0: y,
            u,
            p,
            sx_res_y_res: vec![0.0; projections * n],
            ss_x_res: vec![0.0; projections * n],
            beta: vec![0.0; projections],
            ss_s2: vec![1e-10; projections],
            ss_y_res: vec![0.0; projections],
            sum_e_cv2: vec![1e-10; projections],
            n_data: vec![1e-10; projections],
            h: vec![0.0; projections],
            r: vec![0.0; projections],
            sum_w: 1e-10,
            sum_e2: 1e-10,
            ss_p: 0.0,
            lambda: config.init_lambda,
            trustworthy: false,
            meta_b,
            meta_h,
        }
    }

    fn projections(&self) -> usize {
        self.beta.len()
    }

    /// Activation exp(−½·(x−c)ᵀD(x−c)).
    fn activation(&self, x: &[f64]) -> f64 {
        let q: f64 = x.iter().zip(&self.centre).zip(&self.m).map(|((xi, ci), mi)| (mi * (xi - ci)).powi(2)).sum();
        (-0.5 * q).exp()
    }

    /// The projections s of the mean-free input z, and (when asked) the residual input at
    /// each stage (projection-major).
    fn project(&self, z: &[f64], s: &mut Vec<f64>, residuals: Option<&mut Vec<f64>>, x_res: &mut Vec<f64>) {
        let n = z.len();
        x_res.clear();
        x_res.extend_from_slice(z);
        s.clear();
        let mut stages = residuals;
        if let Some(r) = stages.as_deref_mut() {
            r.clear();
        }
        for k in 0..self.projections() {
            if let Some(r) = stages.as_deref_mut() {
                r.extend_from_slice(x_res);
            }
            let sk = dot(&self.u[k * n..(k + 1) * n], x_res);
            for (xi, pi) in x_res.iter_mut().zip(&self.p[k * n..(k + 1) * n]) {
                *xi -= pi * sk;
            }
            s.push(sk);
        }
    }

    /// Zeroes the newest projection in `s` while it has too little data to count (the
    /// reference's rule, in updates and predictions); returns the index of the last
    /// projection that counts.
    fn drop_unready_projection(&self, s: &mut [f64]) -> usize {
        let last = self.projections() - 1;
        if self.n_data[last] <= 2.0 * self.centre.len() as f64 {
            s[last] = 0.0;
            return last.saturating_sub(1);
        }
        last
    }

    /// The field's prediction at `x` and the index of the last projection it used. Leaves
    /// the projections in `scratch.s`.
    fn predict(&self, x: &[f64], scratch: &mut Scratch) -> (f64, usize) {
        let Scratch { z, s, work, .. } = scratch;
        z.clear();
        z.extend(x.iter().zip(&self.x0).map(|(a, b)| a - b));
        self.project(z, s, None, work);
        let last = self.drop_unready_projection(s);
        (self.beta0 + dot(&self.beta, s), last)
    }

    /// One sample with activation w; returns the field's prediction after the update.
    fn update(&mut self, config: &LwprConfig, x: &[f64], y: f64, w: f64, scratch: &mut Scratch) -> f64 {
        let Scratch { z, s, x_res, y_res, work } = scratch;
        let n = x.len();
        let lambda = self.lambda;
        // Weighted means, then mean-free variables.
        let total = self.sum_w * lambda + w;
        for (x0, xi) in self.x0.iter_mut().zip(x) {
            *x0 = (self.sum_w * lambda * *x0 + w * xi) / total;
        }
        self.beta0 = (self.sum_w * lambda * self.beta0 + w * y) / total;
        z.clear();
        z.extend(x.iter().zip(&self.x0).map(|(a, b)| a - b));
        let y_mz = y - self.beta0;

        // Regression: errors before the update (leave-one-out style), then the PLS statistics.
        self.project(z, s, Some(x_res), work);
        let projections = self.projections();
        // The residual after each projection before the update: the leave-one-out errors.
        y_res.clear();
        let mut acc = 0.0;
        for k in 0..projections {
            acc += self.beta[k] * s[k];
            y_res.push(y_mz - acc);
        }
        let e_cv_stages: &[f64] = y_res;
        let lambda_slow = 0.9 + 0.1 * lambda;
        for k in 0..projections {
            let target = if k == 0 { y_mz } else { y_res[k - 1] };
            let row = k * n..(k + 1) * n;
            for (sxy, xr) in self.sx_res_y_res[row.clone()].iter_mut().zip(&x_res[row.clone()]) {
                *sxy = *sxy * lambda_slow + w * target * xr;
            }
            self.ss_s2[k] = lambda * self.ss_s2[k] + w * s[k] * s[k];
            self.ss_y_res[k] = lambda * self.ss_y_res[k] + w * target * s[k];
            for (sx, xr) in self.ss_x_res[row.clone()].iter_mut().zip(&x_res[row.clone()]) {
                *sx = lambda * *sx + w * s[k] * xr;
            }
        }
        let norm =
            |k: usize| dot(&self.sx_res_y_res[k * n..(k + 1) * n], &self.sx_res_y_res[k * n..(k + 1) * n]).sqrt();
        if (0..projections).all(|k| norm(k) > 1e-12) {
            for k in 0..projections {
                let inverse = 1.0 / norm(k);
                for i in 0..n {
                    self.u[k * n + i] = self.sx_res_y_res[k * n + i] * inverse;
                }
            }
        }
        for k in 0..projections {
            let inverse = 1.0 / self.ss_s2[k];
            self.beta[k] = self.ss_y_res[k] * inverse;
            for i in 0..n {
                self.p[k * n + i] = self.ss_x_res[k * n + i] * inverse;
            }
        }
        self.ss_p = lambda * self.ss_p + w * w * s.iter().zip(&self.ss_s2).map(|(sk, ss)| sk * sk / ss).sum::<f64>();
        // The prediction after the update; a projection with too little data does not count.
        self.project(z, s, None, work);
        self.drop_unready_projection(s);
        let fit = dot(&self.beta, s);
        let e = y_mz - fit;
        if self.n_data[0] * (1.0 - lambda) > 0.1 {
            for k in 0..projections {
                self.sum_e_cv2[k] = self.sum_e_cv2[k] * lambda + w * e_cv_stages[k] * e_cv_stages[k];
            }
            self.sum_e2 = self.sum_e2 * lambda + w * e * e;
        }
        let e_cv = e_cv_stages[projections - 1];
        if self.n_data[0] > 2.0 * n as f64 {
            self.trustworthy = true;
        }
        if config.update_d {
            self.update_metric(config, x, w, e_cv, e, s);
        }
        self.check_add_projection(config, n);
        self.sum_w = self.sum_w * lambda + w;
        for d in &mut self.n_data {
            *d = *d * lambda + 1.0;
        }
        self.lambda = config.tau_lambda * lambda + config.final_lambda * (1.0 - config.tau_lambda);
        self.beta0 + fit
    }

    /// Gradient step on M of the penalised leave-one-out cost (diagonal D = M²), with the
    /// reference's safety heuristics: a transient multiplier that damps steps while the
    /// leave-one-out error is unreliable, and a halved rate for steps over a tenth of M.
    /// With meta-learning the rates first follow the reference's second-order rule (its
    /// `lwpr_aux_update_distance_metric`, diagonal case); a halved rate is not written back
    /// to b, so the next step's exp(b) replaces it, as there.
    fn update_metric(&mut self, config: &LwprConfig, x: &[f64], w: f64, e_cv: f64, e: f64, s: &[f64]) {
        let n = x.len();
        let lambda = self.lambda;
        // A projection's derivative terms count once it has seen enough data.
        let ok = |k: usize| self.n_data[k] > 0.1 / (1.0 - lambda);
        if !ok(0) {
            return;
        }
        let penalty = config.penalty / n as f64;
        let last = self.projections() - 1;
        let big_e = self.sum_e_cv2[last];
        let big_w = self.sum_w * lambda + w;
        let transient = (self.sum_e2 / (big_e + 1e-10)).powi(4).min(1.0);
        let ps = |k: usize| if ok(k) { s[k] / self.ss_s2[k] } else { 0.0 };
        let h: f64 = w * (0..=last).map(|k| s[k] * ps(k)).sum::<f64>();
        let dj1_dw = -big_e / (big_w * big_w)
            + (e_cv * e_cv
                - (0..=last).map(|k| 2.0 * ps(k) * e * self.h[k]).sum::<f64>()
                - (0..=last).map(|k| 2.0 * ps(k) * ps(k) * self.r[k]).sum::<f64>())
                / big_w;
        // ∂²J1/∂w², for meta-learning only.
        let dd_j1_dw_dw = if config.meta {
            let s_pse: f64 = (0..=last).map(|k| s[k] * ps(k) * e).sum();
            let mut v = 2.0 * (e * e * h / w - e_cv * e_cv / big_w) + big_e / (big_w * big_w);
            for k in 0..=last {
                v += 4.0 * (ps(k) * e / big_w + ps(k) * s_pse) * self.h[k];
            }
            v / big_w
        } else {
            0.0
        };
        // w = exp(−q/2): dw/dq = −w/2, d²w/dq² = w/4; q = Σ (M_ii·dx_i)², dq/dM_ii = 2·M_ii·dx_i².
        let (dw_dq, ddw_dq_dq) = (-0.5 * w, 0.25 * w);
        let max_m = self.m.iter().map(|v| v.abs()).fold(0.0, f64::max);
        for i in 0..n {
            let dx = x[i] - self.centre[i];
            let dq_dm = 2.0 * self.m[i] * dx * dx;
            let dw_dm = dw_dq * dq_dm;
            let d_ii = self.m[i] * self.m[i];
            let dj2_dm = 2.0 * penalty * d_ii * 2.0 * self.m[i];
            let dj_dm = dw_dm * dj1_dw + w / big_w * dj2_dm;
            if config.meta {
                let ddw_dm_dm = ddw_dq_dq * dq_dm * dq_dm + 2.0 * dw_dq * dx * dx;
                let ddj2_dm_dm = 2.0 * penalty * (2.0 * d_ii + (2.0 * self.m[i]).powi(2));
                let ddj_dm_dm = w / big_w * ddj2_dm_dm + ddw_dm_dm * dj1_dw + dw_dm * dw_dm * dd_j1_dw_dw;
                let step = (config.meta_rate * transient * dj_dm * self.meta_h[i]).clamp(-0.1, 0.1);
                self.meta_b[i] = (self.meta_b[i] - step).clamp(-10.0, 10.0);
                self.alpha[i] = self.meta_b[i].exp();
                let decay = (1.0 - self.alpha[i] * ddj_dm_dm * transient).max(0.0);
                self.meta_h[i] = self.meta_h[i] * decay - self.alpha[i] * transient * dj_dm;
            }
            let delta = self.alpha[i] * dj_dm * transient;
            if delta > 0.1 * max_m {
                self.alpha[i] /= 2.0;
            } else {
                self.m[i] -= delta;
            }
        }
        let enough_data = 0.1 / (1.0 - lambda);
        for k in 0..=last {
            if self.n_data[k] > enough_data {
                self.h[k] = lambda * self.h[k] + (w / (1.0 - h)) * s[k] * e_cv * transient;
                self.r[k] = lambda * self.r[k] + (w * w * e_cv * e_cv / (1.0 - h)) * s[k] * s[k] * transient;
            }
        }
    }

    /// Adds a projection when the last one cut the leave-one-out error below
    /// `add_threshold` of the one before and both have seen enough data.
    fn check_add_projection(&mut self, config: &LwprConfig, n: usize) {
        let k = self.projections();
        if k >= n || k < 2 {
            return;
        }
        let mse = |j: usize| self.sum_e_cv2[j] / self.sum_w.max(1e-10);
        let enough = self.n_data[k - 1] / self.n_data[0] > 0.99 && self.n_data[k - 1] * (1.0 - self.lambda) > 0.5;
        if enough && mse(k - 1) / mse(k - 2) < config.add_threshold {
            // The new direction starts along the input axis the field has used least.
            let axis = (0..n)
                .min_by(|&a, &b| {
                    let used = |i: usize| (0..k).map(|j| self.u[j * n + i].abs()).sum::<f64>();
                    used(a).total_cmp(&used(b))
                })
                .unwrap_or(0);
            let mut unit = vec![0.0; n];
            unit[axis] = 1.0;
            self.u.extend_from_slice(&unit);
            self.p.extend_from_slice(&unit);
            self.sx_res_y_res.extend(std::iter::repeat_n(0.0, n));
            self.ss_x_res.extend(std::iter::repeat_n(0.0, n));
            self.beta.push(0.0);
            self.ss_s2.push(1e-10);
            self.ss_y_res.push(0.0);
            self.sum_e_cv2.push(1e-10);
            self.n_data.push(1e-10);
            self.h.push(0.0);
            self.r.push(0.0);
        }
    }

    fn trace_d(&self) -> f64 {
        self.m.iter().map(|m| m * m).sum()
    }
}

/// Buffers reused across updates, so an update allocates nothing once they have grown.
#[derive(Debug, Clone, Default)]
struct Scratch {
    z: Vec<f64>,
    s: Vec<f64>,
    x_res: Vec<f64>,
    y_res: Vec<f64>,
    work: Vec<f64>,
}

impl PartialEq for Scratch {
    /// Scratch holds no state: any two compare equal.
    fn eq(&self, _: &Scratch) -> bool {
        true
    }
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reach::lwpr_cross::cross_benchmark;
    use rand::{Rng, SeedableRng};

    #[test]
    fn learns_the_cross_function() {
        let (model, result) = cross_benchmark(LwprConfig::cross_benchmark(), 20_000, 1).expect("benchmark");
        assert!(result.nmse < 0.025, "nMSE {:.4} with {} fields", result.nmse, model.receptive_fields());
        assert!((20..200).contains(&model.receptive_fields()), "{} fields", model.receptive_fields());
        // The reference defaults (wider fields, slower metric adaptation) learn it less well.
        let (_, defaults) = cross_benchmark(LwprConfig::new(2), 20_000, 1).expect("benchmark");
        assert!(defaults.nmse > result.nmse && defaults.nmse < 0.15, "{defaults:?}");
    }

    #[test]
    fn meta_learning_adapts_the_rates_and_learns_the_cross_function_better() {
        let (meta, with) = cross_benchmark(LwprConfig::cross_benchmark(), 20_000, 1).expect("benchmark");
        let (plain, without) = cross_benchmark(LwprConfig::cross_example(), 20_000, 1).expect("benchmark");
        // The reference's C code gives 0.017532 and 0.020673 on these samples.
        assert!((with.nmse - 0.017532).abs() < 1e-5 && (without.nmse - 0.020673).abs() < 1e-5, "{with:?} {without:?}");
        let rates = |m: &Lwpr| m.fields.iter().flat_map(|f| f.alpha.clone()).collect::<Vec<_>>();
        assert!(rates(&plain).iter().all(|a| *a <= 250.0), "without meta a rate only halves");
        assert!(rates(&meta).iter().any(|a| *a > 400.0), "meta-learning raises rates where D must grow");
        for f in &meta.fields {
            for (a, b) in f.alpha.iter().zip(&f.meta_b) {
                assert!(*a == b.exp() || (*a - 0.5 * b.exp()).abs() < 1e-9 * a, "α = exp(b), or half of it");
            }
        }
    }

    #[test]
    fn with_a_fixed_metric_the_fields_keep_their_width() {
        let (model, _) = cross_benchmark(LwprConfig { update_d: false, ..LwprConfig::cross_benchmark() }, 3000, 4)
            .expect("benchmark");
        assert!(model.fields.iter().all(|f| f.m.iter().all(|m| (m * m - 50.0).abs() < 1e-9)));
    }

    #[test]
    fn a_model_round_trips_exactly_and_bad_input_is_an_error() {
        let (model, _) = cross_benchmark(LwprConfig::cross_benchmark(), 2000, 2).expect("benchmark");
        let restored = Lwpr::from_json(&model.to_json().expect("json")).expect("restore");
        assert_eq!(restored, model);
        for x in [[0.1, -0.3], [0.7, 0.2]] {
            assert_eq!(restored.predict(&x).expect("p").value, model.predict(&x).expect("p").value);
        }
        let mut model = model;
        assert!(model.update(&[f64::NAN, 0.0], 1.0).is_err());
        assert!(model.update(&[0.0], 1.0).is_err());
        assert!(model.predict(&[0.0, 0.0, 0.0]).is_err());
        assert!(Lwpr::from_json("{}").is_err());
        let mut broken = restored.clone();
        broken.fields[0].ss_s2.pop();
        assert!(
            Lwpr::from_json(&broken.to_json().expect("json")).is_err(),
            "a field with a short vector is refused, not a panic later"
        );
        assert!(Lwpr::new(LwprConfig { init_d: -1.0, ..LwprConfig::new(2) }).is_err());
        // A file's settings are checked as a new model's are, and meta-learning needs its traces.
        let mut bad_rate = restored.clone();
        bad_rate.config.meta_rate = f64::NAN;
        assert!(Lwpr::from_json(&bad_rate.to_json().expect("json")).is_err());
        let mut no_traces = restored.clone();
        no_traces.fields[0].meta_h.clear();
        assert!(Lwpr::from_json(&no_traces.to_json().expect("json")).is_err());
        // Finite but absurd statistics are refused too: they overflow on the next update.
        for change in [|f: &mut Field| f.lambda = 2.0, |f: &mut Field| f.sum_w = 1e308, |f: &mut Field| f.beta0 = 1e200]
        {
            let mut absurd = restored.clone();
            change(&mut absurd.fields[0]);
            assert!(Lwpr::from_json(&absurd.to_json().expect("json")).is_err());
        }
    }

    #[test]
    fn a_projection_with_too_little_data_does_not_predict() {
        // One wide field, so that the prediction is that field's.
        let mut model = Lwpr::new(LwprConfig { init_d: 0.01, update_d: false, ..LwprConfig::new(2) }).expect("model");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        for _ in 0..2000 {
            let x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            model.update(&x, x[0] + (3.0 * x[1]).sin()).expect("update");
        }
        assert_eq!(model.receptive_fields(), 1);
        assert_eq!(model.fields[0].projections(), 2, "the function needs both projections");
        let x = [0.3, 0.4];
        let both = model.predict(&x).expect("p");
        // As if the second projection had just been added: it must not count yet.
        let mut fresh = model.clone();
        fresh.fields[0].n_data[1] = 3.0;
        let mut without = model.clone();
        without.fields[0].beta[1] = 0.0;
        assert_eq!(fresh.predict(&x).expect("p").value, without.predict(&x).expect("p").value);
        assert_ne!(fresh.predict(&x).expect("p").value, both.value);
    }

    #[test]
    fn the_predictive_spread_is_wider_where_there_was_no_data() {
        let mut model = Lwpr::new(LwprConfig::new(1)).expect("model");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..3000 {
            let x: f64 = rng.random_range(-1.0..0.0);
            model.update(&[x], x.sin() + rng.random_range(-0.05..0.05)).expect("update");
        }
        let inside = model.predict(&[-0.5]).expect("p");
        assert!((inside.value - (-0.5f64).sin()).abs() < 0.03, "{inside:?}");
        let outside = model.predict(&[0.8]).expect("p");
        assert!(outside.max_activation < inside.max_activation);
        assert!(outside.std > inside.std || outside.std.is_infinite());
    }

    #[test]
    fn the_rfwr_mode_regresses_on_every_input_from_the_start() {
        let mut model = Lwpr::new(LwprConfig { full_rank: true, ..LwprConfig::new(3) }).expect("model");
        // A plane in three inputs: a full local regression fits it within a few samples.
        let plane = |x: &[f64]| 0.3 * x[0] - 0.2 * x[1] + 0.5 * x[2];
        for k in 0..400 {
            let x = [0.01 * (k % 7) as f64, 0.01 * (k % 5) as f64, 0.01 * (k % 3) as f64];
            model.update(&x, plane(&x)).expect("update");
        }
        assert!(model.fields.iter().all(|f| f.projections() == 3), "three projections in every field");
        let x = [0.03, 0.02, 0.01];
        let predicted = model.predict(&x).expect("predict").value;
        assert!((predicted - plane(&x)).abs() < 1e-3, "{predicted} vs {}", plane(&x));
    }
}
