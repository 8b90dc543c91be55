//! The filter with the real renderer: camera images are shaded renders of the arm at the
//! true offsets, through OpenCV edges and truncated distance transforms; the particles are
//! scored on the GPU over a window of frames, and the estimate is polished over the frames
//! kept. A short run (CI-sized, 24 frames) must move the estimate from zero towards the truth.

use bodyschema_calib::estimation::{
    FilterConfig, FrameWindow, ParticleFilter, ParticleScoring, RefineConfig, WindowFrame, refine,
};
use bodyschema_calib::vision::{self, EdgeOptions, Image8};
use bodyschema_renderer::{BatchRenderer, RendererOptions};
use bodyschema_renderer::{ChamferSum, DistanceImage, Scorer};
use bodyschema_tests::{ArmScene, gpu, rng};
use rand::Rng;

const TRUTH_DEG: [f64; 7] = [-10.0, -10.0, 6.0, -7.0, -1.0, -20.0, 7.0];
const SLOTS: usize = 3;

fn error_deg(offsets: &[f64]) -> f64 {
    offsets.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).powi(2)).sum::<f64>().sqrt()
}

/// A renderer with one camera per frame slot and eye.
fn slot_renderer(scene: &ArmScene, slots: usize) -> BatchRenderer {
    let intrinsics: Vec<_> = (0..slots).flat_map(|_| scene.profile.cameras.iter().map(|c| c.intrinsics)).collect();
    BatchRenderer::new(gpu(), &scene.parts.meshes, &intrinsics, RendererOptions::default()).expect("renderer")
}

#[test]
fn a_short_run_on_rendered_frames_moves_the_estimate_towards_the_true_offsets() {
    let scene = ArmScene::bundled();
    let offsets = scene.profile.calibrated_joints.clone();
    assert_eq!(offsets.len(), 7);
    let truth: Vec<f64> = TRUTH_DEG.iter().map(|d| d.to_radians()).collect();
    let mut camera = scene.renderer(RendererOptions::default());
    let mut renderer = slot_renderer(&scene, SLOTS);
    let mut filter = ParticleFilter::new(FilterConfig { particles: 120, cycles: 2, seed: 3, ..Default::default() }, 7)
        .expect("filter");
    let mut window = FrameWindow::new(SLOTS, 2).expect("window");
    let mut scoring = ParticleScoring::default();
    let mut kept = Vec::new();
    let mut motion = rng(11);
    let head = [-25.0, 0.0, -20.0, -10.0, 0.0, 5.0];
    for frame in 0..24 {
        // Babble around a pose where the hand is in view of both eyes.
        let arm: Vec<f64> =
            [-50.0, 25.0, 30.0, 70.0, -20.0, -10.0, 0.0, 10.0, 30.0, 10.0, 20.0, 30.0, 20.0, 30.0, 20.0, 40.0]
                .iter()
                .enumerate()
                .map(|(i, v)| if i < 7 { v + motion.random_range(-10.0..10.0) } else { *v })
                .collect();
        let measured = scene.configuration(&[("head", &head), ("right_arm", &arm)]);
        let mut real = measured.clone();
        offsets.apply(&mut real, &truth).expect("offsets");
        let mut poses = Vec::new();
        scene.push_hypothesis(&real, &mut poses);
        let images = camera.render_images(&poses, true).expect("render");
        let distances: Vec<DistanceImage> = images
            .iter()
            .map(|v| {
                let image = Image8::gray(v.width, v.height, v.shaded().to_vec()).expect("image");
                vision::distance_to_edges(&image, &EdgeOptions::default()).expect("distances").truncated(10.0)
            })
            .collect();
        let newest = WindowFrame { measured, distances, edges: Vec::new() };
        let slots = window.with_newest(&newest);
        let all: Vec<DistanceImage> = slots.iter().flat_map(|f| f.distances.iter().cloned()).collect();
        renderer.set_distance_images(&all).expect("distances");
        let outcome = filter
            .step(SLOTS, |particles, out| scoring.score(&mut renderer, &scene.parts, &offsets, &slots, particles, out))
            .expect("step");
        assert!(outcome.used, "frame {frame}: the hand is in view");
        if frame % 2 == 0 {
            kept.push(newest.clone());
        }
        window.push(newest);
    }
    let estimate = filter.estimate().expect("estimate").clone();
    assert!(estimate.chamfer_px < 3.0, "the estimate fits the images: d̄ = {:.2} px", estimate.chamfer_px);

    let mut all_frames = slot_renderer(&scene, kept.len());
    let all: Vec<DistanceImage> = kept.iter().flat_map(|f| f.distances.iter().cloned()).collect();
    all_frames.set_distance_images(&all).expect("distances");
    let frames: Vec<&WindowFrame> = kept.iter().collect();
    let mut per_frame = Vec::new();
    let refined = refine(
        &estimate.offsets,
        &filter.principal_axes(),
        &RefineConfig::default(),
        &[],
        |candidates, out: &mut [ChamferSum]| {
            per_frame.resize(out.len() * frames.len(), ChamferSum::default());
            scoring.score(&mut all_frames, &scene.parts, &offsets, &frames, candidates, &mut per_frame)?;
            for (sum, views) in out.iter_mut().zip(per_frame.chunks_exact(frames.len())) {
                *sum = ChamferSum::total(views);
            }
            Ok(())
        },
    )
    .expect("refine");
    let (before, filtered, after) = (error_deg(&[0.0; 7]), error_deg(&estimate.offsets), error_deg(&refined.offsets));
    eprintln!("offset error {before:.1}° at the start, {filtered:.1}° after the filter, {after:.1}° refined");
    assert!(refined.chamfer_px <= refined.start_chamfer_px);
    assert!(
        after < 0.5 * before,
        "offset error {before:.1}° at the start, {filtered:.1}° after the filter, {after:.1}° refined"
    );
}
