//! What a rendered view looks like, for people (overlays, `bodyschema render`) and for
//! golden-image tests: silhouette, edge map, depth, part id and Lambert shading.

use crate::edges::{DEPTH_MASK, DEPTH_UNIT, PART_SHIFT, is_edge};

/// One view read back from the GPU.
#[derive(Debug, Clone, PartialEq)]
pub struct ViewImages {
    /// The view's width (pixels).
    pub width: u32,
    /// The view's height (pixels).
    pub height: u32,
    packed: Vec<u32>,
    shade: Vec<u8>,
    depth_jump: u32,
}

impl ViewImages {
    pub(crate) fn new(width: u32, height: u32, packed: Vec<u32>, shade: Vec<u8>, depth_jump: u32) -> ViewImages {
        ViewImages { width, height, packed, shade, depth_jump }
    }

    pub(crate) fn packed(&self) -> &[u32] {
        &self.packed
    }

    /// 255 where the model covers the pixel, 0 elsewhere.
    pub fn silhouette(&self) -> Vec<u8> {
        self.packed.iter().map(|&p| if p == 0 { 0 } else { 255 }).collect()
    }

    /// 0 for background, else the index of the covering part plus one.
    pub fn part_ids(&self) -> Vec<u16> {
        self.packed.iter().map(|&p| (p >> PART_SHIFT) as u16).collect()
    }

    /// Distance along the optical axis in metres (0 for background), to 0.25 mm.
    pub fn depth_m(&self) -> Vec<f32> {
        self.packed.iter().map(|&p| if p == 0 { 0.0 } else { (p & DEPTH_MASK) as f32 * DEPTH_UNIT }).collect()
    }

    /// 255 on the near side of the model's outlines, 0 elsewhere (the Chamfer score sums over
    /// these and the pixels just across each outline, a half each).
    pub fn edges(&self) -> Vec<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        (0..w * h).map(|i| if is_edge(&self.packed, w, h, i % w, i / w, self.depth_jump) { 255 } else { 0 }).collect()
    }

    /// Number of edge pixels.
    pub fn edge_count(&self) -> usize {
        let (w, h) = (self.width as usize, self.height as usize);
        (0..w * h).filter(|&i| is_edge(&self.packed, w, h, i % w, i / w, self.depth_jump)).count()
    }

    /// Lambert shading with a headlight, 8-bit gray (black background); empty unless the
    /// view was rendered shaded.
    pub fn shaded(&self) -> &[u8] {
        &self.shade
    }
}
