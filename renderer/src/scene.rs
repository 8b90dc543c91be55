//! The meshes of every part, uploaded once into shared vertex and index buffers, each
//! vertex tagged with its part so one draw renders a whole hypothesis.

use bodyschema_model::TriMesh;
use wgpu::util::DeviceExt;

use crate::{Gpu, RenderError};

/// Parts are packed in 12 bits of a pixel (see `shaders.wgsl`).
pub const MAX_PARTS: usize = 4095;

#[repr(C)]
#[derive(Debug, Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
pub(crate) struct Vertex {
    pub(crate) position: [f32; 3],
    pub(crate) part: u32,
}

impl Vertex {
    pub(crate) const LAYOUT: wgpu::VertexBufferLayout<'static> = wgpu::VertexBufferLayout {
        array_stride: std::mem::size_of::<Vertex>() as wgpu::BufferAddress,
        step_mode: wgpu::VertexStepMode::Vertex,
        attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Uint32],
    };
}

#[derive(Debug)]
pub(crate) struct Scene {
    pub(crate) vertices: wgpu::Buffer,
    pub(crate) indices: wgpu::Buffer,
    pub(crate) index_count: u32,
    pub(crate) parts: usize,
    pub(crate) triangles: usize,
}

impl Scene {
    pub(crate) fn upload(gpu: &Gpu, parts: &[TriMesh]) -> Result<Scene, RenderError> {
        if parts.is_empty() || parts.len() > MAX_PARTS {
            return Err(RenderError::Input(format!("a scene needs 1 to {MAX_PARTS} parts, got {}", parts.len())));
        }
        let mut vertices = Vec::new();
        let mut indices: Vec<u32> = Vec::new();
        for (part, mesh) in parts.iter().enumerate() {
            let base = vertices.len() as u32;
            if let Some(bad) = mesh.triangles.iter().flatten().find(|&&i| i as usize >= mesh.vertices.len()) {
                return Err(RenderError::Input(format!("part {part}: triangle index {bad} is past its vertices")));
            }
            if mesh.vertices.iter().flatten().any(|v| !v.is_finite()) {
                return Err(RenderError::Input(format!("part {part} has a non-finite vertex")));
            }
            vertices.extend(mesh.vertices.iter().map(|&position| Vertex { position, part: part as u32 }));
            indices.extend(mesh.triangles.iter().flatten().map(|&i| i + base));
        }
        if indices.is_empty() {
            return Err(RenderError::Input("the scene has no triangles".into()));
        }
        let device = &gpu.device;
        let vertex_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("scene vertices"),
            contents: bytemuck::cast_slice(&vertices),
            usage: wgpu::BufferUsages::VERTEX,
        });
        let index_buffer = device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("scene indices"),
            contents: bytemuck::cast_slice(&indices),
            usage: wgpu::BufferUsages::INDEX,
        });
        Ok(Scene {
            vertices: vertex_buffer,
            indices: index_buffer,
            index_count: indices.len() as u32,
            parts: parts.len(),
            triangles: indices.len() / 3,
        })
    }
}
