//! `bodyschema simulate`: a recorded set with known true offsets, in the project's format,
//! as the robot's cameras would see one of its arms babble ([`bodyschema_experiments::SetSimulator`]),
//! so anyone can try calibration at once and tests have ground truth.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_experiments::{HeadMotion, ReachPose, SetSettings, SetSimulator};
use bodyschema_renderer::{AdapterChoice, Gpu};

use crate::frame_record::FrameRecord;
use crate::recording::{CameraEntry, FORMAT, GroundTruth, Manifest, PortEntry, RecordingWriter, VERSION};
use crate::robot_args::RobotArgs;

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    robot: RobotArgs,
    #[command(flatten)]
    rerun: crate::live_view::RerunArgs,
    /// Output folder of the recorded set
    #[arg(long)]
    out: PathBuf,
    #[arg(long, default_value_t = 60)]
    frames: usize,
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The arm that babbles (a profile arm) [default: the profile's first]
    #[arg(long, default_value = "")]
    arm: String,
    /// True offsets, degrees: JOINT=DEG,... [default: the profile's for the arm]
    #[arg(long)]
    offsets: Option<String>,
    /// Background clutter: 1.0 is a dense wall of shapes and lines, 0 a plain grey wall
    #[arg(long, default_value_t = 0.3)]
    clutter: f64,
    /// Sensor noise, grey levels (standard deviation)
    #[arg(long, default_value_t = 3.0)]
    noise: f64,
    /// Links rendered (these and everything below) [default: the arm's render_from]
    #[arg(long = "links-from")]
    links_from: Vec<String>,
    /// True offsets of the head's encoders, degrees: NAME=DEG,... where NAME is a value of
    /// the head's port (e.g. eyes_tilt, eyes_version, eyes_vergence) or a joint they drive
    #[arg(long, value_name = "NAME=DEG,...")]
    head_offsets: Option<String>,
    /// A camera's true rotation in its link, degrees about its x, y, z axes (the profile's
    /// [head_calibration] must have camera_rotations); repeatable
    #[arg(long, value_name = "CAMERA=RX,RY,RZ")]
    camera_rotation_deg: Vec<String>,
    /// How the head moves: track (it fixates the hand), still (it holds the first
    /// fixation), scan (it fixates the hand with a slow sweep of the neck on top)
    #[arg(long, value_enum, default_value_t = HeadMotionArg::Track)]
    head_motion: HeadMotionArg,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum HeadMotionArg {
    /// The head fixates the hand in every frame
    Track,
    /// The head holds the first frame's fixation
    Still,
    /// The head fixates the hand with a slow sweep of the neck on top
    Scan,
}

impl From<HeadMotionArg> for HeadMotion {
    fn from(motion: HeadMotionArg) -> HeadMotion {
        match motion {
            HeadMotionArg::Track => HeadMotion::Track,
            HeadMotionArg::Still => HeadMotion::Still,
            HeadMotionArg::Scan => HeadMotion::Scan,
        }
    }
}

/// The head parameters' true offsets (degrees, by joint of the model) from `--head-offsets`
/// and `--camera-rotation-deg`, in the order of the profile's head parameters.
fn head_truth_deg(
    head_offsets: Option<&str>,
    camera_rotations: &[String],
    loaded: &crate::loaded_robot::LoadedRobot,
    pose: &ReachPose,
) -> Result<Vec<(String, f64)>> {
    if head_offsets.is_none() && camera_rotations.is_empty() {
        return Ok(Vec::new());
    }
    let (robot, profile) = (&loaded.robot, &loaded.profile);
    let head = profile.head_calibration.as_ref();
    let parameters = head.map(|h| h.parameters()).unwrap_or_default();
    let mut truth: BTreeMap<String, f64> = BTreeMap::new();
    for item in head_offsets.unwrap_or("").split(',').filter(|s| !s.trim().is_empty()) {
        let (name, value) =
            item.split_once('=').with_context(|| format!("--head-offsets: '{item}' is not NAME=DEG"))?;
        let name = name.trim();
        let v: f64 =
            value.trim().parse().with_context(|| format!("--head-offsets {name}: '{value}' is not a number"))?;
        if !v.is_finite() {
            bail!("--head-offsets {name}: {v} is not finite");
        }
        // A value of the head's port: the joints it drives, through the profile's couplings;
        // or a joint one of its values drives.
        let port = profile.gaze()?.port.clone().context("the profile's [gaze] names no port")?;
        let values = profile.encoders.port_values(&port)?;
        let at = pose.simulation.pose_deg.get(&port).cloned().unwrap_or_else(|| vec![0.0; values.len()]);
        let driven = |slot: usize, by: f64| -> Result<Vec<(String, f64)>> {
            let mut moved_at = at.clone();
            moved_at[slot] += by;
            let (mut before, mut after) = (robot.home_positions(), robot.home_positions());
            profile.encoders.apply(&port, &at, &mut before)?;
            profile.encoders.apply(&port, &moved_at, &mut after)?;
            // Rounded to a nano-degree: the couplings' gains are given in decimals.
            Ok(robot
                .variable_names()
                .enumerate()
                .map(|(k, joint)| (joint.to_owned(), ((after[k] - before[k]).to_degrees() * 1e9).round() / 1e9))
                .filter(|(_, moved)| *moved != 0.0)
                .collect())
        };
        let moved = match values.iter().position(|n| n == name) {
            Some(slot) => driven(slot, v)?,
            None => {
                let is_driven =
                    (0..values.len()).any(|slot| driven(slot, 1.0).is_ok_and(|m| m.iter().any(|(j, _)| j == name)));
                if !is_driven {
                    bail!(
                        "--head-offsets: '{name}' is neither a value of the head's port '{port}' ({}) nor a joint they drive",
                        values.join(", ")
                    );
                }
                vec![(name.to_owned(), v)]
            }
        };
        for (joint, offset) in moved {
            *truth.entry(joint).or_default() += offset;
        }
    }
    for item in camera_rotations {
        let (camera, angles) =
            item.split_once('=').with_context(|| format!("--camera-rotation-deg: '{item}' is not CAMERA=RX,RY,RZ"))?;
        let camera = camera.trim();
        let rotated = head.map(|h| h.rotated_cameras.clone()).unwrap_or_default();
        if !rotated.iter().any(|c| c == camera) {
            bail!(
                "--camera-rotation-deg: camera '{camera}' has no rotation joints (the profile's [head_calibration] with camera_rotations = true rotates: {})",
                if rotated.is_empty() { "none".to_owned() } else { rotated.join(", ") }
            );
        }
        let angles: Vec<f64> = angles
            .split(',')
            .map(|a| {
                a.trim()
                    .parse::<f64>()
                    .with_context(|| format!("--camera-rotation-deg {camera}: '{a}' is not a number"))
            })
            .collect::<Result<_>>()?;
        if angles.len() != 3 || angles.iter().any(|a| !a.is_finite()) {
            bail!("--camera-rotation-deg {camera}: needs three finite angles RX,RY,RZ (degrees)");
        }
        for (joint, angle) in bodyschema_model::camera_rotation_joints(camera).into_iter().zip(angles) {
            *truth.entry(joint).or_default() += angle;
        }
    }
    if let Some(head) = head
        && let Some((name, v)) = truth.iter().find(|(_, v)| v.abs() > head.max_offset_deg)
    {
        tracing::warn!(
            "the true offset of {name} ({v:.2}°) is beyond the head's bound (±{}°): a calibration cannot find it",
            head.max_offset_deg
        );
    }
    // The profile's head parameters in its order, then the other head joints by name.
    let mut ordered: Vec<(String, f64)> =
        parameters.iter().filter_map(|p| truth.get(p).map(|v| (p.clone(), *v))).collect();
    ordered.extend(truth.iter().filter(|(j, _)| !parameters.contains(j)).map(|(j, v)| (j.clone(), *v)));
    Ok(ordered)
}

/// The true offsets (degrees) of the arm's joints: `--offsets` when given, else the
/// profile's for the arm.
pub(super) fn true_offsets_deg(offsets: Option<&str>, pose: &ReachPose) -> Result<Vec<f64>> {
    Ok(match offsets {
        Some(text) => parse_offsets(text, &pose.arm.joints)?,
        None => pose.simulation.offsets_deg.clone(),
    })
}

/// `JOINT=DEG,...` for joints of the calibrated set; unnamed joints get 0.
fn parse_offsets(text: &str, joints: &[String]) -> Result<Vec<f64>> {
    let mut values = vec![0.0; joints.len()];
    for item in text.split(',').filter(|s| !s.trim().is_empty()) {
        let (name, value) = item.split_once('=').with_context(|| format!("--offsets: '{item}' is not JOINT=DEG"))?;
        let index = joints.iter().position(|j| j == name.trim()).with_context(|| {
            format!("--offsets: '{}' is not a calibrated joint ({})", name.trim(), joints.join(", "))
        })?;
        let v: f64 = value.trim().parse().with_context(|| format!("--offsets {name}: '{value}' is not a number"))?;
        if !v.is_finite() {
            bail!("--offsets {name}: {v} is not finite");
        }
        values[index] = v;
    }
    Ok(values)
}

pub(super) fn run(args: SimulateArgs) -> Result<()> {
    if args.frames == 0 {
        bail!("--frames must be at least 1");
    }
    args.rerun.check()?;
    let loaded = args.robot.load(true)?;
    let (robot, profile) = (&loaded.robot, &loaded.profile);
    let pose = ReachPose::new(profile, &args.arm).context("--arm")?;
    let truth_deg = true_offsets_deg(args.offsets.as_deref(), &pose)?;
    let head_truth_deg = head_truth_deg(args.head_offsets.as_deref(), &args.camera_rotation_deg, &loaded, &pose)?;
    let settings = SetSettings {
        arm: pose.arm.name.clone(),
        truth_deg,
        head_truth_deg,
        head_motion: args.head_motion.into(),
        links_from: args.links_from.clone(),
        clutter: args.clutter,
        noise: args.noise,
        seed: args.seed,
    };
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let mut simulator =
        SetSimulator::new(gpu, robot, profile, &settings).context("--noise, --clutter, --links-from")?;
    let joints = simulator.joints().to_vec();
    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        urdf: args
            .robot
            .urdf
            .as_ref()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()).display().to_string()),
        profile: args
            .robot
            .profile
            .as_ref()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()).display().to_string()),
        arm: Some(simulator.arm().to_owned()),
        cameras: profile
            .cameras
            .iter()
            .map(|c| CameraEntry { name: c.name.clone(), intrinsics: c.intrinsics })
            .collect(),
        joints: joints.clone(),
        rendered_links_from: simulator.links_from().to_vec(),
        encoder_ports: simulator
            .ports()
            .iter()
            .map(|p| Ok(PortEntry { name: p.clone(), values: profile.encoders.port_values(p)?.to_vec() }))
            .collect::<Result<_>>()?,
        frames: args.frames,
    };
    let view = args.rerun.open("bodyschema_simulate")?;
    let mut writer = RecordingWriter::create(&args.out, &manifest)?;
    let progress = crate::progress::Progress::new(args.frames as u64, "frames", "simulating");
    for t in 0..args.frames {
        let frame = simulator.frame(robot, profile, t)?;
        let mut images = BTreeMap::new();
        for (camera, image) in profile.cameras.iter().zip(&frame.images) {
            let file = format!("frames/{t:06}-{}.png", camera.name);
            crate::png_out::write_rgb(&writer.dir().join(&file), image.width, image.height, &image.data)?;
            images.insert(camera.name.clone(), file);
        }
        if let Some(view) = &view {
            crate::live_view::log_simulated_frame(view, t as u64, t as f64 * 0.1, &profile.cameras, &frame);
        }
        let record = FrameRecord { index: t, timestamp: t as f64 * 0.1, encoders: frame.encoders, images };
        writer.add_frame(&record)?;
        progress.inc(1);
    }
    progress.finish();
    let truth_file = GroundTruth { offsets_deg: simulator.truth_deg().into_iter().collect() };
    let path = args.out.join("ground_truth.json");
    std::fs::write(&path, serde_json::to_string_pretty(&truth_file)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    if let Some(view) = &view {
        let truth: String = truth_file.offsets_deg.iter().map(|(joint, deg)| format!("{joint}: {deg:.3}°\n")).collect();
        view.log_static("truth", &rerun::TextDocument::new(format!("true offsets\n\n{truth}")));
        view.flush();
    }
    println!("wrote {} frames to {} (true offsets in ground_truth.json)", args.frames, args.out.display());
    Ok(())
}
