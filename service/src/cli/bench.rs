//! Benchmarks that print JSON: `bodyschema bench fk` (forward kinematics),
//! `bodyschema bench render` (batched GPU scoring against the naive pipeline, side by side)
//! and `bodyschema bench lwpr` (LWPR on the literature's cross function).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use bodyschema_model::Chain;
use bodyschema_renderer::ScoringPlace;
use nalgebra::{Isometry3, Matrix6xX};
use rand::SeedableRng;
use rayon::prelude::*;
use serde_json::json;

use crate::robot_args::RobotArgs;

#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Forward kinematics and Jacobians per second on one chain, one thread and all threads
    Fk {
        #[command(flatten)]
        robot: RobotArgs,
        /// The chain's base link [default: the profile's base]
        #[arg(long)]
        from: Option<String>,
        /// The chain's end link [default: the hand of the profile's first arm]
        #[arg(long)]
        to: Option<String>,
        /// Seconds spent on each measurement
        #[arg(long, default_value_t = 1.0)]
        seconds: f64,
        #[arg(long, default_value_t = 7)]
        seed: u64,
        #[arg(long, value_name = "FILE", default_value = "-")]
        json: PathBuf,
    },
    /// Hypothesis-views scored per second: batched on the GPU vs one render per hypothesis
    /// with full readback and OpenCV edges on the CPU, for one arm (the bundled robot's
    /// first by default) seen by the profile's cameras
    Render {
        #[command(flatten)]
        robot: RobotArgs,
        /// The arm rendered (a profile arm) [default: the profile's first]
        #[arg(long, default_value = "")]
        arm: String,
        /// Particle counts to measure
        #[arg(long, value_delimiter = ',', default_values_t = [50usize, 200, 1000])]
        particles: Vec<usize>,
        /// Seconds spent on each batched measurement
        #[arg(long, default_value_t = 2.0)]
        seconds: f64,
        /// At most this many hypotheses go through the naive pipeline per run (it is slow)
        #[arg(long, default_value_t = 100)]
        naive_limit: usize,
        /// Where the batched renderer computes edges and sums: on the host for a software
        /// adapter and on the GPU otherwise (auto), or forced
        #[arg(long, value_enum, default_value_t = Scoring::Auto)]
        scoring: Scoring,
        #[arg(long, default_value_t = 7)]
        seed: u64,
        #[arg(long, value_name = "FILE", default_value = "-")]
        json: PathBuf,
    },
    /// LWPR on the 2-D cross function: nMSE on the 41×41 grid after 20 000 noisy samples,
    /// receptive fields, and the time of one update and one prediction
    Lwpr {
        #[arg(long, default_value_t = 20_000)]
        samples: usize,
        /// Without meta-learning: exactly the reference library's cross example
        #[arg(long)]
        no_meta: bool,
        /// Runs with seeds seed, seed+1, ...
        #[arg(long, default_value_t = 1)]
        seed: u64,
        #[arg(long, default_value_t = 5)]
        runs: u64,
        #[arg(long, value_name = "FILE", default_value = "-")]
        json: PathBuf,
    },
}

/// `--scoring`: where the batched renderer computes edges and Chamfer sums.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scoring {
    /// Host for a software adapter, GPU otherwise
    Auto,
    /// A compute pass on the adapter
    Gpu,
    /// The CPU cores
    Host,
}

pub(super) fn run(command: BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Fk { robot, from, to, seconds, seed, json } => {
            fk(robot, from.as_deref(), to.as_deref(), seconds, seed, &json)
        }
        BenchCommand::Render { robot, arm, particles, seconds, naive_limit, scoring, seed, json } => {
            let scoring = match scoring {
                Scoring::Auto => ScoringPlace::Auto,
                Scoring::Gpu => ScoringPlace::Gpu,
                Scoring::Host => ScoringPlace::Host,
            };
            let settings = super::bench_render::Settings { particles, seconds, naive_limit, scoring, seed };
            super::bench_render::run(&robot, &arm, &settings, &json)
        }
        BenchCommand::Lwpr { samples, no_meta, seed, runs, json } => lwpr(samples, !no_meta, seed, runs, &json),
    }
}

fn fk(
    robot: RobotArgs,
    from: Option<&str>,
    to: Option<&str>,
    seconds: f64,
    seed: u64,
    json: &std::path::Path,
) -> Result<()> {
    let loaded = robot.load(false)?;
    let from = from.unwrap_or(&loaded.profile.base).to_owned();
    let to = match to {
        Some(to) => to.to_owned(),
        None => loaded.profile.arm("").context("--to (the profile has no arm whose hand is the default)")?.hand.clone(),
    };
    let (from, to) = (from.as_str(), to.as_str());
    let robot = &loaded.robot;
    let chain = Chain::new(robot, from, to)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let configurations: Vec<Vec<f64>> = (0..1024).map(|_| robot.random_positions(&mut rng)).collect();
    let budget = Duration::from_secs_f64(seconds.clamp(0.05, 60.0));

    let fk_per_s = rate(budget, |i| {
        black_box(chain.forward(&configurations[i % configurations.len()]).map(|p| p.translation.x).unwrap_or(0.0));
    });
    let mut jacobian = Matrix6xX::zeros(chain.len());
    let jacobian_per_s = rate(budget, |i| {
        let _ = chain.jacobian_into(&configurations[i % configurations.len()], &mut jacobian);
        black_box(&jacobian);
    });
    let mut poses = vec![Isometry3::identity(); robot.body_count()];
    let tree_per_s = rate(budget, |i| {
        let _ = robot.body_poses(&configurations[i % configurations.len()], &mut poses);
        black_box(&poses);
    });
    // Many particles per frame: the chain is shared read-only by every rayon thread.
    let batch = 100_000;
    let start = Instant::now();
    let mut batches = 0usize;
    while start.elapsed() < budget {
        let sum: f64 = (0..batch)
            .into_par_iter()
            .map(|i| chain.forward(&configurations[i % configurations.len()]).map(|p| p.translation.x).unwrap_or(0.0))
            .sum();
        black_box(sum);
        batches += 1;
    }
    let parallel_fk_per_s = (batches * batch) as f64 / start.elapsed().as_secs_f64();

    let report = json!({
        "benchmark": "fk",
        "machine": super::machine::machine(),
        "threads": rayon::current_num_threads(),
        "chain": format!("{} -> {}", chain.base(), chain.end()),
        "chain_joints": chain.len(),
        "robot_bodies": robot.body_count(),
        "fk_per_s": fk_per_s.round(),
        "jacobian_per_s": jacobian_per_s.round(),
        "whole_tree_per_s": tree_per_s.round(),
        "parallel_fk_per_s": parallel_fk_per_s.round(),
        "parallel_speedup": parallel_fk_per_s / fk_per_s,
    });
    crate::results::write_json(json, &report)
}

/// Calls per second of `f` over about `budget`, timed in blocks to keep clock reads rare.
fn rate(budget: Duration, mut f: impl FnMut(usize)) -> f64 {
    let start = Instant::now();
    let mut calls = 0usize;
    while start.elapsed() < budget {
        for _ in 0..1000 {
            f(calls);
            calls += 1;
        }
    }
    calls as f64 / start.elapsed().as_secs_f64()
}

fn lwpr(samples: usize, meta: bool, seed: u64, runs: u64, json_path: &std::path::Path) -> Result<()> {
    use bodyschema_calib::reach::lwpr::LwprConfig;
    use bodyschema_calib::reach::lwpr_cross::cross_benchmark;
    if runs == 0 || samples == 0 {
        anyhow::bail!("--runs and --samples must be at least 1");
    }
    let config = if meta { LwprConfig::cross_benchmark() } else { LwprConfig::cross_example() };
    let mut results = Vec::new();
    for s in seed..seed + runs {
        let (_, result) = cross_benchmark(config.clone(), samples, s)?;
        tracing::info!(seed = s, nmse = result.nmse, fields = result.receptive_fields, "cross benchmark run");
        results.push((s, result));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let nmse = median(results.iter().map(|(_, r)| r.nmse).collect());
    let fields = median(results.iter().map(|(_, r)| r.receptive_fields as f64).collect());
    let update_us = median(results.iter().map(|(_, r)| r.update_us).collect());
    let predict_us = median(results.iter().map(|(_, r)| r.predict_us).collect());
    let report = json!({
        "benchmark": "lwpr-cross",
        "nmse": nmse,
        "receptive_fields": fields,
        "update_us": update_us,
        "predict_us": predict_us,
        "samples": samples,
        "statistic": "median over runs",
        "runs": results.iter().map(|(s, r)| json!({
            "seed": s, "nmse": r.nmse, "receptive_fields": r.receptive_fields,
            "update_us": r.update_us, "predict_us": r.predict_us,
        })).collect::<Vec<_>>(),
        "settings": {"init_d": config.init_d, "init_alpha": config.init_alpha, "w_gen": config.w_gen,
                     "w_prune": config.w_prune, "penalty": config.penalty, "diag_only": true,
                     "meta": config.meta, "meta_rate": config.meta_rate,
                     "noise": "uniform ±0.05", "test": "noiseless 41×41 grid on [−1, 1]²"},
        "machine": super::machine::machine(),
    });
    crate::results::write_json(json_path, &report)
}
