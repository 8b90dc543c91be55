//! Triangle meshes in a link frame, and the primitive shapes URDF `<geometry>` can name.

use nalgebra::{Isometry3, Point3, Vector3};

/// A triangle mesh in one frame, in metres. Triangles wind counter-clockwise seen from outside.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TriMesh {
    /// Vertex positions (metres).
    pub vertices: Vec<[f32; 3]>,
    /// Vertex indices of each triangle, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

impl TriMesh {
    /// Adds `other`'s triangles to this mesh.
    pub fn append(&mut self, other: &TriMesh) {
        let base = self.vertices.len() as u32;
        self.vertices.extend_from_slice(&other.vertices);
        self.triangles.extend(other.triangles.iter().map(|t| [t[0] + base, t[1] + base, t[2] + base]));
    }

    /// Scales every vertex per axis (URDF `<mesh scale>`). A negative scale mirrors the mesh,
    /// so the winding is flipped to keep triangles facing outwards.
    pub fn scale(&mut self, scale: Vector3<f64>) {
        for v in &mut self.vertices {
            *v = [(v[0] as f64 * scale.x) as f32, (v[1] as f64 * scale.y) as f32, (v[2] as f64 * scale.z) as f32];
        }
        if scale.x * scale.y * scale.z < 0.0 {
            for t in &mut self.triangles {
                t.swap(1, 2);
            }
        }
    }

    /// Moves every vertex by `to_from_mesh` (the pose of the mesh in the target frame).
    pub fn transform(&mut self, to_from_mesh: &Isometry3<f64>) {
        for v in &mut self.vertices {
            let p = to_from_mesh * Point3::new(v[0] as f64, v[1] as f64, v[2] as f64);
            *v = [p.x as f32, p.y as f32, p.z as f32];
        }
    }

    /// Returns this mesh moved by `to_from_mesh`.
    pub fn transformed(mut self, to_from_mesh: &Isometry3<f64>) -> TriMesh {
        self.transform(to_from_mesh);
        self
    }

    /// Axis-aligned bounds `(min, max)`, or `None` for an empty mesh.
    pub fn bounds(&self) -> Option<([f32; 3], [f32; 3])> {
        let first = *self.vertices.first()?;
        Some(self.vertices.iter().fold((first, first), |(lo, hi), v| {
            ([lo[0].min(v[0]), lo[1].min(v[1]), lo[2].min(v[2])], [hi[0].max(v[0]), hi[1].max(v[1]), hi[2].max(v[2])])
        }))
    }

    fn push_vertex(&mut self, p: Point3<f64>) -> u32 {
        self.vertices.push([p.x as f32, p.y as f32, p.z as f32]);
        (self.vertices.len() - 1) as u32
    }
}

/// A box centred on the origin with the given edge lengths (URDF `<box size>`).
pub fn cuboid(size: [f64; 3]) -> TriMesh {
    let h = [size[0] / 2.0, size[1] / 2.0, size[2] / 2.0];
    let mut mesh = TriMesh::default();
    for i in 0..8 {
        let sign = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
        mesh.push_vertex(Point3::new(sign(1) * h[0], sign(2) * h[1], sign(4) * h[2]));
    }
    // Vertex index bits: 1 = +x, 2 = +y, 4 = +z. Two triangles per face, outward normals.
    let quads: [[u32; 4]; 6] = [
        [0, 2, 3, 1], // -z
        [4, 5, 7, 6], // +z
        [0, 1, 5, 4], // -y
        [2, 6, 7, 3], // +y
        [0, 4, 6, 2], // -x
        [1, 3, 7, 5], // +x
    ];
    for [a, b, c, d] in quads {
        mesh.triangles.push([a, b, c]);
        mesh.triangles.push([a, c, d]);
    }
    mesh
}

/// A frustum along +z from z = 0 to z = `length` whose cross-section is an ellipse with
/// semi-axes `start_radii` (x, y) at the start and `end_radii` at the end; both ends capped.
/// Elliptic sections let a silhouette show rotation about the long axis.
pub fn elliptic_frustum(length: f64, start_radii: [f64; 2], end_radii: [f64; 2], segments: usize) -> TriMesh {
    let segments = segments.max(3);
    let mut mesh = TriMesh::default();
    let ring = |mesh: &mut TriMesh, z: f64, r: [f64; 2]| -> u32 {
        let first = mesh.vertices.len() as u32;
        for k in 0..segments {
            let a = std::f64::consts::TAU * k as f64 / segments as f64;
            mesh.push_vertex(Point3::new(r[0] * a.cos(), r[1] * a.sin(), z));
        }
        first
    };
    let bottom = ring(&mut mesh, 0.0, start_radii);
    let top = ring(&mut mesh, length, end_radii);
    let n = segments as u32;
    for k in 0..n {
        let next = (k + 1) % n;
        mesh.triangles.push([bottom + k, bottom + next, top + next]);
        mesh.triangles.push([bottom + k, top + next, top + k]);
    }
    // Caps as fans: the bottom faces -z, the top +z.
    for k in 1..n - 1 {
        mesh.triangles.push([bottom, bottom + k + 1, bottom + k]);
        mesh.triangles.push([top, top + k, top + k + 1]);
    }
    mesh
}

/// A cylinder centred on the origin along z (URDF `<cylinder>`).
pub fn cylinder(radius: f64, length: f64, segments: usize) -> TriMesh {
    elliptic_frustum(length, [radius; 2], [radius; 2], segments).transformed(&Isometry3::translation(
        0.0,
        0.0,
        -length / 2.0,
    ))
}

/// A UV sphere centred on the origin (URDF `<sphere>`).
pub fn sphere(radius: f64, rings: usize, segments: usize) -> TriMesh {
    let rings = rings.max(2);
    let segments = segments.max(3);
    let mut mesh = TriMesh::default();
    let south = mesh.push_vertex(Point3::new(0.0, 0.0, -radius));
    for r in 1..rings {
        let polar = std::f64::consts::PI * r as f64 / rings as f64;
        let (z, rho) = (-radius * polar.cos(), radius * polar.sin());
        for k in 0..segments {
            let a = std::f64::consts::TAU * k as f64 / segments as f64;
            mesh.push_vertex(Point3::new(rho * a.cos(), rho * a.sin(), z));
        }
    }
    let north = mesh.push_vertex(Point3::new(0.0, 0.0, radius));
    let n = segments as u32;
    let ring_start = |r: u32| 1 + r * n;
    for k in 0..n {
        let next = (k + 1) % n;
        mesh.triangles.push([south, ring_start(0) + next, ring_start(0) + k]);
        let last = ring_start(rings as u32 - 2);
        mesh.triangles.push([north, last + k, last + next]);
    }
    for r in 0..rings as u32 - 2 {
        let (lo, hi) = (ring_start(r), ring_start(r + 1));
        for k in 0..n {
            let next = (k + 1) % n;
            mesh.triangles.push([lo + k, lo + next, hi + next]);
            mesh.triangles.push([lo + k, hi + next, hi + k]);
        }
    }
    mesh
}

/// The URDF `<capsule>`: a cylinder of `length` along z with hemispherical ends.
pub fn capsule(radius: f64, length: f64, segments: usize) -> TriMesh {
    let mut mesh = cylinder(radius, length, segments);
    for z in [-length / 2.0, length / 2.0] {
        mesh.append(&sphere(radius, segments / 2, segments).transformed(&Isometry3::translation(0.0, 0.0, z)));
    }
    mesh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Signed volume by the divergence theorem: positive when every triangle faces outwards.
    fn volume(mesh: &TriMesh) -> f64 {
        mesh.triangles
            .iter()
            .map(|t| {
                let p = |i: u32| Vector3::from(mesh.vertices[i as usize].map(f64::from));
                p(t[0]).dot(&p(t[1]).cross(&p(t[2]))) / 6.0
            })
            .sum()
    }

    #[test]
    fn primitives_are_closed_outward_and_of_the_right_volume() {
        assert!((volume(&cuboid([0.1, 0.2, 0.3])) - 0.006).abs() < 1e-9);
        let cyl = volume(&cylinder(0.05, 0.2, 64));
        assert!((cyl - std::f64::consts::PI * 0.05 * 0.05 * 0.2).abs() / cyl < 0.01);
        let ball = volume(&sphere(0.1, 32, 64));
        assert!((ball - 4.0 / 3.0 * std::f64::consts::PI * 1e-3).abs() / ball < 0.01);
        let frustum = volume(&elliptic_frustum(0.1, [0.02, 0.01], [0.02, 0.01], 128));
        assert!((frustum - std::f64::consts::PI * 0.02 * 0.01 * 0.1).abs() / frustum < 0.01);
    }

    #[test]
    fn negative_scale_keeps_triangles_facing_outwards() {
        let mut mirrored = cuboid([0.1, 0.1, 0.1]);
        mirrored.scale(Vector3::new(-1.0, 1.0, 1.0));
        assert!(volume(&mirrored) > 0.0);
    }
}
