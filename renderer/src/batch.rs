//! The batched renderer: many hypotheses × cameras rendered into one atlas (a tile per view,
//! one viewport and scissor each) in one submission, then a compute pass that extracts the
//! model edges of every tile and reduces Σ E·D and Σ E, so only two numbers per view come
//! back to the CPU. GPU resources are made once and reused by every call. On a software
//! adapter the edges and sums are computed on the host instead (see `host_scoring.rs`).

use std::ops::Range;
use std::sync::Arc;

use bodyschema_model::{Intrinsics, TriMesh};
use nalgebra::{Isometry3, Matrix4};

use crate::atlas::{AtlasLayout, tile_bytes};
use crate::edges::depth_jump_units;
use crate::host_scoring::{HostScoring, Submitted, TileRules};
use crate::images::ViewImages;
use crate::options::{RendererOptions, ScoringPlace};
use crate::pipelines::{RasterResources, ScoreResources, shade_texture};
use crate::projection::{clip_from_camera, projected_box, tile_cameras};
use crate::readback::{padded_row_bytes, read_buffer};
use crate::scene::{Cluster, Scene};
use crate::scoring::{ChamferSum, DistanceImage, ScoreError, Scorer};
use crate::{AdapterReport, Gpu, RenderError};

/// The scoring stage as made for the renderer's [`ScoringPlace`].
#[derive(Debug)]
enum Scoring {
    Gpu(ScoreResources),
    Host(HostScoring),
}

/// Renders and scores pose hypotheses of a fixed set of parts from a fixed set of cameras.
#[derive(Debug)]
pub struct BatchRenderer {
    gpu: Arc<Gpu>,
    scene: Scene,
    /// The cameras as rendered: with the margin around each image.
    cameras: Vec<Intrinsics>,
    /// The cameras as given.
    requested: Vec<Intrinsics>,
    options: RendererOptions,
    layout: AtlasLayout,
    depth_jump: u32,
    raster: RasterResources,
    scoring: Scoring,
    /// Distance images were uploaded: scoring may run.
    distances_ready: bool,
    /// Made on the first image request and kept: the shade atlas and a grow-only readback buffer.
    shade: Option<(wgpu::Texture, wgpu::TextureView)>,
    image_readback: Option<wgpu::Buffer>,
    pose_staging: Vec<[f32; 16]>,
    rect_staging: Vec<[u32; 4]>,
    /// Per view of the current submission and cluster of the scene: whether the cluster's
    /// bounds reach into the tile (a cluster outside it is not drawn).
    cluster_in_view: Vec<bool>,
    /// Triangles in view, over the views of the latest `score_views` or `render_images`.
    triangles_in_view: usize,
}

impl BatchRenderer {
    /// Uploads the parts and makes every GPU resource. All cameras must share one image size.
    pub fn new(
        gpu: Arc<Gpu>,
        parts: &[TriMesh],
        cameras: &[Intrinsics],
        options: RendererOptions,
    ) -> Result<BatchRenderer, RenderError> {
        let tile_cameras = tile_cameras(&gpu, cameras, &options)?;
        let scene = Scene::upload(&gpu, parts)?;
        let first = &tile_cameras[0];
        let layout = AtlasLayout::new(
            first.width,
            first.height,
            options.max_views_per_submission,
            &gpu.limits,
            scene.parts,
            tile_cameras.len(),
        )?;
        tracing::debug!(?layout, "atlas");
        let shader = gpu.device.create_shader_module(wgpu::include_wgsl!("shaders.wgsl"));
        let raster = RasterResources::new(&gpu.device, &shader, &tile_cameras, &options, scene.parts, &layout);
        let depth_jump = depth_jump_units(options.depth_edge_m);
        let on_host = match options.scoring {
            ScoringPlace::Auto => gpu.report.is_software(),
            ScoringPlace::Gpu => false,
            ScoringPlace::Host => true,
        };
        let scoring = if on_host {
            Scoring::Host(HostScoring::new(&gpu.device, &layout))
        } else {
            Scoring::Gpu(ScoreResources::new(&gpu.device, &shader, &tile_cameras, &options, &layout, depth_jump))
        };
        Ok(BatchRenderer {
            gpu,
            scene,
            cameras: tile_cameras,
            requested: cameras.to_vec(),
            options,
            layout,
            depth_jump,
            raster,
            scoring,
            distances_ready: false,
            shade: None,
            image_readback: None,
            pose_staging: Vec::with_capacity(layout.capacity * parts.len()),
            rect_staging: Vec::with_capacity(layout.capacity),
            cluster_in_view: Vec::new(),
            triangles_in_view: 0,
        })
    }

    /// The adapter the renderer runs on.
    pub fn adapter(&self) -> &AdapterReport {
        &self.gpu.report
    }

    /// Triangles of one hypothesis (all parts).
    pub fn triangles(&self) -> usize {
        self.scene.triangles
    }

    /// Triangles of one hypothesis in closed parts, which scoring draws with back faces culled.
    pub fn closed_triangles(&self) -> usize {
        self.scene.clusters[..self.scene.closed_clusters].iter().map(|c| c.indices.len() / 3).sum()
    }

    /// Triangles the latest [`BatchRenderer::score_views`] or [`BatchRenderer::render_images`]
    /// drew, summed over its views: those of the clusters in view (see `scene.rs`), at most
    /// [`BatchRenderer::triangles`] per view.
    pub fn triangles_in_view(&self) -> usize {
        self.triangles_in_view
    }

    /// Views rendered per submission (whole hypotheses); larger requests are split transparently.
    pub fn views_per_submission(&self) -> usize {
        self.layout.capacity
    }

    /// The settings the renderer was made with.
    pub fn options(&self) -> &RendererOptions {
        &self.options
    }

    /// Where the edges and sums are computed: [`ScoringPlace::Gpu`] or [`ScoringPlace::Host`].
    pub fn scoring_place(&self) -> ScoringPlace {
        match self.scoring {
            Scoring::Gpu(_) => ScoringPlace::Gpu,
            Scoring::Host(_) => ScoringPlace::Host,
        }
    }

    /// The cameras as given (without the margin).
    pub fn intrinsics(&self) -> &[Intrinsics] {
        &self.requested
    }

    /// Number of views in `camera_from_part`, checking it holds whole hypotheses.
    fn view_count(&self, camera_from_part: &[Isometry3<f32>]) -> Result<usize, RenderError> {
        let per_hypothesis = self.scene.parts * self.cameras.len();
        if !camera_from_part.len().is_multiple_of(per_hypothesis) {
            return Err(RenderError::Input(format!(
                "{} poses are not whole hypotheses of {} parts × {} cameras",
                camera_from_part.len(),
                self.scene.parts,
                self.cameras.len()
            )));
        }
        if let Some(i) = camera_from_part.iter().position(|p| {
            !(p.translation.vector.iter().all(|v| v.is_finite()) && p.rotation.coords.iter().all(|v| v.is_finite()))
        }) {
            return Err(RenderError::Input(format!("pose {i} is not finite")));
        }
        Ok(camera_from_part.len() / self.scene.parts)
    }

    /// Uploads the poses of views `first .. first + count` as clip_from_part (the camera's
    /// projection times the pose), and the pixel rectangle each view can cover: the
    /// projected bounds of its clusters (the whole tile when one reaches behind the near
    /// plane, empty when nothing is in view). Notes which clusters' bounds reach into each
    /// view's tile: only those are drawn.
    fn upload_poses(&mut self, camera_from_part: &[Isometry3<f32>], first: usize, count: usize) {
        let parts = self.scene.parts;
        let projections: Vec<Matrix4<f32>> =
            self.cameras.iter().map(|c| clip_from_camera(c, self.options.near_m, self.options.far_m)).collect();
        let (w, h) = (self.layout.tile_width, self.layout.tile_height);
        self.pose_staging.clear();
        self.rect_staging.clear();
        self.cluster_in_view.clear();
        // One pixel of margin against rounding; clamped to the tile (empty when nothing is
        // in front of the camera).
        let clamp = |v: f32, size: u32| if v.is_nan() { 0 } else { v.clamp(0.0, size as f32) as u32 };
        let rect = |lo: [f32; 2], hi: [f32; 2]| {
            [clamp(lo[0] - 1.0, w), clamp(lo[1] - 1.0, h), clamp(hi[0] + 2.0, w), clamp(hi[1] + 2.0, h)]
        };
        for view in first..first + count {
            let camera = &self.cameras[view % self.cameras.len()];
            let projection = &projections[view % self.cameras.len()];
            let poses = &camera_from_part[view * parts..(view + 1) * parts];
            for pose in poses {
                let mut m = [0.0f32; 16];
                m.copy_from_slice((projection * pose.to_homogeneous()).as_slice()); // column-major, as WGSL's mat4x4
                self.pose_staging.push(m);
            }
            let (mut view_lo, mut view_hi) = ([f32::MAX; 2], [f32::MIN; 2]);
            for cluster in &self.scene.clusters {
                let (lo, hi) = projected_box(camera, &poses[cluster.part], cluster.bounds, self.options.near_m);
                let [x0, y0, x1, y1] = rect(lo, hi);
                let in_view = x0 < x1 && y0 < y1;
                self.cluster_in_view.push(in_view);
                if in_view {
                    self.triangles_in_view += cluster.indices.len() / 3;
                }
                view_lo = [view_lo[0].min(lo[0]), view_lo[1].min(lo[1])];
                view_hi = [view_hi[0].max(hi[0]), view_hi[1].max(hi[1])];
            }
            self.rect_staging.push(rect(view_lo, view_hi));
        }
        self.gpu.queue.write_buffer(&self.raster.poses, 0, bytemuck::cast_slice(&self.pose_staging));
        if let Scoring::Gpu(scoring) = &self.scoring {
            self.gpu.queue.write_buffer(&scoring.rects, 0, bytemuck::cast_slice(&self.rect_staging));
        }
    }

    /// Records the render pass of `count` views into their tiles. The depths are always
    /// cleared; `keep_colours` leaves the packed atlas as it is (host scoring tells this
    /// submission's pixels by their tag), else it is cleared too.
    fn encode_raster(&self, encoder: &mut wgpu::CommandEncoder, count: usize, display: bool, keep_colours: bool) {
        let color_load = if keep_colours { wgpu::LoadOp::Load } else { wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT) };
        let clear = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations { load: color_load, store: wgpu::StoreOp::Store },
            })
        };
        let mut targets = vec![clear(&self.raster.packed)];
        if display && let Some((_, shade)) = &self.shade {
            targets.push(clear(shade));
        }
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("hypotheses"),
            color_attachments: &targets,
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.raster.depth,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_bind_group(0, &self.raster.bind_group, &[]);
        pass.set_vertex_buffer(0, self.scene.vertices.slice(..));
        pass.set_index_buffer(self.scene.indices.slice(..), wgpu::IndexFormat::Uint32);
        // Scoring draws the closed parts with back faces culled, then the open ones; images
        // for people draw everything from both sides (the same pixels, shaded).
        let (culled, two_sided) = if display {
            (&self.raster.display_pipeline, &self.raster.display_pipeline)
        } else {
            (&self.raster.packed_culled_pipeline, &self.raster.packed_pipeline)
        };
        let (w, h) = (self.layout.tile_width, self.layout.tile_height);
        let set_view = |pass: &mut wgpu::RenderPass<'_>, view: usize, [x0, y0, x1, y1]: [u32; 4]| {
            let origin = self.layout.origin(view);
            pass.set_viewport(origin.x as f32, origin.y as f32, w as f32, h as f32, 0.0, 1.0);
            pass.set_scissor_rect(origin.x + x0, origin.y + y0, x1 - x0, y1 - y0);
        };
        let in_image = |&(_, &[x0, y0, x1, y1]): &(usize, &[u32; 4])| x0 < x1 && y0 < y1;
        let (clusters, closed) = (&self.scene.clusters, self.scene.closed_clusters);
        for (pipeline, group) in [(culled, 0..closed), (two_sided, closed..clusters.len())] {
            if group.is_empty() {
                continue;
            }
            pass.set_pipeline(pipeline);
            // A view with an empty rectangle has nothing in the image.
            for (view, &rect) in self.rect_staging.iter().enumerate().take(count).filter(in_image) {
                set_view(&mut pass, view, rect);
                let in_view = &self.cluster_in_view[view * clusters.len()..(view + 1) * clusters.len()];
                for indices in visible_runs(&clusters[group.clone()], &in_view[group.clone()]) {
                    pass.draw_indexed(indices, 0, view as u32..view as u32 + 1);
                }
            }
        }
    }

    /// The tag the next submission's packed pixels carry.
    fn set_tag(&self, tag: u32) {
        let params = crate::gpu_types::RasterParams { tag, ..self.raster.params_value };
        self.gpu.queue.write_buffer(&self.raster.params, 0, bytemuck::bytes_of(&params));
    }

    /// Copies each tile of the atlas into the scoring buffer, one after the other.
    fn encode_tile_copies(&self, encoder: &mut wgpu::CommandEncoder, scoring: &ScoreResources, count: usize) {
        let (w, h) = (self.layout.tile_width, self.layout.tile_height);
        for view in 0..count {
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: &self.raster.packed_texture,
                    mip_level: 0,
                    origin: self.layout.origin(view),
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer: &scoring.tiles,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset: view as u64 * tile_bytes(w, h),
                        bytes_per_row: Some(padded_row_bytes(w * 4)),
                        rows_per_image: Some(h),
                    },
                },
                wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
            );
        }
    }

    /// Σ E·D and Σ E of every view; `out` has one entry per view (hypothesis-major).
    pub fn score_views(
        &mut self,
        camera_from_part: &[Isometry3<f32>],
        out: &mut [ChamferSum],
    ) -> Result<(), RenderError> {
        let views = self.view_count(camera_from_part)?;
        self.triangles_in_view = 0;
        if out.len() != views {
            return Err(RenderError::Input(format!("{views} views need {views} outputs, got {}", out.len())));
        }
        if !self.distances_ready {
            return Err(RenderError::Input("set the distance images before scoring".into()));
        }
        let mut first = 0;
        // Host scoring: the submission the host scores while the adapter renders the next.
        let mut unscored: Option<Submitted> = None;
        while first < views {
            let count = (views - first).min(self.layout.capacity);
            self.upload_poses(camera_from_part, first, count);
            let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
            if let Scoring::Gpu(scoring) = &self.scoring {
                self.set_tag(0);
                self.encode_raster(&mut encoder, count, false, false);
                self.score_on_gpu(encoder, scoring, &mut out[first..first + count])?;
            } else {
                let submitted = self.submit_for_host(encoder, first, count)?;
                if let Some(previous) = unscored.replace(submitted) {
                    self.score_on_host(previous, out)?;
                }
            }
            first += count;
        }
        if let Some(last) = unscored {
            self.score_on_host(last, out)?;
        }
        Ok(())
    }

    /// Scores the views just rendered with the compute pass: tiles copied into a buffer,
    /// edges and sums on the adapter, only the sums read back.
    fn score_on_gpu(
        &self,
        mut encoder: wgpu::CommandEncoder,
        scoring: &ScoreResources,
        out: &mut [ChamferSum],
    ) -> Result<(), RenderError> {
        let count = out.len();
        self.encode_tile_copies(&mut encoder, scoring, count);
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&scoring.pipeline);
            pass.set_bind_group(0, &scoring.bind_group, &[]);
            pass.dispatch_workgroups(count as u32, 1, 1);
        }
        let bytes = (count * std::mem::size_of::<[f32; 4]>()) as u64;
        encoder.copy_buffer_to_buffer(&scoring.sums, 0, &scoring.sums_readback, 0, bytes);
        self.gpu.queue.submit([encoder.finish()]);
        let sums: Vec<[f32; 4]> = read_buffer(&self.gpu.device, &scoring.sums_readback, bytes)?;
        for (slot, [weighted, edges, visible, _]) in out.iter_mut().zip(sums) {
            *slot = ChamferSum { weighted: weighted as f64, edge_pixels: edges as f64, visible_pixels: visible as f64 };
        }
        Ok(())
    }

    /// Renders views `first .. first + count` (their poses uploaded) for host scoring and
    /// copies each view's rectangle (the scissor it was drawn in, so everything around it
    /// is background) into the next readback, one after the other; submits without waiting.
    fn submit_for_host(
        &mut self,
        mut encoder: wgpu::CommandEncoder,
        first: usize,
        count: usize,
    ) -> Result<Submitted, RenderError> {
        let Scoring::Host(host) = &mut self.scoring else {
            return Err(RenderError::Input("the renderer scores on the GPU".into()));
        };
        let (tag, keep_colours) = host.next_tag();
        self.set_tag(tag);
        self.encode_raster(&mut encoder, count, false, keep_colours);
        let Scoring::Host(host) = &mut self.scoring else {
            return Err(RenderError::Input("the renderer scores on the GPU".into()));
        };
        Ok(host.submit(&self.gpu.queue, encoder, &self.raster.packed_texture, &self.layout, &self.rect_staging, first))
    }

    /// Waits for a submission of [`BatchRenderer::submit_for_host`] and scores its views on
    /// the CPU cores into their places of `out` (all the views of the `score_views` call).
    fn score_on_host(&mut self, submitted: Submitted, out: &mut [ChamferSum]) -> Result<(), RenderError> {
        let Scoring::Host(host) = &mut self.scoring else {
            return Err(RenderError::Input("the renderer scores on the GPU".into()));
        };
        let rules = TileRules {
            width: self.layout.tile_width,
            height: self.layout.tile_height,
            margin: self.options.margin_px,
            depth_jump: self.depth_jump,
            tag: submitted.tag,
        };
        host.score(&self.gpu.device, submitted, rules, self.cameras.len(), out)
    }

    /// Uploads one distance image per camera (each clamped to 255 by [`DistanceImage`]), the
    /// size of the cameras' images (the margin's pixels read no distance).
    pub fn set_distances(&mut self, images: &[DistanceImage]) -> Result<(), RenderError> {
        if images.len() != self.cameras.len() {
            return Err(RenderError::Input(format!(
                "{} cameras need {} distance images, got {}",
                self.cameras.len(),
                self.cameras.len(),
                images.len()
            )));
        }
        let (w, h) = (self.requested[0].width, self.requested[0].height);
        let m = self.options.margin_px;
        for (layer, image) in images.iter().enumerate() {
            if (image.width, image.height) != (w, h) || image.data.len() != (w * h) as usize {
                return Err(RenderError::Input(format!(
                    "distance image {layer} is {}×{}, the cameras are {w}×{h}",
                    image.width, image.height
                )));
            }
        }
        match &mut self.scoring {
            Scoring::Gpu(scoring) => {
                for (layer, image) in images.iter().enumerate() {
                    let data = image.padded(m).data;
                    let offset = (layer * data.len() * 4) as u64;
                    self.gpu.queue.write_buffer(&scoring.distances, offset, bytemuck::cast_slice(&data));
                }
            }
            // The host reads the images as they are (no margin), into buffers it keeps: the
            // online refinement sets dozens of them every frame.
            Scoring::Host(host) => host.set_distances(images),
        }
        self.distances_ready = true;
        Ok(())
    }

    /// Renders every view and reads back its packed part/depth image and, when `shaded`,
    /// its Lambert shading. For people and tests; the scoring path never reads images.
    pub fn render_images(
        &mut self,
        camera_from_part: &[Isometry3<f32>],
        shaded: bool,
    ) -> Result<Vec<ViewImages>, RenderError> {
        let views = self.view_count(camera_from_part)?;
        self.triangles_in_view = 0;
        let (w, h) = (self.layout.tile_width, self.layout.tile_height);
        if shaded && self.shade.is_none() {
            let texture = shade_texture(&self.gpu.device, &self.layout);
            let view = texture.create_view(&Default::default());
            self.shade = Some((texture, view));
        }
        let packed_pitch = padded_row_bytes(w * 4) as u64;
        let shade_pitch = padded_row_bytes(w) as u64;
        let per_view = packed_pitch * h as u64 + if shaded { shade_pitch * h as u64 } else { 0 };
        let mut images = Vec::with_capacity(views);
        let mut first = 0;
        while first < views {
            let count = (views - first).min(self.layout.capacity);
            let needed = per_view * count as u64;
            let readback = match &self.image_readback {
                Some(buffer) if buffer.size() >= needed => buffer.clone(),
                _ => {
                    let buffer = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                        label: Some("image readback"),
                        size: needed,
                        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                        mapped_at_creation: false,
                    });
                    self.image_readback = Some(buffer.clone());
                    buffer
                }
            };
            self.upload_poses(camera_from_part, first, count);
            let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
            self.set_tag(0);
            if let Scoring::Host(host) = &mut self.scoring {
                host.mark_untagged(); // this pass's pixels carry no tag: the next scoring clears
            }
            self.encode_raster(&mut encoder, count, shaded, false);
            let extent = wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 };
            for view in 0..count {
                let offset = per_view * view as u64;
                let copy = |texture, offset, pitch| {
                    (
                        wgpu::TexelCopyTextureInfo {
                            texture,
                            mip_level: 0,
                            origin: self.layout.origin(view),
                            aspect: wgpu::TextureAspect::All,
                        },
                        wgpu::TexelCopyBufferInfo {
                            buffer: &readback,
                            layout: wgpu::TexelCopyBufferLayout {
                                offset,
                                bytes_per_row: Some(pitch as u32),
                                rows_per_image: Some(h),
                            },
                        },
                    )
                };
                let (src, dst) = copy(&self.raster.packed_texture, offset, packed_pitch);
                encoder.copy_texture_to_buffer(src, dst, extent);
                if let (true, Some((shade, _))) = (shaded, &self.shade) {
                    let (src, dst) = copy(shade, offset + packed_pitch * h as u64, shade_pitch);
                    encoder.copy_texture_to_buffer(src, dst, extent);
                }
            }
            self.gpu.queue.submit([encoder.finish()]);
            let bytes: Vec<u8> = read_buffer(&self.gpu.device, &readback, needed)?;
            for view in 0..count {
                let start = (per_view * view as u64) as usize;
                let rows = |offset: usize, pitch: u64, row_bytes: usize| -> Vec<u8> {
                    (0..h as usize)
                        .flat_map(|y| {
                            let row = offset + y * pitch as usize;
                            bytes[row..row + row_bytes].iter().copied()
                        })
                        .collect()
                };
                let packed: Vec<u32> = bytemuck::pod_collect_to_vec(&rows(start, packed_pitch, w as usize * 4));
                let shade = if shaded {
                    rows(start + (packed_pitch * h as u64) as usize, shade_pitch, w as usize)
                } else {
                    Vec::new()
                };
                images.push(ViewImages::new(w, h, packed, shade, self.depth_jump));
            }
            first += count;
        }
        Ok(images)
    }
}

/// The index ranges of `clusters` in view, adjacent ranges merged into one draw.
fn visible_runs<'a>(clusters: &'a [Cluster], in_view: &'a [bool]) -> impl Iterator<Item = Range<u32>> + 'a {
    let mut ranges = clusters.iter().zip(in_view).filter(|(_, seen)| **seen).map(|(c, _)| c.indices.clone()).peekable();
    std::iter::from_fn(move || {
        let mut run = ranges.next()?;
        while let Some(next) = ranges.next_if(|next| next.start == run.end) {
            run.end = next.end;
        }
        Some(run)
    })
}

impl Scorer for BatchRenderer {
    fn parts(&self) -> usize {
        self.scene.parts
    }

    fn cameras(&self) -> usize {
        self.cameras.len()
    }

    fn set_distance_images(&mut self, images: &[DistanceImage]) -> Result<(), ScoreError> {
        self.set_distances(images).map_err(to_score_error)
    }

    fn score(&mut self, camera_from_part: &[Isometry3<f32>], out: &mut [ChamferSum]) -> Result<(), ScoreError> {
        self.score_views(camera_from_part, out).map_err(to_score_error)
    }
}

pub(crate) fn to_score_error(e: RenderError) -> ScoreError {
    match e {
        RenderError::Input(message) => ScoreError::Input(message),
        other => ScoreError::Backend(other.to_string()),
    }
}

#[cfg(test)]
mod tests {
    use super::visible_runs;
    use crate::scene::Cluster;

    #[test]
    fn clusters_in_view_are_drawn_in_runs_of_adjacent_ranges() {
        let cluster = |part, indices| Cluster { part, indices, bounds: ([0.0; 3], [1.0; 3]) };
        let clusters = [cluster(2, 0..6), cluster(0, 6..9), cluster(0, 9..30), cluster(1, 42..48)];
        let runs = |in_view: [bool; 4]| visible_runs(&clusters, &in_view).collect::<Vec<_>>();
        assert_eq!(runs([true; 4]), [0..30, 42..48]);
        assert_eq!(runs([true, false, true, true]), [0..6, 9..30, 42..48], "one cluster left out");
        assert_eq!(runs([false, true, false, false]), vec![6..9]);
        assert!(runs([false; 4]).is_empty());
    }
}
