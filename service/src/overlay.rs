//! Overlay pictures in the style of the source paper's figure 3: the camera image, dimmed,
//! with the model's outline and fingertips drawn over it before calibration (red) and after
//! (green), the cameras side by side. The image's own edges, the ones the score measures
//! distances to, are drawn under them (blue): where the arm's outline has none, the fit
//! cannot see it, and the edge thresholds are too high for the images.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use bodyschema_calib::vision::{EdgeMap, Image8};
use bodyschema_model::{Camera, HandView, PartSet};
use bodyschema_renderer::{BatchRenderer, Gpu, RendererOptions};
use nalgebra::Point2;

pub const BEFORE: [u8; 3] = [255, 64, 64];
pub const AFTER: [u8; 3] = [64, 255, 96];
pub const IMAGE_EDGES: [u8; 3] = [70, 140, 255];

/// One camera's layers: its image and its edges, the model's edge maps (non-zero on an
/// edge) and the projected fingertips, before and after calibration. The maps have the
/// image's size.
#[derive(Debug)]
pub struct OverlayView<'a> {
    pub image: &'a Image8,
    pub image_edges: &'a [u8],
    pub edges_before: &'a [u8],
    pub edges_after: &'a [u8],
    pub tips_before: &'a [Point2<f64>],
    pub tips_after: &'a [Point2<f64>],
}

/// An RGB picture of every view side by side: (width, height, pixels).
pub fn compose(views: &[OverlayView<'_>]) -> (u32, u32, Vec<u8>) {
    let width: u32 = views.iter().map(|v| v.image.width).sum();
    let height = views.iter().map(|v| v.image.height).max().unwrap_or(0);
    let mut out = vec![0u8; width as usize * height as usize * 3];
    let mut left = 0u32;
    for view in views {
        let (w, h) = (view.image.width, view.image.height);
        let gray = view.image.to_gray();
        let mut put = |x: i64, y: i64, colour: [u8; 3]| {
            if (0..w as i64).contains(&x) && (0..h as i64).contains(&y) {
                let i = (y as usize * width as usize + left as usize + x as usize) * 3;
                out[i..i + 3].copy_from_slice(&colour);
            }
        };
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let v = (gray[(y * w as i64 + x) as usize] as f32 * 0.6) as u8;
                put(x, y, [v, v, v]);
            }
        }
        for (edges, colour) in [(view.image_edges, IMAGE_EDGES), (view.edges_before, BEFORE), (view.edges_after, AFTER)]
        {
            for (i, _) in edges.iter().enumerate().filter(|(_, e)| **e > 0) {
                put((i % w as usize) as i64, (i / w as usize) as i64, colour);
            }
        }
        for (tips, colour) in [(view.tips_before, BEFORE), (view.tips_after, AFTER)] {
            for tip in tips {
                let (cx, cy) = (tip.x.round() as i64, tip.y.round() as i64);
                for d in -4..=4 {
                    put(cx + d, cy + d, colour);
                    put(cx + d, cy - d, colour);
                }
            }
        }
        left += w;
    }
    (width, height, out)
}

/// Writes the overlay picture of a frame: a renderer of its own (one view per camera) and
/// the pictures' folder. The images and their edges are the frame's as the calibration
/// found them: nothing is read or detected again.
#[derive(Debug)]
pub struct OverlayWriter {
    dir: PathBuf,
    every: usize,
    outlines: ModelOutlines,
}

/// The model's outline as each camera sees it at some joint configurations: a renderer of
/// its own, one view per camera (the overlay pictures and the live view draw these).
#[derive(Debug)]
pub struct ModelOutlines {
    renderer: BatchRenderer,
    poses: Vec<nalgebra::Isometry3<f32>>,
    cameras: usize,
}

impl ModelOutlines {
    pub fn new(gpu: Arc<Gpu>, parts: &PartSet, cameras: &[Camera]) -> Result<ModelOutlines> {
        let intrinsics: Vec<_> = cameras.iter().map(|c| c.intrinsics).collect();
        // An atlas for the two configurations drawn (before and after), not the scoring's
        // hundreds of views: its memory and its clear at every submission scale with it.
        let options = RendererOptions { max_views_per_submission: 2 * cameras.len().max(1), ..Default::default() };
        let renderer = BatchRenderer::new(gpu, &parts.meshes, &intrinsics, options)?;
        Ok(ModelOutlines { renderer, poses: Vec::new(), cameras: cameras.len() })
    }

    /// Per configuration, per camera: the model's edge map at the camera's size (non-zero on
    /// an edge).
    pub fn render(&mut self, parts: &PartSet, configurations: &[&[f64]]) -> Result<Vec<Vec<Vec<u8>>>> {
        self.poses.clear();
        for q in configurations {
            parts.push_hypothesis(q, &mut self.poses)?;
        }
        let rendered = self.renderer.render_images(&self.poses, false)?;
        let edges: Vec<Vec<u8>> = rendered.iter().map(|v| v.edges()).collect();
        Ok(edges.chunks(self.cameras.max(1)).map(|c| c.to_vec()).collect())
    }
}

/// A frame's camera images and their edge maps, one per camera.
#[derive(Debug, Clone, Copy)]
pub struct FramePictures<'a> {
    pub index: usize,
    pub images: &'a [Image8],
    pub edges: &'a [EdgeMap],
}

impl OverlayWriter {
    /// Pictures of every `every`-th frame into `dir`.
    pub fn new(dir: &Path, every: usize, gpu: Arc<Gpu>, parts: &PartSet, cameras: &[Camera]) -> Result<OverlayWriter> {
        if every == 0 {
            bail!("--overlay-every must be at least 1");
        }
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        Ok(OverlayWriter { dir: dir.to_owned(), every, outlines: ModelOutlines::new(gpu, parts, cameras)? })
    }

    /// Whether frame `index` gets a picture.
    pub fn wants(&self, index: usize) -> bool {
        index.is_multiple_of(self.every)
    }

    /// The picture of `frame` (when [`OverlayWriter::wants`] it): the model at the `measured`
    /// and `calibrated` joint positions, with the fingertips of `before` and `after`.
    pub fn write(
        &mut self,
        frame: FramePictures<'_>,
        parts: &PartSet,
        [measured, calibrated]: [&[f64]; 2],
        [before, after]: [&[HandView]; 2],
    ) -> Result<()> {
        if !self.wants(frame.index) {
            return Ok(());
        }
        let outlines = self.outlines.render(parts, &[measured, calibrated])?;
        let cameras = frame.images.len();
        let image_edges: Vec<Vec<u8>> = frame
            .edges
            .iter()
            .enumerate()
            .map(|(c, e)| e.to_mask().with_context(|| format!("frame {}: camera {c}: a damaged edge map", frame.index)))
            .collect::<Result<_>>()?;
        let tips = |view: &HandView| view.tips.iter().flatten().copied().collect::<Vec<_>>();
        let tips: Vec<(Vec<_>, Vec<_>)> = before.iter().zip(after).map(|(b, a)| (tips(b), tips(a))).collect();
        let views: Vec<OverlayView<'_>> = (0..cameras)
            .map(|c| OverlayView {
                image: &frame.images[c],
                image_edges: &image_edges[c],
                edges_before: &outlines[0][c],
                edges_after: &outlines[1][c],
                tips_before: &tips[c].0,
                tips_after: &tips[c].1,
            })
            .collect();
        let (w, h, rgb) = compose(&views);
        crate::png_out::write_rgb(&self.dir.join(format!("frame-{:06}.png", frame.index)), w, h, &rgb)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layers_land_in_their_view_with_their_colour() {
        let image = Image8::gray(4, 3, vec![100; 12]).expect("image");
        let mut before = vec![0u8; 12];
        before[5] = 255; // (1, 1)
        let after = vec![0u8; 12];
        let mut found = vec![0u8; 12];
        found[5] = 255;
        found[6] = 255; // (2, 1), under no model edge
        let tip = [Point2::new(2.0, 0.0)];
        let views = [
            OverlayView {
                image: &image,
                image_edges: &found,
                edges_before: &before,
                edges_after: &after,
                tips_before: &[],
                tips_after: &[],
            },
            OverlayView {
                image: &image,
                image_edges: &after,
                edges_before: &after,
                edges_after: &after,
                tips_before: &[],
                tips_after: &tip,
            },
        ];
        let (w, h, rgb) = compose(&views);
        assert_eq!((w, h), (8, 3));
        let px = |x: usize, y: usize| &rgb[(y * 8 + x) * 3..(y * 8 + x) * 3 + 3];
        assert_eq!(px(1, 1), BEFORE, "the model's outline over the image's edges");
        assert_eq!(px(2, 1), IMAGE_EDGES);
        assert_eq!(px(0, 0), [60, 60, 60], "the image, dimmed");
        assert_eq!(px(4 + 2, 0), AFTER, "the second view's tip, shifted by the first view's width");
    }
}
