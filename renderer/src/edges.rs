//! The model-edge rules on the CPU, the same as the GPU's (`shaders.wgsl`, `edge_against` and
//! `side_weight`): for images people look at and for the reference scorer that checks the
//! GPU sums.

/// Packed pixel: 0 = background, else `((part + 1) << 20) | tag << 16 | depth / DEPTH_UNIT`,
/// the tag the submission's for host scoring (see `host_scoring.rs`), 0 otherwise.
pub(crate) const PART_SHIFT: u32 = 20;
pub(crate) const DEPTH_MASK: u32 = 0xFFFF;
/// Where the submission tag lies, and its mask (after the shift).
pub(crate) const TAG_SHIFT: u32 = 16;
pub(crate) const TAG_MASK: u32 = 0xF;
/// Metres per packed depth step.
pub(crate) const DEPTH_UNIT: f32 = 0.00025;

fn edge_against(center: u32, neighbour: u32, depth_jump: u32) -> bool {
    neighbour == 0
        || ((center >> PART_SHIFT) != (neighbour >> PART_SHIFT)
            && (neighbour & DEPTH_MASK) > (center & DEPTH_MASK) + depth_jump)
}

/// Whether pixel (x, y) of a packed `width × height` image is a model edge.
pub(crate) fn is_edge(packed: &[u32], width: usize, height: usize, x: usize, y: usize, depth_jump: u32) -> bool {
    let center = packed[y * width + x];
    if center == 0 {
        return false;
    }
    let at = |x: usize, y: usize| packed[y * width + x];
    (x > 0 && edge_against(center, at(x - 1, y), depth_jump))
        || (x + 1 < width && edge_against(center, at(x + 1, y), depth_jump))
        || (y > 0 && edge_against(center, at(x, y - 1), depth_jump))
        || (y + 1 < height && edge_against(center, at(x, y + 1), depth_jump))
}

/// The weight of pixel (x, y) in the Chamfer sums: ½ when it lies on the near side of an
/// outline, ½ when on the far side (background or the part behind), so an outline counts on
/// both of the pixels it runs between (see `side_weight` in `shaders.wgsl` for why).
pub(crate) fn edge_weight(packed: &[u32], width: usize, height: usize, x: usize, y: usize, depth_jump: u32) -> f64 {
    let center = packed[y * width + x];
    let at = |x: usize, y: usize| packed[y * width + x];
    let mut neighbours = Vec::with_capacity(4);
    if x > 0 {
        neighbours.push(at(x - 1, y));
    }
    if x + 1 < width {
        neighbours.push(at(x + 1, y));
    }
    if y > 0 {
        neighbours.push(at(x, y - 1));
    }
    if y + 1 < height {
        neighbours.push(at(x, y + 1));
    }
    let near = center != 0 && neighbours.iter().any(|&n| edge_against(center, n, depth_jump));
    let far = neighbours.iter().any(|&n| n != 0 && edge_against(n, center, depth_jump));
    0.5 * (near as u8 as f64) + 0.5 * (far as u8 as f64)
}

/// Packed depth steps that make a depth discontinuity of `metres`.
pub(crate) fn depth_jump_units(metres: f32) -> u32 {
    (metres / DEPTH_UNIT).round().max(0.0) as u32
}
