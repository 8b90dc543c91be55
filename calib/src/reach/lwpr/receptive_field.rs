//! One receptive field: its Gaussian kernel with a diagonal metric D = MᵀM, its weighted
//! means and its incremental PLS regression, with the updates of its statistics, of its
//! metric (the penalised leave-one-out gradient, optionally meta-learnt rates) and the
//! addition of projections.

use serde::{Deserialize, Serialize};

use super::LwprConfig;

/// One receptive field: its kernel, its mean, and its PLS regression (per projection r).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct Field {
    pub(super) centre: Vec<f64>,
    /// Diagonal of M (D = M²) and the learning rate of each.
    pub(super) m: Vec<f64>,
    pub(super) alpha: Vec<f64>,
    /// Weighted means of the input and output.
    pub(super) x0: Vec<f64>,
    pub(super) beta0: f64,
    /// Projections (n_in each, projection-major): directions U, input reductions P and
    /// their statistics Σ w·x_res·y_res and Σ w·s·x_res.
    pub(super) u: Vec<f64>,
    pub(super) p: Vec<f64>,
    pub(super) sx_res_y_res: Vec<f64>,
    pub(super) ss_x_res: Vec<f64>,
    /// Per projection: regression β, Σ w·s², Σ w·s·y_res, leave-one-out error, data count,
    /// the gradient memory traces H and r.
    pub(super) beta: Vec<f64>,
    pub(super) ss_s2: Vec<f64>,
    pub(super) ss_y_res: Vec<f64>,
    pub(super) sum_e_cv2: Vec<f64>,
    pub(super) n_data: Vec<f64>,
    pub(super) h: Vec<f64>,
    pub(super) r: Vec<f64>,
    pub(super) sum_w: f64,
    pub(super) sum_e2: f64,
    pub(super) ss_p: f64,
    pub(super) lambda: f64,
    pub(super) trustworthy: bool,
    /// With meta-learning, per M element: b = ln α and the memory trace of dM/db (empty
    /// without).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(super) meta_b: Vec<f64>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(super) meta_h: Vec<f64>,
}

/// Σ over the first `n` of a·b.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

impl Field {
    pub(super) fn new(config: &LwprConfig, x: &[f64], y: f64, template: Option<&Field>) -> Field {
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

    pub(super) fn projections(&self) -> usize {
        self.beta.len()
    }

    /// Activation exp(−½·(x−c)ᵀD(x−c)).
    pub(super) fn activation(&self, x: &[f64]) -> f64 {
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
    pub(super) fn predict(&self, x: &[f64], scratch: &mut Scratch) -> (f64, usize) {
        let Scratch { z, s, work, .. } = scratch;
        z.clear();
        z.extend(x.iter().zip(&self.x0).map(|(a, b)| a - b));
        self.project(z, s, None, work);
        let last = self.drop_unready_projection(s);
        (self.beta0 + dot(&self.beta, s), last)
    }

    /// One sample with activation w; returns the field's prediction after the update.
    pub(super) fn update(&mut self, config: &LwprConfig, x: &[f64], y: f64, w: f64, scratch: &mut Scratch) -> f64 {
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

    pub(super) fn trace_d(&self) -> f64 {
        self.m.iter().map(|m| m * m).sum()
    }
}

/// Buffers reused across updates, so an update allocates nothing once they have grown.
#[derive(Debug, Clone, Default)]
pub(super) struct Scratch {
    z: Vec<f64>,
    pub(super) s: Vec<f64>,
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
