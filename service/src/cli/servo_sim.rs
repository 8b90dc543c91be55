//! `bodyschema servo-sim`: the reach-to-grasp experiment of Vicente et al. (ICRA 2017,
//! Table I) in simulation. The simulated robot's real joints are measured + β*; a box the
//! size of the YCB pudding box stands at six places in front of it, and the hand must reach
//! a grasp pose with thumb and index on either side of it. Open loop moves the arm with the
//! uncalibrated kinematics K(q); closed loop starts from the same configuration, calibrates
//! online on rendered stereo frames while it moves and servos with the current β̂. Errors
//! are the real fingertips against the desired ones.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_calib::filter::{FilterConfig, PolishConfig};
use bodyschema_calib::model::{Chain, JointOffsets};
use bodyschema_calib::servo::{self, Gain, RunStatus, ServoConfig, ServoModel};
use bodyschema_calib::sim::{Babbling, DEFAULT_OFFSETS_DEG};
use bodyschema_renderer::{AdapterChoice, Gpu};
use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use serde_json::json;

use super::simulate::{ARM, BABBLING_AMPLITUDE_DEG, CameraSimulator, HAND, HEAD, HandTracking, parse_offsets};
use crate::calibrator::{Calibrator, CalibratorSettings};
use crate::robot_args::{LoadedRobot, RobotArgs};

/// The pudding box (m): width between the fingers, depth, height.
const BOX_SIZE_M: [f64; 3] = [0.089, 0.035, 0.11];

/// Where the six objects stand: arm configurations (degrees, added to the reach pose) whose
/// real hand poses are the grasp poses, spread over the right arm's workspace in view.
const PLACES_DEG: [[f64; 7]; 6] = [
    [8.0, -6.0, -8.0, 10.0, 10.0, 8.0, 5.0],
    [-8.0, 8.0, 10.0, -6.0, -10.0, -5.0, -5.0],
    [6.0, 10.0, 4.0, 18.0, 15.0, 0.0, 8.0],
    [-2.0, -4.0, -12.0, 14.0, 0.0, 10.0, -8.0],
    [4.0, -6.0, 4.0, -2.0, -15.0, -8.0, 3.0],
    [6.0, 4.0, -4.0, 6.0, 5.0, 6.0, -3.0],
];

/// The start of every reach (degrees, added to the reach pose).
const START_DEG: [f64; 7] = [14.0, -10.0, 0.0, -18.0, 0.0, 6.0, 0.0];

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
    /// True offsets, degrees: JOINT=DEG,... [default: the bundled robot's reference offsets]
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
    /// The estimate is polished over the kept frames every this many frames while reaching
    #[arg(long, default_value_t = 15)]
    polish_every: usize,
    #[arg(long, default_value_t = 0.3)]
    clutter: f64,
}

/// One reach's fingertip errors (mm) and how it ended.
#[derive(Debug, Clone)]
struct Outcome {
    thumb_mm: f64,
    index_mm: f64,
    steps: usize,
    converged: bool,
}

impl Outcome {
    fn mean(&self) -> f64 {
        0.5 * (self.thumb_mm + self.index_mm)
    }
}

/// The fingertips of the eye's view, and the truth of the simulated world.
struct World {
    loaded: LoadedRobot,
    truth: Vec<f64>,
    offsets: JointOffsets,
    thumb: Chain,
    index: Chain,
}

impl World {
    fn real(&self, measured: &[f64]) -> Result<Vec<f64>> {
        let mut q = measured.to_vec();
        self.offsets.apply(&mut q, &self.truth)?;
        Ok(q)
    }

    /// The thumb and index tips in the eye frame at real positions `q`.
    fn tips(&self, q: &[f64]) -> Result<[Vector3<f64>; 2]> {
        Ok([self.thumb.forward(q)?.translation.vector, self.index.forward(q)?.translation.vector])
    }

    fn outcome(&self, measured: &[f64], desired: &[Vector3<f64>; 2], steps: usize, converged: bool) -> Result<Outcome> {
        let [thumb, index] = self.tips(&self.real(measured)?)?;
        Ok(Outcome {
            thumb_mm: (thumb - desired[0]).norm() * 1000.0,
            index_mm: (index - desired[1]).norm() * 1000.0,
            steps,
            converged,
        })
    }
}

/// One sample of the traced closed-loop reach.
struct TraceSample {
    time_s: f64,
    error: [f64; 6],
    true_translation_m: f64,
    velocities: Vec<f64>,
}

pub(super) fn run(args: ServoSimArgs) -> Result<()> {
    if args.poses == 0 || args.poses > PLACES_DEG.len() {
        bail!("--poses must be between 1 and {}", PLACES_DEG.len());
    }
    if args.trace_pose == 0 || args.trace_pose > args.poses {
        bail!("--trace-pose must be between 1 and --poses ({})", args.poses);
    }
    if args.max_steps == 0 || args.polish_every == 0 {
        bail!("--max-steps and --polish-every must be at least 1");
    }
    let started = std::time::Instant::now();
    let loaded = args.robot.load(true)?;
    let (robot, profile) = (&loaded.robot, &loaded.profile);
    let joints = profile.calibrated_joints.names().to_vec();
    let truth_deg = match &args.offsets {
        Some(text) => parse_offsets(text, &joints)?,
        None => {
            joints.iter().map(|j| DEFAULT_OFFSETS_DEG.iter().find(|(n, _)| n == j).map_or(0.0, |(_, v)| *v)).collect()
        }
    };
    let left = profile.camera("left").context("the profile has no 'left' camera")?.clone();
    let model = ServoModel::new(robot, &left, "r_hand", &joints)?;
    let world = World {
        truth: truth_deg.iter().map(|d| d.to_radians()).collect(),
        offsets: profile.calibrated_joints.clone(),
        thumb: Chain::from_camera(robot, &left, "r_thumb_tip")?,
        index: Chain::from_camera(robot, &left, "r_index_tip")?,
        loaded: args.robot.load(false)?,
    };
    let arm_port = |arm: &[f64]| -> Vec<f64> { arm.iter().copied().chain(HAND).collect() };
    let configuration = |arm: &[f64]| -> Result<Vec<f64>> {
        let mut q = world.loaded.robot.home_positions();
        profile.encoders.apply("head", &HEAD, &mut q)?;
        profile.encoders.apply("right_arm", &arm_port(arm), &mut q)?;
        Ok(q)
    };
    // Every reach starts from one configuration with the hand in view, away from all places.
    let start_arm: Vec<f64> = ARM.iter().zip(START_DEG).map(|(a, d)| a + d).collect();
    let start = configuration(&start_arm)?;
    let mut jitter = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed ^ 0x0b1ec7);
    let goals: Vec<(Isometry3<f64>, [Vector3<f64>; 2])> = PLACES_DEG[..args.poses]
        .iter()
        .enumerate()
        .map(|(k, place)| {
            let arm: Vec<f64> = ARM.iter().zip(place).map(|(a, p)| a + p + jitter.random_range(-2.0..2.0)).collect();
            let real = world.real(&configuration(&arm)?)?;
            let hand = model.camera_from_hand(&real)?;
            for camera in &profile.cameras {
                let chain = Chain::from_camera(robot, camera, "r_hand")?;
                let p = chain.forward(&real)?.translation.vector;
                // The hand's origin at least 15 px inside the image, so the fingers show too.
                let pixel = camera.intrinsics.project(&p.into());
                let (w, h) = (camera.intrinsics.width as f64, camera.intrinsics.height as f64);
                if pixel.is_none_or(|px| px.x < 15.0 || px.y < 15.0 || px.x > w - 15.0 || px.y > h - 15.0) {
                    bail!(
                        "object place {}: the grasp pose ({pixel:?}) is not in view of camera '{}'",
                        k + 1,
                        camera.name
                    );
                }
            }
            Ok((hand, world.tips(&real)?))
        })
        .collect::<Result<_>>()?;
    let config = ServoConfig { gain: Gain::Scalar(1.5), period_s: 0.1, null_space_gain: 0.1, ..Default::default() };

    // Open loop: servo on the uncalibrated model (β̂ = 0) with no visual feedback.
    let mut open = Vec::new();
    for (goal, desired) in &goals {
        let run = servo::run_on_model(&model, &start, goal, &config, 400, 40)?;
        open.push(world.outcome(&run.q, desired, run.steps, run.status == RunStatus::Converged)?);
    }

    // Closed loop: calibrate online while babbling, then reach each object in turn.
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let mut cameras = CameraSimulator::new(
        gpu.clone(),
        robot,
        &profile.cameras,
        &["r_upper_arm".to_owned()],
        args.clutter,
        3.0,
        args.seed,
    )?;
    let settings = CalibratorSettings {
        filter: FilterConfig { particles: args.particles, cycles: 1, seed: args.seed, ..Default::default() },
        keep_at_most: 20,
        ..Default::default()
    };
    let mut calibrator =
        Calibrator::new(gpu, cameras.parts().clone(), profile.cameras.clone(), world.offsets.clone(), settings)?;
    let total = args.warmup_frames + args.poses * args.max_steps;
    let progress = crate::progress::bar(total as u64, "servo-sim");
    // The warm-up babbles as `simulate` does, with the head tracking the hand: narrow
    // babbling under a still head (12°, as before) left seed 1's shoulder pitch at +3° for
    // −10° and the wrist yaw at the prior's bound.
    let babbling = Babbling::new(&ARM, &BABBLING_AMPLITUDE_DEG, &[0.0; 7], 0, args.seed);
    let tracking = HandTracking::new(robot, &profile.cameras)?;
    for t in 0..args.warmup_frames {
        let still_head = configuration(&babbling.at(t))?;
        let real_still = world.real(&still_head)?;
        let real = tracking.look_at_hand(&real_still)?;
        // Only the gaze joints moved: the encoders read the head's motion as it is.
        let measured: Vec<f64> =
            still_head.iter().zip(real.iter().zip(&real_still)).map(|(m, (r, s))| m + (r - s)).collect();
        let distances = calibrator.distances(&cameras.images(&real)?)?;
        calibrator.observe(measured, distances)?;
        progress.inc(1);
    }
    let full = PolishConfig::default();
    // The re-polish during the reaches starts near its answer: probes alone, no population.
    let again = PolishConfig { initial_step_deg: 0.5, iterations: 20, population: 0, ..Default::default() };
    let mut beta = match calibrator.polish(None, &full)? {
        Some(p) => p.offsets,
        None => calibrator.estimate().map_or(vec![0.0; joints.len()], |e| e.offsets.clone()),
    };
    let mut closed = Vec::new();
    let mut trace = Vec::new();
    // β̂ as the servo sees it follows the calibrator's at most this fast, so a new estimate
    // bends the motion instead of kicking it.
    let max_beta_step = 0.25f64.to_radians();
    let mut beta_servo = beta.clone();
    for (k, (goal, desired)) in goals.iter().enumerate() {
        let mut measured = start.clone();
        let mut steps = 0;
        let mut converged = false;
        while steps < args.max_steps {
            let distances = calibrator.distances(&cameras.images(&world.real(&measured)?)?)?;
            calibrator.observe(measured.clone(), distances)?;
            progress.inc(1);
            steps += 1;
            if steps % args.polish_every == 0
                && let Some(p) = calibrator.polish(Some(&beta), &again)?
            {
                beta = p.offsets;
            }
            for (s, b) in beta_servo.iter_mut().zip(&beta) {
                *s += (b - *s).clamp(-max_beta_step, max_beta_step);
            }
            let mut believed = measured.clone();
            world.offsets.apply(&mut believed, &beta_servo)?;
            let command = servo::servo_step(&model, &believed, goal, &config)?;
            if k + 1 == args.trace_pose {
                let real_hand = model.camera_from_hand(&world.real(&measured)?)?;
                trace.push(TraceSample {
                    time_s: (steps - 1) as f64 * config.period_s,
                    error: command.error,
                    true_translation_m: servo::pose_error(goal, &real_hand).fixed_rows::<3>(0).norm(),
                    velocities: command.velocities.clone(),
                });
            }
            let settled = beta_servo.iter().zip(&beta).all(|(s, b)| (s - b).abs() < 1e-9);
            if command.converged && settled {
                converged = true;
                break;
            }
            for (j, &v) in model.joint_variables().iter().enumerate() {
                measured[v] += command.velocities[j] * config.period_s;
            }
        }
        progress.inc((args.max_steps - steps) as u64);
        closed.push(world.outcome(&measured, desired, steps, converged)?);
    }
    progress.finish_and_clear();

    print_table(&open, &closed);
    std::fs::create_dir_all(&args.out).with_context(|| format!("cannot create {}", args.out.display()))?;
    write_trace(&args.out, args.trace_pose, &trace, model.joint_names())?;
    let summary = |outcomes: &[Outcome]| {
        let means: Vec<f64> = outcomes.iter().map(Outcome::mean).collect();
        let (mean, std) = mean_std(&means);
        json!({
            "poses": outcomes.iter().map(|o| json!({
                "thumb": o.thumb_mm, "index": o.index_mm, "mean": o.mean(), "steps": o.steps, "converged": o.converged,
            })).collect::<Vec<_>>(),
            "mean": mean,
            "std": std,
        })
    };
    let names = calibrator.offsets().names();
    let by_joint = |values: &[f64]| -> serde_json::Map<String, serde_json::Value> {
        names.iter().zip(values).map(|(n, v)| (n.clone(), json!(v.to_degrees()))).collect()
    };
    if let Some(path) = &args.json {
        let report = json!({
            "benchmark": "servo-sim",
            "seed": args.seed,
            "open_loop_mm": summary(&open),
            "closed_loop_mm": summary(&closed),
            "true_offsets_deg": by_joint(&world.truth),
            "final_offsets_deg": by_joint(&beta),
            "box_size_m": BOX_SIZE_M,
            "particles": args.particles,
            "warmup_frames": args.warmup_frames,
            "adapter": calibrator.adapter().to_string(),
            "seconds": started.elapsed().as_secs_f64(),
        });
        super::write_json(path, &report)?;
    }
    Ok(())
}

fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    (mean, (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt())
}

/// Table I of the paper: per pose, thumb, index and mean fingertip errors, open and closed loop.
fn print_table(open: &[Outcome], closed: &[Outcome]) {
    println!("{:<6} {:>27}   {:>27}", "", "open loop [mm]", "closed loop [mm]");
    println!("{:<6} {:>8} {:>8} {:>9}   {:>8} {:>8} {:>9}", "pose", "thumb", "index", "mean", "thumb", "index", "mean");
    for (k, (o, c)) in open.iter().zip(closed).enumerate() {
        println!(
            "{:<6} {:>8.1} {:>8.1} {:>9.1}   {:>8.1} {:>8.1} {:>9.1}{}",
            k + 1,
            o.thumb_mm,
            o.index_mm,
            o.mean(),
            c.thumb_mm,
            c.index_mm,
            c.mean(),
            if c.converged { "" } else { "  (not converged)" }
        );
    }
    let (om, os) = mean_std(&open.iter().map(Outcome::mean).collect::<Vec<_>>());
    let (cm, cs) = mean_std(&closed.iter().map(Outcome::mean).collect::<Vec<_>>());
    println!("{:<6} {:>27}   {:>27}", "mean", format!("{om:.1} ± {os:.1}"), format!("{cm:.1} ± {cs:.1}"));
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
