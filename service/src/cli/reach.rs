//! `bodyschema reach`: the experiments of Jamone et al. (RAS 2014) with the gaze-coded
//! reachability map.
//!
//! - `learn`: random targets are drawn in the space the head can fixate, each is fixated
//!   (q_gaze = [neck yaw, neck pitch, vergence]) and reached for; the attempt's label R
//!   updates the map R = f(q_gaze), whose NMSE on held-out attempts is reported after 25,
//!   50, 200 and 500 trials.
//! - `wholebody`: targets the head alone fixates badly (R < 0.5) or not at all are made
//!   reachable by moving torso and gaze up the map, then reached for.
//! - `slice`: a picture of the map at one neck pitch.
//! - `strategy`: which arm, with or without the torso, or none (`reach_strategy.rs`).
//! - `learn-arm`: reaching learnt in gaze coordinates, no kinematic model (`reach_learn_arm.rs`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_calib::reach::attempt::{ReachConfig, attempt};
use bodyschema_calib::reach::map::{Attempt, ReachabilityMap};
use bodyschema_calib::reach::wholebody::PrepareConfig;
use rand::SeedableRng;
use serde_json::json;

use bodyschema_calib::reach::ReachSetup;

use super::arm_args::ArmArgs;
use crate::map_slice::slice_png;

const CHECKPOINTS: [usize; 4] = [25, 50, 200, 500];

#[derive(Debug, clap::Subcommand)]
pub enum ReachCommand {
    /// Learn an arm's reachability map from reaching attempts and report its NMSE
    Learn(LearnArgs),
    /// Move torso and gaze up the map for badly reachable targets, then reach for them
    Wholebody(WholebodyArgs),
    /// Draw the map at one neck pitch as a yaw × vergence picture with a colour bar
    Slice(SliceArgs),
    /// Choose how to reach (which arm, with or without the torso, or not at all) for
    /// simulated targets, against an oracle on the true model
    Strategy(super::reach_strategy::StrategyArgs),
    /// Learn to reach in gaze coordinates without the kinematic model (the James protocol):
    /// the eye–arm forward map, the learned Jacobian, then reaches
    LearnArm(super::reach_learn_arm::LearnArmArgs),
    /// Online SOM motor map and open/closed-loop blending with the hand, or the hand and one
    /// eye, occluded (Gaskett and Cheng)
    Occlusion(super::reach_learn_arm::OcclusionArgs),
}

#[derive(Debug, clap::Args)]
pub struct LearnArgs {
    #[command(flatten)]
    arm: ArmArgs,
    #[arg(long, default_value_t = 500)]
    trials: usize,
    /// Held-out attempts the NMSE is measured on
    #[arg(long, default_value_t = 250)]
    test: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the learnt map (JSON: LWPR model, gaze box and the attempts)
    #[arg(long, value_name = "FILE")]
    map_out: Option<PathBuf>,
    /// Write every training attempt as CSV (yaw, pitch, vergence in degrees, R, reached)
    #[arg(long, value_name = "FILE")]
    attempts_csv: Option<PathBuf>,
    #[command(flatten)]
    rerun: crate::live_view::RerunArgs,
}

#[derive(Debug, clap::Args)]
pub struct WholebodyArgs {
    #[command(flatten)]
    arm: ArmArgs,
    /// A map written by `reach learn --map-out`; without it, one is learnt first
    #[arg(long, value_name = "FILE")]
    map: Option<PathBuf>,
    /// Attempts the map is learnt from when no --map is given
    #[arg(long, default_value_t = 500)]
    trials: usize,
    #[arg(long, default_value_t = 25)]
    targets: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

#[derive(Debug, clap::Args)]
pub struct SliceArgs {
    /// A map written by `reach learn --map-out`
    #[arg(long, value_name = "FILE")]
    map: PathBuf,
    /// The neck pitch of the slice (degrees)
    #[arg(long, allow_hyphen_values = true)]
    pitch: f64,
    /// Attempts within this many degrees of the pitch are drawn on the slice
    #[arg(long, default_value_t = 4.0)]
    tolerance_deg: f64,
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
}

pub(super) fn run(command: ReachCommand) -> Result<()> {
    match command {
        ReachCommand::Learn(args) => learn(args),
        ReachCommand::Wholebody(args) => wholebody(args),
        ReachCommand::Slice(args) => slice(args),
        ReachCommand::Strategy(args) => super::reach_strategy::run(args),
        ReachCommand::LearnArm(args) => super::reach_learn_arm::run(args),
        ReachCommand::Occlusion(args) => super::reach_learn_arm::run_occlusion(args),
    }
}

fn nmse(map: &ReachabilityMap, test: &[Attempt]) -> Result<f64> {
    let mean = test.iter().map(|a| a.r).sum::<f64>() / test.len() as f64;
    let variance = test.iter().map(|a| (a.r - mean).powi(2)).sum::<f64>() / test.len() as f64;
    let mut mse = 0.0;
    for a in test {
        mse += (map.r(&a.gaze)? - a.r).powi(2);
    }
    Ok(mse / test.len() as f64 / variance.max(1e-12))
}

/// What learning a map measured.
struct Learnt {
    map: ReachabilityMap,
    nmse_after: BTreeMap<usize, f64>,
    update_us: f64,
    query_us: f64,
}

/// Learns a map from `trials` attempts drawn with `seed`; the NMSE on `test` is taken at the
/// checkpoints (none when `test` is empty).
fn learn_map(bench: &ReachSetup, trials: usize, seed: u64, test: &[Attempt]) -> Result<Learnt> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut nmse_after = BTreeMap::new();
    let (mut update_s, mut query_s, mut queries) = (0.0, 0.0, 0usize);
    let progress = crate::progress::Progress::new(trials as u64, "attempts", "reaching");
    let map = bench.learn_map(trials, &mut rng, |map, update| -> Result<()> {
        update_s += update.as_secs_f64();
        let done = map.attempts().len();
        if !test.is_empty() && (CHECKPOINTS.contains(&done) || done == trials) {
            let start = std::time::Instant::now();
            nmse_after.insert(done, nmse(map, test)?);
            query_s += start.elapsed().as_secs_f64();
            queries += test.len();
        }
        progress.inc(1);
        Ok(())
    })?;
    progress.finish();
    Ok(Learnt {
        map,
        nmse_after,
        update_us: update_s * 1e6 / trials as f64,
        query_us: query_s * 1e6 / queries.max(1) as f64,
    })
}

fn learn(args: LearnArgs) -> Result<()> {
    if args.trials == 0 || args.test < 2 {
        bail!("--trials must be at least 1 and --test at least 2");
    }
    args.rerun.check()?;
    let bench = args.arm.setup()?;
    let mut test_rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed ^ 0x7e57);
    let mut test = Vec::with_capacity(args.test);
    while test.len() < args.test {
        if let Some(attempt) = bench.attempt(&bench.draw(&mut test_rng))? {
            test.push(attempt);
        }
    }
    let learnt = learn_map(&bench, args.trials, args.seed, &test)?;
    let map = &learnt.map;
    let reached = map.attempts().iter().filter(|a| a.reached).count();
    let reachable = test.iter().filter(|a| a.r >= 0.5).count() as f64 / test.len() as f64;
    println!("{:<8} {:>8}", "trials", "NMSE");
    for (k, v) in &learnt.nmse_after {
        println!("{k:<8} {v:>8.3}");
    }
    println!(
        "{} arm: {reached} of {} attempts reached; {:.0} % of the held-out targets reachable; {} receptive fields",
        bench.arm_name,
        args.trials,
        100.0 * reachable,
        map.receptive_fields()
    );
    if let Some(view) = args.rerun.open("bodyschema_reach_learn")? {
        let checkpoints: Vec<(usize, f64)> = learnt.nmse_after.iter().map(|(k, v)| (*k, *v)).collect();
        crate::live_view::log_reach_map(&view, map, &checkpoints)?;
    }
    if let Some(path) = &args.map_out {
        std::fs::write(path, map.to_json()?).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.attempts_csv {
        let mut csv = String::from("yaw_deg,pitch_deg,vergence_deg,r,reached\n");
        for a in map.attempts() {
            let [y, p, v] = a.gaze.map(f64::to_degrees);
            csv += &format!("{y:.4},{p:.4},{v:.4},{:.5},{}\n", a.r, a.reached as u8);
        }
        std::fs::write(path, csv).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = &args.json {
        let nmse_after: BTreeMap<String, f64> = learnt.nmse_after.iter().map(|(k, v)| (k.to_string(), *v)).collect();
        let report = json!({
            "benchmark": "reach-learn",
            "arm": bench.arm_name,
            "seed": args.seed,
            "trials": args.trials,
            "test_samples": test.len(),
            "nmse_after": nmse_after,
            "reached_fraction": reached as f64 / args.trials as f64,
            "test_reachable_fraction": reachable,
            "receptive_fields": map.receptive_fields(),
            "update_us": learnt.update_us,
            "query_us": learnt.query_us,
            "machine": super::machine::machine(),
        });
        crate::results::write_json(path, &report)?;
    }
    Ok(())
}

fn read_map(path: &Path) -> Result<ReachabilityMap> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read the map {}", path.display()))?;
    ReachabilityMap::from_json(&text).with_context(|| format!("{} is not a reachability map", path.display()))
}

/// One target of the whole-body experiment and how it ended.
#[derive(Debug, serde::Serialize)]
struct WholebodyRow {
    target_m: [f64; 3],
    /// The map's R with the head alone fixating it (torso at rest); `None`: it cannot.
    r_head_alone: Option<f64>,
    r_estimated: f64,
    r_actual: f64,
    reached: bool,
    torso_deg: [f64; 3],
    gaze_deg: [f64; 3],
    steps: usize,
    body_turning_steps: usize,
}

fn wholebody(args: WholebodyArgs) -> Result<()> {
    let bench = args.arm.setup()?;
    let map = match &args.map {
        Some(path) => read_map(path)?,
        None => learn_map(&bench, args.trials.max(1), args.seed, &[])?.map,
    };
    if map.arm != bench.arm_name {
        bail!("the map is for the {} arm, not the {} arm (--arm)", map.arm, bench.arm_name);
    }
    let start = bench.start();
    let body = bench.whole_body()?;
    let config = PrepareConfig::default();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed ^ 0xb0d1);
    let mut rows = Vec::with_capacity(args.targets);
    let progress = crate::progress::Progress::new(args.targets as u64, "targets", "whole-body reaching");
    for _ in 0..args.targets {
        let target = bench.draw_torso_target(&map, &mut rng, 100_000)?.ok_or_else(|| {
            anyhow::anyhow!("found no target that the body makes reachable in 100 000 draws: is the map learnt?")
        })?;
        let prepared = body.prepare(&map, &start, &target, &config)?;
        let outcome = attempt(&bench.arm, &bench.eyes, &prepared.q, &target, &ReachConfig::default())?;
        let r_head_alone = bench.gaze.fixate(&bench.rest, &target).ok().map(|g| map.r(&g)).transpose()?;
        rows.push(WholebodyRow {
            target_m: [target.x, target.y, target.z],
            r_head_alone,
            r_estimated: prepared.r,
            r_actual: outcome.r,
            reached: outcome.reached && prepared.fixated,
            torso_deg: body.torso(&prepared.q).map(f64::to_degrees),
            gaze_deg: prepared.gaze.map(f64::to_degrees),
            steps: prepared.steps,
            body_turning_steps: prepared.body_turning_steps,
        });
        progress.inc(1);
    }
    progress.finish();
    println!(
        "{:>3} {:>10} {:>7} {:>7} {:>8} {:>22} {:>6}",
        "#", "R alone", "R est", "R real", "reached", "torso yaw/pitch/roll °", "steps"
    );
    for (i, row) in rows.iter().enumerate() {
        let alone = row.r_head_alone.map_or("no fixation".to_owned(), |r| format!("{r:.3}"));
        let [y, p, r] = row.torso_deg;
        println!(
            "{:>3} {alone:>10} {:>7.3} {:>7.3} {:>8} {:>22} {:>6}",
            i + 1,
            row.r_estimated,
            row.r_actual,
            if row.reached { "yes" } else { "no" },
            format!("{y:.1} / {p:.1} / {r:.1}"),
            row.steps
        );
    }
    let reached = rows.iter().filter(|r| r.reached).count();
    let above_half = rows.iter().filter(|r| r.r_actual > 0.5).count();
    let mean_abs_r_error =
        rows.iter().map(|r| (r.r_actual - r.r_estimated).abs()).sum::<f64>() / rows.len().max(1) as f64;
    println!(
        "{reached} of {} targets reached, {above_half} end with R > 0.5; mean |R_actual − R_estimated| = {mean_abs_r_error:.4}",
        rows.len()
    );
    if let Some(path) = &args.json {
        let k = body.k_bh;
        let report = json!({
            "benchmark": "reach-wholebody",
            "arm": bench.arm_name,
            "seed": args.seed,
            "map_attempts": map.attempts().len(),
            "attempts": rows.len(),
            "reached": reached,
            "final_r": rows.iter().map(|r| r.r_actual).collect::<Vec<_>>(),
            "estimated_r": rows.iter().map(|r| r.r_estimated).collect::<Vec<_>>(),
            "mean_abs_r_error": mean_abs_r_error,
            "k_bh": rows_of(&k),
            "gaze_per_body": rows_of(&body.gaze_per_body),
            "targets": rows,
            "machine": super::machine::machine(),
        });
        crate::results::write_json(path, &report)?;
    }
    Ok(())
}

fn rows_of(m: &nalgebra::Matrix3<f64>) -> [[f64; 3]; 3] {
    [0, 1, 2].map(|r| [m[(r, 0)], m[(r, 1)], m[(r, 2)]])
}

fn slice(args: SliceArgs) -> Result<()> {
    let map = read_map(&args.map)?;
    let (png, shown) = slice_png(&map, args.pitch, args.tolerance_deg)?;
    std::fs::write(&args.out, png).with_context(|| format!("cannot write {}", args.out.display()))?;
    println!("wrote {} ({shown} attempts within ±{}° of the pitch)", args.out.display(), args.tolerance_deg);
    Ok(())
}
