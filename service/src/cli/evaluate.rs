//! `bodyschema evaluate`: a calibration result against its set's ground truth — each
//! joint's error, the hand's position error and the fingertips' reprojection error, with
//! and without the offsets, and the filter's error frame by frame.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use bodyschema_model::Chain;
use nalgebra::Point3;

use super::recorded_set::{SetArgs, SetRobot, measured_positions, set_robot};
use crate::recording::Recording;
use crate::results::{CalibrationResult, EvaluationReport};
use crate::robot_args::RobotArgs;

#[derive(Debug, clap::Args)]
pub struct EvaluateArgs {
    /// The recorded set, with its ground_truth.json
    dir: PathBuf,
    #[command(flatten)]
    set: SetArgs,
    /// A result of `bodyschema calibrate`
    result: PathBuf,
    /// Which of the result's estimates to score: its result (`offsets_deg`) or the last
    /// estimate published frame by frame (`online_offsets_deg`)
    #[arg(long, value_enum, default_value_t = Which::Final)]
    estimate: Which,
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Also score the truth, the estimate and the prior against the set's images (charged
    /// d̄ at full resolution over every frame, as the calibration scores): whether a miss is
    /// the search's (the truth fits better) or the likelihood's (the estimate fits better)
    #[arg(long)]
    score: bool,
    /// Each joint's absolute error against frames, from the result's history, as CSV
    #[arg(long, value_name = "FILE")]
    csv: Option<PathBuf>,
    /// ... and as a PNG plot
    #[arg(long, value_name = "FILE")]
    plot: Option<PathBuf>,
    #[command(flatten)]
    robot: RobotArgs,
}

/// The estimates of a result `evaluate` can score.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Which {
    /// The result (`offsets_deg`): the online estimate, or the offline pass's when it ran
    Final,
    /// The last estimate published frame by frame (`online_offsets_deg`)
    Online,
}

/// Each arm joint's absolute error (degrees) after every frame of a result's history, of
/// the estimate published after it (the online refinement's, else the filter's); frames
/// before the first estimate have none. `truth` is by joint (radians); the history's
/// vectors are in the order of the result's `joints`.
fn error_history(
    result: &CalibrationResult,
    names: &[String],
    truth: &[f64],
    what: &Path,
) -> Result<Vec<(usize, Option<Vec<f64>>)>> {
    let slots: Vec<usize> = names
        .iter()
        .map(|n| {
            result
                .joints
                .iter()
                .position(|j| j == n)
                .with_context(|| format!("{}: joints has no '{n}'", what.display()))
        })
        .collect::<Result<_>>()?;
    result
        .history
        .iter()
        .enumerate()
        .map(|(i, entry)| {
            let errors = match entry.online_offsets_deg.as_ref().or(entry.offsets_deg.as_ref()) {
                None => None,
                Some(values) if values.len() == result.joints.len() => {
                    Some(slots.iter().zip(truth).map(|(&k, t)| (values[k] - t.to_degrees()).abs()).collect())
                }
                Some(values) => bail!(
                    "{}: history entry {i} has {} offsets for {} joints",
                    what.display(),
                    values.len(),
                    result.joints.len()
                ),
            };
            Ok((entry.frame, errors))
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
            "absolute offset error per joint: as published frame by frame; the result's (dots)",
            "frame",
            "|error| [°]",
            &series,
        )?;
    }
    Ok(())
}

/// The offsets (radians) of `names` from a map of degrees by joint; every joint must have a
/// finite number.
fn offsets_from(degrees: &std::collections::BTreeMap<String, f64>, names: &[String], what: &Path) -> Result<Vec<f64>> {
    names
        .iter()
        .map(|n| {
            degrees
                .get(n)
                .copied()
                .filter(|v| v.is_finite())
                .map(f64::to_radians)
                .with_context(|| format!("{}: offsets_deg has no number for joint '{n}'", what.display()))
        })
        .collect()
}

pub(super) fn evaluate(args: EvaluateArgs) -> Result<()> {
    let recording = args.set.open(&args.dir, &args.robot)?;
    // Meshes only to render the set's images with --score.
    let set = set_robot(&recording, &args.robot, &args.set.arm, args.score)?;
    let names = set.offsets.names().to_vec();
    let truth_file = Recording::ground_truth(&args.dir)?;
    let truth_path = args.dir.join("ground_truth.json");
    let truth = offsets_from(&truth_file.offsets_deg, &names, &truth_path)?;
    let result: CalibrationResult = crate::results::read(&args.result)?;
    let chosen = match args.estimate {
        Which::Final => &result.offsets_deg,
        Which::Online => &result.online_offsets_deg,
    };
    let estimate = offsets_from(chosen, &names, &args.result)?;
    let errors: Vec<f64> = estimate.iter().zip(&truth).map(|(e, t)| (e - t).abs().to_degrees()).collect();
    // The head parameters the truth or the result has beyond the arm's joints: the result's
    // 0 where it did not estimate one (the prior), the truth's 0 where the set has none.
    let head_names = head_parameters(&set, &truth_file.offsets_deg, chosen, &names);
    let value = |map: &std::collections::BTreeMap<String, f64>, n: &String| {
        map.get(n).copied().filter(|v| v.is_finite()).unwrap_or(0.0).to_radians()
    };
    let head_truth: Vec<f64> = head_names.iter().map(|n| value(&truth_file.offsets_deg, n)).collect();
    let head_estimate: Vec<f64> = head_names.iter().map(|n| value(chosen, n)).collect();
    let head_errors: Vec<f64> =
        head_estimate.iter().zip(&head_truth).map(|(e, t)| (e - t).abs().to_degrees()).collect();
    if args.csv.is_some() || args.plot.is_some() {
        let history = error_history(&result, &names, &truth, &args.result)?;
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
    let all_names: Vec<String> = names.iter().chain(&head_names).cloned().collect();
    let all_offsets = bodyschema_model::JointOffsets::new(&set.loaded.robot, &all_names)
        .with_context(|| format!("{}: a joint of the truth or the result is not in the robot", truth_path.display()))?;
    let all_truth: Vec<f64> = truth.iter().chain(&head_truth).copied().collect();
    let all_estimate: Vec<f64> = estimate.iter().chain(&head_estimate).copied().collect();
    let hand = hand_errors(&recording, &set, &all_offsets, &all_truth, &all_estimate)?;
    println!("{:<20} {:>10} {:>10} {:>10}", "joint", "true [°]", "found [°]", "error [°]");
    for (i, name) in names.iter().enumerate() {
        println!("{name:<20} {:>10.3} {:>10.3} {:>10.3}", truth[i].to_degrees(), estimate[i].to_degrees(), errors[i]);
    }
    println!("median |error| {median:.3}°, max {max:.3}° (the arm's joints)");
    if !head_names.is_empty() {
        println!("{:<20} {:>10} {:>10} {:>10}", "head parameter", "true [°]", "found [°]", "error [°]");
        for (i, name) in head_names.iter().enumerate() {
            let found =
                if chosen.contains_key(name) { format!("{:.3}", head_estimate[i].to_degrees()) } else { "–".into() };
            println!("{name:<20} {:>10.3} {found:>10} {:>10.3}", head_truth[i].to_degrees(), head_errors[i]);
        }
    }
    if matches!(args.estimate, Which::Final) && result.state != "converged" {
        println!(
            "the result is {}: what is scored is the prior it kept ({})",
            result.state,
            result.reason.as_deref().unwrap_or("no reason given")
        );
    }
    let scores = if args.score {
        let candidates = [all_truth.clone(), all_estimate.clone(), vec![0.0; all_truth.len()]];
        Some(image_scores(&recording, &set, &all_offsets, &candidates)?)
    } else {
        None
    };
    if let Some([truth_px, estimate_px, prior_px]) = scores {
        println!(
            "d̄ over the set's images: truth {truth_px:.4} px, estimate {estimate_px:.4} px, prior {prior_px:.4} px ({})",
            if truth_px < estimate_px {
                "the truth fits better: a search miss"
            } else {
                "the estimate fits better: the likelihood prefers it"
            }
        );
    }
    println!("hand position error {:.2} mm calibrated, {:.2} mm uncalibrated", hand.calibrated_mm, hand.raw_mm);
    for (camera, calibrated, raw) in &hand.camera_deg {
        println!("camera {camera}: orientation {calibrated:.3}° from the true one calibrated, {raw:.3}° uncalibrated");
    }
    println!("fingertip reprojection {:.2} px calibrated, {:.2} px uncalibrated", hand.calibrated_px, hand.raw_px);
    if let Some(path) = args.json {
        let (format, version) = crate::results::header::<EvaluationReport>();
        let report = EvaluationReport {
            format,
            version,
            estimate: match args.estimate {
                Which::Final => result.estimate.clone(),
                Which::Online if result.online.is_some() => "online".to_owned(),
                Which::Online => "filter".to_owned(),
            },
            abs_error_deg: names.iter().cloned().zip(errors.iter().copied()).collect(),
            head_abs_error_deg: head_names.iter().cloned().zip(head_errors.iter().copied()).collect(),
            camera_orientation_error_deg: hand.camera_deg.iter().map(|(c, e, _)| (c.clone(), *e)).collect(),
            uncalibrated_camera_orientation_error_deg: hand
                .camera_deg
                .iter()
                .map(|(c, _, e)| (c.clone(), *e))
                .collect(),
            median_abs_error_deg: median,
            max_abs_error_deg: max,
            hand_position_error_mm: hand.calibrated_mm,
            uncalibrated_hand_position_error_mm: hand.raw_mm,
            fingertip_reprojection_px: hand.calibrated_px,
            uncalibrated_fingertip_reprojection_px: hand.raw_px,
            frames: recording.frames.len(),
            chamfer_px: scores.map(|[truth, estimate, prior]| crate::results::ImageScores { truth, estimate, prior }),
        };
        crate::results::write_json(&path, &report)?;
    }
    Ok(())
}

/// Mean errors over the set's frames of the hand's position (mm) in the first camera and of
/// the fingertips' projections (px), with the estimate and with no offsets, against the truth.
struct HandErrors {
    calibrated_mm: f64,
    raw_mm: f64,
    calibrated_px: f64,
    raw_px: f64,
    /// Per camera: the mean angle (degrees) between its true orientation in the profile's
    /// base frame and the one calibrated, and the one with no offsets.
    camera_deg: Vec<(String, f64, f64)>,
}

/// The charged d̄ of each candidate (offsets of `offsets`' joints) over all the set's frames.
fn image_scores(
    recording: &Recording,
    set: &SetRobot,
    offsets: &bodyschema_model::JointOffsets,
    candidates: &[Vec<f64>; 3],
) -> Result<[f64; 3]> {
    use bodyschema_calib::estimation::{Calibrator, CalibratorSettings, WindowFrame};
    let gpu = std::sync::Arc::new(bodyschema_renderer::Gpu::new(bodyschema_renderer::AdapterChoice::from_env()?)?);
    let loaded = &set.loaded;
    let budget = loaded.profile.scoring_triangles();
    let parts = bodyschema_model::PartSet::below(&loaded.robot, &set.cameras, &recording.manifest.rendered_links_from)?
        .within_triangle_budget(budget);
    let settings = CalibratorSettings::default().with_scoring_budget(budget, loaded.profile.filter_triangles);
    let mut calibrator = Calibrator::new(gpu, parts, set.cameras.clone(), offsets.clone(), settings)?;
    let mut frames = Vec::new();
    for frame in &recording.frames {
        let measured = measured_positions(&set.loaded, frame)?;
        let images: Vec<_> =
            recording.manifest.cameras.iter().map(|camera| recording.image(frame, camera)).collect::<Result<_>>()?;
        let edges = calibrator.frame_edges(&images).with_context(|| format!("frame {}", frame.index))?;
        frames.push(WindowFrame { measured, distances: edges.distances, edges: Vec::new() });
    }
    let scores = calibrator.score_frames(&frames, candidates)?;
    Ok([scores[0], scores[1], scores[2]])
}

/// The head parameters beyond the arm's joints `arm` that the truth or the result name: the
/// profile's head parameters first, in its order, then any other joint, by name.
fn head_parameters(
    set: &SetRobot,
    truth: &std::collections::BTreeMap<String, f64>,
    result: &std::collections::BTreeMap<String, f64>,
    arm: &[String],
) -> Vec<String> {
    let named = |n: &String| !arm.contains(n) && (truth.contains_key(n) || result.contains_key(n));
    let profile = set.loaded.profile.head_calibration.as_ref().map(|h| h.parameters()).unwrap_or_default();
    let mut names: Vec<String> = profile.iter().filter(|n| named(n)).cloned().collect();
    for n in truth.keys().chain(result.keys()) {
        if named(n) && !names.contains(n) {
            names.push(n.clone());
        }
    }
    names
}

/// `offsets` are the arm's joints and the head parameters; `truth` and `estimate` one
/// value (radians) per joint of them.
fn hand_errors(
    recording: &Recording,
    set: &SetRobot,
    offsets: &bodyschema_model::JointOffsets,
    truth: &[f64],
    estimate: &[f64],
) -> Result<HandErrors> {
    let robot = &set.loaded.robot;
    let camera = set.cameras.first().context("the set has no camera")?;
    let hand = Chain::from_camera(robot, camera, &set.arm.hand)?;
    let tips: Vec<Chain> =
        set.arm.fingertips.iter().map(|t| Chain::from_camera(robot, camera, t)).collect::<Result<_, _>>()?;
    let zero = vec![0.0; truth.len()];
    let (mut hand_mm, mut hand_raw_mm, mut tip_px, mut tip_raw_px) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let base = &set.loaded.profile.base;
    let views: Vec<Chain> = set.cameras.iter().map(|c| Chain::from_camera(robot, c, base)).collect::<Result<_, _>>()?;
    let mut camera_sums = vec![(0.0, 0.0); views.len()];
    for frame in &recording.frames {
        let measured = measured_positions(&set.loaded, frame)?;
        let with = |beta: &[f64]| super::calibrate::with_offsets(offsets, &measured, beta);
        let (real, calibrated, raw) = (with(truth)?, with(estimate)?, with(&zero)?);
        let position = |q: &[f64]| -> Result<nalgebra::Vector3<f64>> { Ok(hand.forward(q)?.translation.vector) };
        hand_mm.push((position(&calibrated)? - position(&real)?).norm() * 1000.0);
        for (view, sums) in views.iter().zip(&mut camera_sums) {
            let turned = |q: &[f64]| -> Result<f64> {
                let (a, b) = (view.forward(&real)?.rotation, view.forward(q)?.rotation);
                Ok(a.angle_to(&b).to_degrees())
            };
            sums.0 += turned(&calibrated)?;
            sums.1 += turned(&raw)?;
        }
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
    Ok(HandErrors {
        calibrated_mm: mean(&hand_mm),
        raw_mm: mean(&hand_raw_mm),
        calibrated_px: mean(&tip_px),
        raw_px: mean(&tip_raw_px),
        camera_deg: set
            .cameras
            .iter()
            .zip(camera_sums)
            .map(|(c, (calibrated, raw))| {
                let n = recording.frames.len().max(1) as f64;
                (c.name.clone(), calibrated / n, raw / n)
            })
            .collect(),
    })
}
