//! Binary STL: an 80-byte header, the triangle count, then per triangle its facet normal,
//! three vertices (little-endian f32) and a zero attribute word.

use bodyschema_model::mesh::TriMesh;
use nalgebra::Vector3;

/// STL files are in millimetres, as the real iCub meshes are; the URDF scales them by 0.001.
const MILLIMETRES_PER_METRE: f64 = 1000.0;

/// Encodes `mesh` (metres) as binary STL in millimetres; `title` goes into the header.
pub(crate) fn binary_stl(mesh: &TriMesh, title: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(84 + 50 * mesh.triangles.len());
    // A header starting with "solid" would make readers take the file for ASCII STL.
    let mut header = [0u8; 80];
    let text = format!("bodyschema-meshgen {title} (mm)");
    let n = text.len().min(80);
    header[..n].copy_from_slice(&text.as_bytes()[..n]);
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    let vertex =
        |i: u32| -> [f32; 3] { mesh.vertices[i as usize].map(|c| (f64::from(c) * MILLIMETRES_PER_METRE) as f32) };
    for t in &mesh.triangles {
        let corners = [vertex(t[0]), vertex(t[1]), vertex(t[2])];
        let [a, b, c] = corners.map(|p| Vector3::from(p.map(f64::from)));
        let normal = (b - a).cross(&(c - a));
        let normal = if normal.norm() > 0.0 { normal.normalize() } else { normal };
        for value in [normal.x, normal.y, normal.z] {
            out.extend_from_slice(&(value as f32).to_le_bytes());
        }
        for corner in corners {
            for value in corner {
                out.extend_from_slice(&value.to_le_bytes());
            }
        }
        out.extend_from_slice(&0u16.to_le_bytes());
    }
    out
}

/// The triangle count of a binary STL, `None` if `bytes` is too short to be one.
pub fn triangle_count(bytes: &[u8]) -> Option<u32> {
    let count: [u8; 4] = bytes.get(80..84)?.try_into().ok()?;
    Some(u32::from_le_bytes(count))
}

#[cfg(test)]
mod tests {
    use bodyschema_model::mesh::cuboid;

    use super::*;

    #[test]
    fn a_box_encodes_to_twelve_facets_in_millimetres_with_outward_normals() {
        let bytes = binary_stl(&cuboid([0.1, 0.2, 0.3]), "box");
        assert_eq!(bytes.len(), 84 + 12 * 50);
        assert_eq!(triangle_count(&bytes), Some(12));
        assert!(!bytes.starts_with(b"solid"));
        for facet in bytes[84..].chunks(50) {
            let f = |k: usize| f32::from_le_bytes([facet[4 * k], facet[4 * k + 1], facet[4 * k + 2], facet[4 * k + 3]]);
            let normal = Vector3::new(f(0), f(1), f(2));
            let first = Vector3::new(f(3), f(4), f(5));
            // Each face of a centred box lies at ±half size along its normal.
            let half = normal.dot(&first);
            assert!([50.0, 100.0, 150.0].iter().any(|h| (half - h).abs() < 1e-3), "{half}");
        }
    }
}
