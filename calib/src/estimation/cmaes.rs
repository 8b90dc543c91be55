//! CMA-ES (Hansen's covariance matrix adaptation evolution strategy, the "purecma" form of
//! Hansen 2016, "The CMA Evolution Strategy: A Tutorial") for small bounded problems whose
//! objective is evaluated in batches: each generation's candidates are scored together, so
//! a GPU scorer renders them in one submission.
//!
//! Why here: summed over many frames, the Chamfer objective of the arm's offsets has a few
//! shallow basins besides the true one (a wrist turned the other way, made up for by the
//! shoulder), and a descent from the filter's estimate stays in whichever it starts in. A
//! population spread over degrees sees the landscape at that scale and moves to the
//! deeper basin before it narrows down.

use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::random::standard_normal;

/// Settings of [`minimise`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CmaConfig {
    /// Candidates per generation (0: 4 + ⌊3·ln n⌋).
    pub population: usize,
    /// Initial step size, in the units of the variables.
    pub initial_sigma: f64,
    /// Stop when the step size falls below this, or after this many generations.
    pub min_sigma: f64,
    /// The most generations run.
    pub generations: usize,
    /// Every variable is kept within ± this.
    pub bound: f64,
    /// Seed of the random draws.
    pub seed: u64,
}

/// What [`minimise`] found: the best candidate scored (the start included).
#[derive(Debug, Clone, PartialEq)]
pub struct CmaResult {
    /// The best candidate.
    pub best: Vec<f64>,
    /// The objective's value at `best`.
    pub value: f64,
    /// Generations run.
    pub generations: usize,
    /// Candidates scored, the start included.
    pub evaluations: usize,
}

/// A CMA-ES run that is driven a generation at a time ([`Cma::ask`], then [`Cma::tell`]):
/// for an objective that changes between generations (frames arriving online) as well as
/// for [`minimise`].
#[derive(Debug, Clone)]
pub struct Cma {
    n: usize,
    lambda: usize,
    weights: Vec<f64>,
    mueff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
    /// Variable i is kept within ± bounds[i]: the config's bound times its scale.
    bounds: Vec<f64>,
    rng: ChaCha8Rng,
    mean: DVector<f64>,
    sigma: f64,
    covariance: DMatrix<f64>,
    pc: DVector<f64>,
    ps: DVector<f64>,
    generations: usize,
    candidates: Vec<f64>,
    /// Which candidates of the generation were injected ([`Cma::inject`]).
    injected: Vec<bool>,
    /// The eigen-decomposition of the covariance the candidates were drawn with: B and D.
    basis: DMatrix<f64>,
    scales: DVector<f64>,
}

impl Cma {
    /// A run around `mean` with the step size `config.initial_sigma` (`population`, `bound`
    /// and `seed` from `config` too).
    pub fn new(mean: &[f64], config: &CmaConfig) -> Cma {
        Cma::scaled(mean, config, &vec![1.0; mean.len()])
    }

    /// Like [`Cma::new`], with variable i's initial spread and bound `scale[i]` times the
    /// config's (variables of different prior widths; a scale of 1 everywhere is `new`).
    pub fn scaled(mean: &[f64], config: &CmaConfig, scale: &[f64]) -> Cma {
        let n = mean.len();
        let scale: Vec<f64> = (0..n).map(|i| scale.get(i).copied().unwrap_or(1.0)).collect();
        let lambda = if config.population > 0 { config.population } else { 4 + (3.0 * (n as f64).ln()) as usize };
        let mu = lambda / 2;
        // Recombination weights, log-decreasing, normalised.
        let raw: Vec<f64> = (0..mu).map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - ((i + 1) as f64).ln()).collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let cs = (mueff + 2.0) / (nf + mueff + 5.0);
        Cma {
            n,
            lambda,
            cc: (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf),
            cs,
            c1: 2.0 / ((nf + 1.3).powi(2) + mueff),
            cmu: (1.0 - 2.0 / ((nf + 1.3).powi(2) + mueff))
                .min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff)),
            damps: 2.0 * mueff / lambda as f64 + 0.3 + cs,
            chi_n: nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf)),
            weights,
            mueff,
            bounds: scale.iter().map(|s| config.bound * s).collect(),
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            mean: DVector::from_column_slice(mean),
            sigma: config.initial_sigma,
            covariance: DMatrix::from_diagonal(&DVector::from_iterator(n, scale.iter().map(|s| s * s))),
            pc: DVector::zeros(n),
            ps: DVector::zeros(n),
            generations: 0,
            candidates: vec![0.0; lambda * n],
            injected: vec![false; lambda],
            basis: DMatrix::identity(n, n),
            scales: DVector::from_column_slice(&scale),
        }
    }

    /// The current step size.
    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// Raises the step size to `min` when it has fallen below: for an objective that keeps
    /// changing (frames arriving), a run that has narrowed to nothing cannot follow it.
    pub fn hold_sigma_at_least(&mut self, min: f64) {
        self.sigma = self.sigma.max(min);
    }

    /// Each variable's spread in the search distribution: σ·√Cᵢᵢ.
    pub fn spread(&self) -> Vec<f64> {
        (0..self.n).map(|i| self.sigma * self.covariance[(i, i)].max(0.0).sqrt()).collect()
    }

    /// The current mean.
    pub fn mean(&self) -> &[f64] {
        self.mean.as_slice()
    }

    /// Generations told so far.
    pub fn generations(&self) -> usize {
        self.generations
    }

    /// Candidates per generation.
    pub fn population(&self) -> usize {
        self.lambda
    }

    /// The next generation's candidates (candidate-major), to be scored and passed to
    /// [`Cma::tell`].
    pub fn ask(&mut self) -> &[f64] {
        let n = self.n;
        // C = B·D²·Bᵀ; sampling x = m + σ·B·D·z.
        let eigen = self.covariance.clone().symmetric_eigen();
        self.scales = eigen.eigenvalues.map(|v| v.max(1e-20).sqrt());
        self.basis = eigen.eigenvectors;
        let bd = &self.basis * DMatrix::from_diagonal(&self.scales);
        for k in 0..self.lambda {
            let z = DVector::from_fn(n, |_, _| standard_normal(&mut self.rng));
            let x = &self.mean + (&bd * z) * self.sigma;
            for ((slot, v), bound) in self.candidates[k * n..(k + 1) * n].iter_mut().zip(x.iter()).zip(&self.bounds) {
                *slot = v.clamp(-bound, *bound);
            }
        }
        self.injected.iter_mut().for_each(|i| *i = false);
        &self.candidates
    }

    /// Replaces candidate `k` of the generation [`Cma::ask`] gave by `x` (a point found
    /// elsewhere: the best so far, another estimator's), kept within the bounds. It is
    /// scored as it is; in the update its step from the mean counts at most as far as a
    /// typical sample's (Hansen 2011, "Injecting external solutions into CMA-ES"), so a
    /// far point pulls the search toward it without blowing up the step size.
    pub fn inject(&mut self, k: usize, x: &[f64]) {
        let n = self.n;
        if k >= self.lambda || x.len() != n {
            return;
        }
        for ((slot, v), bound) in self.candidates[k * n..(k + 1) * n].iter_mut().zip(x).zip(&self.bounds) {
            *slot = v.clamp(-bound, *bound);
        }
        self.injected[k] = true;
    }

    /// The candidates of the generation, as scored (candidate-major).
    pub fn candidates(&self) -> &[f64] {
        &self.candidates
    }

    /// Updates the distribution from the values of the candidates [`Cma::ask`] gave (lower is
    /// better); returns the index of the best.
    pub fn tell(&mut self, values: &[f64]) -> usize {
        let (n, nf) = (self.n, self.n as f64);
        self.generations += 1;
        let mut order: Vec<usize> = (0..self.lambda).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        let old_mean = self.mean.clone();
        // C^(-1/2) through the eigen-decomposition.
        let b = &self.basis;
        let inv_sqrt = b * DMatrix::from_diagonal(&self.scales.map(|v| 1.0 / v)) * b.transpose();
        // Each selected candidate's step from the mean in units of σ; an injected one's
        // clipped to the Mahalanobis length √n + 2n/(n + 2).
        let clip = nf.sqrt() + 2.0 * nf / (nf + 2.0);
        let steps: Vec<DVector<f64>> = order[..self.weights.len()]
            .iter()
            .map(|&k| {
                let y = (DVector::from_column_slice(&self.candidates[k * n..(k + 1) * n]) - &old_mean) / self.sigma;
                let length = (&inv_sqrt * &y).norm();
                if self.injected[k] && length > clip { y * (clip / length) } else { y }
            })
            .collect();
        let mut step = DVector::zeros(n);
        for (w, y) in self.weights.iter().zip(&steps) {
            step += y * *w;
        }
        let mean = &old_mean + &step * self.sigma;
        let (cs, cc, mueff) = (self.cs, self.cc, self.mueff);
        self.ps = &self.ps * (1.0 - cs) + (&inv_sqrt * &step) * (cs * (2.0 - cs) * mueff).sqrt();
        let generation = self.generations as f64;
        let hsig =
            self.ps.norm() / (1.0 - (1.0 - cs).powf(2.0 * generation)).sqrt() / self.chi_n < 1.4 + 2.0 / (nf + 1.0);
        self.pc = &self.pc * (1.0 - cc) + &step * if hsig { (cc * (2.0 - cc) * mueff).sqrt() } else { 0.0 };
        let mut rank_mu = DMatrix::<f64>::zeros(n, n);
        for (w, y) in self.weights.iter().zip(&steps) {
            rank_mu += y * y.transpose() * *w;
        }
        let correction = if hsig { 0.0 } else { self.c1 * cc * (2.0 - cc) };
        self.covariance = &self.covariance * (1.0 - self.c1 - self.cmu + correction)
            + &self.pc * self.pc.transpose() * self.c1
            + rank_mu * self.cmu;
        self.sigma *= ((cs / self.damps) * (self.ps.norm() / self.chi_n - 1.0)).exp();
        self.mean = mean;
        order[0]
    }
}

/// A [`Cma`] run's state between generations, for saving and restoring it bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmaSnapshot {
    /// The mean, the step size, the covariance (row-major) and the two evolution paths.
    pub mean: Vec<f64>,
    /// The step size.
    pub sigma: f64,
    /// The covariance matrix, row-major.
    pub covariance: Vec<f64>,
    /// The covariance's evolution path.
    pub pc: Vec<f64>,
    /// The step size's evolution path.
    pub ps: Vec<f64>,
    /// Generations told so far.
    pub generations: usize,
    /// The ChaCha8 random stream: its seed, stream number and position (32-bit words).
    pub rng_seed: [u8; 32],
    /// The stream number.
    pub rng_stream: u64,
    /// The position in the stream.
    pub rng_word_pos: u128,
}

impl Cma {
    /// The run's state after a [`Cma::tell`] (the draws of an unanswered [`Cma::ask`] are not kept).
    pub fn snapshot(&self) -> CmaSnapshot {
        CmaSnapshot {
            mean: self.mean.as_slice().to_vec(),
            sigma: self.sigma,
            covariance: self.covariance.transpose().as_slice().to_vec(),
            pc: self.pc.as_slice().to_vec(),
            ps: self.ps.as_slice().to_vec(),
            generations: self.generations,
            rng_seed: self.rng.get_seed(),
            rng_stream: self.rng.get_stream(),
            rng_word_pos: self.rng.get_word_pos(),
        }
    }

    /// A run with `config`'s population and bound (times `scale`, as [`Cma::scaled`]) in the
    /// state `snapshot`; `None` when its sizes do not agree or it holds values that are not
    /// finite.
    pub fn restore(config: &CmaConfig, scale: &[f64], snapshot: &CmaSnapshot) -> Option<Cma> {
        let n = snapshot.mean.len();
        let sizes = n > 0 && snapshot.covariance.len() == n * n && snapshot.pc.len() == n && snapshot.ps.len() == n;
        let values = [&snapshot.mean, &snapshot.covariance, &snapshot.pc, &snapshot.ps];
        let finite = values.iter().all(|v| v.iter().all(|x| x.is_finite())) && snapshot.sigma.is_finite();
        if !(sizes && finite && snapshot.sigma > 0.0) {
            return None;
        }
        let mut cma = Cma::scaled(&snapshot.mean, config, scale);
        cma.sigma = snapshot.sigma;
        cma.covariance = DMatrix::from_row_slice(n, n, &snapshot.covariance);
        cma.pc = DVector::from_column_slice(&snapshot.pc);
        cma.ps = DVector::from_column_slice(&snapshot.ps);
        cma.generations = snapshot.generations;
        let mut rng = ChaCha8Rng::from_seed(snapshot.rng_seed);
        rng.set_stream(snapshot.rng_stream);
        rng.set_word_pos(snapshot.rng_word_pos);
        cma.rng = rng;
        Some(cma)
    }
}

/// Minimises `objective` from `start`, variable i's initial spread and bound `scale[i]`
/// times the config's ([`Cma::scaled`]). `objective` gets candidates (candidate-major, one
/// after the other) and fills one value per candidate; lower is better. Errors of the
/// objective are passed on.
pub fn minimise<E>(
    start: &[f64],
    config: &CmaConfig,
    scale: &[f64],
    mut objective: impl FnMut(&[f64], &mut [f64]) -> Result<(), E>,
) -> Result<CmaResult, E> {
    let n = start.len();
    let mut cma = Cma::scaled(start, config, scale);
    let mut first = [0.0];
    objective(start, &mut first)?;
    let mut result = CmaResult { best: start.to_vec(), value: first[0], generations: 0, evaluations: 1 };
    let mut values = vec![0.0; cma.population()];
    while result.generations < config.generations && cma.sigma() >= config.min_sigma {
        result.generations += 1;
        let candidates = cma.ask().to_vec();
        objective(&candidates, &mut values)?;
        result.evaluations += values.len();
        let best = cma.tell(&values);
        if values[best] < result.value {
            result.value = values[best];
            result.best = candidates[best * n..(best + 1) * n].to_vec();
        }
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn batch(f: impl Fn(&[f64]) -> f64, n: usize) -> impl FnMut(&[f64], &mut [f64]) -> Result<(), ()> {
        move |xs, out| {
            for (x, o) in xs.chunks_exact(n).zip(out.iter_mut()) {
                *o = f(x);
            }
            Ok(())
        }
    }

    #[test]
    fn finds_the_minimum_of_an_ill_conditioned_rotated_quadratic() {
        let target = [0.3, -0.2, 0.1, 0.25, -0.15, 0.05, 0.2];
        let f = |x: &[f64]| {
            // Axes scaled 1 to 100 and coupled pairwise.
            x.windows(2)
                .enumerate()
                .map(|(i, w)| (1.0 + 15.0 * i as f64) * (w[0] - w[1] - target[i] + target[i + 1]).powi(2))
                .sum::<f64>()
                + x.iter().zip(&target).map(|(a, b)| (a - b).powi(2)).sum::<f64>()
        };
        let config =
            CmaConfig { population: 0, initial_sigma: 0.2, min_sigma: 1e-7, generations: 2000, bound: 1.0, seed: 3 };
        let result = minimise(&[0.0; 7], &config, &[], batch(f, 7)).expect("runs");
        for (a, b) in result.best.iter().zip(&target) {
            assert!((a - b).abs() < 1e-4, "{:?}", result.best);
        }
    }

    #[test]
    fn leaves_a_shallow_basin_for_a_deeper_one_within_its_step_size() {
        // A narrow shallow well at the start and a wide deeper one 0.35 away on every axis.
        let f = |x: &[f64]| {
            let r0: f64 = x.iter().map(|v| v * v).sum();
            let r1: f64 = x.iter().map(|v| (v - 0.35).powi(2)).sum();
            -0.5 * (-r0 / 0.02).exp() - 1.0 * (-r1 / 0.3).exp()
        };
        let config =
            CmaConfig { population: 16, initial_sigma: 0.2, min_sigma: 1e-4, generations: 500, bound: 1.0, seed: 1 };
        let result = minimise(&[0.0; 4], &config, &[], batch(f, 4)).expect("runs");
        assert!(result.best.iter().all(|v| (v - 0.35).abs() < 0.01), "{:?}", result.best);
    }

    #[test]
    fn a_restored_run_draws_and_moves_exactly_as_the_original() {
        let config =
            CmaConfig { population: 8, initial_sigma: 0.3, min_sigma: 0.0, generations: 0, bound: 1.0, seed: 4 };
        let f = |x: &[f64]| x.iter().enumerate().map(|(i, v)| (i as f64 + 1.0) * (v - 0.2).powi(2)).sum::<f64>();
        let mut original = Cma::new(&[0.0; 3], &config);
        let generation = |cma: &mut Cma| {
            let values: Vec<f64> = cma.ask().chunks_exact(3).map(f).collect();
            cma.tell(&values);
        };
        for _ in 0..5 {
            generation(&mut original);
        }
        let mut restored = Cma::restore(&config, &[], &original.snapshot()).expect("restores");
        for _ in 0..5 {
            generation(&mut original);
            generation(&mut restored);
        }
        assert_eq!(restored.snapshot(), original.snapshot());
        let mut broken = original.snapshot();
        broken.pc.pop();
        assert!(Cma::restore(&config, &[], &broken).is_none());
    }

    #[test]
    fn a_scaled_variable_starts_narrower_and_keeps_its_own_bound() {
        // The optimum at (0.5, 0.5): the first variable reaches it, the second's bound of
        // 0.2 (scale 0.2) holds it at 0.2; its first generation's spread is a fifth of the other's.
        let config =
            CmaConfig { population: 12, initial_sigma: 0.3, min_sigma: 1e-6, generations: 300, bound: 1.0, seed: 2 };
        let f = |x: &[f64]| (x[0] - 0.5).powi(2) + (x[1] - 0.5).powi(2);
        let found = minimise(&[0.0, 0.0], &config, &[1.0, 0.2], batch(f, 2)).expect("runs");
        assert!((found.best[0] - 0.5).abs() < 1e-3 && (found.best[1] - 0.2).abs() < 1e-9, "{:?}", found.best);
        let spread = Cma::scaled(&[0.0, 0.0], &config, &[1.0, 0.2]).spread();
        assert!((spread[1] / spread[0] - 0.2).abs() < 1e-12, "{spread:?}");
    }

    #[test]
    fn the_same_seed_gives_the_same_result_and_bounds_hold() {
        let f = |x: &[f64]| x.iter().map(|v| (v - 5.0).powi(2)).sum::<f64>();
        let config =
            CmaConfig { population: 0, initial_sigma: 0.5, min_sigma: 1e-6, generations: 300, bound: 1.0, seed: 9 };
        let a = minimise(&[0.0; 3], &config, &[], batch(f, 3)).expect("runs");
        let b = minimise(&[0.0; 3], &config, &[], batch(f, 3)).expect("runs");
        assert_eq!(a, b);
        assert!(a.best.iter().all(|v| (v - 1.0).abs() < 1e-3), "pushed against the bound: {:?}", a.best);
    }
}
