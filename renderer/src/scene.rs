//! The meshes of every part, uploaded once into shared vertex and index buffers, each
//! vertex tagged with its part so one draw renders a whole hypothesis.
//!
//! Closed parts come first in the index buffer, wound outward, and the scoring pass draws
//! them with back faces culled: seen from outside, a closed surface's back faces lie behind
//! its front faces, so the image is the same and the rasteriser (llvmpipe spends most of a
//! frame on triangles) skips about half of them. Open parts (an exported shell with holes,
//! an unwelded triangle soup) are drawn without culling, so that no one sees through a hole.
//!
//! Each part's triangles are split into compact clusters of at most [`CLUSTER_TRIANGLES`],
//! each contiguous in the index buffer with its own bounds, so a view draws only the
//! clusters in its image (see `BatchRenderer::upload_poses`): a cluster outside the image
//! cannot cover a pixel of it. A long part (an upper arm reaching out of the image) then
//! costs only its end in view.

use std::collections::HashMap;
use std::ops::Range;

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

/// Most triangles in one cluster: small enough that a part mostly out of view is mostly
/// skipped, large enough that the clusters' bounds cost little to project.
pub(crate) const CLUSTER_TRIANGLES: usize = 256;

/// Triangles of one part drawn together: a contiguous index range and its bounds.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Cluster {
    pub(crate) part: usize,
    pub(crate) indices: Range<u32>,
    /// Axis-aligned bounds in the part's frame: (min, max).
    pub(crate) bounds: ([f32; 3], [f32; 3]),
}

#[derive(Debug)]
pub(crate) struct Scene {
    pub(crate) vertices: wgpu::Buffer,
    pub(crate) indices: wgpu::Buffer,
    /// In index-buffer order: first the clusters of closed, outward-wound parts (drawn
    /// culled; see the module), then those of the other parts.
    pub(crate) clusters: Vec<Cluster>,
    /// How many of `clusters` belong to closed parts.
    pub(crate) closed_clusters: usize,
    pub(crate) parts: usize,
    pub(crate) triangles: usize,
}

impl Scene {
    pub(crate) fn upload(gpu: &Gpu, parts: &[TriMesh]) -> Result<Scene, RenderError> {
        if parts.is_empty() || parts.len() > MAX_PARTS {
            return Err(RenderError::Input(format!("a scene needs 1 to {MAX_PARTS} parts, got {}", parts.len())));
        }
        let mut vertices = Vec::new();
        // Closed parts' triangles and clusters, then the open ones'.
        let (mut closed, mut open) = ((Vec::new(), Vec::new()), (Vec::new(), Vec::new()));
        for (part, mesh) in parts.iter().enumerate() {
            let base = vertices.len() as u32;
            if let Some(bad) = mesh.triangles.iter().flatten().find(|&&i| i as usize >= mesh.vertices.len()) {
                return Err(RenderError::Input(format!("part {part}: triangle index {bad} is past its vertices")));
            }
            if mesh.vertices.iter().flatten().any(|v| !v.is_finite()) {
                return Err(RenderError::Input(format!("part {part} has a non-finite vertex")));
            }
            vertices.extend(mesh.vertices.iter().map(|&position| Vertex { position, part: part as u32 }));
            let outward = outward_triangles(mesh);
            let ((indices, clusters), mut triangles) = match outward {
                Some(triangles) => (&mut closed, triangles),
                None => (&mut open, mesh.triangles.clone()),
            };
            for cluster in split_into_clusters(&mut triangles, &mesh.vertices) {
                let start = indices.len() as u32;
                indices.extend(cluster.iter().flatten().map(|&i| i + base));
                let bounds = cluster
                    .iter()
                    .flatten()
                    .map(|&i| mesh.vertices[i as usize])
                    .fold(([f32::MAX; 3], [f32::MIN; 3]), |(lo, hi), v| {
                        (std::array::from_fn(|a| lo[a].min(v[a])), std::array::from_fn(|a| hi[a].max(v[a])))
                    });
                clusters.push(Cluster { part, indices: start..indices.len() as u32, bounds });
            }
        }
        // The open parts' clusters follow the closed parts' in the one index buffer.
        let ((mut indices, mut clusters), (mut open_indices, mut open_clusters)) = (closed, open);
        let (offset, closed_clusters) = (indices.len() as u32, clusters.len());
        for cluster in &mut open_clusters {
            cluster.indices = cluster.indices.start + offset..cluster.indices.end + offset;
        }
        indices.append(&mut open_indices);
        clusters.append(&mut open_clusters);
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
            clusters,
            closed_clusters,
            parts: parts.len(),
            triangles: indices.len() / 3,
        })
    }
}

/// Splits `triangles` (reordering them) into compact clusters of at most
/// [`CLUSTER_TRIANGLES`]: halves at the median centroid along the longest side, recursively.
fn split_into_clusters<'a>(triangles: &'a mut [[u32; 3]], vertices: &[[f32; 3]]) -> Vec<&'a [[u32; 3]]> {
    if triangles.is_empty() {
        return Vec::new();
    }
    if triangles.len() <= CLUSTER_TRIANGLES {
        return vec![triangles];
    }
    let centroid = |t: &[u32; 3], axis: usize| t.iter().map(|&i| vertices[i as usize][axis]).sum::<f32>();
    let (mut lo, mut hi) = ([f32::MAX; 3], [f32::MIN; 3]);
    for t in triangles.iter() {
        for axis in 0..3 {
            lo[axis] = lo[axis].min(centroid(t, axis));
            hi[axis] = hi[axis].max(centroid(t, axis));
        }
    }
    let axis = (0..3).max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b]))).unwrap_or(0);
    let middle = triangles.len() / 2;
    triangles.select_nth_unstable_by(middle, |a, b| centroid(a, axis).total_cmp(&centroid(b, axis)));
    let (first, second) = triangles.split_at_mut(middle);
    let mut clusters = split_into_clusters(first, vertices);
    clusters.extend(split_into_clusters(second, vertices));
    clusters
}

/// The triangles of `mesh` wound outward when its surface is closed (every edge as often
/// in one direction as in the other), else `None`. Each connected piece is turned outward
/// on its own, by the sign of the volume it encloses; a flat piece, which encloses nothing,
/// has no back and makes the part open. Edges shared by more than two triangles (two shells
/// touching, common in CAD exports) are allowed: the surface stays closed.
pub(crate) fn outward_triangles(mesh: &TriMesh) -> Option<Vec<[u32; 3]>> {
    let triangles: Vec<[u32; 3]> =
        mesh.triangles.iter().copied().filter(|&[a, b, c]| a != b && b != c && c != a).collect();
    let mut balance: HashMap<(u32, u32), i32> = HashMap::with_capacity(3 * triangles.len() / 2);
    for &[a, b, c] in &triangles {
        for (from, to) in [(a, b), (b, c), (c, a)] {
            *balance.entry((from.min(to), from.max(to))).or_default() += if from < to { 1 } else { -1 };
        }
    }
    if triangles.is_empty() || balance.values().any(|&n| n != 0) {
        return None;
    }
    // Connected pieces by shared vertices (union–find), and six times each one's signed
    // volume, Σ a · (b × c).
    let mut parent: Vec<u32> = (0..mesh.vertices.len() as u32).collect();
    fn root(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            parent[v as usize] = parent[parent[v as usize] as usize];
            v = parent[v as usize];
        }
        v
    }
    for &[a, b, c] in &triangles {
        for other in [b, c] {
            let (ra, ro) = (root(&mut parent, a), root(&mut parent, other));
            parent[ra.max(ro) as usize] = ra.min(ro);
        }
    }
    let mut pieces: HashMap<u32, (f64, f64)> = HashMap::new();
    for &[a, b, c] in &triangles {
        let piece = pieces.entry(root(&mut parent, a)).or_default();
        let [a, b, c] = [a, b, c].map(|i| mesh.vertices[i as usize].map(f64::from));
        let cross = [b[1] * c[2] - b[2] * c[1], b[2] * c[0] - b[0] * c[2], b[0] * c[1] - b[1] * c[0]];
        piece.0 += a[0] * cross[0] + a[1] * cross[1] + a[2] * cross[2];
        piece.1 = a.iter().chain(&b).chain(&c).fold(piece.1, |m, v| m.max(v.abs()));
    }
    if pieces.values().any(|&(volume, extent)| volume.abs() <= 1e-9 * extent.powi(3)) {
        return None;
    }
    Some(
        triangles
            .into_iter()
            .map(|[a, b, c]| if pieces[&root(&mut parent, a)].0 > 0.0 { [a, b, c] } else { [a, c, b] })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> TriMesh {
        let vertices = (0..8).map(|i| [(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32]).collect();
        // Two triangles per face, counter-clockwise seen from outside.
        let faces = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let triangles = faces.iter().flat_map(|&[a, b, c, d]| [[a, b, c], [a, c, d]]).collect();
        TriMesh { vertices, triangles }
    }

    fn shifted(mesh: &TriMesh, by: f32) -> TriMesh {
        TriMesh { vertices: mesh.vertices.iter().map(|v| [v[0] + by, v[1], v[2]]).collect(), ..mesh.clone() }
    }

    fn flipped(triangles: &[[u32; 3]]) -> Vec<[u32; 3]> {
        triangles.iter().map(|&[a, b, c]| [a, c, b]).collect()
    }

    #[test]
    fn closed_meshes_are_wound_outward_and_open_ones_are_told_apart() {
        let outward = cube();
        assert_eq!(outward_triangles(&outward), Some(outward.triangles.clone()));
        let mirrored = TriMesh { triangles: flipped(&outward.triangles), ..cube() };
        assert_eq!(outward_triangles(&mirrored), Some(outward.triangles.clone()), "an inside-out cube is turned");

        // Two cubes, one inside out: each piece is turned on its own.
        let mut two = cube();
        let far = shifted(&cube(), 3.0);
        two.vertices.extend(&far.vertices);
        two.triangles.extend(flipped(&far.triangles).iter().map(|t| t.map(|i| i + 8)));
        let turned = outward_triangles(&two).expect("closed");
        assert_eq!(turned[..12], outward.triangles[..]);
        assert_eq!(turned[12..], two.triangles[12..].iter().map(|&[a, b, c]| [a, c, b]).collect::<Vec<_>>()[..]);

        // Two cubes sharing an edge: four triangles meet there, and the surface is closed.
        let mut touching = cube();
        let next =
            TriMesh { vertices: cube().vertices.iter().map(|v| [v[0] + 1.0, v[1] + 1.0, v[2]]).collect(), ..cube() };
        touching.vertices.extend(&next.vertices);
        touching.triangles.extend(next.triangles.iter().map(|t| t.map(|i| i + 8)));
        touching.triangles.iter_mut().flatten().for_each(|i| {
            // Weld the shared edge: the second cube's (0,0,z) corners are the first's (1,1,z).
            *i = match *i {
                8 => 3,
                12 => 7,
                other => other,
            };
        });
        assert!(outward_triangles(&touching).is_some(), "a non-manifold edge keeps the surface closed");

        let mut open = cube();
        open.triangles.pop();
        assert_eq!(outward_triangles(&open), None, "a hole");
        let mut flipped_face = cube();
        flipped_face.triangles[0] = [0, 3, 2];
        assert_eq!(outward_triangles(&flipped_face), None, "one face wound the other way");
        let flat = TriMesh {
            vertices: vec![[0.0; 3], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2], [0, 2, 1]],
        };
        assert_eq!(outward_triangles(&flat), None, "a two-sided sheet has no back");
    }
}
