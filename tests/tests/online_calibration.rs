//! A calibration session as the CLI and the server run it (the calibrator: the filter at
//! half resolution, then the online refinement over the kept frames after every frame), on
//! frames simulated as `simulate` makes them. CI-sized: 16 frames, 48 particles. So few
//! leave both estimates far from the truth, and where each ends depends on the rounding of
//! every score; so the first check runs three filter seeds (3, 4, 5: the filter ends 14.1°,
//! 23.1° and 15.9° from the truth, the published estimate 3.0°, 8.4° and 8.3°, a mean
//! ratio of 0.36). While its search is wide, the refinement scores 12 candidates on 4
//! frames at half resolution, two candidates in each hypothesis's 8 frame slots, five
//! generations a frame.
//!
//! - the published (refined) estimate must end closer to the truth than the filter's on
//!   every seed, and at most half the filter's distance on average;
//! - the same seed must publish the same estimates, frame by frame;
//! - a session saved halfway and restored into a fresh calibrator must go on to publish
//!   exactly what the uninterrupted one does.

use bodyschema_calib::estimation::{Calibrator, CalibratorSettings, FilterConfig, OnlineConfig};
use bodyschema_calib::vision::Image8;
use bodyschema_experiments::{SetSettings, SetSimulator};
use bodyschema_tests::{ArmScene, gpu};

const TRUTH_DEG: [f64; 7] = [-10.0, -10.0, 6.0, -7.0, -1.0, -20.0, 7.0];
const FRAMES: usize = 16;

fn error_deg(offsets: &[f64]) -> f64 {
    offsets.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).powi(2)).sum::<f64>().sqrt()
}

/// The encoder readings and the camera images of each frame, as `simulate` makes them: the
/// arm babbles, the head tracks the hand, on a cluttered wall with sensor noise.
fn simulated_frames(scene: &ArmScene) -> Vec<(Vec<f64>, Vec<Image8>)> {
    let settings = SetSettings {
        arm: String::new(),
        truth_deg: TRUTH_DEG.to_vec(),
        head_truth_deg: Vec::new(),
        head_motion: Default::default(),
        links_from: Vec::new(),
        clutter: 0.3,
        noise: 3.0,
        seed: 2,
    };
    let (robot, profile) = (&scene.robot, &scene.profile);
    let mut simulator = SetSimulator::new(gpu(), robot, profile, &settings).expect("simulator");
    (0..FRAMES)
        .map(|t| {
            let frame = simulator.frame(robot, profile, t).expect("frame");
            let mut measured = robot.home_positions();
            for (port, values) in &frame.encoders {
                profile.encoders.apply(port, values, &mut measured).expect("encoders");
            }
            (measured, frame.images)
        })
        .collect()
}

fn settings() -> CalibratorSettings {
    CalibratorSettings {
        filter: FilterConfig { particles: 48, cycles: 1, seed: 3, ..Default::default() },
        window: 2,
        window_spacing: 1,
        coarse_frames: 6,
        keep_every: 1,
        online: OnlineConfig {
            frames: 8,
            frames_wide: 4,
            min_frames: 4,
            population: 6,
            population_wide: 12,
            seed: 5,
            ..Default::default()
        },
        ..Default::default()
    }
}

fn calibrator(scene: &ArmScene, filter_seed: u64) -> Calibrator {
    let mut settings = settings();
    settings.filter.seed = filter_seed;
    Calibrator::new(
        gpu(),
        scene.parts.clone(),
        scene.profile.cameras.clone(),
        scene.profile.calibrated_joints.clone(),
        settings,
    )
    .expect("calibrator")
}

/// Feeds `frames` and returns the published offsets after each.
fn run(calibrator: &mut Calibrator, frames: &[(Vec<f64>, Vec<Image8>)]) -> Vec<Vec<f64>> {
    frames
        .iter()
        .map(|(measured, images)| {
            let edges = calibrator.frame_edges(images).expect("edges");
            calibrator.observe(measured.clone(), edges).expect("observe");
            calibrator.published_offsets().expect("an estimate").to_vec()
        })
        .collect()
}

#[test]
fn the_session_publishes_a_refined_estimate_that_beats_the_filter_deterministically_and_across_a_restart() {
    let scene = ArmScene::bundled();
    let frames = simulated_frames(&scene);

    let (mut ratios, mut published_with_seed_3) = (Vec::new(), Vec::new());
    for seed in [3, 4, 5] {
        let mut whole = calibrator(&scene, seed);
        let published = run(&mut whole, &frames);
        let online = whole.online_estimate().expect("the refinement ran").clone();
        let filter = error_deg(&whole.estimate().expect("filter estimate").offsets);
        let refined = error_deg(published.last().expect("frames"));
        eprintln!(
            "seed {seed}: offset error {:.1}° at the start, {filter:.2}° the filter's, {refined:.2}° published after {} generations",
            error_deg(&[0.0; 7]),
            online.generations
        );
        assert_eq!(published.last(), Some(&online.offsets), "the refined estimate is the one published");
        assert!(refined < filter, "seed {seed}: published {refined:.2}°, filter {filter:.2}°");
        ratios.push(refined / filter);
        if seed == 3 {
            published_with_seed_3 = published;
        }
    }
    let mean_ratio = ratios.iter().sum::<f64>() / ratios.len() as f64;
    assert!(mean_ratio <= 0.5, "published ÷ filter {ratios:.2?}");
    let published = published_with_seed_3;

    // Saved after half the frames, as the server stores a session, and restored into a
    // fresh calibrator: the same seed publishes the same before, and the same after.
    let half = FRAMES / 2;
    let mut first = calibrator(&scene, 3);
    let before = run(&mut first, &frames[..half]);
    assert_eq!(before, published[..half], "the same seed publishes the same estimates");
    let saved = first.to_json().expect("saved");
    drop(first);
    let mut resumed = calibrator(&scene, 3);
    resumed.restore(&saved).expect("restored");
    assert_eq!(resumed.kept_frames(), half, "the kept frames are restored");
    let after = run(&mut resumed, &frames[half..]);
    assert_eq!(after, published[half..], "a restored session goes on as the uninterrupted one");
}

#[test]
fn the_filter_renders_meshes_at_its_share_of_the_scoring_budget() {
    let scene = ArmScene::bundled();
    let cameras = &scene.profile.cameras;
    // The triangles of the filter's, the narrow search's and the wide search's renderers.
    let triangles = |settings: CalibratorSettings| {
        let renderers = Calibrator::renderers_for(gpu(), &scene.parts, cameras, &settings).expect("renderers");
        let count = |r: &bodyschema_calib::estimation::SharedRenderer| r.lock().expect("renderer").triangles();
        let online = renderers.online.expect("online renderers");
        (count(&renderers.filter), count(&online.narrow), count(&online.wide))
    };
    let full = scene.parts.triangles();
    // The bundled arm's 968 triangles are within half of the default budget: untouched.
    let default_budget = scene.profile.scoring_triangles();
    assert_eq!(triangles(settings().with_scoring_budget(default_budget, None)), (full, full, full));
    // Within a budget of 1 200 the filter (at half resolution) gets 600, and so does the
    // wide search at the same resolution; the narrow search all.
    let (filter, narrow, wide) = triangles(settings().with_scoring_budget(1200, None));
    assert!(filter <= 600 && filter > 300, "{filter} triangles for the filter's 600");
    assert_eq!((narrow, wide), (full, filter));
    // A profile's filter_triangles sets the filter's budget alone.
    let (filter, narrow, wide) = triangles(settings().with_scoring_budget(1200, Some(400)));
    assert!(filter <= 400 && filter > 200, "{filter} triangles for the filter's 400");
    assert_eq!((narrow, wide), (full, filter));
    // A wide search at full resolution scores the full meshes.
    let mut at_full = settings().with_scoring_budget(1200, None);
    at_full.online.wide_downscale = 1;
    assert_eq!(triangles(at_full).2, full);
}
