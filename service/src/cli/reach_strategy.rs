//! `bodyschema reach strategy`: strategy selection over the arms and the torso (the ASIMO
//! whole-body interaction paper) on the simulated robot, against an oracle on the true
//! model. Learns every arm's map first, then runs the experiments of
//! [`bodyschema_experiments::strategy_experiment`] and reports the acceptance's figures.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use bodyschema_calib::decide::strategy::StrategyConfig;
use bodyschema_calib::reach::ReachSetup;
use bodyschema_experiments::strategy_experiment::{
    ExperimentArm, StrategyExperiment, StrategyExperimentConfig, StrategyReport,
};
use rand::SeedableRng;
use serde_json::json;

use crate::plots::{Series, line_plot};
use crate::robot_args::RobotArgs;

#[derive(Debug, clap::Args)]
pub struct StrategyArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Attempts each arm's map is learnt from
    #[arg(long, default_value_t = 500)]
    trials: usize,
    /// Single-decision targets
    #[arg(long, default_value_t = 125)]
    targets: usize,
    /// Searches for a target placed at random
    #[arg(long, default_value_t = 20)]
    searches: usize,
    /// Duration of the boundary hold (s)
    #[arg(long, default_value_t = 60.0)]
    hold_s: f64,
    /// The chosen strategy is replaced only by one cheaper by this much [default: the
    /// selector's]
    #[arg(long)]
    switch_margin: Option<f64>,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the figures, every target and the sweep as JSON
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the sweep's plots (chosen strategy and costs over time) into this folder
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
    #[command(flatten)]
    rerun: crate::live_view::RerunArgs,
}

/// The acceptance's targets, printed beside the measured figures.
const TARGETS: [(&str, &str); 8] = [
    ("success_rate", "≥ 0.95"),
    ("wrong_none_rate", "≤ 0.05"),
    ("mean_abs_r_error", "≤ 0.024"),
    ("oracle_agreement", "≥ 0.95"),
    ("boundary_switches", "0"),
    ("occlusion_bridge_error_mm", "≤ 10"),
    ("search_fixations_mean", "≤ 35"),
    ("select_us", "≤ 5000"),
];

pub(super) fn run(args: StrategyArgs) -> Result<()> {
    if !(args.hold_s.is_finite() && args.hold_s > 0.0) {
        anyhow::bail!("--hold-s must be a positive number of seconds");
    }
    args.rerun.check()?;
    let loaded = args.robot.load(false)?;
    let names: Vec<String> = loaded
        .profile
        .arms
        .iter()
        .filter(|a| loaded.profile.gaze().is_ok_and(|g| g.boxes.contains_key(&a.name)))
        .map(|a| a.name.clone())
        .collect();
    let mut arms = Vec::with_capacity(names.len());
    for (k, name) in names.iter().enumerate() {
        let setup = ReachSetup::new(&loaded.robot, &loaded.profile, name).with_context(|| format!("the {name} arm"))?;
        let body = setup.whole_body()?;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed.wrapping_add(k as u64));
        let progress = crate::progress::Progress::new(args.trials as u64, "attempts", &format!("{name} arm's map"));
        let map = setup.learn_map(args.trials.max(1), &mut rng, |_, _| -> Result<()> {
            progress.inc(1);
            Ok(())
        })?;
        progress.finish();
        arms.push(ExperimentArm { setup, body, map });
    }
    let config = StrategyExperimentConfig {
        targets: args.targets,
        searches: args.searches,
        hold_s: args.hold_s,
        seed: args.seed,
        ..StrategyExperimentConfig::default()
    };
    let mut strategy = StrategyConfig::default();
    if let Some(margin) = args.switch_margin {
        if !(margin.is_finite() && margin >= 0.0) {
            anyhow::bail!("--switch-margin must be a non-negative number");
        }
        strategy.switch_margin = margin;
    }
    let mut experiment = StrategyExperiment::new(&arms, config, strategy)?;
    let report = experiment.run(|stage| eprintln!("reach strategy: {stage}"))?;
    print_report(&report);
    if let Some(view) = args.rerun.open("bodyschema_reach_strategy")? {
        crate::live_view::log_strategy_sweep(&view, &report.strategies, &report.sweep);
    }
    if let Some(dir) = &args.plots {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        plot_sweep(&report, dir)?;
    }
    if let Some(path) = &args.json {
        let extra = json!({ "seed": args.seed, "map_attempts": args.trials });
        crate::results::write_benchmark(path, &report, "reach-strategy", &super::machine::machine(), extra)?;
    }
    Ok(())
}

fn print_report(report: &StrategyReport) {
    crate::results::print_figures(report, &TARGETS);
    println!(
        "{:<38} {:>12} {:>10}",
        "boundary_switches_without_hysteresis", report.boundary_switches_without_hysteresis, "(reported)"
    );
    println!(
        "{} of {} targets reachable by some strategy on the true model; {} of them reached",
        report.reachable_targets, report.targets, report.reachable_reached
    );
}

/// Two plots of the sweep: the chosen and the oracle's strategy over time (0 = none, then
/// the strategies in order), and every strategy's cost.
fn plot_sweep(report: &StrategyReport, dir: &Path) -> Result<()> {
    let level = |name: &str| report.strategies.iter().position(|s| s == name).map_or(0.0, |k| (k + 1) as f64);
    let steps = |pick: &dyn Fn(&bodyschema_experiments::strategy_experiment::SweepRow) -> &str| Series {
        name: String::new(),
        points: report.sweep.iter().map(|r| (r.t_s, level(pick(r)))).collect(),
        dot: None,
    };
    let chosen = Series { name: "chosen".into(), ..steps(&|r| r.chosen.as_str()) };
    let mut oracle = Series { name: "oracle (true model)".into(), ..steps(&|r| r.oracle.as_str()) };
    // Offset a little so both lines show where they agree.
    oracle.points.iter_mut().for_each(|p| p.1 += 0.06);
    let legend: Vec<String> = std::iter::once("0 none".to_owned())
        .chain(report.strategies.iter().enumerate().map(|(k, s)| format!("{} {s}", k + 1)))
        .collect();
    line_plot(
        &dir.join("sweep_strategy.png"),
        &format!("strategy over the sweep ({})", legend.join(", ")),
        "time (s)",
        "strategy",
        &[chosen, oracle],
    )?;
    let costs: Vec<Series> = report
        .strategies
        .iter()
        .enumerate()
        .map(|(k, name)| Series {
            name: name.clone(),
            points: report.sweep.iter().filter_map(|r| r.costs.get(k).map(|c| (r.t_s, c.min(2.0)))).collect(),
            dot: None,
        })
        .collect();
    line_plot(
        &dir.join("sweep_costs.png"),
        "strategy costs over the sweep (clipped at 2)",
        "time (s)",
        "cost",
        &costs,
    )?;
    Ok(())
}
