// Rendering of pose hypotheses into atlas tiles, and the per-tile edge + Chamfer reduction.
// A pixel of the atlas packs the part that covers it and its depth:
//   0 = background, else ((part + 1) << 20) | tag << 16 | depth in DEPTH_UNIT steps (16 bits),
//   the tag naming the submission for host scoring (1–15; see host_scoring.rs), else 0.

struct Camera {
    fx: f32, fy: f32, cx: f32, cy: f32,
    width: f32, height: f32, near: f32, far: f32,
}

struct RasterParams {
    parts: u32,
    cameras: u32,
    tag: u32,
    _pad1: u32,
}

@group(0) @binding(0) var<storage, read> cameras: array<Camera>;
// Per view and part: clip_from_part, the camera's projection times camera_from_part.
@group(0) @binding(1) var<storage, read> part_matrices: array<mat4x4<f32>>;
@group(0) @binding(2) var<uniform> raster: RasterParams;

const DEPTH_UNIT: f32 = 0.00025; // metres per packed depth step: 16 m of range in 16 bits
const DEPTH_MAX: f32 = 65535.0;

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
    return pack(in.part, in.depth) | (raster.tag << 16u);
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
// Read four pixels at a time.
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

// The near side of an outline, for four pixels `center` against their 4-neighbours
// `neighbour`: a covered pixel whose neighbour is background (silhouette) or belongs to
// another part lying more than depth_jump behind it (occlusion boundary). A pixel is also
// the far side of an outline when its neighbour is the near side against it: an outline
// runs between two pixel centres, and an edge detector puts it on whichever pixel the real
// edge is nearer; counting only the near side would score every outline half a pixel inside
// itself, and the fit would grow the model to make up for it. So each side weighs a half.
fn near_side(center: vec4<u32>, neighbour: vec4<u32>) -> vec4<bool> {
    let covered = center != vec4<u32>(0u);
    let background = neighbour == vec4<u32>(0u);
    let other_part = (center >> vec4<u32>(20u)) != (neighbour >> vec4<u32>(20u));
    let behind = (neighbour & vec4<u32>(0xFFFFu)) > (center & vec4<u32>(0xFFFFu)) + vec4<u32>(score.depth_jump);
    return covered & (background | (other_part & behind));
}

// Four pixels of a row and the pixel left and right of them (0 beyond the buffer's row).
struct Row {
    pixels: vec4<u32>,
    left: u32,
    right: u32,
}

fn load_row(base: u32, y: u32, k: u32) -> Row {
    let at = base + y * score.row_pitch + k;
    var row = Row(tiles[at], 0u, 0u);
    if (k > 0u) { row.left = tiles[at - 1u].w; }
    if (k + 1u < score.row_pitch) { row.right = tiles[at + 1u].x; }
    return row;
}

// One workgroup per view: Σ w·D, Σ w and Σ w inside the image over the tile, w each
// pixel's edge weight in {0, ½, 1}, reduced in workgroup memory.
//
// Each lane walks down a band of rows, four pixels wide, keeping the row above and the
// outline pairs with it from the step before: each row is read once, and each pair of
// neighbours is compared once for both of its pixels. Software rasterisers run the lanes
// in SIMD with masks, so every lane costs the whole loop body whatever it finds; the work
// is in the body, not in branches around it. The exception is the distance loads: llvmpipe
// loads storage values one lane at a time and skips masked-off lanes, so they sit behind
// the one branch (measured: 19 % more views a second on `bench render`, same scores).
@compute @workgroup_size(64)
fn cs_score(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let view = group.x;
    let base = view * score.tile_stride;
    let layer = view % score.cameras;
    let w = score.tile_width;
    let h = score.tile_height;
    let m = score.margin;
    let rect = rects[view];
    // Eight bands of rows (lane / 8) by eight columns of four-pixel blocks (lane % 8), so
    // that neighbouring lanes read neighbouring memory and no lane divides (integer
    // division is scalar on SIMD software rasterisers).
    let band = (rect.w - min(rect.y, rect.w) + 7u) >> 3u;
    let y0 = rect.y + (lane >> 3u) * band;
    let y1 = min(y0 + band, rect.w);
    var acc = vec4<f32>(0.0);
    for (var k = rect.x / 4u + (lane & 7u); k < (rect.z + 3u) / 4u; k += 8u) {
        if (y0 >= y1) {
            break;
        }
        let x = 4u * k;
        let xs = vec4<u32>(x, x + 1u, x + 2u, x + 3u);
        let in_tile = xs < vec4<u32>(w);
        // Neighbours outside the tile are not background: the tile's border is no edge.
        let has_left = xs > vec4<u32>(0u);
        let has_right = xs + vec4<u32>(1u) < vec4<u32>(w);
        let inside_x = (xs >= vec4<u32>(m)) & (xs + vec4<u32>(m) < vec4<u32>(w));
        var row = load_row(base, y0, k);
        // This row's near and far sides against the row above.
        var near_up = vec4<bool>(false);
        var far_up = vec4<bool>(false);
        if (y0 > 0u) {
            let above = tiles[base + (y0 - 1u) * score.row_pitch + k];
            near_up = near_side(row.pixels, above);
            far_up = near_side(above, row.pixels);
        }
        for (var y = y0; y < y1; y++) {
            let c = row.pixels;
            var below = Row(vec4<u32>(0u), 0u, 0u);
            var near_down = vec4<bool>(false);
            var far_down = vec4<bool>(false);
            if (y + 1u < h) {
                below = load_row(base, y + 1u, k);
                near_down = near_side(c, below.pixels);
                far_down = near_side(below.pixels, c);
            }
            // c[i] against c[i − 1] and against c[i + 1]; each pair once for both pixels.
            let against_left = near_side(c, vec4<u32>(row.left, c.x, c.y, c.z));
            let against_right = near_side(c, vec4<u32>(c.y, c.z, c.w, row.right));
            let left_edge = near_side(vec4<u32>(row.left), vec4<u32>(c.x)).x;
            let right_edge = near_side(vec4<u32>(row.right), vec4<u32>(c.w)).x;
            let far_left = vec4<bool>(left_edge, against_right.x, against_right.y, against_right.z);
            let far_right = vec4<bool>(against_left.y, against_left.z, against_left.w, right_edge);
            let near = (against_left & has_left) | (against_right & has_right) | near_up | near_down;
            let far = (far_left & has_left) | (far_right & has_right) | far_up | far_down;
            let weight = select(vec4<f32>(0.0), vec4<f32>(0.5), near & in_tile)
                + select(vec4<f32>(0.0), vec4<f32>(0.5), far & in_tile);
            let inside = inside_x & vec4<bool>(y >= m && y + m < h);
            let weight_inside = select(vec4<f32>(0.0), weight, inside);
            // The one branch in the body: llvmpipe loads storage values lane by lane and
            // skips the lanes a branch masks off, and most blocks hold no outline pixel.
            // A skipped block adds 0, as its zero weights would (the distances are finite).
            var d = vec4<f32>(0.0);
            if (any(weight_inside != vec4<f32>(0.0))) {
                let at = (layer * h + y) * w;
                d = vec4<f32>(
                    distances[at + min(xs.x, w - 1u)],
                    distances[at + min(xs.y, w - 1u)],
                    distances[at + min(xs.z, w - 1u)],
                    distances[at + min(xs.w, w - 1u)],
                );
            }
            let ones = vec4<f32>(1.0);
            acc += vec4<f32>(dot(weight_inside, d), dot(weight, ones), dot(weight_inside, ones), 0.0);
            row = below;
            near_up = far_down;
            far_up = near_down;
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
