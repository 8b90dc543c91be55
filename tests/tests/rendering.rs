//! The renderer against calib's own geometry: projection to a tenth of a pixel, GPU Chamfer
//! sums against the CPU reference, out-of-view hypotheses, and transparent batch splitting.

use bodyschema_model::{Intrinsics, TriMesh, mesh};
use bodyschema_renderer::{BatchRenderer, ReferenceScorer, RendererOptions, ScoringPlace};
use bodyschema_renderer::{ChamferSum, DistanceImage, Scorer};
use bodyschema_tests::{ArmScene, gpu, rng};
use nalgebra::{Isometry3, Point3, Vector3};
use rand::Rng;

#[test]
fn a_rendered_square_lands_where_calib_projects_it_to_a_tenth_of_a_pixel() {
    let camera = Intrinsics { width: 320, height: 240, fx: 257.34, fy: 251.9, cx: 161.3, cy: 118.7 };
    let square = mesh::cuboid([0.06, 0.06, 0.0001]);
    let mut renderer = BatchRenderer::new(gpu(), &[square], &[camera], RendererOptions::default()).expect("renderer");
    for (centre, spin) in [(Vector3::new(0.0123, -0.0071, 0.5), 0.3), (Vector3::new(-0.08, 0.05, 0.42), -0.7)] {
        // Facing the camera and turned in-plane, so its edges cross pixels at all phases.
        let pose = Isometry3::new(centre, Vector3::z() * spin).cast::<f32>();
        let images = renderer.render_images(&[pose], false).expect("render");
        let silhouette = images[0].silhouette();
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for (i, &v) in silhouette.iter().enumerate() {
            if v != 0 {
                n += 1.0;
                sx += (i % 320) as f64 + 0.5; // pixel centres, origin at the top-left corner
                sy += (i / 320) as f64 + 0.5;
            }
        }
        let expected = camera.project(&Point3::from(centre)).expect("in front");
        let (dx, dy) = (sx / n - expected.x, sy / n - expected.y);
        assert!(dx.abs() < 0.1 && dy.abs() < 0.1, "centroid off by ({dx:.3}, {dy:.3}) px");
        // The area is the projected area of the square (a plane at constant depth).
        let side = 0.06 / centre.z;
        let expected_area = side * side * camera.fx * camera.fy;
        assert!((n - expected_area).abs() / expected_area < 0.01, "area {n} vs {expected_area}");
    }
}

/// A deterministic stand-in for a camera's distance transform: distance to a few lines.
fn synthetic_distances(width: u32, height: u32, seed: u64) -> DistanceImage {
    let mut rng = rng(seed);
    let lines: Vec<(f32, f32, f32)> = (0..4)
        .map(|_| {
            let angle: f32 = rng.random_range(0.0..std::f32::consts::PI);
            (angle.cos(), angle.sin(), rng.random_range(50.0..250.0))
        })
        .collect();
    let data = (0..width * height)
        .map(|i| {
            let (x, y) = ((i % width) as f32 + 0.5, (i / width) as f32 + 0.5);
            lines.iter().map(|&(a, b, c)| (a * x + b * y - c).abs()).fold(f32::MAX, f32::min)
        })
        .collect();
    DistanceImage::new(width, height, data).expect("image")
}

fn random_hypotheses(scene: &ArmScene, count: usize, seed: u64) -> Vec<Isometry3<f32>> {
    let mut rng = rng(seed);
    let head = [-25.0, 0.0, -20.0, -10.0, 0.0, 5.0];
    let mut poses = Vec::new();
    for _ in 0..count {
        let arm: Vec<f64> =
            [-50.0, 25.0, 30.0, 70.0, -20.0, -10.0, 0.0, 10.0, 30.0, 10.0, 20.0, 30.0, 20.0, 30.0, 20.0, 40.0]
                .iter()
                .enumerate()
                .map(|(i, v)| if i < 7 { v + rng.random_range(-15.0..15.0) } else { *v })
                .collect();
        let q = scene.configuration(&[("head", &head), ("right_arm", &arm)]);
        scene.push_hypothesis(&q, &mut poses);
    }
    poses
}

#[test]
fn batched_sums_on_the_gpu_and_on_the_host_equal_the_cpu_reference_and_out_of_view_arms_score_no_edges() {
    let scene = ArmScene::bundled();
    let images = [synthetic_distances(320, 240, 1), synthetic_distances(320, 240, 2)];
    let mut poses = random_hypotheses(&scene, 24, 3);
    // One more hypothesis far behind the cameras: nothing of it is in view.
    let behind: Vec<Isometry3<f32>> =
        poses[..2 * scene.parts.links.len()].iter().map(|p| Isometry3::translation(0.0, 0.0, -5.0) * p).collect();
    poses.extend(behind);
    let views = poses.len() / scene.parts.links.len();

    let mut by_margin = Vec::new();
    for margin_px in [0, 40] {
        let mut reference = ReferenceScorer::new(scene.renderer(RendererOptions { margin_px, ..Default::default() }));
        reference.set_distance_images(&images).expect("images");
        let mut slow = vec![ChamferSum::default(); views];
        reference.score(&poses, &mut slow).expect("cpu");
        // Both places the batched renderer can score in: the compute pass, and the host
        // reading only each view's rectangle (the rest of its tile never cleared).
        for scoring in [ScoringPlace::Gpu, ScoringPlace::Host] {
            let mut batched = scene.renderer(RendererOptions { margin_px, scoring, ..Default::default() });
            assert_eq!(batched.scoring_place(), scoring);
            batched.set_distance_images(&images).expect("images");
            let mut fast = vec![ChamferSum::default(); views];
            batched.score(&poses, &mut fast).expect("batched");

            let visible = fast[..views - 2].iter().filter(|s| s.visible_pixels > 100.0).count();
            assert!(visible > views / 2, "most hypotheses show the arm: {visible} of {views}");
            for (view, (f, s)) in fast.iter().zip(&slow).enumerate() {
                let at = format!("{scoring:?}, margin {margin_px}, view {view}");
                assert_eq!(f.edge_pixels, s.edge_pixels, "{at}: edge pixel counts differ");
                assert_eq!(f.visible_pixels, s.visible_pixels, "{at}: visible counts differ");
                let relative = (f.weighted - s.weighted).abs() / s.weighted.max(1.0);
                assert!(relative < 1e-3, "{at}: Σ E·D {} batched vs {} on the CPU", f.weighted, s.weighted);
            }
            for s in &fast[views - 2..] {
                assert_eq!(*s, ChamferSum::default(), "an arm out of view has no edges");
                assert_eq!(s.mean(), None, "and no Chamfer mean");
            }
            if scoring == ScoringPlace::Host {
                by_margin.push(fast);
            }
        }
    }
    // The margin counts the edges beyond the image's border; what lies inside is scored as
    // before, but for the border's own pixels.
    let mut cut_by_the_border = 0;
    for (plain, wide) in by_margin[0].iter().zip(&by_margin[1]) {
        // Up to the pixels along the border next to model parts just beyond it.
        assert!((plain.visible_pixels - wide.visible_pixels).abs() <= 0.02 * plain.visible_pixels + 2.0);
        assert!(wide.edge_pixels >= wide.visible_pixels);
        if wide.edge_pixels > wide.visible_pixels {
            cut_by_the_border += 1;
            assert!((wide.weighted - plain.weighted).abs() <= 0.02 * plain.weighted + 20.0, "no distance read beyond");
        }
    }
    assert!(cut_by_the_border > 0, "some hypotheses reach beyond the image");
}

#[test]
fn scoring_with_back_faces_culled_sees_what_a_two_sided_render_sees() {
    let scene = ArmScene::bundled();
    // As calibration renders them: welded (an unwelded mesh has no closed part to cull).
    let welded = scene.parts.clone().within_triangle_budget(scene.profile.scoring_triangles());
    let intrinsics: Vec<_> = scene.profile.cameras.iter().map(|c| c.intrinsics).collect();
    let mut renderer =
        BatchRenderer::new(gpu(), &welded.meshes, &intrinsics, RendererOptions::default()).expect("renderer");
    assert_eq!(renderer.closed_triangles(), renderer.triangles(), "every part of the bundled arm is closed");
    let poses = random_hypotheses(&scene, 12, 5);
    let culled = renderer.render_images(&poses, false).expect("scoring render");
    let two_sided = renderer.render_images(&poses, true).expect("display render");
    let mut covered = 0;
    for (view, (a, b)) in culled.iter().zip(&two_sided).enumerate() {
        assert_eq!(a.part_ids(), b.part_ids(), "view {view}: parts differ");
        assert_eq!(a.depth_m(), b.depth_m(), "view {view}: depths differ");
        covered += a.part_ids().iter().filter(|&&p| p > 0).count();
    }
    assert!(covered > 24 * 500, "the arm is in view: {covered} pixels");
}

/// A closed square tube along x from `x0` to `x1`, `side` wide, cut into `segments` rings.
fn tube(x0: f32, x1: f32, side: f32, segments: u32) -> TriMesh {
    let h = side / 2.0;
    let corners = [[-h, -h], [h, -h], [h, h], [-h, h]];
    let vertices = (0..=segments)
        .flat_map(|s| {
            let x = x0 + (x1 - x0) * s as f32 / segments as f32;
            corners.map(|[y, z]| [x, y, z])
        })
        .collect();
    let mut triangles = Vec::new();
    for s in 0..segments {
        for k in 0..4 {
            let (a, b) = (4 * s + k, 4 * s + (k + 1) % 4);
            triangles.extend([[a, b, b + 4], [a, b + 4, a + 4]]);
        }
    }
    let last = 4 * segments;
    triangles.extend([[0, 2, 1], [0, 3, 2], [last, last + 1, last + 2], [last, last + 2, last + 3]]);
    TriMesh { vertices, triangles }
}

#[test]
fn clusters_out_of_the_image_are_skipped_without_changing_it() {
    let camera = Intrinsics { width: 320, height: 240, fx: 257.34, fy: 251.9, cx: 161.3, cy: 118.7 };
    // 0.8 m long at 0.4 m: about 0.3 m of it is in the image, the rest beyond its right edge.
    let bar = tube(-0.1, 0.7, 0.03, 400);
    let pose = Isometry3::new(Vector3::new(0.0, 0.01, 0.4), Vector3::new(0.0, 0.15, 0.2)).cast::<f32>();
    let mut plain =
        BatchRenderer::new(gpu(), std::slice::from_ref(&bar), &[camera], RendererOptions::default()).expect("renderer");
    // With a margin of 500 px all of the bar lies in the tile: nothing is skipped.
    let m = 500;
    let options = RendererOptions { margin_px: m, ..RendererOptions::default() };
    let mut wide = BatchRenderer::new(gpu(), &[bar], &[camera], options).expect("renderer");
    let inside = &plain.render_images(&[pose], false).expect("render")[0];
    let drawn = plain.triangles_in_view();
    let all = &wide.render_images(&[pose], false).expect("render")[0];
    assert_eq!(wide.triangles_in_view(), wide.triangles(), "the wide tile holds the whole bar");
    assert!(drawn < wide.triangles() / 2, "{drawn} of {} triangles drawn", wide.triangles());
    let crop = |values: Vec<u16>| -> Vec<u16> {
        (0..240)
            .flat_map(|y| (0..320).map(move |x| (x + m, y + m)))
            .map(|(x, y)| values[(y * all.width + x) as usize])
            .collect()
    };
    assert!(inside.part_ids().iter().filter(|&&p| p > 0).count() > 2000, "the bar is in the image");
    assert_eq!(inside.part_ids(), crop(all.part_ids()), "the same pixels covered");
    let depth_units = |d: Vec<f32>| d.iter().map(|v| (v * 4000.0).round() as u16).collect::<Vec<_>>();
    assert_eq!(depth_units(inside.depth_m()), crop(depth_units(all.depth_m())), "at the same depths");
}

#[test]
fn more_views_than_one_submission_holds_are_split_transparently() {
    let scene = ArmScene::bundled();
    let images = [synthetic_distances(320, 240, 4), synthetic_distances(320, 240, 5)];
    let poses = random_hypotheses(&scene, 11, 6);
    let views = poses.len() / scene.parts.links.len();
    let mut whole = scene.renderer(RendererOptions::default());
    let mut split = scene.renderer(RendererOptions { max_views_per_submission: 5, ..Default::default() });
    // Submissions hold whole stereo hypotheses: 5 views round down to 4.
    assert_eq!(split.views_per_submission(), 4);
    let (mut a, mut b) = (vec![ChamferSum::default(); views], vec![ChamferSum::default(); views]);
    for (renderer, out) in [(&mut whole, &mut a), (&mut split, &mut b)] {
        renderer.set_distance_images(&images).expect("images");
        renderer.score(&poses, out).expect("score");
        // Scoring again reuses every buffer and gives the same numbers whatever was drawn
        // before: on the host, over more submissions than tags between two clears of the
        // atlas (6 a call when split), after a call of other poses (which leaves the tags
        // elsewhere), and after images were rendered into the same atlas.
        let others = random_hypotheses(&scene, 7, 9);
        for round in 0..4 {
            if round == 1 {
                let mut other_sums = vec![ChamferSum::default(); others.len() / scene.parts.links.len()];
                renderer.score(&others, &mut other_sums).expect("score");
            }
            if round == 2 {
                renderer.render_images(&poses[..2 * scene.parts.links.len()], true).expect("images");
            }
            let mut again = vec![ChamferSum::default(); views];
            renderer.score(&poses, &mut again).expect("score");
            assert_eq!(*out, again, "round {round}");
        }
    }
    for (view, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(x.edge_pixels, y.edge_pixels, "view {view}");
        // Tiles sit elsewhere in the atlas, so the reduction may round differently.
        assert!((x.weighted - y.weighted).abs() <= 1e-5 * x.weighted.max(1.0), "view {view}: {x:?} vs {y:?}");
    }
}

/// Sessions share renderers, so what a call scores must not depend on what the renderer
/// drew before it (a stored session restarted elsewhere goes on to the same estimate). On
/// the host the packed atlas is cleared only every 15 submissions: older pixels are told by
/// their tag. (Depths kept between submissions in slices of the depth range were tried and
/// not kept, docs/RESULTS.md: slices by tag let a streamed session's estimate leave the
/// CLI's in the last digits, python test_grpc, which this test did not catch.)
#[test]
fn the_sums_of_a_call_do_not_depend_on_what_the_renderer_drew_before() {
    let scene = ArmScene::bundled();
    let images = [synthetic_distances(320, 240, 4), synthetic_distances(320, 240, 5)];
    let poses = random_hypotheses(&scene, 40, 12);
    let others = random_hypotheses(&scene, 13, 13);
    let views = |p: &[Isometry3<f32>]| p.len() / scene.parts.links.len();
    for per_submission in [512, 8] {
        let mut renderer =
            scene.renderer(RendererOptions { max_views_per_submission: per_submission, ..Default::default() });
        renderer.set_distance_images(&images).expect("images");
        let mut first = vec![ChamferSum::default(); views(&poses)];
        renderer.score(&poses, &mut first).expect("score");
        for round in 0..3 {
            let mut other_sums = vec![ChamferSum::default(); views(&others)];
            for _ in 0..=round {
                renderer.score(&others, &mut other_sums).expect("score");
            }
            let mut again = vec![ChamferSum::default(); views(&poses)];
            renderer.score(&poses, &mut again).expect("score");
            assert_eq!(first, again, "{per_submission} views a submission, after {} other calls", round + 1);
        }
    }
}

#[test]
fn bad_scoring_input_is_an_error_not_a_panic() {
    let scene = ArmScene::bundled();
    let mut renderer = scene.renderer(RendererOptions::default());
    let poses = random_hypotheses(&scene, 1, 7);
    let mut out = vec![ChamferSum::default(); 2];
    assert!(renderer.score(&poses, &mut out).expect_err("no images yet").to_string().contains("distance images"));
    let small = DistanceImage::new(160, 120, vec![0.0; 160 * 120]).expect("image");
    assert!(renderer.set_distance_images(&[small.clone(), small]).expect_err("size").to_string().contains("160×120"));
    renderer.set_distance_images(&[synthetic_distances(320, 240, 1), synthetic_distances(320, 240, 2)]).expect("ok");
    assert!(renderer.score(&poses[1..], &mut out).is_err(), "not whole hypotheses");
    assert!(renderer.score(&poses, &mut out[..1]).is_err(), "too few outputs");
    let mut nan = poses.clone();
    nan[3].translation.vector.x = f32::NAN;
    assert!(renderer.score(&nan, &mut out).expect_err("NaN").to_string().contains("pose 3"));
    assert!(
        BatchRenderer::new(gpu(), &[TriMesh::default()], &[Intrinsics::ICUB_320X240], RendererOptions::default())
            .is_err()
    );
    assert!(BatchRenderer::new(gpu(), &scene.parts.meshes, &[], RendererOptions::default()).is_err());
    assert!(DistanceImage::new(2, 2, vec![0.0; 3]).is_err());
    let clamped = DistanceImage::new(2, 1, vec![300.0, f32::NAN]).expect("image");
    assert_eq!(clamped.data, vec![255.0, 255.0]);
}

/// A camera that integrates light over each pixel sees a square's outline wherever it truly
/// lies; the model, rasterised on the pixel grid, draws it between two pixel centres. Scoring
/// both of those pixels (a half each) finds the square at its true depth; scoring the near
/// side alone (the pixels the model covers) finds it too close, grown by half a pixel on
/// every side — the bias that used to pull the wrist's offsets off by a degree.
#[test]
fn the_chamfer_fit_finds_a_square_at_its_true_depth_not_grown_by_half_a_pixel() {
    use bodyschema_calib::vision::{self, EdgeOptions, Image8};
    let camera = Intrinsics::ICUB_320X240;
    let samples = 3u32;
    let fine = Intrinsics {
        width: camera.width * samples,
        height: camera.height * samples,
        fx: camera.fx * samples as f64,
        fy: camera.fy * samples as f64,
        cx: camera.cx * samples as f64,
        cy: camera.cy * samples as f64,
    };
    let square = mesh::cuboid([0.06, 0.06, 0.0001]);
    let mut fine_renderer =
        BatchRenderer::new(gpu(), std::slice::from_ref(&square), &[fine], RendererOptions::default())
            .expect("renderer");
    let mut renderer = BatchRenderer::new(gpu(), &[square], &[camera], RendererOptions::default()).expect("renderer");
    let depths_mm: Vec<f64> = (-10..=10).map(|k| 2.0 * k as f64).collect();
    let (w, h) = (camera.width as usize, camera.height as usize);
    let (mut both_sides, mut near_side) = (Vec::new(), Vec::new());
    for (centre, spin) in [(Vector3::new(0.0123, -0.0071, 0.5), 0.3), (Vector3::new(-0.031, 0.022, 0.45), -0.7)] {
        let pose =
            |dz_mm: f64| Isometry3::new(centre + Vector3::z() * dz_mm / 1000.0, Vector3::z() * spin).cast::<f32>();
        // The camera's image: a bright square on a dark wall, each pixel the mean of 3×3.
        let covered = fine_renderer.render_images(&[pose(0.0)], false).expect("render")[0].silhouette();
        let s = samples as usize;
        let data: Vec<u8> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let inside = (0..s * s).filter(|k| covered[(y * s + k / s) * w * s + x * s + k % s] != 0).count();
                (50.0 + 150.0 * inside as f64 / (s * s) as f64).round() as u8
            })
            .collect();
        let image = Image8 { width: camera.width, height: camera.height, channels: 1, data };
        let distances = vision::distance_to_edges(&image, &EdgeOptions::default()).expect("edges").truncated(10.0);
        renderer.set_distance_images(std::slice::from_ref(&distances)).expect("distances");
        let poses: Vec<_> = depths_mm.iter().map(|&dz| pose(dz)).collect();
        let mut sums = vec![ChamferSum::default(); poses.len()];
        renderer.score(&poses, &mut sums).expect("score");
        both_sides.push(sums.iter().map(|s| s.mean().expect("edges")).collect::<Vec<_>>());
        let views = renderer.render_images(&poses, false).expect("render");
        near_side.push(
            views
                .iter()
                .map(|v| {
                    let edges = v.edges();
                    let n = edges.iter().filter(|&&e| e != 0).count() as f64;
                    edges.iter().zip(&distances.data).filter(|(e, _)| **e != 0).map(|(_, d)| *d as f64).sum::<f64>() / n
                })
                .collect::<Vec<_>>(),
        );
    }
    let best = |per_pose: &[Vec<f64>]| {
        let total: Vec<f64> = (0..depths_mm.len()).map(|k| per_pose.iter().map(|d| d[k]).sum()).collect();
        let k = (0..total.len()).min_by(|&a, &b| total[a].total_cmp(&total[b])).expect("depths");
        depths_mm[k]
    };
    let (fit, near_fit) = (best(&both_sides), best(&near_side));
    println!("best depth offset: both sides {fit} mm, near side alone {near_fit} mm");
    assert!(fit.abs() <= 2.0, "both sides put the square {fit} mm off its depth");
    assert!(near_fit <= -4.0, "the near side alone should grow the square (came out {near_fit} mm)");
}
