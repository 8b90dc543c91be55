//! The bundled robot's scoring meshes at the profile's triangle budgets keep the outline of
//! the full meshes at the resolution each is rendered at: the scoring meshes (the online
//! refinement's narrowed search, the offline pass) at the cameras' resolution, the particle
//! filter's (which also serve the wide search) at the filter's.

use bodyschema_calib::estimation::CalibratorSettings;
use bodyschema_experiments::ReachPose;
use bodyschema_model::PartSet;
use bodyschema_tests::{bundled_profile, bundled_robot, outline_agreements};

/// The worst silhouette difference and the worst fraction of edges within a pixel of the
/// full meshes' over eight arm poses (the reach pose and seven within ±15° of it) × both
/// eyes, rendered at 1/`downscale` of the cameras' resolution.
fn worst_outline_agreement(budget: usize, downscale: u32) -> (f64, f64) {
    let robot = bundled_robot(true);
    let profile = bundled_profile(&robot);
    let pose = ReachPose::new(&profile, "right").expect("reach pose");
    let full = PartSet::below(&robot, &profile.cameras, &pose.arm.render_from).expect("parts");
    let simple = full.clone().within_triangle_budget(budget);
    assert!(simple.triangles() <= budget, "{} triangles for a budget of {budget}", simple.triangles());
    let agreements = outline_agreements(&robot, &profile, &pose, (&full, &simple), downscale, 8);
    let silhouette = agreements.iter().map(|a| a.2).fold(0.0, f64::max);
    let edges = agreements.iter().map(|a| a.3).fold(1.0, f64::min);
    eprintln!(
        "budget {budget} at 1/{downscale}: {} of {} triangles; silhouettes differ by {:.2} % at most, {:.1} % of edges within a pixel at least",
        simple.triangles(),
        full.triangles(),
        100.0 * silhouette,
        100.0 * edges
    );
    (silhouette, edges)
}

#[test]
fn the_bundled_scoring_meshes_keep_the_outline_at_full_resolution() {
    let robot = bundled_robot(false);
    let budget = bundled_profile(&robot).scoring_triangles();
    let (silhouette, edges) = worst_outline_agreement(budget, 1);
    assert!(silhouette <= 0.02, "silhouettes differ by {:.2} %", 100.0 * silhouette);
    assert!(edges >= 0.95, "{:.1} % of edges within a pixel", 100.0 * edges);
}

#[test]
fn the_bundled_filter_meshes_keep_the_edges_within_a_pixel_at_the_filter_s_resolution() {
    let robot = bundled_robot(false);
    let budget = bundled_profile(&robot).filter_triangles.expect("the bundled profile sets the filter's budget");
    let (silhouette, edges) = worst_outline_agreement(budget, CalibratorSettings::default().filter_downscale);
    // The filter only has to find the basin (the narrowed search scores the scoring meshes):
    // its outline may lose some area, but its edges stay within one of its pixels.
    assert!(silhouette <= 0.05, "silhouettes differ by {:.2} %", 100.0 * silhouette);
    assert!(edges >= 0.95, "{:.1} % of edges within a pixel", 100.0 * edges);
}
