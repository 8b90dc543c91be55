//! Golden images of the bundled robot's right arm at distinct poses, both cameras,
//! silhouettes and edge maps. `BLESS=1 cargo test --test golden_images` rewrites them.

use bodyschema_renderer::RendererOptions;
use bodyschema_tests::ArmScene;
use bodyschema_tests::golden::{self, Metric};

/// Tolerances: lavapipe and hardware rasterisers disagree on a few boundary pixels, while a
/// one-pixel shift of the arm must fail (checked below for every golden).
const SILHOUETTE: Metric = Metric::SilhouetteIou(0.98);
const EDGES: Metric = Metric::EdgeMismatch(0.35);

const HEAD: [f64; 6] = [-25.0, 0.0, -20.0, -10.0, 0.0, 5.0];
const OPEN_HAND: [f64; 9] = [10.0, 30.0, 10.0, 20.0, 30.0, 20.0, 30.0, 20.0, 40.0];

/// (name, head port, the seven arm joints, the nine hand values), degrees.
fn poses() -> Vec<(&'static str, [f64; 6], [f64; 7], [f64; 9])> {
    let bent = [-50.0, 25.0, 30.0, 70.0, -20.0, -10.0, 0.0];
    vec![
        ("stretched", HEAD, [-75.0, 35.0, 25.0, 20.0, -20.0, -10.0, 0.0], OPEN_HAND),
        ("elbow_bent", HEAD, [-45.0, 25.0, 30.0, 100.0, -20.0, -10.0, 0.0], OPEN_HAND),
        ("wrist_rotated", HEAD, [-50.0, 25.0, 30.0, 70.0, 40.0, -45.0, 20.0], OPEN_HAND),
        ("fingers_closed", HEAD, bent, [40.0, 80.0, 80.0, 150.0, 85.0, 170.0, 85.0, 170.0, 240.0]),
        ("near_border", [-25.0, 0.0, -2.0, -10.0, 0.0, 5.0], bent, OPEN_HAND),
    ]
}

fn render_all() -> Vec<(String, u32, u32, Vec<u8>, Vec<u8>)> {
    let scene = ArmScene::bundled();
    let mut camera_from_part = Vec::new();
    for (_, head, arm, hand) in poses() {
        let port: Vec<f64> = arm.iter().chain(&hand).copied().collect();
        scene.push_hypothesis(&scene.configuration(&[("head", &head), ("right_arm", &port)]), &mut camera_from_part);
    }
    let images = scene.renderer(RendererOptions::default()).render_images(&camera_from_part, false).expect("render");
    let names = poses_names(&scene);
    images.into_iter().zip(names).map(|(v, name)| (name, v.width, v.height, v.silhouette(), v.edges())).collect()
}

fn poses_names(scene: &ArmScene) -> Vec<String> {
    poses()
        .iter()
        .flat_map(|(pose, ..)| scene.profile.cameras.iter().map(move |c| format!("{pose}-{}", c.name)))
        .collect()
}

#[test]
fn the_arm_renders_like_its_goldens() {
    for (name, w, h, silhouette, edges) in render_all() {
        assert!(silhouette.iter().filter(|&&v| v != 0).count() > 2000, "{name}: the arm is in view");
        golden::check(&format!("{name}-silhouette"), w, h, &silhouette, SILHOUETTE);
        golden::check(&format!("{name}-edges"), w, h, &edges, EDGES);
    }
}

#[test]
fn a_one_pixel_shift_of_the_arm_fails_every_golden() {
    let scene = ArmScene::bundled();
    for name in poses_names(&scene) {
        for (kind, metric) in [("silhouette", SILHOUETTE), ("edges", EDGES)] {
            let path = golden::golden_dir().join(format!("{name}-{kind}.png"));
            let (w, h, pixels) =
                golden::read_gray_png(&path).unwrap_or_else(|| panic!("{} is missing", path.display()));
            assert!(metric.evaluate(&pixels, &pixels).1, "{name}-{kind} passes against itself");
            for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
                let (value, passes) = metric.evaluate(&pixels, &golden::shifted(&pixels, w, h, dx, dy));
                assert!(!passes, "{name}-{kind} shifted by ({dx}, {dy}) still passes: {metric:?} = {value:.4}");
            }
        }
    }
}
