//! `bodyschema reach learn-arm`: the James protocol on the simulated robot, whose arm carries
//! the profile's simulation offsets (the learnt maps must absorb them): the eye–arm forward
//! map from babbling, the learned inverse Jacobian from perturbations, then reaches (open
//! loop on the inverted map, closed loop on the hand's stereo projections), beside the
//! model-based reach with the nominal and the true kinematics
//! ([`bodyschema_experiments::learn_arm`]).
//!
//! `bodyschema reach occlusion`: after the same learning, two minutes of online SOM learning
//! and the reaches with the hand, or the hand and one eye, occluded
//! ([`bodyschema_experiments::occlusion_experiment`]).

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use bodyschema_calib::learn::jacobian::Learns;
use bodyschema_experiments::learn_arm::{self, LearnArmConfig, LearnArmReport};
use bodyschema_experiments::occlusion_experiment::{self, OcclusionConfig, OcclusionReport};
use bodyschema_model::REFERENCE_OFFSETS_DEG;
use serde_json::json;

use crate::plots::{Series, line_plot};

#[derive(Debug, clap::Args)]
pub struct LearnArmArgs {
    #[command(flatten)]
    arm: super::arm_args::ArmArgs,
    /// Babbling samples the forward map learns from
    #[arg(long, default_value_t = 2168)]
    train: usize,
    /// Reaches to measure
    #[arg(long, default_value_t = 50)]
    reaches: usize,
    /// Learn the forward map in RFWR mode (full local regressions, no projection)
    #[arg(long)]
    rfwr: bool,
    /// Learn J's coefficients over the postures and invert the prediction (Ĵ⁺ = pinv(Ĵ)),
    /// instead of J⁺'s coefficients (the paper's)
    #[arg(long)]
    learn_jacobian: bool,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the figures and every reach as JSON
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the learning curve and one reach's image path into this folder
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
}

/// The acceptance's targets, printed beside the measured figures.
const TARGETS: [(&str, &str); 5] = [
    ("forward_map_mse_deg2", "≤ 5.7"),
    ("jacobian_mse", "≤ 2"),
    ("reached_fraction", "≥ 0.95"),
    ("open_loop_median_error_mm", "≤ 30"),
    ("path_ratio_median", "≤ 1.15"),
];

pub(super) fn run(args: LearnArmArgs) -> Result<()> {
    if args.train < 10 || args.reaches == 0 {
        bail!("--train must be at least 10 and --reaches at least 1");
    }
    let (setup, offsets_deg) = arm_with_offsets(&args.arm)?;
    let mut config = LearnArmConfig {
        train_samples: args.train,
        reaches: args.reaches,
        ..LearnArmConfig::new(args.seed, offsets_deg.iter().map(|d| d.to_radians()).collect())
    };
    config.forward.rfwr = args.rfwr;
    if args.learn_jacobian {
        config.jacobian_learns = Learns::Jacobian;
    }
    let report = learn_arm::run(&setup, &config, |stage| eprintln!("reach learn-arm: {stage}"))
        .with_context(|| format!("the {} arm", setup.arm_name))?;
    print_report(&report, &setup.arm_name);
    if let Some(dir) = &args.plots {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        plot(&report, dir)?;
    }
    if let Some(path) = &args.json {
        let extra = json!({ "seed": args.seed, "arm": setup.arm_name, "offsets_deg": offsets_deg });
        crate::results::write_benchmark(path, &report, "reach-learn-arm", &super::machine::machine(), extra)?;
    }
    Ok(())
}

/// The arm's setup and its true offsets: the profile's simulation offsets, else the
/// calibration benchmark's reference offsets (degrees).
fn arm_with_offsets(arm: &super::arm_args::ArmArgs) -> Result<(bodyschema_calib::reach::ReachSetup, Vec<f64>)> {
    let setup = arm.setup()?;
    let loaded = arm.robot.load(false)?;
    let spec = loaded.profile.arm(&setup.arm_name)?;
    let offsets_deg = spec
        .simulation
        .as_ref()
        .map(|s| s.offsets_deg.clone())
        .filter(|o| o.len() == spec.joints.len())
        .unwrap_or_else(|| REFERENCE_OFFSETS_DEG.iter().copied().take(spec.joints.len()).collect());
    Ok((setup, offsets_deg))
}

#[derive(Debug, clap::Args)]
pub struct OcclusionArgs {
    #[command(flatten)]
    arm: super::arm_args::ArmArgs,
    /// Seconds of online SOM learning
    #[arg(long, default_value_t = 120.0)]
    learn_s: f64,
    /// Targets of the occlusion reaches
    #[arg(long, default_value_t = 30)]
    reaches: usize,
    /// Babbling samples the forward map learns from first
    #[arg(long, default_value_t = 2168)]
    train: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Write the figures as JSON
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Write the SOM's coverage over the online learning into this folder
    #[arg(long, value_name = "DIR")]
    plots: Option<PathBuf>,
}

const OCCLUSION_TARGETS: [(&str, &str); 4] = [
    ("som_coverage", "≥ 0.9"),
    ("hand_and_eye_occluded_median_error_mm", "≤ 60"),
    ("blend_peak_accel_ratio", "≤ 0.5"),
    ("all_visible_median_error_mm", "—"),
];

pub(super) fn run_occlusion(args: OcclusionArgs) -> Result<()> {
    if !(args.learn_s.is_finite() && args.learn_s > 0.0) || args.reaches == 0 || args.train < 10 {
        bail!("--learn-s must be positive, --reaches at least 1 and --train at least 10");
    }
    let (setup, offsets_deg) = arm_with_offsets(&args.arm)?;
    let protocol = LearnArmConfig {
        train_samples: args.train,
        ..LearnArmConfig::new(args.seed, offsets_deg.iter().map(|d| d.to_radians()).collect())
    };
    let config = OcclusionConfig { learn_s: args.learn_s, reaches: args.reaches, ..OcclusionConfig::default() };
    let report = occlusion_experiment::run(&setup, &protocol, &config, |stage| eprintln!("reach occlusion: {stage}"))
        .with_context(|| format!("the {} arm", setup.arm_name))?;
    print_occlusion(&report);
    if let Some(dir) = &args.plots {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let curve = Series { name: "SOM coverage".into(), points: report.coverage_curve.clone(), dot: None };
        line_plot(
            &dir.join("som_coverage.png"),
            "SOM: share of the 400 units whose posture puts the hand in both images",
            "online learning (s)",
            "coverage",
            &[curve],
        )?;
    }
    if let Some(path) = &args.json {
        let extra = json!({ "seed": args.seed, "arm": setup.arm_name, "offsets_deg": offsets_deg });
        crate::results::write_benchmark(path, &report, "reach-occlusion", &super::machine::machine(), extra)?;
    }
    Ok(())
}

fn print_occlusion(report: &OcclusionReport) {
    crate::results::print_figures(report, &OCCLUSION_TARGETS);
    let hidden = report.hand_occluded_median_error_mm;
    println!(
        "hand occluded, median: {:.1} mm with the forward map (≤ 30), {:.1} mm with the SOM alone (≤ 50); \
         hand and eye occluded with the SOM: {:.1} mm; {} SOM samples",
        hidden.lwpr, hidden.som, report.hand_and_eye_occluded_som_median_error_mm, report.som_samples
    );
}

fn print_report(report: &LearnArmReport, arm: &str) {
    crate::results::print_figures(report, &TARGETS);
    println!(
        "{arm} arm, median hand error: learnt {:.1} mm open loop, {:.2} mm closed loop; model-based open loop {:.1} mm \
         uncalibrated, {:.2} mm calibrated",
        report.open_loop_median_error_mm,
        report.final_median_error_mm,
        report.uncalibrated_median_error_mm,
        report.calibrated_median_error_mm
    );
}

/// The forward map's test MSE over the training samples, and the first reach's hand path in
/// the left image with its target.
fn plot(report: &LearnArmReport, dir: &std::path::Path) -> Result<()> {
    let curve = Series {
        name: "f_arm test MSE".into(),
        points: report.learning_curve.iter().map(|&(n, m)| (n as f64, m)).collect(),
        dot: None,
    };
    line_plot(
        &dir.join("learning_curve.png"),
        "forward map: test MSE (mean of yaw, pitch, vergence)",
        "training samples",
        "MSE (deg²)",
        &[curve],
    )?;
    if let Some(reach) = report.reaches.first() {
        let path = Series {
            name: "hand (left image)".into(),
            points: reach.left_path_px.iter().map(|p| (p[0], -p[1])).collect(),
            dot: reach.left_path_px.last().map(|p| (p[0], -p[1])),
        };
        line_plot(
            &dir.join("reach_image_path.png"),
            "one closed-loop reach: the hand's path in the left image (v up)",
            "u (px)",
            "−v (px)",
            &[path],
        )?;
    }
    Ok(())
}
