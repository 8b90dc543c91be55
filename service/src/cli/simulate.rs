//! `bodyschema simulate`: a recorded set of the bundled robot with known true offsets, in
//! the project's format, so anyone can try calibration at once and tests have ground truth.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_calib::sim::reach_pose::{
    ARM_DEG, BABBLING_AMPLITUDE_DEG, DEFAULT_OFFSETS_DEG, HAND_PORT_DEG, HEAD_PORT_DEG,
};
use bodyschema_calib::sim::{Babbling, CameraSimulator, HandTracking};
use bodyschema_renderer::{AdapterChoice, Gpu};

use crate::recording::{CameraEntry, FORMAT, FrameRecord, GroundTruth, Manifest, PortEntry, RecordingWriter, VERSION};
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
    /// True offsets, degrees: JOINT=DEG,... [default: the bundled robot's reference offsets]
    #[arg(long)]
    offsets: Option<String>,
    /// Background clutter: 1.0 is a dense wall of shapes and lines, 0 a plain grey wall
    #[arg(long, default_value_t = 0.3)]
    clutter: f64,
    /// Sensor noise, grey levels (standard deviation)
    #[arg(long, default_value_t = 3.0)]
    noise: f64,
    /// Links rendered (these and everything below)
    #[arg(long = "links-from", default_values_t = ["r_upper_arm".to_owned()])]
    links_from: Vec<String>,
}

/// The true offsets (degrees) of `joints`: `--offsets` when given, else the reference
/// offsets of the bundled robot (0 for the joints it has none for).
pub(super) fn true_offsets_deg(offsets: Option<&str>, joints: &[String]) -> Result<Vec<f64>> {
    Ok(match offsets {
        Some(text) => parse_offsets(text, joints)?,
        None => {
            joints.iter().map(|j| DEFAULT_OFFSETS_DEG.iter().find(|(n, _)| n == j).map_or(0.0, |(_, v)| *v)).collect()
        }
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
    let joints = profile.calibrated_joints.names().to_vec();
    if joints.is_empty() {
        bail!("the robot profile names no calibrated_joints");
    }
    let truth_deg = true_offsets_deg(args.offsets.as_deref(), &joints)?;
    let truth: Vec<f64> = truth_deg.iter().map(|d| d.to_radians()).collect();
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let mut cameras =
        CameraSimulator::new(gpu, robot, &profile.cameras, &args.links_from, args.clutter, args.noise, args.seed)?;

    let manifest = Manifest {
        format: FORMAT.into(),
        version: VERSION,
        urdf: args
            .robot
            .urdf
            .as_ref()
            .map(|p| std::fs::canonicalize(p).unwrap_or_else(|_| p.clone()).display().to_string()),
        cameras: profile
            .cameras
            .iter()
            .map(|c| CameraEntry { name: c.name.clone(), intrinsics: c.intrinsics })
            .collect(),
        joints: joints.clone(),
        rendered_links_from: args.links_from.clone(),
        encoder_ports: ["head", "torso", "right_arm"]
            .iter()
            .map(|p| Ok(PortEntry { name: (*p).into(), values: profile.encoders.port_values(p)?.to_vec() }))
            .collect::<Result<_>>()?,
        frames: args.frames,
    };
    let mut writer = RecordingWriter::create(&args.out, &manifest)?;
    // Babble around the reach pose; every 15th stretch the arm swings down out of view.
    let away = [45.0, -20.0, 0.0, -50.0, 0.0, 0.0, 0.0];
    let babbling = Babbling::new(&ARM_DEG, &BABBLING_AMPLITUDE_DEG, &away, 15, args.seed);
    let in_view = Babbling::new(&ARM_DEG, &BABBLING_AMPLITUDE_DEG, &[0.0; 7], 0, args.seed);
    let tracking = HandTracking::new(robot, &profile.cameras)?;
    let progress = crate::progress::bar(args.frames as u64, "simulating");
    for t in 0..args.frames {
        // Where the head looks: at the real hand of the babbling pose without the swing away.
        let mut looking = robot.home_positions();
        profile.encoders.apply("head", &HEAD_PORT_DEG, &mut looking)?;
        let in_view_arm: Vec<f64> = in_view.at(t).into_iter().chain(HAND_PORT_DEG).collect();
        profile.encoders.apply("right_arm", &in_view_arm, &mut looking)?;
        profile.calibrated_joints.apply(&mut looking, &truth)?;
        // Rounded to a micro-degree, as an encoder would report (no 1e-15 residues in the file).
        let head: Vec<f64> = profile
            .encoders
            .encode("head", &tracking.look_at_hand(&looking)?)?
            .iter()
            .map(|v| (v * 1e6).round() / 1e6)
            .collect();
        let arm: Vec<f64> = babbling.at(t).into_iter().chain(HAND_PORT_DEG).collect();
        let mut measured = robot.home_positions();
        profile.encoders.apply("head", &head, &mut measured)?;
        profile.encoders.apply("right_arm", &arm, &mut measured)?;
        let mut real = measured.clone();
        profile.calibrated_joints.apply(&mut real, &truth)?;
        let mut images = BTreeMap::new();
        for (camera, image) in profile.cameras.iter().zip(cameras.images(&real)?) {
            let file = format!("frames/{t:06}-{}.png", camera.name);
            crate::png_out::write_rgb(&writer.dir().join(&file), image.width, image.height, &image.data)?;
            images.insert(camera.name.clone(), file);
        }
        let encoders = BTreeMap::from([
            ("head".to_owned(), head),
            ("torso".to_owned(), vec![0.0; 3]),
            ("right_arm".to_owned(), arm),
        ]);
        writer.add_frame(&FrameRecord { index: t, timestamp: t as f64 * 0.1, encoders, images })?;
        progress.inc(1);
    }
    progress.finish_and_clear();
    let truth_file = GroundTruth { offsets_deg: joints.iter().cloned().zip(truth_deg.iter().copied()).collect() };
    let path = args.out.join("ground_truth.json");
    std::fs::write(&path, serde_json::to_string_pretty(&truth_file)? + "\n")
        .with_context(|| format!("cannot write {}", path.display()))?;
    println!("wrote {} frames to {} (true offsets in ground_truth.json)", args.frames, args.out.display());
    Ok(())
}
