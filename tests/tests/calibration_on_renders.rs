//! The filter with the real renderer: camera images are shaded renders of the arm at the
//! true offsets, through OpenCV edges and distance transforms; the particles are scored on
//! the GPU. A short run (CI-sized, 24 frames) must move the estimate from zero towards the truth.

use bodyschema_calib::filter::{FilterConfig, ParticleFilter, ParticleScoring};
use bodyschema_calib::scoring::{DistanceImage, Scorer};
use bodyschema_calib::vision::{self, EdgeOptions, Image8};
use bodyschema_renderer::RendererOptions;
use bodyschema_tests::{ArmScene, rng};
use rand::Rng;

const TRUTH_DEG: [f64; 7] = [-10.0, -10.0, 6.0, -7.0, -1.0, -20.0, 7.0];

fn error_deg(offsets: &[f64]) -> f64 {
    offsets.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).powi(2)).sum::<f64>().sqrt()
}

#[test]
fn a_short_run_on_rendered_frames_moves_the_estimate_towards_the_true_offsets() {
    let scene = ArmScene::bundled();
    let offsets = scene.profile.calibrated_joints.clone();
    assert_eq!(offsets.len(), 7);
    let truth: Vec<f64> = TRUTH_DEG.iter().map(|d| d.to_radians()).collect();
    let mut renderer = scene.renderer(RendererOptions::default());
    let mut filter = ParticleFilter::new(FilterConfig { particles: 120, cycles: 2, seed: 3, ..Default::default() }, 7)
        .expect("filter");
    let mut scoring = ParticleScoring::default();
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
        let images = renderer.render_images(&poses, true).expect("render");
        let distances: Vec<DistanceImage> = images
            .iter()
            .map(|v| {
                let image = Image8::gray(v.width, v.height, v.shaded().to_vec()).expect("image");
                vision::distance_to_edges(&image, &EdgeOptions::default()).expect("distances")
            })
            .collect();
        renderer.set_distance_images(&distances).expect("distances");
        let outcome = filter
            .step(|particles, out| scoring.score(&mut renderer, &scene.parts, &offsets, &measured, particles, out))
            .expect("step");
        assert!(outcome.used, "frame {frame}: the hand is in view");
    }
    let estimate = filter.estimate().expect("estimate");
    let (before, after) = (error_deg(&[0.0; 7]), error_deg(&estimate.offsets));
    assert!(after < 0.5 * before, "offset error {before:.1}° at the start, {after:.1}° after 24 frames");
    assert!(estimate.chamfer_px < 3.0, "the estimate fits the images: d̄ = {:.2} px", estimate.chamfer_px);
}
