//! `bodyschema calibrate` and `bodyschema evaluate`: the main job on a recorded set, and
//! its comparison with the set's ground truth.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_calib::filter::{FilterConfig, ParticleFilter, ParticleScoring};
use bodyschema_calib::model::{Camera, Chain, JointOffsets, PartSet};
use bodyschema_calib::scoring::DistanceImage;
use bodyschema_calib::vision::{self, EdgeOptions};
use bodyschema_renderer::{AdapterChoice, BatchRenderer, Gpu, RendererOptions};
use nalgebra::Point3;
use serde_json::json;

use crate::recording::{FrameRecord, Recording};
use crate::robot_args::{LoadedRobot, RobotArgs};

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The recorded set (manifest.json, frames.jsonl, images)
    dir: PathBuf,
    /// Where the result goes
    #[arg(long, default_value = "result.json")]
    out: PathBuf,
    #[arg(long, default_value_t = 200)]
    particles: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Cycles (weigh, resample, jitter) per frame
    #[arg(long, default_value_t = 3)]
    cycles: usize,
    /// Likelihood sharpness λ in exp(−λ·d̄), per pixel
    #[arg(long, default_value_t = 1.0)]
    lambda: f64,
    #[command(flatten)]
    robot: RobotArgs,
}

/// The robot of a recorded set (the URDF given, else the manifest's, else the bundled
/// one) with the set's cameras, and the set's calibrated joints and rendered links.
struct SetRobot {
    loaded: LoadedRobot,
    cameras: Vec<Camera>,
    offsets: JointOffsets,
}

fn set_robot(recording: &Recording, robot: &RobotArgs, meshes: bool) -> Result<SetRobot> {
    let mut robot = robot.clone();
    if robot.urdf.is_none() {
        robot.urdf = recording.manifest.urdf.as_ref().map(|u| recording.dir.join(u));
    }
    let loaded = robot.load(meshes)?;
    let cameras = recording
        .manifest
        .cameras
        .iter()
        .map(|entry| {
            let mut camera = loaded.profile.camera(&entry.name).with_context(|| "manifest.json: cameras")?.clone();
            camera.intrinsics = entry.intrinsics;
            Ok(camera)
        })
        .collect::<Result<Vec<_>>>()?;
    let offsets = JointOffsets::new(&loaded.robot, &recording.manifest.joints).context("manifest.json: joints")?;
    Ok(SetRobot { loaded, cameras, offsets })
}

/// The measured joint positions of a frame, from its encoder ports.
fn measured_positions(loaded: &LoadedRobot, frame: &FrameRecord) -> Result<Vec<f64>> {
    let mut q = loaded.robot.home_positions();
    for (port, values) in &frame.encoders {
        loaded
            .profile
            .encoders
            .apply(port, values, &mut q)
            .with_context(|| format!("frame {}: encoders", frame.index))?;
    }
    Ok(q)
}

pub(super) fn calibrate(args: CalibrateArgs) -> Result<()> {
    let recording = Recording::open(&args.dir)?;
    if recording.frames.is_empty() {
        bail!("{}: the set has no frames", args.dir.display());
    }
    let set = set_robot(&recording, &args.robot, true)?;
    let robot = &set.loaded.robot;
    let parts = PartSet::below(robot, &set.cameras, &recording.manifest.rendered_links_from)?;
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let intrinsics: Vec<_> = set.cameras.iter().map(|c| c.intrinsics).collect();
    let mut renderer = BatchRenderer::new(gpu, &parts.meshes, &intrinsics, RendererOptions::default())?;
    let config = FilterConfig {
        particles: args.particles,
        seed: args.seed,
        cycles: args.cycles,
        lambda: args.lambda,
        ..Default::default()
    };
    let mut filter = ParticleFilter::new(config, set.offsets.len())?;
    let mut scoring = ParticleScoring::default();
    let mut history = Vec::new();
    let progress = crate::progress::bar(recording.frames.len() as u64, "calibrating");
    let start = std::time::Instant::now();
    for frame in &recording.frames {
        let measured = measured_positions(&set.loaded, frame)?;
        let distances: Vec<DistanceImage> = recording
            .manifest
            .cameras
            .iter()
            .map(|camera| {
                let image = recording.image(frame, camera)?;
                vision::distance_to_edges(&image, &EdgeOptions::default())
                    .with_context(|| format!("frame {}: camera '{}'", frame.index, camera.name))
            })
            .collect::<Result<_>>()?;
        renderer.set_distances(&distances)?;
        let outcome = filter
            .step(|particles, out| scoring.score(&mut renderer, &parts, &set.offsets, &measured, particles, out))?;
        if !outcome.used {
            tracing::info!(
                frame = frame.index,
                edge_pixels = outcome.best_edge_pixels,
                "frame skipped: the hand is not visible enough"
            );
        }
        let estimate = filter.estimate();
        history.push(json!({
            "frame": frame.index,
            "used": outcome.used,
            "offsets_deg": estimate.map(|e| e.offsets.iter().map(|v| v.to_degrees()).collect::<Vec<_>>()),
            "std_deg": estimate.map(|e| e.std.iter().map(|v| v.to_degrees()).collect::<Vec<_>>()),
            "confidence": estimate.map(|e| e.confidence),
            "chamfer_px": estimate.map(|e| e.chamfer_px),
            "noise_deg": outcome.noise_deg,
        }));
        progress.inc(1);
    }
    progress.finish_and_clear();
    let seconds_per_frame = start.elapsed().as_secs_f64() / recording.frames.len() as f64;
    let estimate = filter.estimate().context("no frame showed the hand: nothing was estimated")?;
    let names = set.offsets.names();
    println!("{:<20} {:>12} {:>10}", "joint", "offset [°]", "std [°]");
    for (name, (b, s)) in names.iter().zip(estimate.offsets.iter().zip(&estimate.std)) {
        println!("{name:<20} {:>12.3} {:>10.3}", b.to_degrees(), s.to_degrees());
    }
    println!(
        "confidence {:.2}, {} frames used, {} skipped, {:.2} s per frame on {}",
        estimate.confidence,
        filter.frames_used(),
        filter.frames_skipped(),
        seconds_per_frame,
        renderer.adapter()
    );
    let by_joint = |values: &[f64]| -> serde_json::Map<String, serde_json::Value> {
        names.iter().zip(values).map(|(n, v)| (n.clone(), json!(v.to_degrees()))).collect()
    };
    let result = json!({
        "joints": names,
        "offsets_deg": by_joint(&estimate.offsets),
        "mean_deg": by_joint(&estimate.mean),
        "std_deg": by_joint(&estimate.std),
        "confidence": estimate.confidence,
        "frames_used": filter.frames_used(),
        "frames_skipped": filter.frames_skipped(),
        "adapter": renderer.adapter().to_string(),
        "particles": args.particles,
        "cycles": args.cycles,
        "seed": args.seed,
        "seconds_per_frame": seconds_per_frame,
        "history": history,
    });
    super::write_json(&args.out, &result)
}

#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// The recorded set, with its ground_truth.json
    dir: PathBuf,
    /// A result of `bodyschema calibrate`
    result: PathBuf,
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    #[command(flatten)]
    robot: RobotArgs,
}

fn offsets_from(value: &serde_json::Value, names: &[String], what: &Path) -> Result<Vec<f64>> {
    names
        .iter()
        .map(|n| {
            value
                .get(n)
                .and_then(|v| v.as_f64())
                .filter(|v| v.is_finite())
                .map(f64::to_radians)
                .with_context(|| format!("{}: offsets_deg has no number for joint '{n}'", what.display()))
        })
        .collect()
}

pub(super) fn evaluate(args: EvaluateArgs) -> Result<()> {
    let recording = Recording::open(&args.dir)?;
    let set = set_robot(&recording, &args.robot, false)?;
    let robot = &set.loaded.robot;
    let names = set.offsets.names().to_vec();
    let truth = Recording::ground_truth(&args.dir)?;
    let truth_path = args.dir.join("ground_truth.json");
    let truth = offsets_from(&serde_json::to_value(&truth.offsets_deg)?, &names, &truth_path)?;
    let text =
        std::fs::read_to_string(&args.result).with_context(|| format!("cannot read {}", args.result.display()))?;
    let result: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", args.result.display()))?;
    let estimate = offsets_from(&result["offsets_deg"], &names, &args.result)?;

    let errors: Vec<f64> = estimate.iter().zip(&truth).map(|(e, t)| (e - t).abs().to_degrees()).collect();
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let median = if sorted.len() % 2 == 1 {
        sorted[sorted.len() / 2]
    } else {
        (sorted[sorted.len() / 2 - 1] + sorted[sorted.len() / 2]) / 2.0
    };
    let max = sorted.last().copied().unwrap_or(0.0);

    // Hand and fingertips in the first camera: calibrated and uncalibrated against the truth.
    let camera = set.cameras.first().context("the set has no camera")?;
    let hand = Chain::from_camera(robot, camera, "r_hand")?;
    let tips: Vec<Chain> = ["r_thumb_tip", "r_index_tip", "r_middle_tip"]
        .iter()
        .map(|t| Chain::from_camera(robot, camera, t))
        .collect::<Result<_, _>>()?;
    let zero = vec![0.0; names.len()];
    let (mut hand_mm, mut hand_raw_mm, mut tip_px, mut tip_raw_px) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for frame in &recording.frames {
        let measured = measured_positions(&set.loaded, frame)?;
        let with = |beta: &[f64]| -> Result<Vec<f64>> {
            let mut q = measured.clone();
            set.offsets.apply(&mut q, beta)?;
            Ok(q)
        };
        let (real, calibrated, raw) = (with(&truth)?, with(&estimate)?, with(&zero)?);
        let position = |q: &[f64]| -> Result<nalgebra::Vector3<f64>> { Ok(hand.forward(q)?.translation.vector) };
        hand_mm.push((position(&calibrated)? - position(&real)?).norm() * 1000.0);
        hand_raw_mm.push((position(&raw)? - position(&real)?).norm() * 1000.0);
        for tip in &tips {
            let project = |q: &[f64]| -> Result<Option<nalgebra::Point2<f64>>> {
                Ok(camera.intrinsics.project(&Point3::from(tip.forward(q)?.translation.vector)))
            };
            if let (Some(r), Some(c), Some(u)) = (project(&real)?, project(&calibrated)?, project(&raw)?) {
                tip_px.push((c - r).norm());
                tip_raw_px.push((u - r).norm());
            }
        }
    }
    let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
    println!("{:<20} {:>10} {:>10} {:>10}", "joint", "true [°]", "found [°]", "error [°]");
    for (i, name) in names.iter().enumerate() {
        println!("{name:<20} {:>10.3} {:>10.3} {:>10.3}", truth[i].to_degrees(), estimate[i].to_degrees(), errors[i]);
    }
    println!("median |error| {median:.3}°, max {max:.3}°");
    println!("hand position error {:.2} mm calibrated, {:.2} mm uncalibrated", mean(&hand_mm), mean(&hand_raw_mm));
    println!("fingertip reprojection {:.2} px calibrated, {:.2} px uncalibrated", mean(&tip_px), mean(&tip_raw_px));
    if let Some(path) = args.json {
        let report = json!({
            "abs_error_deg": names.iter().zip(&errors).map(|(n, e)| (n.clone(), json!(e))).collect::<serde_json::Map<_, _>>(),
            "median_abs_error_deg": median,
            "max_abs_error_deg": max,
            "hand_position_error_mm": mean(&hand_mm),
            "uncalibrated_hand_position_error_mm": mean(&hand_raw_mm),
            "fingertip_reprojection_px": mean(&tip_px),
            "uncalibrated_fingertip_reprojection_px": mean(&tip_raw_px),
            "frames": recording.frames.len(),
        });
        super::write_json(&path, &report)?;
    }
    Ok(())
}
