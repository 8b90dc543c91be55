//! `bodyschema calibrate` and `bodyschema evaluate`: the main job on a recorded set, and
//! its comparison with the set's ground truth.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_calib::filter::{FilterConfig, PolishConfig};
use bodyschema_calib::model::{Camera, Chain, JointOffsets, PartSet};
use bodyschema_calib::vision::{self, EdgeOptions};
use bodyschema_renderer::{AdapterChoice, BatchRenderer, Gpu, RendererOptions};
use nalgebra::Point3;
use serde_json::json;

use crate::calibrator::{Calibrator, CalibratorSettings};
use crate::hand_geometry::{FINGERTIPS, HandGeometry, HandView};
use crate::recording::{FrameRecord, Recording, SetFormat};
use crate::robot_args::{LoadedRobot, RobotArgs};

/// Candidates per generation of the wide search.
const SEARCH_POPULATION: usize = 48;

#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// The recorded set: the project's format or a yarpdatadumper dump
    dir: PathBuf,
    #[command(flatten)]
    set: SetArgs,
    /// Where the result goes
    #[arg(long, default_value = "result.json")]
    out: PathBuf,
    #[arg(long, default_value_t = 200)]
    particles: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Cycles (weigh, resample, jitter) per frame
    #[arg(long, default_value_t = 1)]
    cycles: usize,
    /// Likelihood sharpness λ in exp(−λ·d̄), per pixel
    #[arg(long, default_value_t = 1.0)]
    lambda: f64,
    /// Standard deviation of the particles' initial offsets, degrees: about half the
    /// largest offset expected
    #[arg(long, default_value_t = FilterConfig::default().initial_spread_deg)]
    initial_spread: f64,
    /// No weighing leaves fewer effective particles than this fraction of them (the
    /// likelihood is tempered when it would): higher explores longer
    #[arg(long, default_value_t = FilterConfig::default().min_ess)]
    min_ess: f64,
    /// Distances beyond this many pixels count as this (truncated Chamfer); 255: no cap
    #[arg(long, default_value_t = 10.0)]
    truncate_px: f64,
    /// Coarse to fine: the cap starts at this many pixels and falls to --truncate-px over
    /// the first --coarse-frames used frames, so a hand far from its image is drawn to it
    #[arg(long, default_value_t = CalibratorSettings::default().truncate_start_px)]
    truncate_start_px: f64,
    #[arg(long, default_value_t = CalibratorSettings::default().coarse_frames)]
    coarse_frames: usize,
    /// Canny's hysteresis thresholds on the (blurred) gray images: an edge starts where the
    /// gradient exceeds the high one and goes on while it exceeds the low one. Lower them
    /// when the arm's outline is faint against the background (see the overlays)
    #[arg(long, default_value_t = EdgeOptions::default().canny_low)]
    canny_low: f64,
    #[arg(long, default_value_t = EdgeOptions::default().canny_high)]
    canny_high: f64,
    /// Frames (spread over the set) of the final descent on d̄ from the filter's estimate;
    /// 0: report the filter's estimate as it is
    #[arg(long, default_value_t = 40)]
    polish_frames: usize,
    /// Generations at most of the wide search over the polish's frames (CMA-ES from zero
    /// offsets with --initial-spread), which replaces the filter's estimate as the polish's
    /// start when it fits them better; 0: no search
    #[arg(long, default_value_t = 150)]
    search_generations: usize,
    /// Write a picture per frame (or every --overlay-every frames): the camera images with
    /// the model's outline and fingertips before (red) and after (green) calibration
    #[arg(long, value_name = "DIR")]
    overlay: Option<PathBuf>,
    #[arg(long, default_value_t = 1, value_name = "K")]
    overlay_every: usize,
    /// Frames scored together: the newest and the last ones the hand was seen in
    #[arg(long, default_value_t = 4)]
    window: usize,
    /// Used frames between the window's frames
    #[arg(long, default_value_t = 4)]
    window_spacing: usize,
    #[command(flatten)]
    robot: RobotArgs,
}

/// How to read a recorded set.
#[derive(Debug, Clone, clap::Args)]
pub(super) struct SetArgs {
    /// The set's layout
    #[arg(long, value_enum, default_value_t = SetFormat::Auto)]
    format: SetFormat,
    /// For a yarpdatadumper dump: a TOML file naming its folders (left, right, [encoders]) and
    /// the pairing tolerance_s [default: iCub folder names, 0.05 s]
    #[arg(long, value_name = "FILE")]
    layout: Option<PathBuf>,
}

impl SetArgs {
    pub(super) fn open(&self, dir: &Path, robot: &RobotArgs) -> Result<Recording> {
        let own = self.format == SetFormat::Bodyschema
            || (self.format == SetFormat::Auto && dir.join("manifest.json").is_file());
        if own {
            // The set names its own robot; the robot flags apply later.
            return Recording::open(dir);
        }
        let profile = robot.load(false)?.profile;
        Recording::open_as(dir, self.format, self.layout.as_deref(), &profile)
    }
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

fn tips_json(view: &HandView) -> serde_json::Value {
    FINGERTIPS
        .iter()
        .zip(&view.tips)
        .map(|(name, tip)| (name.trim_start_matches("r_").to_owned(), json!(tip.map(|p| [p.x, p.y]))))
        .collect::<serde_json::Map<_, _>>()
        .into()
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
    let recording = args.set.open(&args.dir, &args.robot)?;
    if recording.frames.is_empty() {
        bail!("{}: the set has no frames", args.dir.display());
    }
    let set = set_robot(&recording, &args.robot, true)?;
    let robot = &set.loaded.robot;
    let parts = PartSet::below(robot, &set.cameras, &recording.manifest.rendered_links_from)?;
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let settings = CalibratorSettings {
        filter: FilterConfig {
            particles: args.particles,
            seed: args.seed,
            cycles: args.cycles,
            lambda: args.lambda,
            initial_spread_deg: args.initial_spread,
            min_ess: args.min_ess,
            ..Default::default()
        },
        window: args.window,
        window_spacing: args.window_spacing,
        truncate_px: args.truncate_px,
        truncate_start_px: args.truncate_start_px,
        coarse_frames: args.coarse_frames,
        edges: EdgeOptions { canny_low: args.canny_low, canny_high: args.canny_high, ..EdgeOptions::default() },
        keep_every: if args.polish_frames > 0 { 1 } else { 0 },
        keep_at_most: args.polish_frames,
    };
    let mut calibrator =
        Calibrator::new(gpu.clone(), parts.clone(), set.cameras.clone(), set.offsets.clone(), settings)?;
    let geometry = HandGeometry::new(&set.loaded.robot, &set.cameras)?;
    let mut overlay = match &args.overlay {
        Some(dir) => Some(Overlay::new(dir, args.overlay_every, gpu.clone(), &parts, &set.cameras, settings.edges)?),
        None => None,
    };
    let mut history = Vec::new();
    let progress = crate::progress::bar(recording.frames.len() as u64, "calibrating");
    let start = std::time::Instant::now();
    for frame in &recording.frames {
        let measured = measured_positions(&set.loaded, frame)?;
        let images: Vec<_> =
            recording.manifest.cameras.iter().map(|camera| recording.image(frame, camera)).collect::<Result<_>>()?;
        let distances = calibrator.distances(&images).with_context(|| format!("frame {}", frame.index))?;
        let outcome = calibrator.observe(measured.clone(), distances)?;
        if !outcome.used {
            tracing::info!(
                frame = frame.index,
                edge_pixels = outcome.best_edge_pixels,
                "frame skipped: the hand is not visible enough"
            );
        }
        let estimate = calibrator.estimate();
        let zero = vec![0.0; set.offsets.len()];
        let calibrated_q = with_offsets(&set.offsets, &measured, estimate.map_or(&zero, |e| &e.offsets))?;
        let (before, after) = (geometry.views(&measured)?, geometry.views(&calibrated_q)?);
        if let Some(overlay) = &mut overlay {
            overlay.write(&recording, frame, &parts, &measured, &calibrated_q, &before, &after)?;
        }
        let hand = &after[0].camera_from_hand;
        let rotation = hand.rotation.scaled_axis();
        history.push(json!({
            "frame": frame.index,
            "used": outcome.used,
            "offsets_deg": estimate.map(|e| e.offsets.iter().map(|v| v.to_degrees()).collect::<Vec<_>>()),
            "std_deg": estimate.map(|e| e.std.iter().map(|v| v.to_degrees()).collect::<Vec<_>>()),
            "confidence": estimate.map(|e| e.confidence),
            "chamfer_px": estimate.map(|e| e.chamfer_px),
            "noise_deg": outcome.noise_deg,
            "hand_in_camera": {
                "camera": set.cameras[0].name,
                "translation_m": [hand.translation.x, hand.translation.y, hand.translation.z],
                "rotation_vector_rad": [rotation.x, rotation.y, rotation.z],
            },
            "fingertips_px": set.cameras.iter().zip(before.iter().zip(&after)).map(|(c, (b, a))| {
                (c.name.clone(), json!({"uncalibrated": tips_json(b), "calibrated": tips_json(a)}))
            }).collect::<serde_json::Map<_, _>>(),
        }));
        progress.inc(1);
    }
    progress.finish_and_clear();
    let seconds_per_frame = start.elapsed().as_secs_f64() / recording.frames.len() as f64;
    let estimate = calibrator.estimate().context("no frame showed the hand: nothing was estimated")?.clone();
    let search_start = std::time::Instant::now();
    let searched = calibrator.search(args.search_generations, SEARCH_POPULATION)?;
    let search_seconds = search_start.elapsed().as_secs_f64();
    if let Some(s) = &searched {
        tracing::info!(
            seconds = search_seconds,
            generations = s.generations,
            search_px = s.chamfer_px,
            filter_px = s.filter_chamfer_px,
            adopted = s.adopted,
            "searched the polish's frames"
        );
    }
    let start = searched.as_ref().filter(|s| s.adopted).map(|s| s.offsets.as_slice());
    let polish_start = std::time::Instant::now();
    let polished = calibrator.polish(start, &PolishConfig::default())?;
    let polish_seconds = polish_start.elapsed().as_secs_f64();
    if let Some(polished) = &polished {
        tracing::info!(
            frames = calibrator.kept_frames(),
            iterations = polished.iterations,
            from_px = polished.start_chamfer_px,
            to_px = polished.chamfer_px,
            seconds = polish_seconds,
            "polished the estimate"
        );
    }
    let offsets = polished.as_ref().map_or(&estimate.offsets, |p| &p.offsets);
    let names = set.offsets.names();
    println!("{:<20} {:>12} {:>10} {:>14}", "joint", "offset [°]", "std [°]", "filter's [°]");
    for (name, ((b, s), f)) in names.iter().zip(offsets.iter().zip(&estimate.std).zip(&estimate.offsets)) {
        println!("{name:<20} {:>12.3} {:>10.3} {:>14.3}", b.to_degrees(), s.to_degrees(), f.to_degrees());
    }
    println!(
        "confidence {:.2}, {} frames used, {} skipped, {:.2} s per frame on {}",
        estimate.confidence,
        calibrator.filter().frames_used(),
        calibrator.filter().frames_skipped(),
        seconds_per_frame,
        calibrator.adapter()
    );
    let by_joint = |values: &[f64]| -> serde_json::Map<String, serde_json::Value> {
        names.iter().zip(values).map(|(n, v)| (n.clone(), json!(v.to_degrees()))).collect()
    };
    let result = json!({
        "joints": names,
        "offsets_deg": by_joint(offsets),
        "filter_offsets_deg": by_joint(&estimate.offsets),
        "polish": polished.as_ref().map(|p| json!({
            "frames": calibrator.kept_frames(),
            "generations": p.generations,
            "iterations": p.iterations,
            "start_chamfer_px": p.start_chamfer_px,
            "chamfer_px": p.chamfer_px,
            "seconds": polish_seconds,
        })),
        "search": searched.as_ref().map(|s| json!({
            "offsets_deg": by_joint(&s.offsets),
            "generations": s.generations,
            "chamfer_px": s.chamfer_px,
            "filter_chamfer_px": s.filter_chamfer_px,
            "adopted": s.adopted,
            "seconds": search_seconds,
        })),
        "mean_deg": by_joint(&estimate.mean),
        "std_deg": by_joint(&estimate.std),
        "confidence": estimate.confidence,
        "frames_used": calibrator.filter().frames_used(),
        "frames_skipped": calibrator.filter().frames_skipped(),
        "adapter": calibrator.adapter().to_string(),
        "particles": args.particles,
        "cycles": args.cycles,
        "truncate_px": args.truncate_px,
        "truncate_start_px": args.truncate_start_px,
        "coarse_frames": args.coarse_frames,
        "canny": [args.canny_low, args.canny_high],
        "window": args.window,
        "window_spacing": args.window_spacing,
        "seed": args.seed,
        "seconds_per_frame": seconds_per_frame,
        "history": history,
    });
    super::write_json(&args.out, &result)
}

fn with_offsets(offsets: &JointOffsets, measured: &[f64], beta: &[f64]) -> Result<Vec<f64>> {
    let mut q = measured.to_vec();
    offsets.apply(&mut q, beta)?;
    Ok(q)
}

/// `--overlay`: a renderer of its own (one view per camera) and the pictures' folder.
struct Overlay {
    dir: PathBuf,
    every: usize,
    renderer: BatchRenderer,
    poses: Vec<nalgebra::Isometry3<f32>>,
    edge_options: EdgeOptions,
}

impl Overlay {
    fn new(
        dir: &Path,
        every: usize,
        gpu: Arc<Gpu>,
        parts: &PartSet,
        cameras: &[Camera],
        edge_options: EdgeOptions,
    ) -> Result<Overlay> {
        if every == 0 {
            bail!("--overlay-every must be at least 1");
        }
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
        let renderer = BatchRenderer::new(gpu, &parts.meshes, &intrinsics, RendererOptions::default())?;
        Ok(Overlay { dir: dir.to_owned(), every, renderer, poses: Vec::new(), edge_options })
    }

    #[allow(clippy::too_many_arguments)]
    fn write(
        &mut self,
        recording: &Recording,
        frame: &FrameRecord,
        parts: &PartSet,
        measured: &[f64],
        calibrated: &[f64],
        before: &[HandView],
        after: &[HandView],
    ) -> Result<()> {
        if !frame.index.is_multiple_of(self.every) {
            return Ok(());
        }
        self.poses.clear();
        parts.push_hypothesis(measured, &mut self.poses)?;
        parts.push_hypothesis(calibrated, &mut self.poses)?;
        let rendered = self.renderer.render_images(&self.poses, false)?;
        let cameras = recording.manifest.cameras.len();
        let images: Vec<_> =
            recording.manifest.cameras.iter().map(|c| recording.image(frame, c)).collect::<Result<_>>()?;
        let edges: Vec<Vec<u8>> = rendered.iter().map(|v| v.edges()).collect();
        let image_edges: Vec<Vec<u8>> = images
            .iter()
            .zip(&recording.manifest.cameras)
            .map(|(image, camera)| {
                vision::edges(image, &self.edge_options)
                    .with_context(|| format!("frame {}: camera '{}'", frame.index, camera.name))
            })
            .collect::<Result<_>>()?;
        let tips = |view: &HandView| view.tips.iter().flatten().copied().collect::<Vec<_>>();
        let tips: Vec<(Vec<_>, Vec<_>)> = before.iter().zip(after).map(|(b, a)| (tips(b), tips(a))).collect();
        let views: Vec<crate::overlay::OverlayView<'_>> = (0..cameras)
            .map(|c| crate::overlay::OverlayView {
                image: &images[c],
                image_edges: &image_edges[c],
                edges_before: &edges[c],
                edges_after: &edges[cameras + c],
                tips_before: &tips[c].0,
                tips_after: &tips[c].1,
            })
            .collect();
        let (w, h, rgb) = crate::overlay::compose(&views);
        crate::png_out::write_rgb(&self.dir.join(format!("frame-{:06}.png", frame.index)), w, h, &rgb)
    }
}

#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// The recorded set, with its ground_truth.json
    dir: PathBuf,
    #[command(flatten)]
    set: SetArgs,
    /// A result of `bodyschema calibrate`
    result: PathBuf,
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Each joint's absolute error against frames, from the result's history, as CSV
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// ... and as a PNG plot
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    robot: RobotArgs,
}

/// Each joint's absolute error (degrees) after every frame of a result's history; frames
/// before the first estimate have none.
fn error_history(result: &serde_json::Value, truth: &[f64], what: &Path) -> Result<Vec<(usize, Option<Vec<f64>>)>> {
    let history = result["history"].as_array().with_context(|| format!("{}: no history array", what.display()))?;
    history
        .iter()
        .enumerate()
        .map(|(i, entry)| {
            let frame = entry["frame"].as_u64().map_or(i, |f| f as usize);
            let errors = match entry["offsets_deg"].as_array() {
                None => None,
                Some(values) if values.len() == truth.len() => Some(
                    values
                        .iter()
                        .zip(truth)
                        .map(|(v, t)| {
                            v.as_f64()
                                .map(|v| (v - t.to_degrees()).abs())
                                .with_context(|| format!("{}: history entry {i}: offsets_deg", what.display()))
                        })
                        .collect::<Result<_>>()?,
                ),
                Some(values) => bail!(
                    "{}: history entry {i} has {} offsets for {} joints",
                    what.display(),
                    values.len(),
                    truth.len()
                ),
            };
            Ok((frame, errors))
        })
        .collect()
}

/// Each joint's error against frames, as CSV and as a plot; the plot marks `final_errors`
/// (the result's, after the search and the polish) with a dot just after the last frame.
fn write_error_history(
    history: &[(usize, Option<Vec<f64>>)],
    final_errors: &[f64],
    names: &[String],
    csv: Option<&Path>,
    plot: Option<&Path>,
) -> Result<()> {
    if let Some(path) = csv {
        let mut text = format!("frame,{}\n", names.join(","));
        for (frame, errors) in history {
            let cells: Vec<String> = match errors {
                Some(e) => e.iter().map(|v| format!("{v:.4}")).collect(),
                None => vec![String::new(); names.len()],
            };
            text += &format!("{frame},{}\n", cells.join(","));
        }
        std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    if let Some(path) = plot {
        let after_last = history.iter().map(|(f, _)| *f).max().unwrap_or(0) as f64 + 1.0;
        let series: Vec<crate::plots::Series> = names
            .iter()
            .enumerate()
            .map(|(j, name)| crate::plots::Series {
                name: name.clone(),
                points: history.iter().filter_map(|(f, e)| e.as_ref().map(|e| (*f as f64, e[j]))).collect(),
                dot: final_errors.get(j).map(|e| (after_last, *e)),
            })
            .collect();
        crate::plots::line_plot(
            path,
            "absolute offset error per joint: the filter's, frame by frame; the result's (dots)",
            "frame",
            "|error| [°]",
            &series,
        )?;
    }
    Ok(())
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
    let recording = args.set.open(&args.dir, &args.robot)?;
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
    if args.csv.is_some() || args.plot.is_some() {
        let history = error_history(&result, &truth, &args.result)?;
        write_error_history(&history, &errors, &names, args.csv.as_deref(), args.plot.as_deref())?;
    }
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
