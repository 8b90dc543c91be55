//! `bodyschema simulate`: a recorded set with known true offsets, in the project's format,
//! as the robot's cameras would see one of its arms babble ([`bodyschema_experiments::SetSimulator`]),
//! so anyone can try calibration at once and tests have ground truth.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_experiments::{ReachPose, SetSettings, SetSimulator};
use bodyschema_renderer::{AdapterChoice, Gpu};

use crate::frame_record::FrameRecord;
use crate::recording::{CameraEntry, FORMAT, GroundTruth, Manifest, PortEntry, RecordingWriter, VERSION};
use crate::robot_args::RobotArgs;

#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    #[command(flatten)]
    robot: RobotArgs,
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
    let loaded = args.robot.load(true)?;
    let (robot, profile) = (&loaded.robot, &loaded.profile);
    let pose = ReachPose::new(profile, &args.arm).context("--arm")?;
    let truth_deg = true_offsets_deg(args.offsets.as_deref(), &pose)?;
    let settings = SetSettings {
        arm: pose.arm.name.clone(),
        truth_deg: truth_deg.clone(),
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
        let record = FrameRecord { index: t, timestamp: t as f64 * 0.1, encoders: frame.encoders, images };
        writer.add_frame(&record)?;
        progress.inc(1);
    }
    progress.finish();
    let truth_file = GroundTruth { offsets_deg: joints.iter().cloned().zip(truth_deg.iter().copied()).collect() };
    let path = args.out.join("ground_truth.json");
    std::fs::write(&path, serde_json::to_string_pretty(&truth_file)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {} frames to {} (true offsets in ground_truth.json)", args.frames, args.out.display());
    Ok(())
}
