//! `bodyschema bench render`: the renderer's main job measured side by side on one adapter.
//! Batched: all hypotheses × cameras in one submission, edges and Chamfer sums on the GPU.
//! Naive: what a first implementation does — one render per hypothesis, the whole image read
//! back, OpenCV Canny on it and the Chamfer sum on the CPU.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use bodyschema_calib::vision::{self, EdgeOptions, Image8};
use bodyschema_model::PartSet;
use bodyschema_renderer::{AdapterChoice, BatchRenderer, Gpu, RendererOptions, ScoringPlace};
use bodyschema_renderer::{ChamferSum, DistanceImage};
use nalgebra::Isometry3;
use rand::{Rng, SeedableRng};
use serde_json::json;

use bodyschema_experiments::ReachPose;

use crate::robot_args::RobotArgs;

/// What `bench render` measures: particle counts, seconds per batched measurement, the most
/// hypotheses timed through the naive pipeline, where the batched renderer scores, the seed.
pub(super) struct Settings {
    pub(super) particles: Vec<usize>,
    pub(super) seconds: f64,
    pub(super) naive_limit: usize,
    pub(super) scoring: ScoringPlace,
    pub(super) seed: u64,
}

pub(super) fn run(robot: &RobotArgs, arm: &str, settings: &Settings, json_path: &Path) -> Result<()> {
    let Settings { ref particles, seconds, naive_limit, scoring, seed } = *settings;
    if particles.is_empty() || particles.contains(&0) {
        bail!("--particles needs positive counts");
    }
    let loaded = robot.load(true)?;
    let pose = ReachPose::new(&loaded.profile, arm).context("--arm")?;
    let cameras = &loaded.profile.cameras;
    let full = PartSet::below(&loaded.robot, cameras, &pose.arm.render_from)?;
    let full_triangles = full.triangles();
    let started = Instant::now();
    let parts = full.within_triangle_budget(loaded.profile.scoring_triangles());
    let simplify_seconds = started.elapsed().as_secs_f64();
    let gpu = Arc::new(Gpu::new(AdapterChoice::from_env()?)?);
    let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
    let options = RendererOptions { scoring, ..RendererOptions::default() };
    let mut renderer = BatchRenderer::new(gpu, &parts.meshes, &intrinsics, options)?;
    let (width, height) = (intrinsics[0].width, intrinsics[0].height);

    // The "camera images": shaded renders of the true pose, through the real edge pipeline.
    let truth = perturbed_reach_pose(&loaded, &pose, 0.0, &mut rand_chacha::ChaCha8Rng::seed_from_u64(seed))?;
    let mut poses = Vec::new();
    parts.push_hypothesis(&truth, &mut poses)?;
    let observed = renderer.render_images(&poses, true)?;
    let distances: Vec<DistanceImage> = observed
        .iter()
        .map(|v| vision::distance_to_edges(&Image8::gray(width, height, v.shaded().to_vec())?, &EdgeOptions::default()))
        .collect::<Result<_, _>>()?;
    renderer.set_distances(&distances)?;

    let mut runs = Vec::new();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    for &m in particles.iter() {
        let mut hypotheses: Vec<Isometry3<f32>> = Vec::with_capacity(m * cameras.len() * parts.links.len());
        for _ in 0..m {
            let q = perturbed_reach_pose(&loaded, &pose, 5.0, &mut rng)?;
            parts.push_hypothesis(&q, &mut hypotheses)?;
        }
        let views = m * cameras.len();
        let mut sums = vec![ChamferSum::default(); views];
        renderer.score_views(&hypotheses, &mut sums)?; // warm-up: pipelines compiled, caches filled
        let start = Instant::now();
        let mut calls = 0;
        while calls < 3 || start.elapsed().as_secs_f64() < seconds {
            renderer.score_views(&hypotheses, &mut sums)?;
            calls += 1;
        }
        let batched = (calls * views) as f64 / start.elapsed().as_secs_f64();
        // The share of each view's triangles in clusters in view, the rest skipped.
        let in_view = renderer.triangles_in_view() as f64 / (views * renderer.triangles()) as f64;

        let naive_count = m.min(naive_limit.max(1));
        let per_hypothesis = cameras.len() * parts.links.len();
        let start = Instant::now();
        for h in 0..naive_count {
            let one = &hypotheses[h * per_hypothesis..(h + 1) * per_hypothesis];
            for (view, image) in renderer.render_images(one, true)?.iter().enumerate() {
                let edges = vision::edges(
                    &Image8::gray(width, height, image.shaded().to_vec())?,
                    &EdgeOptions { blur: false, ..Default::default() },
                )?;
                let d = &distances[view];
                let weighted: f64 = edges.iter().zip(&d.data).filter(|(e, _)| **e != 0).map(|(_, &v)| v as f64).sum();
                std::hint::black_box(weighted);
            }
        }
        let naive = (naive_count * cameras.len()) as f64 / start.elapsed().as_secs_f64();
        tracing::info!(particles = m, batched, naive, "render benchmark");
        runs.push(json!({
            "particles": m,
            "cameras": cameras.len(),
            "batched_views_per_s": batched.round(),
            "naive_views_per_s": naive.round(),
            "speedup": batched / naive,
            "naive_hypotheses_timed": naive_count,
            "views_per_submission": renderer.views_per_submission(),
            "triangles_in_view_fraction": in_view,
        }));
    }
    let adapter = renderer.adapter().clone();
    let report = json!({
        "benchmark": "render",
        "adapter": adapter.name,
        "backend": adapter.backend,
        "device_type": adapter.device_type,
        "scoring": format!("{:?}", renderer.scoring_place()).to_lowercase(),
        "machine": super::machine::machine(),
        "width": width,
        "height": height,
        "triangles": renderer.triangles(),
        "culled_triangles": renderer.closed_triangles(),
        "full_mesh_triangles": full_triangles,
        "simplify_seconds": simplify_seconds,
        "parts": parts.links.len(),
        "runs": runs,
    });
    crate::results::write_json(json_path, &report)
}

/// The simulator's reach pose with the arm's joints perturbed uniformly by up to `spread_deg`.
fn perturbed_reach_pose(
    loaded: &crate::loaded_robot::LoadedRobot,
    pose: &ReachPose,
    spread_deg: f64,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<Vec<f64>> {
    let mut arm = pose.arm_deg();
    for v in arm.iter_mut() {
        if spread_deg > 0.0 {
            *v += rng.random_range(-spread_deg..spread_deg);
        }
    }
    Ok(pose.configuration(&loaded.robot, &loaded.profile, &arm)?)
}
