//! Scoring meshes at a triangle budget. A real robot's description carries meshes made for
//! looks (tens of thousands of triangles per arm), and a software rasteriser draws every
//! triangle of every hypothesis; the score only needs the outline. So each rendered link's
//! mesh is welded (exported meshes often repeat every vertex for each triangle, which
//! leaves a simplifier nothing to collapse) and simplified with meshoptimizer until the
//! links together fit the budget, keeping each part's borders where they are.

use crate::TriMesh;

/// Vertices closer than this (metres) are one vertex after welding: well below a pixel at
/// any distance a camera sees an arm from, and above the rounding of exported float text.
const WELD_TOLERANCE_M: f32 = 1e-6;

/// The simplifier stops before moving the surface by more than this fraction of the mesh's
/// extent: the budget decides how far a mesh is simplified, this keeps a small link from
/// collapsing to a few triangles when the budget would allow it.
const MAX_RELATIVE_ERROR: f32 = 0.02;

/// No link is simplified below this many triangles.
const MIN_TRIANGLES: usize = 12;

/// `mesh` with every set of vertices within [`WELD_TOLERANCE_M`] of each other merged into
/// one, degenerate triangles dropped and unused vertices removed.
pub fn welded(mesh: &TriMesh) -> TriMesh {
    let quantised: Vec<[i64; 3]> =
        mesh.vertices.iter().map(|v| v.map(|c| (c / WELD_TOLERANCE_M).round() as i64)).collect();
    let (count, remap) = meshopt::generate_vertex_remap(&quantised, None);
    let mut vertices = vec![[0.0f32; 3]; count];
    for (old, &new) in remap.iter().enumerate() {
        vertices[new as usize] = mesh.vertices[old];
    }
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .filter(|[a, b, c]| a != b && b != c && a != c)
        .collect();
    compacted(TriMesh { vertices, triangles })
}

/// `mesh` simplified towards `target` triangles (at least [`MIN_TRIANGLES`]); borders stay
/// in place, so a part keeps where it meets the next one.
pub fn simplified(mesh: &TriMesh, target: usize) -> TriMesh {
    let target = target.max(MIN_TRIANGLES);
    if mesh.triangles.len() <= target {
        return mesh.clone();
    }
    let indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let bytes: &[u8] = bytemuck::cast_slice(&mesh.vertices);
    let Ok(adapter) = meshopt::VertexDataAdapter::new(bytes, std::mem::size_of::<[f32; 3]>(), 0) else {
        return mesh.clone();
    };
    let kept = meshopt::simplify(
        &indices,
        &adapter,
        target * 3,
        MAX_RELATIVE_ERROR,
        meshopt::SimplifyOptions::LockBorder,
        None,
    );
    let triangles = kept.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    compacted(TriMesh { vertices: mesh.vertices.clone(), triangles })
}

/// Each mesh welded, then the meshes together simplified to at most about `budget`
/// triangles: a mesh smaller than an even share of what is left stays whole, the others
/// share the rest in proportion to their size.
pub fn within_budget(meshes: &[TriMesh], budget: usize) -> Vec<TriMesh> {
    let welded: Vec<TriMesh> = meshes.iter().map(welded).collect();
    let mut order: Vec<usize> = (0..welded.len()).collect();
    order.sort_by_key(|&k| welded[k].triangles.len());
    let mut shares = vec![usize::MAX; welded.len()];
    let mut left = budget;
    for (position, &k) in order.iter().enumerate() {
        let size = welded[k].triangles.len();
        let rest = &order[position..];
        if size * rest.len() <= left {
            left -= size;
            continue;
        }
        // This and every larger mesh share what is left in proportion to their sizes.
        let sizes: usize = rest.iter().map(|&r| welded[r].triangles.len()).sum();
        for &r in rest {
            shares[r] = (left as f64 * welded[r].triangles.len() as f64 / sizes as f64).floor() as usize;
        }
        break;
    }
    welded.iter().zip(shares).map(|(m, share)| if share == usize::MAX { m.clone() } else { simplified(m, share) }).collect()
}

/// `mesh` with the vertices no triangle uses removed (triangles renumbered).
fn compacted(mesh: TriMesh) -> TriMesh {
    let mut new_index = vec![u32::MAX; mesh.vertices.len()];
    let mut vertices = Vec::new();
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| {
            t.map(|i| {
                let slot = &mut new_index[i as usize];
                if *slot == u32::MAX {
                    *slot = vertices.len() as u32;
                    vertices.push(mesh.vertices[i as usize]);
                }
                *slot
            })
        })
        .collect();
    TriMesh { vertices, triangles }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::sphere;

    /// A mesh as many exporters write it: three vertices of its own for every triangle.
    fn unwelded(mesh: &TriMesh) -> TriMesh {
        let vertices = mesh.triangles.iter().flat_map(|t| t.map(|i| mesh.vertices[i as usize])).collect();
        let triangles = (0..mesh.triangles.len() as u32).map(|k| [3 * k, 3 * k + 1, 3 * k + 2]).collect();
        TriMesh { vertices, triangles }
    }

    #[test]
    fn welding_merges_repeated_vertices_and_keeps_every_triangle() {
        let ball = sphere(0.05, 24, 48);
        let soup = unwelded(&ball);
        assert_eq!(soup.vertices.len(), 3 * ball.triangles.len());
        let welded = welded(&soup);
        assert_eq!(welded.triangles.len(), soup.triangles.len());
        assert!(welded.vertices.len() <= ball.vertices.len(), "{} vertices", welded.vertices.len());
    }

    #[test]
    fn simplification_reaches_the_budget_and_keeps_the_shape() {
        let ball = welded(&unwelded(&sphere(0.05, 48, 96)));
        let small = simplified(&ball, 800);
        assert!(small.triangles.len() <= 800 && small.triangles.len() > 400, "{}", small.triangles.len());
        // Every kept vertex is still on the sphere (within 1 % of its radius).
        for v in &small.vertices {
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!((r - 0.05).abs() < 0.0005, "{r}");
        }
        let parts = within_budget(&[ball.clone(), sphere(0.01, 4, 8)], 1000);
        let total: usize = parts.iter().map(|m| m.triangles.len()).sum();
        assert!(total <= 1000, "{total}");
        assert_eq!(parts[1].triangles.len(), sphere(0.01, 4, 8).triangles.len(), "a small part stays whole");
    }
}
