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

use crate::scoring::ChamferSum;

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

/// Whether a covered pixel `center` lies on the near side of an outline against `neighbour`:
/// the neighbour is background, or another part more than `depth_jump` behind it.
/// Bitwise, not short-circuit, so that a row's loop has no branches and vectorises.
#[inline(always)]
fn near_side(center: u32, neighbour: u32, depth_jump: u32) -> bool {
    let other_part = (center >> PART_SHIFT) != (neighbour >> PART_SHIFT);
    let behind = (neighbour & DEPTH_MASK) > (center & DEPTH_MASK) + depth_jump;
    (center != 0) & ((neighbour == 0) | (other_part & behind))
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
    /// One row's edge weights, in halves.
    halves: Vec<u8>,
}

/// One view's sums: Σ w·D, Σ w and Σ w inside the image over its rectangle, w each pixel's
/// edge weight in {0, ½, 1} (½ for the near side of an outline, ½ for the far side).
///
/// The rectangle is copied into `padded` with a border of one pixel: background where the
/// tile goes on (nothing is drawn outside the rectangle, the scissor), the pixel itself
/// where the tile ends (the tile's border is no edge: a pixel is no edge against itself).
/// A pixel of an older submission (another tag) is background.
fn score_rect(rows: &[u8], copy: &RectCopy, distances: &[f32], rules: TileRules, scratch: &mut Scratch) -> ChamferSum {
    let [x0, y0, x1, y1] = copy.rect.map(|v| v as usize);
    let (rw, rh) = (x1 - x0, y1 - y0);
    let stride = rw + 2;
    let Scratch { padded, halves } = scratch;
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
    let jump = rules.depth_jump;
    // Columns of the rectangle inside the image (the margin excluded); empty when none is.
    let inside_x = x0.max(m)..x1.min(w.saturating_sub(m));
    halves.clear();
    halves.resize(rw, 0);
    let (mut weighted, mut edge_halves, mut visible_halves) = (0.0f64, 0u64, 0u64);
    for y in 0..rh {
        let up = &padded[y * stride..(y + 1) * stride];
        let row = &padded[(y + 1) * stride..(y + 2) * stride];
        let down = &padded[(y + 2) * stride..(y + 3) * stride];
        // Branch-free over the row, so it vectorises: each pixel's weight in halves.
        for x in 0..rw {
            let (c, l, r, u, d) = (row[x + 1], row[x], row[x + 2], up[x + 1], down[x + 1]);
            let near = near_side(c, l, jump) | near_side(c, r, jump) | near_side(c, u, jump) | near_side(c, d, jump);
            let far = near_side(l, c, jump) | near_side(r, c, jump) | near_side(u, c, jump) | near_side(d, c, jump);
            halves[x] = near as u8 + far as u8;
        }
        let row_halves: u64 = halves.iter().map(|&v| v as u64).sum();
        if row_halves == 0 {
            continue;
        }
        edge_halves += row_halves;
        let ty = y0 + y;
        if ty < m || ty + m >= h {
            continue;
        }
        // The distance image has no margin: its row ty - m, its column tx - m.
        let image_width = w - 2 * m;
        let line = &distances[(ty - m) * image_width..(ty - m + 1) * image_width];
        for tx in inside_x.clone() {
            let half = halves[tx - x0];
            if half != 0 {
                visible_halves += half as u64;
                weighted += half as f64 * line[tx - m] as f64;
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
}
