//! The CPU reference scorer: the same GPU render, every image read back, edges and Chamfer
//! sums computed on the CPU in f64. Slow; it exists to check the GPU reduction and to stand
//! in for it in tests.

use crate::scoring::{ChamferSum, DistanceImage, ScoreError, Scorer};
use nalgebra::Isometry3;

use crate::BatchRenderer;
use crate::batch::to_score_error;
use crate::edges::edge_weight;

/// A [`Scorer`] that renders on the GPU and computes edges and Chamfer sums on the CPU.
#[derive(Debug)]
pub struct ReferenceScorer {
    renderer: BatchRenderer,
    distances: Vec<DistanceImage>,
}

impl ReferenceScorer {
    /// A scorer on `renderer`'s parts and cameras.
    pub fn new(renderer: BatchRenderer) -> ReferenceScorer {
        ReferenceScorer { renderer, distances: Vec::new() }
    }
}

impl Scorer for ReferenceScorer {
    fn parts(&self) -> usize {
        self.renderer.parts()
    }

    fn cameras(&self) -> usize {
        self.renderer.intrinsics().len()
    }

    fn set_distance_images(&mut self, images: &[DistanceImage]) -> Result<(), ScoreError> {
        // The GPU renderer checks the sizes; keep the same images for the CPU sums.
        self.renderer.set_distance_images(images)?;
        self.distances = images.to_vec();
        Ok(())
    }

    fn score(&mut self, camera_from_part: &[Isometry3<f32>], out: &mut [ChamferSum]) -> Result<(), ScoreError> {
        if self.distances.is_empty() {
            return Err(ScoreError::Input("set the distance images before scoring".into()));
        }
        let images = self.renderer.render_images(camera_from_part, false).map_err(to_score_error)?;
        if out.len() != images.len() {
            return Err(ScoreError::Input(format!(
                "{} views need {} outputs, got {}",
                images.len(),
                images.len(),
                out.len()
            )));
        }
        let cameras = self.distances.len();
        let depth_jump = crate::edges::depth_jump_units(self.renderer.options().depth_edge_m);
        let m = self.renderer.options().margin_px as usize;
        let padded: Vec<DistanceImage> = self.distances.iter().map(|d| d.padded(m as u32)).collect();
        // Distances are read inside the image only; the margin's pixels just count.
        for (view, (image, slot)) in images.iter().zip(out.iter_mut()).enumerate() {
            let distance = &padded[view % cameras];
            let (w, h) = (image.width as usize, image.height as usize);
            let mut sum = ChamferSum::default();
            for y in 0..h {
                for x in 0..w {
                    let weight = edge_weight(image.packed(), w, h, x, y, depth_jump);
                    if weight > 0.0 {
                        sum.edge_pixels += weight;
                        if (m..w - m).contains(&x) && (m..h - m).contains(&y) {
                            sum.weighted += weight * distance.data[y * w + x] as f64;
                            sum.visible_pixels += weight;
                        }
                    }
                }
            }
            *slot = sum;
        }
        Ok(())
    }
}
