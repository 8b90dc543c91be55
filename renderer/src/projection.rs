//! The cameras as the atlas's tiles render them: checked and moved in by the margin, their
//! OpenCV pinhole projection as a clip-space matrix, and the pixel bounds of a posed box.

use bodyschema_model::Intrinsics;
use nalgebra::{Isometry3, Matrix4};

use crate::options::RendererOptions;
use crate::{Gpu, RenderError};

/// The OpenCV pinhole projection of `camera` as a clip-space matrix: u = fx·x/z + cx with the
/// pixel origin at the top-left corner, mapped to NDC x = 2u/W − 1, y = 1 − 2v/H, depth
/// far·(z − near)/((far − near)·z), w = z. Made on the CPU once per view and part, so the
/// vertex stage does one matrix product per vertex and nothing per camera.
pub(crate) fn clip_from_camera(camera: &Intrinsics, near: f32, far: f32) -> Matrix4<f32> {
    let (fx, fy, cx, cy) = (camera.fx as f32, camera.fy as f32, camera.cx as f32, camera.cy as f32);
    let (w, h) = (camera.width as f32, camera.height as f32);
    #[rustfmt::skip]
    let m = Matrix4::new(
        2.0 * fx / w, 0.0, 2.0 * cx / w - 1.0, 0.0,
        0.0, -2.0 * fy / h, 1.0 - 2.0 * cy / h, 0.0,
        0.0, 0.0, far / (far - near), -far * near / (far - near),
        0.0, 0.0, 1.0, 0.0,
    );
    m
}

/// The pixel bounds (min, max) of the box `bounds` posed by `pose`, clipped at the near
/// plane as the rasteriser clips it: its corners in front, and where its edges cross the
/// plane. Empty (min > max) when all of it is behind.
pub(crate) fn projected_box(
    camera: &Intrinsics,
    pose: &Isometry3<f32>,
    (min, max): ([f32; 3], [f32; 3]),
    near: f32,
) -> ([f32; 2], [f32; 2]) {
    let corners: [nalgebra::Point3<f32>; 8] = std::array::from_fn(|c| {
        let pick = |axis: usize| if c & (1 << axis) == 0 { min[axis] } else { max[axis] };
        pose * nalgebra::Point3::new(pick(0), pick(1), pick(2))
    });
    let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
    let mut include = |p: nalgebra::Point3<f32>| {
        let u = camera.fx as f32 * p.x / p.z + camera.cx as f32;
        let v = camera.fy as f32 * p.y / p.z + camera.cy as f32;
        lo = [lo[0].min(u), lo[1].min(v)];
        hi = [hi[0].max(u), hi[1].max(v)];
    };
    for (c, a) in corners.iter().enumerate() {
        if a.z >= near {
            include(*a);
        }
        for axis in 0..3 {
            let b = corners[c | (1 << axis)];
            if (a.z < near) != (b.z < near) {
                include(a + (b - a) * ((near - a.z) / (b.z - a.z)));
            }
        }
    }
    (lo, hi)
}

/// The cameras as their tiles render them, after checking them: one image size for all,
/// valid intrinsics, and the image with its margin within the adapter's texture limit. The
/// tiles hold the image and its margin: the same cameras with the principal point moved in
/// by the margin.
pub(crate) fn tile_cameras(
    gpu: &Gpu,
    cameras: &[Intrinsics],
    options: &RendererOptions,
) -> Result<Vec<Intrinsics>, RenderError> {
    let first = cameras.first().ok_or_else(|| RenderError::Input("at least one camera is needed".into()))?;
    for (i, c) in cameras.iter().enumerate() {
        if (c.width, c.height) != (first.width, first.height) {
            return Err(RenderError::Input(format!(
                "camera {i} is {}×{} but camera 0 is {}×{}; one renderer needs one image size",
                c.width, c.height, first.width, first.height
            )));
        }
        let finite = [c.fx, c.fy, c.cx, c.cy].iter().all(|v| v.is_finite());
        if !finite || c.fx <= 0.0 || c.fy <= 0.0 {
            return Err(RenderError::Input(format!("camera {i} has invalid intrinsics {c:?}")));
        }
    }
    let max = gpu.limits.max_texture_dimension_2d;
    if first.width == 0 || first.height == 0 || first.width > max || first.height > max {
        return Err(RenderError::Input(format!(
            "image size {}×{} is outside 1..{max} pixels",
            first.width, first.height
        )));
    }
    if first.width.saturating_add(2 * options.margin_px) > max
        || first.height.saturating_add(2 * options.margin_px) > max
    {
        return Err(RenderError::Input(format!("a margin of {} pixels makes the tiles too large", options.margin_px)));
    }
    let valid_planes = options.near_m > 0.0 && options.far_m > options.near_m && options.far_m.is_finite();
    if !valid_planes || !(options.depth_edge_m >= 0.0) {
        return Err(RenderError::Input(format!("invalid renderer options {options:?}")));
    }
    let m = options.margin_px;
    Ok(cameras
        .iter()
        .map(|c| Intrinsics {
            width: c.width + 2 * m,
            height: c.height + 2 * m,
            cx: c.cx + m as f64,
            cy: c.cy + m as f64,
            ..*c
        })
        .collect())
}
