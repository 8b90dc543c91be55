// Rendering of pose hypotheses into atlas tiles, and the per-tile edge + Chamfer reduction.
// A pixel of the atlas packs the part that covers it and its depth:
//   0 = background, else ((part + 1) << 20) | depth in DEPTH_UNIT steps (20 bits).

struct Camera {
    fx: f32, fy: f32, cx: f32, cy: f32,
    width: f32, height: f32, near: f32, far: f32,
}

struct RasterParams {
    parts: u32,
    cameras: u32,
    _pad0: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
// Per view and part: clip_from_part, the camera's projection times camera_from_part.
@group(0) @binding(1) var<storage, read> part_matrices: array<mat4x4<f32>>;
@group(0) @binding(2) var<uniform> raster: RasterParams;

const DEPTH_UNIT: f32 = 0.00025; // metres per packed depth step: 262 m of range in 20 bits
const DEPTH_MAX: f32 = 1048575.0;

struct ScoreVertex {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) part: u32,
    @location(1) depth: f32,
}

// instance_index is the view within the submission: view = hypothesis * cameras + camera.
// The camera's projection is already in the matrix (made on the CPU), and only the depth
// is interpolated: a software rasteriser does the vertex and triangle set-up work of every
// view on one thread, and each varying adds to the set-up of every triangle.
@vertex
fn vs_score(@location(0) position: vec3<f32>, @location(1) part: u32, @builtin(instance_index) view: u32) -> ScoreVertex {
    let clip = part_matrices[view * raster.parts + part] * vec4<f32>(position, 1.0);
    var out: ScoreVertex;
    out.clip = clip;
    out.part = part;
    out.depth = clip.w; // the camera's z: the projection's last row is (0, 0, 1, 0)
    return out;
}

struct DisplayVertex {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) part: u32,
    @location(1) camera_point: vec3<f32>,
}

// The same clip position as vs_score (the same pixels and depths), and the camera-frame
// point for the shading, undone from it: x = (clip.x − (2cx/W − 1)·z)·W/(2fx), and so for y.
@vertex
fn vs_display(@location(0) position: vec3<f32>, @location(1) part: u32, @builtin(instance_index) view: u32) -> DisplayVertex {
    let cam = cameras[view % raster.cameras];
    let clip = part_matrices[view * raster.parts + part] * vec4<f32>(position, 1.0);
    let z = clip.w;
    var out: DisplayVertex;
    out.clip = clip;
    out.part = part;
    out.camera_point = vec3<f32>(
        (clip.x - (2.0 * cam.cx / cam.width - 1.0) * z) * cam.width / (2.0 * cam.fx),
        ((1.0 - 2.0 * cam.cy / cam.height) * z - clip.y) * cam.height / (2.0 * cam.fy),
        z,
    );
    return out;
}

fn pack(part: u32, depth: f32) -> u32 {
    return ((part + 1u) << 20u) | u32(clamp(depth / DEPTH_UNIT, 0.0, DEPTH_MAX));
}

@fragment
fn fs_packed(in: ScoreVertex) -> @location(0) u32 {
    return pack(in.part, in.depth);
}

struct DisplayOut {
    @location(0) packed: u32,
    @location(1) shade: vec4<f32>,
}

// Lambert with a headlight: the light sits at the camera, so the face normal from screen-space
// derivatives against the viewing ray gives the shade.
@fragment
fn fs_display(in: DisplayVertex) -> DisplayOut {
    let normal = normalize(cross(dpdx(in.camera_point), dpdy(in.camera_point)));
    let to_camera = normalize(-in.camera_point);
    let lambert = abs(dot(normal, to_camera));
    var out: DisplayOut;
    out.packed = pack(in.part, in.camera_point.z);
    out.shade = vec4<f32>(vec3<f32>(0.15 + 0.85 * lambert), 1.0);
    return out;
}

struct ScoreParams {
    tile_width: u32,
    tile_height: u32,
    // vec4s of pixels per row and per tile of the packed buffer (rows padded for the copy).
    row_pitch: u32,
    tile_stride: u32,
    cameras: u32,
    depth_jump: u32,
    // Pixels of margin around the image on each side of the tile.
    margin: u32,
    _pad0: u32,
}

// The tiles copied out of the atlas, one after the other: on software rasterisers plain
// buffer loads are several times cheaper than texel fetches.
// Read four pixels at a time: most of a tile is background, and one load then skips four.
@group(0) @binding(0) var<storage, read> tiles: array<vec4<u32>>;
// One distance image per camera, row-major, one after the other.
@group(0) @binding(1) var<storage, read> distances: array<f32>;
@group(0) @binding(2) var<uniform> score: ScoreParams;
// Per view: Σ E·D inside the image, Σ E, Σ E inside the image (the margin excluded), unused.
@group(0) @binding(3) var<storage, read_write> sums: array<vec4<f32>>;
// Per view, the pixel rectangle [x0, x1) × [y0, y1) that holds everything it covers.
@group(0) @binding(4) var<storage, read> rects: array<vec4<u32>>;

const WORKGROUP: u32 = 64u;
var<workgroup> partial: array<vec4<f32>, 64>;

// The near side of an outline: a covered pixel whose 4-neighbour is background (silhouette)
// or belongs to another part lying more than depth_jump behind it (occlusion boundary).
fn edge_against(center: u32, neighbour: u32) -> bool {
    if (neighbour == 0u) {
        return true;
    }
    let other_part = (center >> 20u) != (neighbour >> 20u);
    return other_part && (neighbour & 0xFFFFFu) > (center & 0xFFFFFu) + score.depth_jump;
}

// How much of the pixel's edge term an outline next to it carries: a half for the near side
// and a half for the far side (the background, or the part behind). An outline runs between
// two pixel centres, and an edge detector puts it on whichever pixel the real edge is
// nearer; counting only the near side would score every outline half a pixel inside
// itself, and the fit would grow the model to make up for it.
fn side_weight(center: u32, neighbour: u32) -> vec2<f32> {
    var w = vec2<f32>(0.0, 0.0);
    if (center != 0u && edge_against(center, neighbour)) {
        w.x = 0.5;
    }
    if (neighbour != 0u && edge_against(neighbour, center)) {
        w.y = 0.5;
    }
    return w;
}

// (w·D inside the image, w, w inside the image, 0) for the pixel at (x, y), w its edge
// weight in {0, ½, 1}.
// Neighbours outside the tile are not background: the tile's border is no edge.
fn pixel_score(center: u32, left: u32, right: u32, up: u32, down: u32, x: u32, y: u32, layer: u32) -> vec4<f32> {
    if (x >= score.tile_width) {
        return vec4<f32>(0.0);
    }
    var sides = vec2<f32>(0.0, 0.0);
    if (x > 0u) { sides = max(sides, side_weight(center, left)); }
    if (x + 1u < score.tile_width) { sides = max(sides, side_weight(center, right)); }
    if (y > 0u) { sides = max(sides, side_weight(center, up)); }
    if (y + 1u < score.tile_height) { sides = max(sides, side_weight(center, down)); }
    let weight = sides.x + sides.y;
    if (weight == 0.0) {
        return vec4<f32>(0.0);
    }
    let m = score.margin;
    let inside = x >= m && y >= m && x + m < score.tile_width && y + m < score.tile_height;
    let d = distances[(layer * score.tile_height + y) * score.tile_width + x];
    return vec4<f32>(select(0.0, weight * d, inside), weight, select(0.0, weight, inside), 0.0);
}

// One workgroup per view: Σ E·D and Σ E over the tile, reduced in workgroup memory.
@compute @workgroup_size(64)
fn cs_score(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let view = group.x;
    let base = view * score.tile_stride;
    let pitch = score.row_pitch;
    let layer = view % score.cameras;
    let w = score.tile_width;
    let h = score.tile_height;
    let rect = rects[view];
    var acc = vec4<f32>(0.0);
    // Lanes walk along the rows of the view's rectangle, four pixels each: neighbouring
    // lanes read neighbouring memory and no lane divides (integer division is scalar on
    // SIMD software rasterisers).
    for (var y = rect.y + (lane >> 3u); y < rect.w; y += 8u) {
        for (var k = rect.x / 4u + (lane & 7u); k < (rect.z + 3u) / 4u; k += 8u) {
            let at = base + y * pitch + k;
            let centers = tiles[at];
            var up = vec4<u32>(0u);
            var down = vec4<u32>(0u);
            if (y > 0u) { up = tiles[at - pitch]; }
            if (y + 1u < h) { down = tiles[at + pitch]; }
            var left = 0u;
            var right = 0u;
            if (k > 0u) { left = tiles[at - 1u].w; }
            if (k + 1u < pitch) { right = tiles[at + 1u].x; }
            // Background with no model next to it: no edge.
            if (all((centers | up | down) == vec4<u32>(0u)) && (left | right) == 0u) {
                continue;
            }
            // Each pixel against its left, right, upper and lower neighbour, written out four
            // times: indexing vectors by a loop variable spills them to memory on llvmpipe.
            let x = 4u * k;
            acc += pixel_score(centers.x, left, centers.y, up.x, down.x, x, y, layer);
            acc += pixel_score(centers.y, centers.x, centers.z, up.y, down.y, x + 1u, y, layer);
            acc += pixel_score(centers.z, centers.y, centers.w, up.z, down.z, x + 2u, y, layer);
            acc += pixel_score(centers.w, centers.z, right, up.w, down.w, x + 3u, y, layer);
        }
    }
    partial[lane] = acc;
    workgroupBarrier();
    for (var stride = WORKGROUP / 2u; stride > 0u; stride = stride / 2u) {
        if (lane < stride) {
            partial[lane] += partial[lane + stride];
        }
        workgroupBarrier();
    }
    if (lane == 0u) {
        sums[view] = partial[0];
    }
}
