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
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

fn normal(rng: &mut ChaCha8Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Minimises `objective` from `start`. `objective` gets candidates (candidate-major, one
/// after the other) and fills one value per candidate; lower is better. Errors of the
/// objective are passed on.
pub fn minimise<E>(
    start: &[f64],
    config: &CmaConfig,
    mut objective: impl FnMut(&[f64], &mut [f64]) -> Result<(), E>,
) -> Result<CmaResult, E> {
    let n = start.len();
    let lambda = if config.population > 0 { config.population } else { 4 + (3.0 * (n as f64).ln()) as usize };
    let mu = lambda / 2;
    // Recombination weights, log-decreasing, normalised.
    let raw: Vec<f64> = (0..mu).map(|i| ((lambda as f64 + 1.0) / 2.0).ln() - ((i + 1) as f64).ln()).collect();
    let total: f64 = raw.iter().sum();
    let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
    let mueff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
    let nf = n as f64;
    let cc = (4.0 + mueff / nf) / (nf + 4.0 + 2.0 * mueff / nf);
    let cs = (mueff + 2.0) / (nf + mueff + 5.0);
    let c1 = 2.0 / ((nf + 1.3).powi(2) + mueff);
    let cmu = (1.0 - c1).min(2.0 * (mueff - 2.0 + 1.0 / mueff) / ((nf + 2.0).powi(2) + mueff));
    let damps = 2.0 * mueff / lambda as f64 + 0.3 + cs;
    let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));

    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let mut mean = DVector::from_column_slice(start);
    let mut sigma = config.initial_sigma;
    let mut covariance = DMatrix::<f64>::identity(n, n);
    let (mut pc, mut ps) = (DVector::<f64>::zeros(n), DVector::<f64>::zeros(n));
    let mut first = [0.0];
    objective(start, &mut first)?;
    let mut result = CmaResult { best: start.to_vec(), value: first[0], generations: 0, evaluations: 1 };
    let mut candidates = vec![0.0; lambda * n];
    let mut values = vec![0.0; lambda];
    while result.generations < config.generations && sigma >= config.min_sigma {
        result.generations += 1;
        // C = B·D²·Bᵀ; sampling x = m + σ·B·D·z.
        let eigen = covariance.clone().symmetric_eigen();
        let d = eigen.eigenvalues.map(|v| v.max(1e-20).sqrt());
        let b = eigen.eigenvectors;
        let bd = &b * DMatrix::from_diagonal(&d);
        for k in 0..lambda {
            let z = DVector::from_fn(n, |_, _| normal(&mut rng));
            let x = &mean + (&bd * z) * sigma;
            for (slot, v) in candidates[k * n..(k + 1) * n].iter_mut().zip(x.iter()) {
                *slot = v.clamp(-config.bound, config.bound);
            }
        }
        objective(&candidates, &mut values)?;
        result.evaluations += lambda;
        let mut order: Vec<usize> = (0..lambda).collect();
        order.sort_by(|&a, &b| values[a].total_cmp(&values[b]));
        if values[order[0]] < result.value {
            result.value = values[order[0]];
            result.best = candidates[order[0] * n..(order[0] + 1) * n].to_vec();
        }
        let old_mean = mean.clone();
        mean = DVector::zeros(n);
        for (w, &k) in weights.iter().zip(&order) {
            mean += DVector::from_column_slice(&candidates[k * n..(k + 1) * n]) * *w;
        }
        let step = (&mean - &old_mean) / sigma;
        // C^(-1/2)·step through the eigen-decomposition.
        let inv_sqrt = &b * DMatrix::from_diagonal(&d.map(|v| 1.0 / v)) * b.transpose();
        ps = &ps * (1.0 - cs) + (&inv_sqrt * &step) * (cs * (2.0 - cs) * mueff).sqrt();
        let generation = result.generations as f64;
        let hsig = ps.norm() / (1.0 - (1.0 - cs).powf(2.0 * generation)).sqrt() / chi_n < 1.4 + 2.0 / (nf + 1.0);
        pc = &pc * (1.0 - cc) + &step * if hsig { (cc * (2.0 - cc) * mueff).sqrt() } else { 0.0 };
        let mut rank_mu = DMatrix::<f64>::zeros(n, n);
        for (w, &k) in weights.iter().zip(&order) {
            let y = (DVector::from_column_slice(&candidates[k * n..(k + 1) * n]) - &old_mean) / sigma;
            rank_mu += &y * y.transpose() * *w;
        }
        let correction = if hsig { 0.0 } else { c1 * cc * (2.0 - cc) };
        covariance = &covariance * (1.0 - c1 - cmu + correction) + &pc * pc.transpose() * c1 + rank_mu * cmu;
        sigma *= ((cs / damps) * (ps.norm() / chi_n - 1.0)).exp();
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
        let result = minimise(&[0.0; 7], &config, batch(f, 7)).expect("runs");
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
        let result = minimise(&[0.0; 4], &config, batch(f, 4)).expect("runs");
        assert!(result.best.iter().all(|v| (v - 0.35).abs() < 0.01), "{:?}", result.best);
    }

    #[test]
    fn the_same_seed_gives_the_same_result_and_bounds_hold() {
        let f = |x: &[f64]| x.iter().map(|v| (v - 5.0).powi(2)).sum::<f64>();
        let config =
            CmaConfig { population: 0, initial_sigma: 0.5, min_sigma: 1e-6, generations: 300, bound: 1.0, seed: 9 };
        let a = minimise(&[0.0; 3], &config, batch(f, 3)).expect("runs");
        let b = minimise(&[0.0; 3], &config, batch(f, 3)).expect("runs");
        assert_eq!(a, b);
        assert!(a.best.iter().all(|v| (v - 1.0).abs() < 1e-3), "pushed against the bound: {:?}", a.best);
    }
}
