//! The LWPR literature's "cross" benchmark: the function, and learning it from noisy samples.

use serde::{Deserialize, Serialize};

use super::lwpr::{Lwpr, LwprConfig, LwprError};

/// The result of [`cross_benchmark`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CrossBenchmark {
    /// The normalised mean squared error on the noiseless grid.
    pub nmse: f64,
    /// Receptive fields of the trained model.
    pub receptive_fields: usize,
    /// Mean time of one update (microseconds).
    pub update_us: f64,
    /// Mean time of one prediction (microseconds).
    pub predict_us: f64,
    /// Training samples learnt.
    pub samples: usize,
}

/// The LWPR literature's benchmark: `samples` points uniform in [−1, 1]² with noise uniform
/// in ±0.05 learnt once each, then the normalised MSE on the noiseless 41×41 grid; the
/// times are per call, averaged over all calls.
pub fn cross_benchmark(config: LwprConfig, samples: usize, seed: u64) -> Result<(Lwpr, CrossBenchmark), LwprError> {
    use rand::{Rng, SeedableRng};
    let mut model = Lwpr::new(config)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let data: Vec<([f64; 2], f64)> = (0..samples)
        .map(|_| {
            let x = [rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)];
            (x, cross(&x) + rng.random_range(-0.05..0.05))
        })
        .collect();
    let start = std::time::Instant::now();
    for (x, y) in &data {
        model.update(x, *y)?;
    }
    let update_us = start.elapsed().as_secs_f64() * 1e6 / samples.max(1) as f64;
    let grid: Vec<[f64; 2]> =
        (0..41).flat_map(|i| (0..41).map(move |j| [-1.0 + i as f64 * 0.05, -1.0 + j as f64 * 0.05])).collect();
    let start = std::time::Instant::now();
    let predictions: Vec<f64> = grid.iter().map(|x| model.predict(x).map(|p| p.value)).collect::<Result<_, _>>()?;
    let predict_us = start.elapsed().as_secs_f64() * 1e6 / grid.len() as f64;
    let truth: Vec<f64> = grid.iter().map(cross).collect();
    let mean = truth.iter().sum::<f64>() / truth.len() as f64;
    let variance = truth.iter().map(|t| (t - mean).powi(2)).sum::<f64>() / truth.len() as f64;
    let mse = predictions.iter().zip(&truth).map(|(p, t)| (p - t).powi(2)).sum::<f64>() / truth.len() as f64;
    let receptive_fields = model.receptive_fields();
    Ok((model, CrossBenchmark { nmse: mse / variance, receptive_fields, update_us, predict_us, samples }))
}

/// The 2-D "cross" function of the LWPR literature.
pub fn cross(x: &[f64; 2]) -> f64 {
    let a = (-10.0 * x[0] * x[0]).exp();
    let b = (-50.0 * x[1] * x[1]).exp();
    let c = 1.25 * (-5.0 * (x[0] * x[0] + x[1] * x[1])).exp();
    a.max(b).max(c)
}
