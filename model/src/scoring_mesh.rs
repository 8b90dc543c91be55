//! Scoring meshes at a triangle budget. A real robot's description carries meshes made for
//! looks (tens of thousands of triangles per arm), and a software rasteriser draws every
//! triangle of every hypothesis; the score only needs the outline. So each rendered link's
//! mesh is welded (exported meshes often repeat every vertex for each triangle, which
//! leaves a simplifier nothing to collapse) and simplified with meshoptimizer (the Rust
//! port `meshoptimizer-rs`, safe code) until the links together fit the budget, keeping
//! each part's borders where they are.
//!
//! The simplifier also moves the kept vertices to fit the surface it removes
//! (`simplify_with_update`): one that only keeps vertices cuts chords through every convex
//! curve and shrinks the outline all round, which the Chamfer score would read as an offset.

use crate::TriMesh;

/// Vertices closer than this (metres) are one vertex after welding: well below a pixel at
/// any distance a camera sees an arm from, and above the rounding of exported float text.
const WELD_TOLERANCE_M: f32 = 1e-6;

/// The largest geometric error (metres) the simplifier may spend: beyond it a part has lost
/// its shape whatever the budget.
const MAX_ERROR_M: f32 = 0.01;

/// Steps of the bisection on the error that brings the parts together to the budget
/// (the error is then known to [`MAX_ERROR_M`] / 2^12, a few micrometres).
const ERROR_BISECTIONS: usize = 12;

/// No link is simplified below this many triangles.
const MIN_TRIANGLES: usize = 12;

/// `mesh` with every set of vertices within [`WELD_TOLERANCE_M`] of each other merged into
/// one, degenerate triangles dropped and unused vertices removed.
pub fn welded(mesh: &TriMesh) -> TriMesh {
    let mut first = std::collections::HashMap::with_capacity(mesh.vertices.len());
    let mut vertices = Vec::new();
    let remap: Vec<u32> = mesh
        .vertices
        .iter()
        .map(|v| {
            let key = v.map(|c| (c / WELD_TOLERANCE_M).round() as i64);
            *first.entry(key).or_insert_with(|| {
                vertices.push(*v);
                vertices.len() as u32 - 1
            })
        })
        .collect();
    let triangles = mesh
        .triangles
        .iter()
        .map(|t| t.map(|i| remap[i as usize]))
        .filter(|[a, b, c]| a != b && b != c && a != c)
        .collect();
    compacted(TriMesh { vertices, triangles })
}

/// `mesh` simplified as far as it goes (down to [`MIN_TRIANGLES`]) without moving its
/// surface by more than `error_m` metres; borders stay in place, so a part keeps where it
/// meets the next one.
pub fn simplified(mesh: &TriMesh, error_m: f32) -> TriMesh {
    if mesh.triangles.len() <= MIN_TRIANGLES {
        return mesh.clone();
    }
    let mut vertices = mesh.vertices.clone();
    let mut indices: Vec<u32> = mesh.triangles.iter().flatten().copied().collect();
    let settings = meshoptimizer_rs::SimplifySettings {
        target_index_count: MIN_TRIANGLES * 3,
        target_error: error_m,
        options: meshoptimizer_rs::SimplifyOptions::LOCK_BORDER | meshoptimizer_rs::SimplifyOptions::ERROR_ABSOLUTE,
    };
    let mut positions = meshoptimizer_rs::PositionsMut::from_packed(&mut vertices);
    let mut workspace = meshoptimizer_rs::Workspace::default();
    let Ok(result) =
        meshoptimizer_rs::simplify_with_update(&mut indices, &mut positions, None, &[], None, settings, &mut workspace)
    else {
        return mesh.clone();
    };
    indices.truncate(result.index_count);
    let triangles = indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    compacted(TriMesh { vertices, triangles })
}

/// Each mesh welded, then all of them simplified to one geometric error, the smallest that
/// brings them together within `budget` triangles (by bisection): the same error on every
/// part keeps the whole outline equally close to the original in the image, where a share
/// per part would leave a small part (a finger) coarse and a large smooth one fine.
pub fn within_budget(meshes: &[TriMesh], budget: usize) -> Vec<TriMesh> {
    let welded: Vec<TriMesh> = meshes.iter().map(welded).collect();
    let triangles = |parts: &[TriMesh]| parts.iter().map(|m| m.triangles.len()).sum::<usize>();
    if triangles(&welded) <= budget {
        return welded;
    }
    let at = |error: f32| welded.iter().map(|m| simplified(m, error)).collect::<Vec<_>>();
    let coarsest = at(MAX_ERROR_M);
    if triangles(&coarsest) > budget {
        return coarsest;
    }
    let (mut fine, mut coarse) = (0.0f32, MAX_ERROR_M);
    let mut best = coarsest;
    for _ in 0..ERROR_BISECTIONS {
        let middle = 0.5 * (fine + coarse);
        let parts = at(middle);
        if triangles(&parts) <= budget {
            (coarse, best) = (middle, parts);
        } else {
            fine = middle;
        }
    }
    best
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
        let small = within_budget(std::slice::from_ref(&ball), 800).remove(0);
        assert!(small.triangles.len() <= 800 && small.triangles.len() > 700, "{}", small.triangles.len());
        // Every kept vertex is still on the sphere (within 1 % of its radius).
        for v in &small.vertices {
            let r = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            assert!((r - 0.05).abs() < 0.0005, "{r}");
        }
        let parts = within_budget(&[ball.clone(), sphere(0.01, 4, 8)], 1000);
        let total: usize = parts.iter().map(|m| m.triangles.len()).sum();
        assert!(total <= 1000 && total > 900, "{total}");
        assert!(parts[1].triangles.len() >= MIN_TRIANGLES, "a small part keeps a shape");
    }
}
