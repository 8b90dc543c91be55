//! The atlas: one tile per view of a submission, laid out in rows within the adapter's limits.

use crate::RenderError;
use crate::readback::padded_row_bytes;

/// Bytes of one tile copied out of the atlas (rows padded for the copy).
pub(crate) fn tile_bytes(width: u32, height: u32) -> u64 {
    padded_row_bytes(width * 4) as u64 * height as u64
}

/// Where view v of a submission lies in the atlas: column `v % columns`, row `v / columns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct AtlasLayout {
    pub(crate) tile_width: u32,
    pub(crate) tile_height: u32,
    columns: u32,
    rows: u32,
    /// Views per submission.
    pub(crate) capacity: usize,
}

impl AtlasLayout {
    /// Submissions hold whole hypotheses (a multiple of `cameras` views), so a view's camera
    /// is its index modulo `cameras` in every submission.
    pub(crate) fn new(
        tile_width: u32,
        tile_height: u32,
        wanted: usize,
        limits: &wgpu::Limits,
        parts: usize,
        cameras: usize,
    ) -> Result<AtlasLayout, RenderError> {
        let max = limits.max_texture_dimension_2d;
        let (fit_x, fit_y) = ((max / tile_width).max(1), (max / tile_height).max(1));
        let pose_bytes = (parts * std::mem::size_of::<[f32; 16]>()) as u64;
        let by_poses = (limits.max_storage_buffer_binding_size / pose_bytes).max(1) as usize;
        let by_tiles = (limits.max_storage_buffer_binding_size / tile_bytes(tile_width, tile_height)) as usize;
        let capacity = wanted
            .max(1)
            .min((fit_x * fit_y) as usize)
            .min(by_poses)
            .min(by_tiles)
            .min(limits.max_compute_workgroups_per_dimension as usize);
        let capacity = (capacity / cameras) * cameras;
        if capacity == 0 {
            return Err(RenderError::Input(format!(
                "the adapter's limits cannot hold one hypothesis of {cameras} views of {parts} parts"
            )));
        }
        let columns = (capacity as u32).min(fit_x);
        let rows = (capacity as u32).div_ceil(columns);
        Ok(AtlasLayout { tile_width, tile_height, columns, rows, capacity })
    }

    pub(crate) fn origin(&self, view: usize) -> wgpu::Origin3d {
        let v = view as u32;
        wgpu::Origin3d { x: (v % self.columns) * self.tile_width, y: (v / self.columns) * self.tile_height, z: 0 }
    }

    pub(crate) fn size(&self) -> wgpu::Extent3d {
        wgpu::Extent3d {
            width: self.columns * self.tile_width,
            height: self.rows * self.tile_height,
            depth_or_array_layers: 1,
        }
    }
}
