//! `bodyschema servo-sim`: the reach-to-grasp experiment of Vicente et al. (ICRA 2017,
//! Table I) in simulation ([`bodyschema_experiments::servo_experiment`]): open loop on the
//! uncalibrated kinematics against servoing with online calibration, printed in the paper's
//! layout, with one reach's error and velocities against time.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_experiments::ReachPose;
use bodyschema_experiments::servo_experiment::{self, ReachResult, ServoExperimentSettings, TraceSample};
use bodyschema_renderer::{AdapterChoice, Gpu};

use super::simulate::true_offsets_deg;
use crate::live_view::RerunArgs;
use crate::results::{ServoSimReport, ServoSummary};
use crate::robot_args::RobotArgs;

#[derive(Debug, clap::Args)]
pub struct ServoSimArgs {
    #[command(flatten)]
    robot: RobotArgs,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The table as JSON (open_loop_mm, closed_loop_mm)
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Folder for one pose's error and joint velocities against time (CSV and PNG)
    #[arg(long, default_value = "servo-sim")]
    out: PathBuf,
    /// Which pose's run is written to --out (1-based)
    #[arg(long, default_value_t = 1)]
    trace_pose: usize,
    /// The arm that reaches (a profile arm) [default: the profile's first]
    #[arg(long, default_value = "")]
    arm: String,
    /// True offsets, degrees: JOINT=DEG,... [default: the profile's for the arm]
    #[arg(long)]
    offsets: Option<String>,
    /// How many of the six object places to run
    #[arg(long, default_value_t = 6)]
    poses: usize,
    #[arg(long, default_value_t = 100)]
    particles: usize,
    /// Babbling frames the calibrator sees before the first reach
    #[arg(long, default_value_t = 60)]
    warmup_frames: usize,
    /// Control steps per reach at most
    #[arg(long, default_value_t = 120)]
    max_steps: usize,
    #[arg(long, default_value_t = 0.3)]
    clutter: f64,
    #[command(flatten)]
    rerun: RerunArgs,
}

pub(super) fn run(args: ServoSimArgs) -> Result<()> {
    let places = servo_experiment::PLACES_DEG.len();
    if args.poses == 0 || args.poses > places {
        bail!("--poses must be between 1 and {places}");
    }
    if args.trace_pose == 0 || args.trace_pose > args.poses {
        bail!("--trace-pose must be between 1 and --poses ({})", args.poses);
    }
    if args.max_steps == 0 {
        bail!("--max-steps must be at least 1");
    }
    args.rerun.check()?;
    let started = std::time::Instant::now();
    let loaded = args.robot.load(true)?;
    let (robot, profile) = (&loaded.robot, &loaded.profile);
    let pose = ReachPose::new(profile, &args.arm).context("--arm")?;
    let joints = pose.arm.joints.clone();
    let truth_deg = true_offsets_deg(args.offsets.as_deref(), &pose)?;
    let settings = ServoExperimentSettings {
        seed: args.seed,
        arm: pose.arm.name.clone(),
        truth: truth_deg.iter().map(|d| d.to_radians()).collect(),
        places: args.poses,
        trace_place: args.trace_pose,
        particles: args.particles,
        warmup_frames: args.warmup_frames,
        max_steps: args.max_steps,
        clutter: args.clutter,
    };
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let total = args.warmup_frames + args.poses * args.max_steps;
    let progress = crate::progress::Progress::new(total as u64, "frames", "servo-sim");
    let experiment = servo_experiment::run(gpu, robot, profile, &settings, &mut |n| progress.inc(n))?;
    progress.finish();

    let table = table(&experiment.open_loop, &experiment.closed_loop);
    print!("{table}");
    if let Some(view) = args.rerun.open("bodyschema_servo_sim")? {
        crate::live_view::log_servo(&view, args.trace_pose, &experiment.trace, &experiment.joints, &table);
    }
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    write_trace(&args.out, args.trace_pose, &experiment.trace, &experiment.joints)?;
    if let Some(path) = &args.json {
        let by_joint = |values: &[f64]| joints.iter().cloned().zip(values.iter().map(|v| v.to_degrees())).collect();
        let (format, version) = crate::results::header::<ServoSimReport>();
        let report = ServoSimReport {
            format,
            version,
            seed: args.seed,
            open_loop_mm: ServoSummary::of(&experiment.open_loop),
            closed_loop_mm: ServoSummary::of(&experiment.closed_loop),
            true_offsets_deg: by_joint(&settings.truth),
            final_offsets_deg: by_joint(&experiment.final_offsets),
            box_size_m: servo_experiment::BOX_SIZE_M,
            particles: args.particles,
            warmup_frames: args.warmup_frames,
            adapter: experiment.adapter.clone(),
            seconds: started.elapsed().as_secs_f64(),
        };
        crate::results::write_json(path, &report)?;
    }
    Ok(())
}

/// Table I of the paper: per pose, thumb, index and mean fingertip errors, open and closed loop.
fn table(open: &[ReachResult], closed: &[ReachResult]) -> String {
    use std::fmt::Write;
    let mut text = String::new();
    let _ = writeln!(text, "{:<6} {:>27}   {:>27}", "", "open loop [mm]", "closed loop [mm]");
    let _ = writeln!(
        text,
        "{:<6} {:>8} {:>8} {:>9}   {:>8} {:>8} {:>9}",
        "pose", "thumb", "index", "mean", "thumb", "index", "mean"
    );
    for (k, (o, c)) in open.iter().zip(closed).enumerate() {
        let _ = writeln!(
            text,
            "{:<6} {:>8.1} {:>8.1} {:>9.1}   {:>8.1} {:>8.1} {:>9.1}{}",
            k + 1,
            o.thumb_mm,
            o.index_mm,
            o.mean_mm(),
            c.thumb_mm,
            c.index_mm,
            c.mean_mm(),
            if c.converged { "" } else { "  (not converged)" }
        );
    }
    let (om, os) = crate::results::mean_std(&open.iter().map(ReachResult::mean_mm).collect::<Vec<_>>());
    let (cm, cs) = crate::results::mean_std(&closed.iter().map(ReachResult::mean_mm).collect::<Vec<_>>());
    let _ = writeln!(text, "{:<6} {:>27}   {:>27}", "mean", format!("{om:.1} ± {os:.1}"), format!("{cm:.1} ± {cs:.1}"));
    text
}

/// The traced reach as CSV and two PNG plots (the paper's figure 2).
fn write_trace(dir: &std::path::Path, pose: usize, trace: &[TraceSample], joints: &[String]) -> Result<()> {
    let csv_path = dir.join(format!("pose{pose}_trace.csv"));
    let mut text = format!(
        "time_s,translation_m,rotation_rad,error_norm,true_translation_m,{}\n",
        joints.iter().map(|j| format!("qdot_{j}_rad_s")).collect::<Vec<_>>().join(",")
    );
    let norms = |s: &TraceSample| {
        let t = s.error[..3].iter().map(|v| v * v).sum::<f64>().sqrt();
        let r = s.error[3..].iter().map(|v| v * v).sum::<f64>().sqrt();
        (t, r, (t * t + r * r).sqrt())
    };
    for s in trace {
        let (t, r, n) = norms(s);
        let velocities: Vec<String> = s.velocities.iter().map(|v| format!("{v:.6}")).collect();
        text += &format!("{:.2},{t:.6},{r:.6},{n:.6},{:.6},{}\n", s.time_s, s.true_translation_m, velocities.join(","));
    }
    std::fs::write(&csv_path, text).with_context(|| format!("cannot write {}", csv_path.display()))?;
    if trace.is_empty() {
        return Ok(());
    }
    let series = |name: &str, f: &dyn Fn(&TraceSample) -> f64| crate::plots::Series {
        name: name.to_owned(),
        points: trace.iter().map(|s| (s.time_s, f(s))).collect(),
        dot: None,
    };
    crate::plots::line_plot(
        &dir.join(format!("pose{pose}_error.png")),
        &format!("pose {pose}: servo error against time (closed loop)"),
        "time [s]",
        "error [m, rad]",
        &[
            series("translation ‖t‖ [m]", &|s| norms(s).0),
            series("rotation θ [rad]", &|s| norms(s).1),
            series("norm ‖e‖", &|s| norms(s).2),
            series("true hand error [m]", &|s| s.true_translation_m),
        ],
    )?;
    let velocity_series: Vec<_> = joints
        .iter()
        .enumerate()
        .map(|(j, name)| crate::plots::Series {
            name: name.clone(),
            points: trace.iter().map(|s| (s.time_s, s.velocities[j])).collect(),
            dot: None,
        })
        .collect();
    crate::plots::line_plot(
        &dir.join(format!("pose{pose}_velocities.png")),
        &format!("pose {pose}: commanded joint velocities"),
        "time [s]",
        "q̇ [rad/s]",
        &velocity_series,
    )
}
