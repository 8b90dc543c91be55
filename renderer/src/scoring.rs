//! The interface between the particle filter and whatever renders and scores hypotheses:
//! for every hypothesis and camera, the Chamfer sums Σ E·D and Σ E of the rendered model's
//! edge map E against the camera's distance-transform image D (Vicente et al. 2017).

use nalgebra::Isometry3;

/// The distance from each pixel to the nearest image edge, in pixels, clamped to 255;
/// row-major, `width × height` values.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceImage {
    /// Image width (pixels).
    pub width: u32,
    /// Image height (pixels).
    pub height: u32,
    /// The distances, row-major (pixels).
    pub data: Vec<f32>,
}

impl DistanceImage {
    /// The largest distance a pixel can report: the value of "no edge anywhere near".
    pub const MAX: f32 = 255.0;

    /// Checks the size and clamps every value into `[0, MAX]` (NaN becomes MAX).
    pub fn new(width: u32, height: u32, mut data: Vec<f32>) -> Result<DistanceImage, ScoreError> {
        if width == 0 || height == 0 || data.len() != width as usize * height as usize {
            return Err(ScoreError::Input(format!(
                "distance image of {width}×{height} pixels needs {} values, got {}",
                width as u64 * height as u64,
                data.len()
            )));
        }
        for v in &mut data {
            *v = if v.is_nan() { Self::MAX } else { v.clamp(0.0, Self::MAX) };
        }
        Ok(DistanceImage { width, height, data })
    }

    /// The distance at column `x`, row `y` (pixels).
    pub fn at(&self, x: u32, y: u32) -> f32 {
        self.data[(y * self.width + x) as usize]
    }

    /// The image with `margin` pixels added on every side (holding its largest value), laid
    /// out as a renderer with that margin reads it; scorers read no distance there.
    pub fn padded(&self, margin: u32) -> DistanceImage {
        if margin == 0 {
            return self.clone();
        }
        let outside = self.data.iter().copied().fold(0.0f32, f32::max);
        let (w, m) = (self.width as usize, margin as usize);
        let width = self.width + 2 * margin;
        let height = self.height + 2 * margin;
        let mut data = vec![outside; width as usize * height as usize];
        for (y, row) in self.data.chunks_exact(w).enumerate() {
            let start = (y + m) * width as usize + m;
            data[start..start + w].copy_from_slice(row);
        }
        DistanceImage { width, height, data }
    }

    /// The image at 1/`factor` of its resolution, for a renderer whose cameras are
    /// [`Intrinsics::downscaled`](bodyschema_model::Intrinsics::downscaled) by the same
    /// factor: each coarse pixel holds the mean of the `factor` × `factor` pixels it covers
    /// (the distance at its centre, near enough), still in pixels of the full image, so a
    /// Chamfer mean means the same at either resolution. 0 and 1 leave it as it is.
    pub fn downscaled(&self, factor: u32) -> DistanceImage {
        if factor <= 1 {
            return self.clone();
        }
        let (width, height) = ((self.width / factor).max(1), (self.height / factor).max(1));
        let f = factor as usize;
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height as usize {
            for x in 0..width as usize {
                let (mut sum, mut count) = (0.0f32, 0.0f32);
                for row in (y * f..(y + 1) * f).filter(|&r| r < self.height as usize) {
                    let start = row * self.width as usize;
                    for v in self.data[start..start + self.width as usize].iter().skip(x * f).take(f) {
                        sum += v;
                        count += 1.0;
                    }
                }
                data.push(if count > 0.0 { sum / count } else { Self::MAX });
            }
        }
        DistanceImage { width, height, data }
    }

    /// Every distance capped at `limit` pixels (a truncated Chamfer distance): a model edge
    /// with no image edge near it costs `limit`, however far the nearest clutter is. Without
    /// the cap, an outline the camera does not show (an arm as grey as the wall behind it)
    /// outweighs everything that fits, and hypotheses that hide the outline win.
    pub fn truncated(mut self, limit: f32) -> DistanceImage {
        let limit = if limit.is_nan() { Self::MAX } else { limit.clamp(0.0, Self::MAX) };
        for v in &mut self.data {
            *v = v.min(limit);
        }
        self
    }
}

/// Σ E·D (`weighted`) and Σ E (`edge_pixels`) of one hypothesis seen by one camera. E is a
/// pixel's edge weight: ½ for each side of an outline it lies on.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ChamferSum {
    /// Σ E·D over the model's edge pixels inside the image (pixels).
    pub weighted: f64,
    /// Σ E over all the model's edge pixels, the renderer's margin included.
    pub edge_pixels: f64,
    /// Σ E over the pixels inside the image (a renderer's margin excluded); `weighted` sums
    /// over these alone.
    pub visible_pixels: f64,
}

impl ChamferSum {
    /// The sums of several views (or frames) added up.
    pub fn total<'a>(sums: impl IntoIterator<Item = &'a ChamferSum>) -> ChamferSum {
        sums.into_iter().fold(ChamferSum::default(), |a, v| ChamferSum {
            weighted: a.weighted + v.weighted,
            edge_pixels: a.edge_pixels + v.edge_pixels,
            visible_pixels: a.visible_pixels + v.visible_pixels,
        })
    }

    /// The Chamfer mean d̄ = Σ E·D / Σ E, or `None` when the model shows no edge in the image
    /// (a hypothesis whose arm is out of view must not get a free score).
    pub fn mean(&self) -> Option<f64> {
        (self.edge_pixels > 0.0).then(|| self.weighted / self.edge_pixels)
    }
}

/// An error of a [`Scorer`]: bad input, or a failure of the renderer behind it.
#[derive(Debug, thiserror::Error)]
pub enum ScoreError {
    /// The distance images, poses or output buffers cannot work; the message says why.
    #[error("{0}")]
    Input(String),
    /// The renderer failed (no device, a failed readback); the message says how.
    #[error("renderer: {0}")]
    Backend(String),
}

/// Renders hypotheses and scores their edges against distance images. The meshes (parts)
/// and cameras are fixed when the scorer is made; a hypothesis is one pose per part per camera.
pub trait Scorer {
    /// Number of rigid parts (meshes) in each hypothesis.
    fn parts(&self) -> usize;
    /// Number of cameras each hypothesis is seen from.
    fn cameras(&self) -> usize;
    /// The distance images the next calls score against, one per camera.
    fn set_distance_images(&mut self, images: &[DistanceImage]) -> Result<(), ScoreError>;
    /// `camera_from_part[(h · cameras + c) · parts + p]` is the pose of part p in camera c for
    /// hypothesis h; `out[h · cameras + c]` receives that view's sums.
    fn score(&mut self, camera_from_part: &[Isometry3<f32>], out: &mut [ChamferSum]) -> Result<(), ScoreError>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_downscaled_distance_image_holds_the_mean_of_each_block_in_full_pixels() {
        // 5 × 3 pixels holding x + 10·y; halved to 2 × 1 (the odd column and row dropped).
        let data = (0..15).map(|i| (i % 5 + 10 * (i / 5)) as f32).collect();
        let image = DistanceImage::new(5, 3, data).expect("image");
        let half = image.downscaled(2);
        assert_eq!((half.width, half.height), (2, 1));
        assert_eq!(half.data, vec![5.5, 7.5]);
        assert_eq!(image.downscaled(1), image);
    }
}
