//! Shared helpers of the workspace-level tests in `tests/`: the bundled robot, its right
//! arm as a renderer scene, and golden-image comparison.

pub mod golden;

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use bodyschema_experiments::ReachPose;
use bodyschema_model::{LoadOptions, PackagePath, PartSet, ProfileSpec, Robot, RobotProfile};
use bodyschema_renderer::{AdapterChoice, BatchRenderer, Gpu, RendererOptions, ViewImages};
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};

/// The repository root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The bundled iCub-like robot, kinematics only or with meshes, with its profile's
/// attachments (the cameras' rotation joints).
pub fn bundled_robot(meshes: bool) -> Robot {
    let urdf = workspace_root().join(bodyschema_model::BUNDLED_URDF);
    let spec = ProfileSpec::load(&workspace_root().join("meshes/icub-like/profile.toml"))
        .unwrap_or_else(|e| panic!("the bundled profile must read: {e}"));
    let options = LoadOptions { package_path: PackagePath::default(), meshes, attachments: spec.attachments() };
    Robot::load(&urdf, &options).unwrap_or_else(|e| panic!("the bundled robot must load: {e}"))
}

pub fn bundled_profile(robot: &Robot) -> RobotProfile {
    RobotProfile::load(&workspace_root().join("meshes/icub-like/profile.toml"), robot)
        .unwrap_or_else(|e| panic!("the bundled profile must load: {e}"))
}

pub fn rng(seed: u64) -> rand_chacha::ChaCha8Rng {
    rand_chacha::ChaCha8Rng::seed_from_u64(seed)
}

/// One GPU device per test binary (software on CI), shared by its tests.
pub fn gpu() -> Arc<Gpu> {
    static GPU: OnceLock<Arc<Gpu>> = OnceLock::new();
    GPU.get_or_init(|| {
        let choice = AdapterChoice::from_env().unwrap_or_else(|e| panic!("{e}"));
        Arc::new(Gpu::new(choice).unwrap_or_else(|e| panic!("{e}")))
    })
    .clone()
}

/// The bundled robot's right arm and hand (every link from the upper arm down) seen by
/// both eyes: the scene of the calibration renders.
#[derive(Debug)]
pub struct ArmScene {
    pub robot: Robot,
    pub profile: RobotProfile,
    pub parts: PartSet,
}

impl ArmScene {
    pub fn bundled() -> ArmScene {
        let robot = bundled_robot(true);
        let profile = bundled_profile(&robot);
        let parts = PartSet::below(&robot, &profile.cameras, &["r_upper_arm"]).unwrap_or_else(|e| panic!("{e}"));
        ArmScene { robot, profile, parts }
    }

    pub fn renderer(&self, options: RendererOptions) -> BatchRenderer {
        let intrinsics: Vec<_> = self.profile.cameras.iter().map(|c| c.intrinsics).collect();
        BatchRenderer::new(gpu(), &self.parts.meshes, &intrinsics, options).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Appends one hypothesis: every part's pose in every camera (camera-major).
    pub fn push_hypothesis(&self, q: &[f64], out: &mut Vec<Isometry3<f32>>) {
        self.parts.push_hypothesis(q, out).unwrap_or_else(|e| panic!("{e}"));
    }

    /// Joint positions from encoder readings in degrees: (port, values) pairs.
    pub fn configuration(&self, readings: &[(&str, &[f64])]) -> Vec<f64> {
        let mut q = self.robot.home_positions();
        for (port, values) in readings {
            self.profile.encoders.apply(port, values, &mut q).unwrap_or_else(|e| panic!("{e}"));
        }
        q
    }
}

/// The fraction of pixels where two silhouettes differ, of the full one's area, and the
/// fraction of the simplified edges within one pixel of a full edge.
pub fn outline_agreement(full: &ViewImages, simple: &ViewImages) -> (f64, f64) {
    let (w, h) = (full.width as usize, full.height as usize);
    let (a, b) = (full.silhouette(), simple.silhouette());
    let area = a.iter().filter(|&&p| p > 0).count().max(1);
    let differ = a.iter().zip(&b).filter(|(x, y)| (**x > 0) != (**y > 0)).count();
    let (full_edges, simple_edges) = (full.edges(), simple.edges());
    let near_full = |x: usize, y: usize| {
        (y.saturating_sub(1)..=(y + 1).min(h - 1))
            .any(|yy| (x.saturating_sub(1)..=(x + 1).min(w - 1)).any(|xx| full_edges[yy * w + xx] > 0))
    };
    let edges: Vec<usize> = (0..w * h).filter(|&i| simple_edges[i] > 0).collect();
    let close = edges.iter().filter(|&&i| near_full(i % w, i / w)).count();
    (differ as f64 / area as f64, close as f64 / edges.len().max(1) as f64)
}

/// [`outline_agreement`] of `simple` against `full` (an arm's parts, from `pose`'s rendered
/// links) for each of `poses` arm poses × each camera, rendered at 1/`downscale` of the
/// cameras' resolution: the first pose is `pose`'s reach pose, the others within ±15° of it
/// on every joint (seeded). Each entry: the pose, the camera, the two fractions.
pub fn outline_agreements(
    robot: &Robot,
    profile: &RobotProfile,
    pose: &ReachPose,
    (full, simple): (&PartSet, &PartSet),
    downscale: u32,
    poses: usize,
) -> Vec<(usize, usize, f64, f64)> {
    let intrinsics: Vec<_> = profile.cameras.iter().map(|c| c.intrinsics.downscaled(downscale)).collect();
    let render = |parts: &PartSet, q: &[f64]| {
        let mut renderer =
            BatchRenderer::new(gpu(), &parts.meshes, &intrinsics, RendererOptions::default()).expect("renderer");
        let mut hypothesis = Vec::new();
        parts.push_hypothesis(q, &mut hypothesis).expect("poses");
        renderer.render_images(&hypothesis, false).expect("render")
    };
    let mut random = rng(11);
    let centre = pose.arm_deg();
    let mut agreements = Vec::new();
    for trial in 0..poses {
        let arm: Vec<f64> =
            centre.iter().map(|c| c + if trial == 0 { 0.0 } else { random.random_range(-15.0..15.0) }).collect();
        let q = pose.configuration(robot, profile, &arm).expect("configuration");
        for (camera, (a, b)) in render(full, &q).iter().zip(render(simple, &q).iter()).enumerate() {
            let (silhouette, edges) = outline_agreement(a, b);
            agreements.push((trial, camera, silhouette, edges));
        }
    }
    agreements
}
