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
@group(0) @binding(1) var<storage, read> camera_from_part: array<mat4x4<f32>>;
@group(0) @binding(2) var<uniform> raster: RasterParams;

const DEPTH_UNIT: f32 = 0.00025; // metres per packed depth step: 262 m of range in 20 bits
const DEPTH_MAX: f32 = 1048575.0;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) @interpolate(flat) part: u32,
    @location(1) camera_point: vec3<f32>,
}

// instance_index is the view within the submission: view = hypothesis * cameras + camera.
@vertex
fn vs_main(@location(0) position: vec3<f32>, @location(1) part: u32, @builtin(instance_index) view: u32) -> VertexOut {
    let cam = cameras[view % raster.cameras];
    let p = camera_from_part[view * raster.parts + part] * vec4<f32>(position, 1.0);
    let z = p.z;
    // OpenCV pinhole u = fx·x/z + cx with the pixel origin at the top-left corner, mapped to
    // NDC x = 2u/W − 1, y = 1 − 2v/H; written premultiplied by w = z.
    var out: VertexOut;
    out.clip = vec4<f32>(
        2.0 * (cam.fx * p.x + cam.cx * z) / cam.width - z,
        z - 2.0 * (cam.fy * p.y + cam.cy * z) / cam.height,
        cam.far * (z - cam.near) / (cam.far - cam.near),
        z,
    );
    out.part = part;
    out.camera_point = p.xyz;
    return out;
}

fn pack(part: u32, depth: f32) -> u32 {
    return ((part + 1u) << 20u) | u32(clamp(depth / DEPTH_UNIT, 0.0, DEPTH_MAX));
}

@fragment
fn fs_packed(in: VertexOut) -> @location(0) u32 {
    return pack(in.part, in.camera_point.z);
}

struct DisplayOut {
    @location(0) packed: u32,
    @location(1) shade: vec4<f32>,
}

// Lambert with a headlight: the light sits at the camera, so the face normal from screen-space
// derivatives against the viewing ray gives the shade.
@fragment
fn fs_display(in: VertexOut) -> DisplayOut {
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
    columns: u32,
    cameras: u32,
    depth_jump: u32,
    _pad0: u32,
    _pad1: u32,
    _pad2: u32,
}

@group(0) @binding(0) var atlas: texture_2d<u32>;
@group(0) @binding(1) var distances: texture_2d_array<f32>;
@group(0) @binding(2) var<uniform> score: ScoreParams;
@group(0) @binding(3) var<storage, read_write> sums: array<vec2<f32>>;

const WORKGROUP: u32 = 256u;
var<workgroup> partial: array<vec2<f32>, 256>;

// A covered pixel is a model edge when a 4-neighbour is background (silhouette) or belongs to
// another part lying more than depth_jump behind it (occlusion boundary, drawn on the near side).
fn edge_against(center: u32, neighbour: u32) -> bool {
    if (neighbour == 0u) {
        return true;
    }
    let other_part = (center >> 20u) != (neighbour >> 20u);
    return other_part && (neighbour & 0xFFFFFu) > (center & 0xFFFFFu) + score.depth_jump;
}

// One workgroup per view: Σ E·D and Σ E over the tile, reduced in workgroup memory.
@compute @workgroup_size(256)
fn cs_score(@builtin(workgroup_id) group: vec3<u32>, @builtin(local_invocation_index) lane: u32) {
    let view = group.x;
    let origin = vec2<u32>((view % score.columns) * score.tile_width, (view / score.columns) * score.tile_height);
    let layer = view % score.cameras;
    let w = score.tile_width;
    let h = score.tile_height;
    var acc = vec2<f32>(0.0, 0.0);
    for (var i = lane; i < w * h; i += WORKGROUP) {
        let x = i % w;
        let y = i / w;
        let center = textureLoad(atlas, origin + vec2<u32>(x, y), 0).r;
        if (center == 0u) {
            continue;
        }
        // Neighbours outside the image are not background: the image border is no edge.
        var edge = false;
        if (x > 0u) { edge = edge || edge_against(center, textureLoad(atlas, origin + vec2<u32>(x - 1u, y), 0).r); }
        if (x + 1u < w) { edge = edge || edge_against(center, textureLoad(atlas, origin + vec2<u32>(x + 1u, y), 0).r); }
        if (y > 0u) { edge = edge || edge_against(center, textureLoad(atlas, origin + vec2<u32>(x, y - 1u), 0).r); }
        if (y + 1u < h) { edge = edge || edge_against(center, textureLoad(atlas, origin + vec2<u32>(x, y + 1u), 0).r); }
        if (edge) {
            acc += vec2<f32>(textureLoad(distances, vec2<u32>(x, y), layer, 0).r, 1.0);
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
