//! Scoring the rendered tiles on the host, for software adapters: each view's rectangle is
//! copied out of the atlas into a mapped buffer, and its model edges and Chamfer sums are
//! computed on the CPU cores, the same rules as the compute pass (`cs_score`).
//!
//! Why: on a software rasteriser the "GPU" is these same cores, and llvmpipe runs a compute
//! shader's storage loads one lane at a time, in a loop with a branch per lane. Measured on
//! an AMD EPYC (2 cores, llvmpipe, 160×120 tiles): the compute pass took about half of each
//! view's time (1 633 views/s with it, 3 102 without it). Here the rows are read straight
//! from memory, and the sums are exact in f64.

use std::ops::Range;

use crate::RenderError;
use crate::atlas::{AtlasLayout, tile_bytes};
use crate::readback::{map_for_reading, padded_row_bytes};
use crate::scoring::{ChamferSum, DistanceImage};

/// Host scoring's state: the distance images (without the margin) and the two mapped buffers
/// the views' rectangles are copied into, used in turn. Why two: while the host scores one
/// submission, the adapter renders the next into the other (on a software adapter the
/// rasteriser's queue thread and the scoring threads share the cores, and each alone leaves
/// one idle for part of a submission).
#[derive(Debug)]
pub(crate) struct HostScoring {
    distances: Vec<Vec<f32>>,
    readbacks: [Readback; 2],
    /// The readback the next submission copies into.
    next_readback: usize,
    threads: usize,
    /// The tag of the latest submission since the atlas was cleared; 0: clear it first.
    tag: u32,
}

/// A mapped buffer the views' rectangles are copied into, and where each lies in it.
#[derive(Debug)]
struct Readback {
    buffer: wgpu::Buffer,
    /// Per view of the submission copied into it: where its rectangle lies in `buffer`.
    copies: Vec<RectCopy>,
}

/// A submission rendered and copied for host scoring, not yet scored.
#[derive(Debug)]
pub(crate) struct Submitted {
    /// Its first view among those of the `score_views` call.
    first: usize,
    /// Which of the two readbacks it copied into, and how many bytes.
    readback: usize,
    bytes: u64,
    /// The tag its pixels carry.
    pub(crate) tag: u32,
    index: wgpu::SubmissionIndex,
}

/// Host scoring clears the packed atlas only every `TAGS` submissions, not every one:
/// submission `tag` (1 to `TAGS`) since the clear writes its tag into every pixel it draws,
/// so the host reads older pixels as background. The depths are cleared every submission,
/// so what a view scores never depends on what was drawn before it. Why: a software
/// rasteriser clears at memory speed, and a clear of every tile (or of every view's
/// rectangle, by a draw) cost about as much as drawing the arms (see docs/RESULTS.md).
const TAGS: u32 = crate::edges::TAG_MASK;

impl HostScoring {
    /// The stage for `layout`: two readbacks, each large enough for every tile of a
    /// submission, no distance images yet.
    pub(crate) fn new(device: &wgpu::Device, layout: &AtlasLayout) -> HostScoring {
        let readback = |label| Readback {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: layout.capacity as u64 * tile_bytes(layout.tile_width, layout.tile_height),
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            copies: Vec::with_capacity(layout.capacity),
        };
        HostScoring {
            distances: Vec::new(),
            readbacks: [readback("view rectangles readback 0"), readback("view rectangles readback 1")],
            next_readback: 0,
            threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
            tag: 0,
        }
    }

    /// The next submission's tag, and whether the packed atlas is kept (not cleared).
    pub(crate) fn next_tag(&mut self) -> (u32, bool) {
        let keep = (1..TAGS).contains(&self.tag);
        self.tag = if keep { self.tag + 1 } else { 1 };
        (self.tag, keep)
    }

    /// Copies each view's rectangle of the submission just encoded (`rects`, one per view:
    /// the scissor it was drawn in, so everything around it is background) out of
    /// `packed_texture` into the next readback, one after the other, and submits without
    /// waiting. The views carry the tag of the latest [`HostScoring::next_tag`]; `first` is
    /// the first view's place among those of the `score_views` call.
    pub(crate) fn submit(
        &mut self,
        queue: &wgpu::Queue,
        mut encoder: wgpu::CommandEncoder,
        packed_texture: &wgpu::Texture,
        layout: &AtlasLayout,
        rects: &[[u32; 4]],
        first: usize,
    ) -> Submitted {
        let tag = self.tag;
        let readback = self.next_readback;
        self.next_readback = 1 - readback;
        let Readback { buffer, copies } = &mut self.readbacks[readback];
        copies.clear();
        let mut offset = 0u64;
        for (view, &rect) in rects.iter().enumerate() {
            let [x0, y0, x1, y1] = rect;
            let pitch = padded_row_bytes((x1.saturating_sub(x0)) * 4);
            let copy = RectCopy { offset, pitch, rect };
            copies.push(copy);
            if copy.is_empty() {
                continue;
            }
            let origin = layout.origin(view);
            encoder.copy_texture_to_buffer(
                wgpu::TexelCopyTextureInfo {
                    texture: packed_texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d { x: origin.x + x0, y: origin.y + y0, z: 0 },
                    aspect: wgpu::TextureAspect::All,
                },
                wgpu::TexelCopyBufferInfo {
                    buffer,
                    layout: wgpu::TexelCopyBufferLayout {
                        offset,
                        bytes_per_row: Some(pitch),
                        rows_per_image: Some(y1 - y0),
                    },
                },
                wgpu::Extent3d { width: x1 - x0, height: y1 - y0, depth_or_array_layers: 1 },
            );
            offset += pitch as u64 * (y1 - y0) as u64;
        }
        let index = queue.submit([encoder.finish()]);
        Submitted { first, readback, bytes: offset, tag, index }
    }

    /// Waits for a submission of [`HostScoring::submit`] and scores its views on the CPU
    /// cores by `rules` into their places of `out` (all the views of the `score_views` call),
    /// a view's camera being its index modulo `cameras`.
    pub(crate) fn score(
        &self,
        device: &wgpu::Device,
        submitted: Submitted,
        rules: TileRules,
        cameras: usize,
        out: &mut [ChamferSum],
    ) -> Result<(), RenderError> {
        let Readback { buffer, copies } = &self.readbacks[submitted.readback];
        let out = &mut out[submitted.first..submitted.first + copies.len()];
        if submitted.bytes == 0 {
            out.fill(ChamferSum::default());
            return Ok(());
        }
        let slice = buffer.slice(..submitted.bytes);
        map_for_reading(device, &slice, Some(submitted.index))?;
        // `score_views` has checked that the distance images were set.
        let scored = slice
            .get_mapped_range()
            .map(|bytes| score_views(&bytes, copies, cameras, &self.distances, rules, self.threads, out));
        // Unmapped whatever happened: a later submission copies into it again.
        buffer.unmap();
        scored.map_err(|e| RenderError::Readback(e.to_string()))
    }

    /// Keeps a copy of the distance images as they are (no margin), in buffers it keeps: the
    /// online refinement sets dozens of them every frame.
    pub(crate) fn set_distances(&mut self, images: &[DistanceImage]) {
        self.distances.resize_with(images.len(), Vec::new);
        for (kept, image) in self.distances.iter_mut().zip(images) {
            kept.clear();
            kept.extend_from_slice(&image.data);
        }
    }

    /// The atlas was drawn without tags (images for people): the next submission clears it.
    pub(crate) fn mark_untagged(&mut self) {
        self.tag = 0;
    }
}

/// Where one view's rectangle lies in the readback buffer, and where in its tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct RectCopy {
    /// Byte offset of the rectangle's first row in the buffer.
    pub(crate) offset: u64,
    /// Bytes from one row to the next.
    pub(crate) pitch: u32,
    /// The rectangle within the tile: [x0, x1) × [y0, y1).
    pub(crate) rect: [u32; 4],
}

impl RectCopy {
    pub(crate) fn is_empty(&self) -> bool {
        let [x0, y0, x1, y1] = self.rect;
        x0 >= x1 || y0 >= y1
    }

    fn bytes(&self) -> Range<usize> {
        let rows = (self.rect[3] - self.rect[1]) as usize;
        self.offset as usize..self.offset as usize + rows * self.pitch as usize
    }
}

/// What the host needs to score a tile: its size, the margin and the depth step of an edge.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TileRules {
    pub(crate) width: u32,
    pub(crate) height: u32,
    pub(crate) margin: u32,
    pub(crate) depth_jump: u32,
    /// The submission's tag: a pixel with another one is an older submission's, background.
    pub(crate) tag: u32,
}

/// Packed pixel: 0 = background, else `((part + 1) << 20) | tag << 16 | depth`; see `edges.rs`.
use crate::edges::{DEPTH_MASK, PART_SHIFT, TAG_MASK, TAG_SHIFT};

/// For two neighbouring pixels `a` and `b`: whether `a` lies on the near side of an outline
/// against `b`, and whether `b` does against `a`, as 1 or 0. A covered pixel is on the near
/// side when its neighbour is background, or another part more than `depth_jump` behind it.
/// Bitwise, not short-circuit, and in 32-bit lanes, so that a row's loop has no branches and
/// vectorises; the depths are 16 bits and `depth_jump` at most 2¹⁶ (see [`score_rect`]), so
/// the signed sums cannot overflow.
#[inline(always)]
fn near_sides(a: u32, b: u32, depth_jump: i32) -> (u32, u32) {
    let other_part = (a >> PART_SHIFT) != (b >> PART_SHIFT);
    let (depth_a, depth_b) = ((a & DEPTH_MASK) as i32, (b & DEPTH_MASK) as i32);
    let a_near = (a != 0) & ((b == 0) | (other_part & (depth_b > depth_a + depth_jump)));
    let b_near = (b != 0) & ((a == 0) | (other_part & (depth_a > depth_b + depth_jump)));
    (a_near as u32, b_near as u32)
}

/// The sums of every view, `copies[v]` locating view `v`'s rectangle in `bytes` and
/// `distances[v % cameras]` its camera's distance image (the image's size, without the
/// tile's margin); the views are shared among `threads` scoped threads (each view's sums do not depend on the split).
pub(crate) fn score_views(
    bytes: &[u8],
    copies: &[RectCopy],
    cameras: usize,
    distances: &[Vec<f32>],
    rules: TileRules,
    threads: usize,
    out: &mut [ChamferSum],
) {
    let chunk = copies.len().div_ceil(threads.max(1)).max(1);
    std::thread::scope(|scope| {
        for (first, (copies, out)) in copies.chunks(chunk).zip(out.chunks_mut(chunk)).enumerate() {
            scope.spawn(move || {
                let mut scratch = Scratch::default();
                for (i, (copy, slot)) in copies.iter().zip(out.iter_mut()).enumerate() {
                    let view = first * chunk + i;
                    *slot = if copy.is_empty() {
                        ChamferSum::default()
                    } else {
                        score_rect(&bytes[copy.bytes()], copy, &distances[view % cameras], rules, &mut scratch)
                    };
                }
            });
        }
    });
}

/// Buffers one thread reuses from view to view.
#[derive(Debug, Default)]
struct Scratch {
    /// The rectangle's pixels with a border of one pixel.
    padded: Vec<u32>,
    /// For each pixel of the row and the one below it (1 or 0): whether this one is on the
    /// near side against the one below, and the one below against this one. Computed with a
    /// row, read with the next.
    near_below: Vec<u32>,
    below_near: Vec<u32>,
    /// One row's edge weights, in halves.
    halves: Vec<u32>,
}

/// One view's sums: Σ w·D, Σ w and Σ w inside the image over its rectangle, w each pixel's
/// edge weight in {0, ½, 1} (½ for the near side of an outline, ½ for the far side).
///
/// The rectangle is copied into `padded` with a border of one pixel: background where the
/// tile goes on (nothing is drawn outside the rectangle, the scissor), the pixel itself
/// where the tile ends (the tile's border is no edge: a pixel is no edge against itself).
/// A pixel of an older submission (another tag) is background.
///
/// A pixel is on the far side against a neighbour exactly when the neighbour is on the near
/// side against it, so each comparison gives both; a pixel's comparisons with the row below
/// are kept for that row's pixels.
///
/// On an x86-64 CPU with AVX2 the same code is compiled for it and run (eight pixels a
/// step instead of SSE2's four): measured on an AMD EPYC, 78 µs a 240 × 140 rectangle with
/// SSE2, 45 µs with AVX2. The sums are the same to the bit (integer weights; the distances
/// are added in the same order).
fn score_rect(rows: &[u8], copy: &RectCopy, distances: &[f32], rules: TileRules, scratch: &mut Scratch) -> ChamferSum {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[allow(unsafe_code)]
        // SAFETY: the CPU has AVX2, checked just above.
        return unsafe { score_rect_avx2(rows, copy, distances, rules, scratch) };
    }
    score_rect_any_cpu(rows, copy, distances, rules, scratch)
}

/// [`score_rect`] compiled for AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn score_rect_avx2(
    rows: &[u8],
    copy: &RectCopy,
    distances: &[f32],
    rules: TileRules,
    scratch: &mut Scratch,
) -> ChamferSum {
    score_rect_any_cpu(rows, copy, distances, rules, scratch)
}

/// [`score_rect`] for the target's baseline CPU, inlined into each variant.
#[inline(always)]
fn score_rect_any_cpu(
    rows: &[u8],
    copy: &RectCopy,
    distances: &[f32],
    rules: TileRules,
    scratch: &mut Scratch,
) -> ChamferSum {
    let [x0, y0, x1, y1] = copy.rect.map(|v| v as usize);
    let (rw, rh) = (x1 - x0, y1 - y0);
    let stride = rw + 2;
    let Scratch { padded, near_below, below_near, halves } = scratch;
    padded.clear();
    padded.resize(stride * (rh + 2), 0);
    for y in 0..rh {
        let row = &rows[y * copy.pitch as usize..][..rw * 4];
        let line = &mut padded[(y + 1) * stride..(y + 2) * stride];
        let current = |v: u32| if (v >> TAG_SHIFT) & TAG_MASK == rules.tag { v } else { 0 };
        // The rows start at multiples of 256 bytes of the mapping, so they are u32-aligned
        // wherever the mapping is; the byte-wise copy is only the fallback.
        match bytemuck::try_cast_slice::<u8, u32>(row) {
            Ok(pixels) => line[1..=rw].iter_mut().zip(pixels).for_each(|(p, &v)| *p = current(v)),
            Err(_) => line[1..=rw]
                .iter_mut()
                .zip(row.chunks_exact(4))
                .for_each(|(p, b)| *p = current(u32::from_ne_bytes([b[0], b[1], b[2], b[3]]))),
        }
        if x0 == 0 {
            line[0] = line[1];
        }
        if x1 == rules.width as usize {
            line[rw + 1] = line[rw];
        }
    }
    if y0 == 0 {
        padded.copy_within(stride..2 * stride, 0);
    }
    if y1 == rules.height as usize {
        padded.copy_within(rh * stride..(rh + 1) * stride, (rh + 1) * stride);
    }

    let (w, h, m) = (rules.width as usize, rules.height as usize, rules.margin as usize);
    // A depth is at most DEPTH_MASK: a larger step never lies behind, as this one does not.
    let jump = rules.depth_jump.min(DEPTH_MASK + 1) as i32;
    // Columns of the rectangle inside the image (the margin excluded); empty when none is.
    let inside_x = x0.max(m)..x1.min(w.saturating_sub(m));
    let image_width = w - 2 * m;
    for buffer in [&mut *near_below, &mut *below_near, &mut *halves] {
        buffer.clear();
        buffer.resize(rw, 0);
    }
    // Slices of one length, not the vectors: the loop then needs no bounds checks and
    // vectorises.
    let (near_below, below_near, halves) = (&mut near_below[..rw], &mut below_near[..rw], &mut halves[..rw]);
    // The row above the rectangle (the border) against its first row.
    for x in 0..rw {
        (near_below[x], below_near[x]) = near_sides(padded[x + 1], padded[stride + x + 1], jump);
    }
    let (mut weighted, mut edge_halves, mut visible_halves) = (0.0f64, 0u64, 0u64);
    for y in 0..rh {
        let row = &padded[(y + 1) * stride..(y + 2) * stride];
        let (left, centre, right) = (&row[..rw], &row[1..=rw], &row[2..rw + 2]);
        let down = &padded[(y + 2) * stride + 1..][..rw];
        // Branch-free over the row, so it vectorises: each pixel's weight in halves.
        for x in 0..rw {
            let c = centre[x];
            let (near_left, left_near) = near_sides(c, left[x], jump);
            let (near_right, right_near) = near_sides(c, right[x], jump);
            let (near_down, down_near) = near_sides(c, down[x], jump);
            // The row above's comparisons with this one, seen from this one.
            let (near_up, up_near) = (below_near[x], near_below[x]);
            let near = near_left | near_right | near_down | near_up;
            let far = left_near | right_near | down_near | up_near;
            halves[x] = near + far;
            (near_below[x], below_near[x]) = (near_down, down_near);
        }
        let row_halves: u32 = halves.iter().sum();
        if row_halves == 0 {
            continue;
        }
        edge_halves += row_halves as u64;
        let ty = y0 + y;
        if ty < m || ty + m >= h || inside_x.is_empty() {
            continue;
        }
        // The distance image has no margin: its row ty - m, its column tx - m. Most of a
        // row is no edge: eight weights at a time are passed over when all are 0.
        let line = &distances[(ty - m) * image_width..][inside_x.start - m..inside_x.end - m];
        let weights = &halves[inside_x.start - x0..inside_x.end - x0];
        for (weights, line) in weights.chunks(8).zip(line.chunks(8)) {
            if weights.iter().fold(0, |any, &v| any | v) == 0 {
                continue;
            }
            for (&half, &distance) in weights.iter().zip(line) {
                visible_halves += half as u64;
                weighted += half as f64 * distance as f64;
            }
        }
    }
    ChamferSum {
        weighted: 0.5 * weighted,
        edge_pixels: 0.5 * edge_halves as f64,
        visible_pixels: 0.5 * visible_halves as f64,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::edges::edge_weight;

    /// A tile of `w × h` packed pixels: a few overlapping boxes of two parts at two depths,
    /// one running off the tile's left and top border.
    fn tile(w: usize, h: usize) -> Vec<u32> {
        let mut packed = vec![0u32; w * h];
        let mut fill = |xs: Range<usize>, ys: Range<usize>, part: u32, depth: u32| {
            for y in ys {
                for x in xs.clone() {
                    packed[y * w + x] = ((part + 1) << PART_SHIFT) | depth;
                }
            }
        };
        fill(0..9, 0..7, 0, 4000);
        fill(5..20, 4..15, 1, 2000);
        fill(12..18, 9..13, 0, 9000); // behind part 1: hidden
        fill(21..26, 3..6, 2, 3000);
        packed
    }

    #[test]
    fn host_sums_equal_the_per_pixel_rules_with_the_rectangle_s_border_as_background() {
        let (w, h, m) = (30usize, 20usize, 3usize);
        let packed = tile(w, h);
        // The image inside the margin, (w - 2m) × (h - 2m).
        let distances: Vec<f32> = (0..(w - 2 * m) * (h - 2 * m)).map(|i| ((i * 7) % 23) as f32 * 0.5).collect();
        let rules = TileRules { width: w as u32, height: h as u32, margin: m as u32, depth_jump: 40, tag: 3 };
        // The rectangle holds everything covered, with a pixel of background around it on
        // the sides where the tile goes on. This submission's pixels carry its tag; where
        // `packed` is background, some pixels hold an older submission's (tag 2).
        let rect = [0u32, 0, 28, 17];
        let pitch = 256u32;
        let mut bytes = vec![0u8; pitch as usize * 17];
        for y in 0..17 {
            for x in 0..28 {
                let p = packed[y * w + x];
                let stored = match p {
                    0 if x >= 10 && y >= 15 => (6 << PART_SHIFT) | (2 << TAG_SHIFT) | 100,
                    0 => 0,
                    p => p | (3 << TAG_SHIFT),
                };
                bytes[y * pitch as usize + x * 4..][..4].copy_from_slice(&stored.to_le_bytes());
            }
        }
        let copy = RectCopy { offset: 0, pitch, rect };
        let mut out = [ChamferSum::default(); 2];
        let empty = RectCopy { offset: 0, pitch, rect: [5, 5, 5, 9] };
        score_views(&bytes, &[copy, empty], 1, std::slice::from_ref(&distances), rules, 2, &mut out);

        let (mut weighted, mut edges, mut visible) = (0.0, 0.0, 0.0);
        for y in 0..h {
            for x in 0..w {
                let weight = edge_weight(&packed, w, h, x, y, 40);
                edges += weight;
                if x >= m && x + m < w && y >= m && y + m < h {
                    visible += weight;
                    weighted += weight * distances[(y - m) * (w - 2 * m) + (x - m)] as f64;
                }
            }
        }
        assert!(edges > 40.0, "the boxes have outlines: {edges}");
        assert_eq!(out[0], ChamferSum { weighted, edge_pixels: edges, visible_pixels: visible });
        assert_eq!(out[1], ChamferSum::default(), "an empty rectangle has no edges");
    }

    /// A seeded xorshift, for the random tiles below.
    fn next(state: &mut u64) -> u64 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        *state
    }

    #[test]
    fn host_sums_equal_the_per_pixel_rules_on_random_tiles_on_every_cpu_variant() {
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        for case in 0..300 {
            let mut random = |n: usize| (next(&mut state) % n as u64) as usize;
            let (w, h) = (1 + random(40), 1 + random(30));
            let m = random(4).min((w - 1) / 2).min((h - 1) / 2);
            let (xa, xb, ya, yb) = (random(w + 1), random(w + 1), random(h + 1), random(h + 1));
            let rect = [xa.min(xb), ya.min(yb), xa.max(xb), ya.max(yb)];
            let (tag, jump) = (1 + random(15) as u32, [0u32, 40, 70_000][random(3)]);
            // Covered pixels lie inside the rectangle, a pixel in from each side where the
            // tile goes on (the renderer's rectangles hold a border of background); around
            // them, an older submission's pixels (another tag), which count as background.
            let inner_x = rect[0] + (rect[0] > 0) as usize..rect[2] - (rect[2] < w && rect[2] > rect[0]) as usize;
            let inner_y = rect[1] + (rect[1] > 0) as usize..rect[3] - (rect[3] < h && rect[3] > rect[1]) as usize;
            let mut truth = vec![0u32; w * h];
            let mut stored = vec![0u32; w * h];
            for y in 0..h {
                for x in 0..w {
                    let pixel = match random(4) {
                        0 => 0,
                        _ => ((random(3) as u32 + 1) << PART_SHIFT) | [1000u32, 1030, 1045, 1100, 0xFFFF][random(5)],
                    };
                    if inner_x.contains(&x) && inner_y.contains(&y) {
                        truth[y * w + x] = pixel;
                        stored[y * w + x] = if pixel == 0 { 0 } else { pixel | (tag << TAG_SHIFT) };
                    } else if pixel != 0 {
                        stored[y * w + x] = pixel | ((tag % 15 + 1) << TAG_SHIFT);
                    }
                }
            }
            let pitch = 256u32;
            let (rw, rh) = (rect[2] - rect[0], rect[3] - rect[1]);
            let mut bytes = vec![0u8; pitch as usize * rh.max(1)];
            for y in 0..rh {
                for x in 0..rw {
                    let p = stored[(rect[1] + y) * w + rect[0] + x];
                    bytes[y * pitch as usize + x * 4..][..4].copy_from_slice(&p.to_le_bytes());
                }
            }
            let distances: Vec<f32> = (0..(w - 2 * m) * (h - 2 * m)).map(|_| random(1000) as f32 * 0.37).collect();
            let rules = TileRules { width: w as u32, height: h as u32, margin: m as u32, depth_jump: jump, tag };
            let copy = RectCopy { offset: 0, pitch, rect: rect.map(|v| v as u32) };

            let (mut weighted, mut edges, mut visible) = (0.0, 0.0, 0.0);
            for y in 0..h {
                for x in 0..w {
                    let weight = edge_weight(&truth, w, h, x, y, jump);
                    edges += weight;
                    if x >= m && x + m < w && y >= m && y + m < h {
                        visible += weight;
                        weighted += weight * distances[(y - m) * (w - 2 * m) + (x - m)] as f64;
                    }
                }
            }
            let expected = ChamferSum { weighted, edge_pixels: edges, visible_pixels: visible };
            let mut scratch = Scratch::default();
            if copy.is_empty() {
                assert_eq!(expected, ChamferSum::default(), "case {case}: nothing outside the rectangle");
                continue;
            }
            let any_cpu = score_rect_any_cpu(&bytes, &copy, &distances, rules, &mut scratch);
            let dispatched = score_rect(&bytes, &copy, &distances, rules, &mut scratch);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * b.abs().max(1.0);
            assert!(
                close(any_cpu.weighted, weighted) && any_cpu.edge_pixels == edges && any_cpu.visible_pixels == visible,
                "case {case}: {w}×{h}, rect {rect:?}, margin {m}: {any_cpu:?}, expected {expected:?}"
            );
            assert_eq!(dispatched, any_cpu, "case {case}: the CPU's variant sums as the baseline one does");
        }
    }
}
