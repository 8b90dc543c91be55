//! `bodyschema calibrate`: the main job on a recorded set — frame by frame the particle
//! filter and the online refinement over frames kept across the set; with `--offline`, the
//! wide search and the refinement over all the kept frames after the last frame.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result};
use bodyschema_calib::estimation::{
    CalibrationOptions, CalibrationState, Calibrator, CalibratorSettings, Estimate, RefineConfig, Refined, WideSearch,
};
use bodyschema_model::{HandGeometry, HandView, JointOffsets, PartSet};
use bodyschema_renderer::{AdapterChoice, Gpu};

use super::recorded_set::{SetArgs, SetRobot, measured_positions, set_robot};
use crate::live_view::{CalibrationView, RerunArgs, ViewedFrame};
use crate::overlay::{FramePictures, OverlayWriter};
use crate::progress::Progress;
use crate::recording::Recording;
use crate::results::{
    CalibrationResult, CalibrationSettingsReport, DegreesByJoint, FingertipsPx, FrameReport, HandInCamera,
    OnlineReport, PublishedReport, RefineReport, SearchReport, TipPixels, ValidationReport,
};
use crate::robot_args::RobotArgs;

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
    #[arg(long, default_value_t = CalibrationOptions::default().particles)]
    particles: usize,
    #[arg(long, default_value_t = CalibrationOptions::default().seed)]
    seed: u64,
    /// Cycles (weigh, resample, jitter) per frame
    #[arg(long, default_value_t = CalibrationOptions::default().cycles)]
    cycles: usize,
    /// Likelihood sharpness λ in exp(−λ·d̄), per pixel
    #[arg(long, default_value_t = CalibrationOptions::default().lambda)]
    lambda: f64,
    /// Standard deviation of the particles' initial offsets, degrees: about half the
    /// largest offset expected
    #[arg(long, default_value_t = CalibrationOptions::default().initial_spread_deg)]
    initial_spread: f64,
    /// No weighing leaves fewer effective particles than this fraction of them (the
    /// likelihood is tempered when it would): higher explores longer
    #[arg(long, default_value_t = CalibrationOptions::default().min_ess)]
    min_ess: f64,
    /// Distances beyond this many pixels count as this (truncated Chamfer); 255: no cap
    #[arg(long, default_value_t = CalibrationOptions::default().truncate_px)]
    truncate_px: f64,
    /// Coarse to fine: the cap starts at this many pixels and falls to --truncate-px over
    /// the first --coarse-frames used frames, so a hand far from its image is drawn to it
    #[arg(long, default_value_t = CalibrationOptions::default().truncate_start_px)]
    truncate_start_px: f64,
    #[arg(long, default_value_t = CalibrationOptions::default().coarse_frames)]
    coarse_frames: usize,
    /// Canny's hysteresis thresholds on the (blurred) gray images: an edge starts where the
    /// gradient exceeds the high one and goes on while it exceeds the low one. Lower them
    /// when the arm's outline is faint against the background (see the overlays)
    #[arg(long, default_value_t = CalibrationOptions::default().canny_low)]
    canny_low: f64,
    #[arg(long, default_value_t = CalibrationOptions::default().canny_high)]
    canny_high: f64,
    /// Frames (spread over the set) kept for the online refinement and the offline pass;
    /// 0: report the filter's estimate as it is
    #[arg(long, default_value_t = CalibrationOptions::default().kept_frames)]
    kept_frames: usize,
    /// Of the kept frames, this many (spread over them, in turn) are scored by each
    /// generation of the online refinement once its search has narrowed; 0: no online
    /// refinement, the filter's estimate is published
    #[arg(long, default_value_t = CalibrationOptions::default().online_frames)]
    online_frames: usize,
    /// Candidates per generation of the online refinement once its search has narrowed
    #[arg(long, default_value_t = CalibrationOptions::default().online_population)]
    online_population: usize,
    /// Frames per generation of the online refinement while its search is wide, at most
    /// --online-frames [default: 12, or --online-frames when that is fewer]
    #[arg(long, value_name = "N")]
    online_frames_wide: Option<usize>,
    /// Candidates per generation of the online refinement while its search is wide
    #[arg(long, default_value_t = CalibrationOptions::default().online_population_wide)]
    online_population_wide: usize,
    /// The online refinement scores at 1/N of the cameras' resolution while its search is
    /// wide (at full resolution once it has narrowed)
    #[arg(long, default_value_t = CalibrationOptions::default().online_wide_downscale, value_name = "N")]
    online_wide_downscale: u32,
    /// Generations of the online refinement per used frame once its search has narrowed
    #[arg(long, default_value_t = CalibrationOptions::default().online_generations)]
    online_generations: usize,
    /// Generations of the online refinement per used frame while its search is wide
    #[arg(long, default_value_t = CalibrationOptions::default().online_generations_wide)]
    online_generations_wide: usize,
    /// The filter scores at 1/N of the cameras' resolution (the online refinement's
    /// narrowed search and the offline pass at full resolution)
    #[arg(long, default_value_t = CalibrationOptions::default().filter_downscale, value_name = "N")]
    filter_downscale: u32,
    /// After the last frame, also run the offline pass over all the kept frames (the wide
    /// search, then the refinement): minutes more, for the last tenth of a degree
    #[arg(long)]
    offline: bool,
    /// Generations at most of the offline wide search over the kept frames (CMA-ES from zero
    /// offsets with --initial-spread), which replaces the online estimate as the
    /// refinement's start when it fits them better; 0: no search
    #[arg(long, default_value_t = 150)]
    search_generations: usize,
    /// Write a picture per frame (or every --overlay-every frames): the camera images with
    /// the model's outline and fingertips before (red) and after (green) calibration
    #[arg(long, value_name = "DIR")]
    overlay: Option<PathBuf>,
    #[arg(long, default_value_t = 1, value_name = "K")]
    overlay_every: usize,
    /// Triangles at most of the scoring meshes of the arm (all rendered links together); a
    /// mesh over its share is welded and simplified [default: the profile's scoring_triangles,
    /// else 3000]
    #[arg(long, value_name = "N")]
    scoring_triangles: Option<usize>,
    /// Triangles at most of the particle filter's meshes, which it renders at
    /// 1/--filter-downscale of the resolution [default: the profile's filter_triangles, else
    /// the scoring budget divided by --filter-downscale]
    #[arg(long, value_name = "N")]
    filter_triangles: Option<usize>,
    /// Fail (exit status 1, after writing the result) when the estimate did not pass the
    /// validation gate and the prior stays in force
    #[arg(long)]
    strict: bool,
    /// Calibrate the head too: the profile's [head_calibration] parameters (eye offsets,
    /// the cameras' rotations) are estimated with the arm's offsets
    #[arg(long)]
    calibrate_head: bool,
    /// Frames scored together: the newest and the last ones the hand was seen in
    #[arg(long, default_value_t = CalibrationOptions::default().window)]
    window: usize,
    /// Used frames between the window's frames
    #[arg(long, default_value_t = CalibrationOptions::default().window_spacing)]
    window_spacing: usize,
    #[command(flatten)]
    rerun: RerunArgs,
    #[command(flatten)]
    robot: RobotArgs,
}

impl CalibrateArgs {
    /// The calibration's options from the flags.
    fn options(&self) -> CalibrationOptions {
        CalibrationOptions {
            particles: self.particles,
            seed: self.seed,
            cycles: self.cycles,
            lambda: self.lambda,
            initial_spread_deg: self.initial_spread,
            min_ess: self.min_ess,
            truncate_px: self.truncate_px,
            truncate_start_px: self.truncate_start_px,
            coarse_frames: self.coarse_frames,
            canny_low: self.canny_low,
            canny_high: self.canny_high,
            kept_frames: self.kept_frames,
            online_frames: self.online_frames,
            online_population: self.online_population,
            online_frames_wide: self.online_frames_wide,
            online_population_wide: self.online_population_wide,
            online_wide_downscale: self.online_wide_downscale,
            online_generations: self.online_generations,
            online_generations_wide: self.online_generations_wide,
            filter_downscale: self.filter_downscale,
            window: self.window,
            window_spacing: self.window_spacing,
        }
    }
}

/// The flag that sets a [`CalibrationOptions`] field.
fn flag(setting: &str) -> String {
    match setting {
        "initial_spread_deg" => "--initial-spread".to_owned(),
        other => format!("--{}", other.replace('_', "-")),
    }
}

/// What the result file says of the settings.
fn settings_report(options: &CalibrationOptions) -> CalibrationSettingsReport {
    let kept = options.kept_frames > 0;
    CalibrationSettingsReport {
        particles: options.particles,
        cycles: options.cycles,
        seed: options.seed,
        truncate_px: options.truncate_px,
        truncate_start_px: options.truncate_start_px,
        coarse_frames: options.coarse_frames,
        canny: [options.canny_low, options.canny_high],
        window: options.window,
        window_spacing: options.window_spacing,
        filter_downscale: options.filter_downscale,
        online_frames: if kept { options.online_frames } else { 0 },
        online_population: options.online_population,
        online_frames_wide: if kept { options.frames_wide() } else { 0 },
        online_population_wide: options.online_population_wide,
        online_wide_downscale: options.online_wide_downscale,
        online_generations: options.online_generations,
        online_generations_wide: options.online_generations_wide,
    }
}

pub(super) fn calibrate(args: CalibrateArgs) -> Result<()> {
    let command_started = std::time::Instant::now();
    // Bad flags fail before the set is read.
    let settings = checked_settings(&args)?;
    args.rerun.check()?;
    let recording = args.set.open(&args.dir, &args.robot)?;
    if recording.frames.is_empty() {
        anyhow::bail!("{}: the set has no frames", args.dir.display());
    }
    let mut set = set_robot(&recording, &args.robot, &args.set.arm, true)?;
    let (mut prior_scale, mut filter_scale) = (vec![1.0; set.offsets.len()], vec![1.0; set.offsets.len()]);
    if args.calibrate_head {
        let arm = set.offsets.names().to_vec();
        let head = set.loaded.with_head(&arm, settings.filter.max_offset_deg).context("--calibrate-head")?;
        (set.offsets, prior_scale, filter_scale) = (head.offsets, head.scale, head.filter_scale);
    }
    let budget = args.scoring_triangles.unwrap_or_else(|| set.loaded.profile.scoring_triangles());
    let full = PartSet::below(&set.loaded.robot, &set.cameras, &recording.manifest.rendered_links_from)?;
    let full_triangles = full.triangles();
    let started = std::time::Instant::now();
    let parts = full.within_triangle_budget(budget);
    tracing::info!(
        triangles = full_triangles,
        scored = parts.triangles(),
        seconds = started.elapsed().as_secs_f64(),
        "scoring meshes"
    );
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let filter_budget = args.filter_triangles.or(set.loaded.profile.filter_triangles);
    let settings = settings.with_scoring_budget(budget, filter_budget);
    let mut calibrator =
        Calibrator::new(gpu.clone(), parts.clone(), set.cameras.clone(), set.offsets.clone(), settings)?
            .with_prior_scale(prior_scale, filter_scale)?;
    let gpu_for_view = gpu.clone();
    let mut overlay = match &args.overlay {
        Some(dir) => Some(OverlayWriter::new(dir, args.overlay_every, gpu, &parts, &set.cameras)?),
        None => None,
    };
    let mut view = live_view(&args.rerun, &recording, &set, gpu_for_view, &parts)?;
    let start = std::time::Instant::now();
    let history = filter_frames(&recording, &set, &mut calibrator, overlay.as_mut(), view.as_mut(), &parts)?;
    let seconds_per_frame = start.elapsed().as_secs_f64() / recording.frames.len() as f64;
    let estimate = calibrator.estimate().context("no frame showed the hand: nothing was estimated")?.clone();
    let online = calibrator.online_estimate().cloned();
    let now = calibrator.published();
    let candidate = now.candidate.clone();
    let offline = if args.offline { Some(offline_pass(&mut calibrator, &args)?) } else { None };
    let refined = offline.as_ref().and_then(|o| o.refined.as_ref());
    let best = refined.map_or(&candidate, |p| &p.offsets);
    let kind = if refined.is_some() { "offline" } else { now.kind.name() };
    // The gate judged the run's estimates on frames they were not fitted to; the offline
    // pass refines the same basin, so it is in force exactly when they are.
    let converged = now.verdict.state == CalibrationState::Converged;
    let offsets = if converged { best.clone() } else { vec![0.0; best.len()] };
    print_summary(&calibrator, &estimate, best, kind, seconds_per_frame);
    if let Some(view) = &view {
        view.finish(now.verdict.state.name(), now.verdict.reason.as_deref());
    }
    match &now.verdict.reason {
        None => println!("converged: the estimate is in force"),
        Some(reason) => {
            tracing::warn!("not converged, the prior (zero offsets) stays in force: {reason}");
            println!("not converged, the prior (zero offsets) stays in force: {reason}");
        }
    }
    let names = set.offsets.names();
    let by_joint = |values: &[f64]| -> DegreesByJoint {
        names.iter().cloned().zip(values.iter().map(|v| v.to_degrees())).collect()
    };
    let (format, version) = crate::results::header::<CalibrationResult>();
    let result = CalibrationResult {
        format,
        version,
        joints: names.to_vec(),
        offsets_deg: by_joint(&offsets),
        state: now.verdict.state.name().to_owned(),
        reason: now.verdict.reason.clone(),
        validation: ValidationReport {
            frames: now.verdict.frames,
            gain_px: now.verdict.gain_px,
            noise_px: now.verdict.noise_px,
        },
        estimate: kind.to_owned(),
        online_offsets_deg: by_joint(&candidate),
        filter_offsets_deg: by_joint(&estimate.offsets),
        published: Some(PublishedReport {
            kind: now.kind.name().to_owned(),
            state: now.verdict.state.name().to_owned(),
            reason: now.verdict.reason.clone(),
            offsets_deg: by_joint(&now.offsets),
            candidate_offsets_deg: by_joint(&now.candidate),
            std_deg: by_joint(&now.std),
            std_source: now.std_source.name().to_owned(),
            chamfer_px: now.chamfer_px,
            confidence: now.confidence,
            refine_generations: now.refine_generations,
        }),
        online: online.as_ref().map(|o| OnlineReport {
            generations: o.generations,
            frames: o.frames,
            chamfer_px: o.chamfer_px,
            step_deg: o.step_deg,
        }),
        refine: offline
            .as_ref()
            .and_then(|o| o.refined.as_ref().map(|p| refine_report(p, calibrator.kept_frames(), o.refine_seconds))),
        search: offline
            .as_ref()
            .and_then(|o| o.searched.as_ref().map(|s| search_report(s, &by_joint(&s.offsets), o.search_seconds))),
        mean_deg: by_joint(&estimate.mean),
        std_deg: by_joint(&estimate.std),
        confidence: estimate.confidence,
        frames_used: calibrator.filter().frames_used(),
        frames_skipped: calibrator.filter().frames_skipped(),
        adapter: calibrator.adapter().to_string(),
        settings: settings_report(&args.options()),
        seconds_per_frame,
        seconds_total: command_started.elapsed().as_secs_f64(),
        history,
    };
    crate::results::write_json(&args.out, &result)?;
    if args.strict && !converged {
        anyhow::bail!(
            "--strict: not converged ({}); {} holds the prior",
            now.verdict.reason.as_deref().unwrap_or(""),
            args.out.display()
        );
    }
    Ok(())
}

/// The calibrator's settings from the flags, checked with errors that name the flags.
fn checked_settings(args: &CalibrateArgs) -> Result<CalibratorSettings> {
    let settings =
        args.options().calibrator_settings().map_err(|e| anyhow::anyhow!("{} {}", flag(e.setting), e.message))?;
    for (flag, value) in
        [("--scoring-triangles", args.scoring_triangles), ("--filter-triangles", args.filter_triangles)]
    {
        if value == Some(0) {
            anyhow::bail!("{flag} must be at least 1 triangle, got 0");
        }
    }
    Ok(settings)
}

/// What the offline pass found, and how long each stage took (seconds).
struct OfflinePass {
    searched: Option<WideSearch>,
    search_seconds: f64,
    refined: Option<Refined>,
    refine_seconds: f64,
}

/// The wide search, then the refinement over all the kept frames, from the search's
/// offsets when they fit better than the published estimate.
fn offline_pass(calibrator: &mut Calibrator, args: &CalibrateArgs) -> Result<OfflinePass> {
    let progress = Progress::new(0, "", "offline pass: searching the kept frames");
    let (searched, search_seconds) = timed(|| calibrator.wide_search(args.search_generations, SEARCH_POPULATION))?;
    if let Some(s) = &searched {
        tracing::info!(
            seconds = search_seconds,
            generations = s.generations,
            search_px = s.chamfer_px,
            estimate_px = s.estimate_chamfer_px,
            adopted = s.adopted,
            "searched the kept frames"
        );
    }
    progress.set_message("offline pass: refining over the kept frames");
    let start = searched.as_ref().filter(|s| s.adopted).map(|s| s.offsets.clone());
    let (refined, refine_seconds) = timed(|| calibrator.refine(start.as_deref(), &RefineConfig::default()))?;
    progress.finish();
    if let Some(refined) = &refined {
        tracing::info!(
            frames = calibrator.kept_frames(),
            iterations = refined.iterations,
            from_px = refined.start_chamfer_px,
            to_px = refined.chamfer_px,
            seconds = refine_seconds,
            "refined the estimate"
        );
    }
    Ok(OfflinePass { searched, search_seconds, refined, refine_seconds })
}

/// Runs `work` and says how long it took (seconds).
fn timed<T, E>(work: impl FnOnce() -> Result<T, E>) -> Result<(T, f64), E> {
    let start = std::time::Instant::now();
    let value = work()?;
    Ok((value, start.elapsed().as_secs_f64()))
}

/// The live view `--rerun`/`--rerun-connect` ask for, with the true offsets when the set is
/// simulated (drawn, never given to the calibrator).
fn live_view(
    args: &RerunArgs,
    recording: &Recording,
    set: &SetRobot,
    gpu: Arc<Gpu>,
    parts: &PartSet,
) -> Result<Option<CalibrationView>> {
    let Some(view) = args.open("bodyschema_calibrate")? else { return Ok(None) };
    let geometry = HandGeometry::new(&set.loaded.robot, &set.cameras, &set.arm.hand, &set.arm.fingertips)?;
    let view = CalibrationView::new(view, gpu, parts, &set.cameras, geometry, set.offsets.clone())?;
    let truth = Recording::ground_truth(&recording.dir).ok().map(|truth| {
        let degrees = |name: &String| truth.offsets_deg.get(name).copied().unwrap_or(0.0);
        set.offsets.names().iter().map(|n| degrees(n).to_radians()).collect()
    });
    Ok(Some(match truth {
        Some(truth) => view.with_truth(truth),
        None => view,
    }))
}

/// The filter over every frame of the set, with its overlay pictures and live view; one
/// report per frame.
fn filter_frames(
    recording: &Recording,
    set: &SetRobot,
    calibrator: &mut Calibrator,
    mut overlay: Option<&mut OverlayWriter>,
    mut view: Option<&mut CalibrationView>,
    parts: &PartSet,
) -> Result<Vec<FrameReport>> {
    let geometry = HandGeometry::new(&set.loaded.robot, &set.cameras, &set.arm.hand, &set.arm.fingertips)?;
    let zero = vec![0.0; set.offsets.len()];
    let mut history = Vec::new();
    let progress = Progress::new(recording.frames.len() as u64, "frames", "calibrating");
    for frame in &recording.frames {
        let measured = measured_positions(&set.loaded, frame)?;
        let images: Vec<_> =
            recording.manifest.cameras.iter().map(|camera| recording.image(frame, camera)).collect::<Result<_>>()?;
        let edges = calibrator.frame_edges(&images).with_context(|| format!("frame {}", frame.index))?;
        // The overlay and the live view draw the edges the calibration scored against.
        let pictured =
            (view.is_some() || overlay.as_deref().is_some_and(|o| o.wants(frame.index))).then(|| edges.edges.clone());
        let outcome = calibrator.observe(measured.clone(), edges)?;
        if let (Some(view), Some(edges)) = (view.as_deref_mut(), &pictured) {
            let viewed = ViewedFrame {
                index: frame.index as u64,
                time_s: frame.timestamp,
                images: &images,
                edges,
                measured: &measured,
                outcome: &outcome,
            };
            view.frame(viewed, calibrator)?;
        }
        if !outcome.used {
            tracing::info!(
                frame = frame.index,
                edge_pixels = outcome.best_edge_pixels,
                "frame skipped: the hand is not visible enough"
            );
        }
        let estimate = calibrator.estimate();
        let published = calibrator.published_offsets().unwrap_or(&zero);
        let calibrated_q = with_offsets(&set.offsets, &measured, published)?;
        let (before, after) = (geometry.views(&measured)?, geometry.views(&calibrated_q)?);
        if let (Some(overlay), Some(edges)) = (overlay.as_deref_mut(), &pictured) {
            let pictures = FramePictures { index: frame.index, images: &images, edges };
            overlay.write(pictures, parts, [&measured, &calibrated_q], [&before, &after])?;
        }
        let online = calibrator.online_estimate().map(|o| o.offsets.as_slice());
        history.push(frame_report(frame.index, &outcome, estimate, online, set, &geometry, [&before, &after]));
        progress.inc(1);
    }
    progress.finish();
    Ok(history)
}

fn frame_report(
    frame: usize,
    outcome: &bodyschema_calib::estimation::FrameOutcome,
    estimate: Option<&Estimate>,
    online: Option<&[f64]>,
    set: &SetRobot,
    geometry: &HandGeometry,
    [before, after]: [&[HandView]; 2],
) -> FrameReport {
    let degrees = |values: &[f64]| values.iter().map(|v| v.to_degrees()).collect::<Vec<_>>();
    let hand = &after[0].camera_from_hand;
    let rotation = hand.rotation.scaled_axis();
    let tips = |view: &HandView| -> TipPixels {
        geometry.fingertips().iter().cloned().zip(view.tips.iter().map(|t| t.map(|p| [p.x, p.y]))).collect()
    };
    FrameReport {
        frame,
        used: outcome.used,
        offsets_deg: estimate.map(|e| degrees(&e.offsets)),
        std_deg: estimate.map(|e| degrees(&e.std)),
        confidence: estimate.map(|e| e.confidence),
        chamfer_px: estimate.map(|e| e.chamfer_px),
        online_offsets_deg: online.map(degrees),
        noise_deg: outcome.noise_deg,
        hand_in_camera: HandInCamera {
            camera: set.cameras[0].name.clone(),
            translation_m: [hand.translation.x, hand.translation.y, hand.translation.z],
            rotation_vector_rad: [rotation.x, rotation.y, rotation.z],
        },
        fingertips_px: set
            .cameras
            .iter()
            .zip(before.iter().zip(after))
            .map(|(c, (b, a))| (c.name.clone(), FingertipsPx { uncalibrated: tips(b), calibrated: tips(a) }))
            .collect(),
    }
}

fn print_summary(calibrator: &Calibrator, estimate: &Estimate, offsets: &[f64], kind: &str, seconds_per_frame: f64) {
    println!("the {kind} estimate:");
    println!("{:<20} {:>12} {:>10} {:>14}", "joint", "offset [°]", "std [°]", "filter's [°]");
    let names = calibrator.offsets().names();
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
}

fn refine_report(refined: &Refined, frames: usize, seconds: f64) -> RefineReport {
    RefineReport {
        frames,
        generations: refined.generations,
        iterations: refined.iterations,
        start_chamfer_px: refined.start_chamfer_px,
        chamfer_px: refined.chamfer_px,
        seconds,
    }
}

fn search_report(searched: &WideSearch, offsets_deg: &DegreesByJoint, seconds: f64) -> SearchReport {
    SearchReport {
        offsets_deg: offsets_deg.clone(),
        generations: searched.generations,
        chamfer_px: searched.chamfer_px,
        estimate_chamfer_px: searched.estimate_chamfer_px,
        adopted: searched.adopted,
        seconds,
    }
}

/// The joint positions `measured` with the offsets `beta` of `offsets`' joints added.
pub(super) fn with_offsets(offsets: &JointOffsets, measured: &[f64], beta: &[f64]) -> Result<Vec<f64>> {
    let mut q = measured.to_vec();
    offsets.apply(&mut q, beta)?;
    Ok(q)
}
