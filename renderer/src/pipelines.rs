//! The GPU resources of a [`BatchRenderer`](crate::BatchRenderer), made once: the raster
//! stage (poses, cameras, the two render pipelines and the atlas textures) and the scoring
//! stage (distance images, tiles, view rectangles, sums and the compute pipeline).

use wgpu::util::DeviceExt;

use crate::atlas::{AtlasLayout, tile_bytes};
use crate::gpu_types::{GpuCamera, RasterParams, ScoreParams};
use crate::options::RendererOptions;
use crate::readback::padded_row_bytes;
use crate::scene::Vertex;
use bodyschema_model::Intrinsics;

pub(crate) const PACKED_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub(crate) const SHADE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// A storage buffer binding, read-only or read-write.
fn storage(binding: u32, visibility: wgpu::ShaderStages, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

fn uniform(binding: u32, visibility: wgpu::ShaderStages) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A bind group of `buffers` at bindings 0, 1, … of `layout`.
fn bind_buffers(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    buffers: &[&wgpu::Buffer],
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry<'_>> = buffers
        .iter()
        .enumerate()
        .map(|(binding, buffer)| wgpu::BindGroupEntry { binding: binding as u32, resource: buffer.as_entire_binding() })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
}

fn buffer(device: &wgpu::Device, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage, mapped_at_creation: false })
}

fn atlas_texture(
    device: &wgpu::Device,
    label: &str,
    layout: &AtlasLayout,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: layout.size(),
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// The shade atlas of image readback, made on the first request for shaded images.
pub(crate) fn shade_texture(device: &wgpu::Device, layout: &AtlasLayout) -> wgpu::Texture {
    let usage = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
    atlas_texture(device, "shade atlas", layout, SHADE_FORMAT, usage)
}

/// The raster stage: every view's part poses and camera, and the atlas it draws into.
#[derive(Debug)]
pub(crate) struct RasterResources {
    pub(crate) poses: wgpu::Buffer,
    pub(crate) bind_group: wgpu::BindGroup,
    /// Writes packed part and depth; the display pipeline writes the shade too.
    pub(crate) packed_pipeline: wgpu::RenderPipeline,
    /// The same with back faces culled, for the closed parts (see `scene.rs`).
    pub(crate) packed_culled_pipeline: wgpu::RenderPipeline,
    pub(crate) display_pipeline: wgpu::RenderPipeline,
    /// The vertex and fragment stages' `RasterParams`, its tag written per submission.
    pub(crate) params: wgpu::Buffer,
    pub(crate) params_value: RasterParams,
    pub(crate) packed_texture: wgpu::Texture,
    pub(crate) packed: wgpu::TextureView,
    pub(crate) depth: wgpu::TextureView,
}

impl RasterResources {
    pub(crate) fn new(
        device: &wgpu::Device,
        shader: &wgpu::ShaderModule,
        cameras: &[Intrinsics],
        options: &RendererOptions,
        parts: usize,
        layout: &AtlasLayout,
    ) -> RasterResources {
        let gpu_cameras: Vec<GpuCamera> = cameras
            .iter()
            .map(|c| GpuCamera {
                fx: c.fx as f32,
                fy: c.fy as f32,
                cx: c.cx as f32,
                cy: c.cy as f32,
                width: c.width as f32,
                height: c.height as f32,
                near: options.near_m,
                far: options.far_m,
            })
            .collect();
        let camera_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cameras"),
            contents: bytemuck::cast_slice(&gpu_cameras),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let pose_bytes = (layout.capacity * parts * std::mem::size_of::<[f32; 16]>()) as u64;
        let poses =
            buffer(device, "part matrices", pose_bytes, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST);
        let params = RasterParams { parts: parts as u32, cameras: cameras.len() as u32, tag: 0, _pad1: 0 };
        let raster_params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("raster params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        });
        let vertex = wgpu::ShaderStages::VERTEX;
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("raster"),
            entries: &[
                storage(0, vertex, true),
                storage(1, vertex, true),
                uniform(2, vertex | wgpu::ShaderStages::FRAGMENT),
            ],
        });
        let bind_group = bind_buffers(device, "raster", &bind_layout, &[&camera_buffer, &poses, &raster_params]);
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("raster"),
            bind_group_layouts: &[Some(&bind_layout)],
            immediate_size: 0,
        });
        let target = |format| Some(wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL });
        let packed = [target(PACKED_FORMAT)];
        let packed_pipeline =
            raster_pipeline(device, shader, &pipeline_layout, ["vs_score", "fs_packed"], &packed, None);
        let packed_culled_pipeline = raster_pipeline(
            device,
            shader,
            &pipeline_layout,
            ["vs_score", "fs_packed"],
            &packed,
            Some(wgpu::Face::Back),
        );
        let display_pipeline = raster_pipeline(
            device,
            shader,
            &pipeline_layout,
            ["vs_display", "fs_display"],
            &[target(PACKED_FORMAT), target(SHADE_FORMAT)],
            None,
        );
        let packed_usage = wgpu::TextureUsages::RENDER_ATTACHMENT
            | wgpu::TextureUsages::TEXTURE_BINDING
            | wgpu::TextureUsages::COPY_SRC;
        let packed_texture = atlas_texture(device, "packed atlas", layout, PACKED_FORMAT, packed_usage);
        let depth_texture =
            atlas_texture(device, "depth atlas", layout, DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        RasterResources {
            poses,
            bind_group,
            packed_pipeline,
            packed_culled_pipeline,
            display_pipeline,
            params: raster_params,
            params_value: params,
            packed: packed_texture.create_view(&Default::default()),
            depth: depth_texture.create_view(&Default::default()),
            packed_texture,
        }
    }
}

/// A render pipeline of the vertex and fragment entry points `[vertex, fragment]`, culling
/// `cull`.
fn raster_pipeline(
    device: &wgpu::Device,
    shader: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    [vertex, fragment]: [&str; 2],
    targets: &[Option<wgpu::ColorTargetState>],
    cull: Option<wgpu::Face>,
) -> wgpu::RenderPipeline {
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(fragment),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some(vertex),
            compilation_options: Default::default(),
            buffers: &[Some(Vertex::LAYOUT)],
        },
        // Counter-clockwise front faces: outward-wound triangles turn counter-clockwise in
        // the NDC this vertex stage writes (image v flipped to NDC y up). A camera inside a
        // culled part sees none of it; the two-sided pipelines draw its inside.
        primitive: wgpu::PrimitiveState { cull_mode: cull, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: Default::default(),
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some(fragment),
            compilation_options: Default::default(),
            targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The scoring stage: the tiles copied out of the atlas, the distance images, and the
/// compute pass that reduces each view to its sums.
#[derive(Debug)]
pub(crate) struct ScoreResources {
    pub(crate) distances: wgpu::Buffer,
    pub(crate) tiles: wgpu::Buffer,
    pub(crate) rects: wgpu::Buffer,
    pub(crate) sums: wgpu::Buffer,
    pub(crate) sums_readback: wgpu::Buffer,
    pub(crate) bind_group: wgpu::BindGroup,
    pub(crate) pipeline: wgpu::ComputePipeline,
}

impl ScoreResources {
    pub(crate) fn new(
        device: &wgpu::Device,
        shader: &wgpu::ShaderModule,
        cameras: &[Intrinsics],
        options: &RendererOptions,
        layout: &AtlasLayout,
        depth_jump: u32,
    ) -> ScoreResources {
        let (width, height) = (cameras[0].width, cameras[0].height);
        let copy_in = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST;
        let distance_bytes = (cameras.len() * width as usize * height as usize * 4) as u64;
        let distances = buffer(device, "distance transforms", distance_bytes, copy_in);
        let params = ScoreParams {
            tile_width: width,
            tile_height: height,
            row_pitch: padded_row_bytes(width * 4) / 16,
            tile_stride: (tile_bytes(width, height) / 16) as u32,
            cameras: cameras.len() as u32,
            depth_jump,
            margin: options.margin_px,
            _pad0: 0,
        };
        let score_params = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("score params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let tiles = buffer(device, "tiles for scoring", layout.capacity as u64 * tile_bytes(width, height), copy_in);
        let rects =
            buffer(device, "view rectangles", (layout.capacity * std::mem::size_of::<[u32; 4]>()) as u64, copy_in);
        let sums_size = (layout.capacity * std::mem::size_of::<[f32; 4]>()) as u64;
        let sums =
            buffer(device, "chamfer sums", sums_size, wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC);
        let readback = wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST;
        let sums_readback = buffer(device, "chamfer sums readback", sums_size, readback);
        let compute = wgpu::ShaderStages::COMPUTE;
        let bind_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("score"),
            entries: &[
                storage(0, compute, true),
                storage(1, compute, true),
                uniform(2, compute),
                storage(3, compute, false),
                storage(4, compute, true),
            ],
        });
        let bind_group =
            bind_buffers(device, "score", &bind_layout, &[&tiles, &distances, &score_params, &sums, &rects]);
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("cs_score"),
            layout: Some(&device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("score"),
                bind_group_layouts: &[Some(&bind_layout)],
                immediate_size: 0,
            })),
            module: shader,
            entry_point: Some("cs_score"),
            compilation_options: Default::default(),
            cache: None,
        });
        ScoreResources { distances, tiles, rects, sums, sums_readback, bind_group, pipeline }
    }
}
