//! `bodyschema simulate`: a recorded set of the bundled robot with known true offsets, in
//! the project's format, so anyone can try calibration at once and tests have ground truth.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_calib::gaze::GazeModel;
use bodyschema_calib::model::{Camera, Chain, Intrinsics, PartSet, Robot};
use bodyschema_calib::sim::{self, Babbling, DEFAULT_OFFSETS_DEG};
use bodyschema_calib::vision::Image8;
use bodyschema_renderer::{AdapterChoice, BatchRenderer, Gpu, RendererOptions};
use rand::SeedableRng;

use crate::recording::{CameraEntry, FORMAT, FrameRecord, GroundTruth, Manifest, PortEntry, RecordingWriter, VERSION};
use crate::robot_args::RobotArgs;

/// Where the head looks and the arm babbles: the right hand in front of both eyes. The
/// head's values are iCub's port order: neck pitch, roll, yaw, eyes' tilt, version, vergence.
pub(crate) const HEAD: [f64; 6] = [-25.0, 0.0, -20.0, -10.0, 0.0, 5.0];
pub(crate) const ARM: [f64; 7] = [-50.0, 25.0, 30.0, 70.0, -20.0, -10.0, 0.0];
pub(crate) const HAND: [f64; 9] = [10.0, 30.0, 10.0, 20.0, 30.0, 20.0, 30.0, 20.0, 40.0];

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

/// `JOINT=DEG,...` for joints of the calibrated set; unnamed joints get 0.
pub(crate) fn parse_offsets(text: &str, joints: &[String]) -> Result<Vec<f64>> {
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

/// Sub-pixels per pixel in each direction of the simulated cameras' renders.
const SUB_PIXELS: u32 = 3;

/// The intrinsics of an image `samples` times finer in each direction (the pixel origin at
/// the top-left corner, so everything scales alike).
fn supersampled(k: &Intrinsics, samples: u32) -> Intrinsics {
    let s = samples as f64;
    Intrinsics {
        width: k.width.saturating_mul(samples),
        height: k.height.saturating_mul(samples),
        fx: k.fx * s,
        fy: k.fy * s,
        cx: k.cx * s,
        cy: k.cy * s,
    }
}

/// The simulated cameras: shaded colour renders of the robot's rendered links over a
/// cluttered wall, each pixel averaging 3×3 sub-pixels, blurred, with sensor noise (what
/// `simulate` writes and `servo-sim` sees).
pub(crate) struct CameraSimulator {
    parts: PartSet,
    colours: Vec<[f32; 3]>,
    renderer: BatchRenderer,
    backgrounds: Vec<Vec<u8>>,
    noise: f64,
    noise_rng: rand_chacha::ChaCha8Rng,
    poses: Vec<nalgebra::Isometry3<f32>>,
}

impl CameraSimulator {
    pub(crate) fn new(
        gpu: Arc<Gpu>,
        robot: &Robot,
        cameras: &[Camera],
        links_from: &[String],
        clutter: f64,
        noise: f64,
        seed: u64,
    ) -> Result<CameraSimulator> {
        if !(noise >= 0.0 && noise.is_finite() && (0.0..=10.0).contains(&clutter)) {
            bail!("--noise must be a non-negative number and --clutter between 0 and 10");
        }
        let parts = PartSet::below(robot, cameras, links_from)?;
        let colours: Vec<[f32; 3]> = parts
            .links
            .iter()
            .map(|&l| {
                robot
                    .meshes()
                    .iter()
                    .find(|m| m.link == l)
                    .and_then(|m| m.color)
                    .map_or([0.8; 3], |c| [c[0], c[1], c[2]])
            })
            .collect();
        let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
        let fine: Vec<_> = intrinsics.iter().map(|k| supersampled(k, SUB_PIXELS)).collect();
        let renderer = BatchRenderer::new(gpu, &parts.meshes, &fine, RendererOptions::default())?;
        let backgrounds = intrinsics
            .iter()
            .enumerate()
            .map(|(c, k)| sim::cluttered_background(k.width, k.height, clutter, seed * 31 + c as u64))
            .collect();
        let noise_rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
        Ok(CameraSimulator { parts, colours, renderer, backgrounds, noise, noise_rng, poses: Vec::new() })
    }

    /// The rendered links, posed in the cameras.
    pub(crate) fn parts(&self) -> &PartSet {
        &self.parts
    }

    /// One RGB image per camera of the robot at real joint positions `q`.
    pub(crate) fn images(&mut self, q: &[f64]) -> Result<Vec<Image8>> {
        self.poses.clear();
        self.parts.push_hypothesis(q, &mut self.poses)?;
        let views = self.renderer.render_images(&self.poses, true)?;
        views
            .iter()
            .zip(&self.backgrounds)
            .map(|(view, background)| {
                let ids = view.part_ids();
                let covered: Vec<bool> = ids.iter().map(|&id| id != 0).collect();
                let rgb: Vec<[u8; 3]> = ids
                    .iter()
                    .zip(view.shaded())
                    .map(|(&id, &shade)| {
                        let colour = self.colours.get((id as usize).wrapping_sub(1)).copied().unwrap_or([0.0; 3]);
                        colour.map(|c| (c * shade as f32).min(255.0) as u8)
                    })
                    .collect();
                let data = sim::camera_image(
                    view.width / SUB_PIXELS,
                    view.height / SUB_PIXELS,
                    SUB_PIXELS,
                    background,
                    &rgb,
                    &covered,
                    self.noise,
                    &mut self.noise_rng,
                );
                Ok(Image8 { width: view.width / SUB_PIXELS, height: view.height / SUB_PIXELS, channels: 3, data })
            })
            .collect()
    }
}

/// The babbling's amplitude per arm joint (degrees, shoulder pitch to wrist yaw): the wrist
/// turns furthest, because a wrist offset shows only in how the hand turns.
pub(super) const BABBLING_AMPLITUDE_DEG: [f64; 7] = [20.0, 15.0, 20.0, 20.0, 30.0, 20.0, 15.0];

/// The head keeps the hand in view, as iCub's gaze controller does when it tracks its hand:
/// each frame it fixates the real hand's centre (halfway from the wrist to the middle
/// fingertip) with neck yaw, neck pitch and vergence. While the arm swings away, the head
/// keeps looking where the babbling would have put the hand, so the hand leaves the view.
pub(super) struct HandTracking {
    gaze: GazeModel,
    wrist: Chain,
    fingertip: Chain,
}

impl HandTracking {
    pub(super) fn new(robot: &Robot, cameras: &[Camera]) -> Result<HandTracking> {
        let camera = |name: &str| {
            cameras.iter().find(|c| c.name == name).with_context(|| format!("the robot profile has no '{name}' camera"))
        };
        let gaze = GazeModel::new(
            robot,
            "root_link",
            camera("left")?,
            camera("right")?,
            ["neck_yaw", "neck_pitch", "l_eye_pan", "r_eye_pan"],
        )?;
        Ok(HandTracking {
            gaze,
            wrist: Chain::new(robot, "root_link", crate::hand_geometry::HAND)?,
            fingertip: Chain::new(robot, "root_link", "r_middle_tip")?,
        })
    }

    /// `q` with the gaze joints fixating the hand as it stands in `q`; `q` unchanged when the
    /// hand is out of the head's reach.
    pub(super) fn look_at_hand(&self, q: &[f64]) -> Result<Vec<f64>> {
        let centre = (self.wrist.forward(q)?.translation.vector + self.fingertip.forward(q)?.translation.vector) / 2.0;
        Ok(match self.gaze.fixate(q, &centre.into()) {
            Ok(gaze) => self.gaze.apply(q, &gaze),
            Err(_) => q.to_vec(),
        })
    }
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
    let truth_deg = match &args.offsets {
        Some(text) => parse_offsets(text, &joints)?,
        None => {
            joints.iter().map(|j| DEFAULT_OFFSETS_DEG.iter().find(|(n, _)| n == j).map_or(0.0, |(_, v)| *v)).collect()
        }
    };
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
    let babbling = Babbling::new(&ARM, &BABBLING_AMPLITUDE_DEG, &away, 15, args.seed);
    let in_view = Babbling::new(&ARM, &BABBLING_AMPLITUDE_DEG, &[0.0; 7], 0, args.seed);
    let tracking = HandTracking::new(robot, &profile.cameras)?;
    let progress = crate::progress::bar(args.frames as u64, "simulating");
    for t in 0..args.frames {
        // Where the head looks: at the real hand of the babbling pose without the swing away.
        let mut looking = robot.home_positions();
        profile.encoders.apply("head", &HEAD, &mut looking)?;
        let in_view_arm: Vec<f64> = in_view.at(t).into_iter().chain(HAND).collect();
        profile.encoders.apply("right_arm", &in_view_arm, &mut looking)?;
        profile.calibrated_joints.apply(&mut looking, &truth)?;
        // Rounded to a micro-degree, as an encoder would report (no 1e-15 residues in the file).
        let head: Vec<f64> = profile
            .encoders
            .encode("head", &tracking.look_at_hand(&looking)?)?
            .iter()
            .map(|v| (v * 1e6).round() / 1e6)
            .collect();
        let arm: Vec<f64> = babbling.at(t).into_iter().chain(HAND).collect();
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
