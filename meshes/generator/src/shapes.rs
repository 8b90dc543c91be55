//! Calib's primitive shapes, placed: between two points, at a centre, mirrored.

use bodyschema_model::mesh::{TriMesh, cuboid, elliptic_frustum, sphere};
use nalgebra::{Isometry3, IsometryMatrix3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// An elliptic frustum from `start` to `end`; the first semi-axis of each section points along
/// `first_axis` (made perpendicular to the frustum), the second along (end − start) × that.
pub(crate) fn frustum_between(
    start: Vector3<f64>,
    end: Vector3<f64>,
    start_radii: [f64; 2],
    end_radii: [f64; 2],
    segments: usize,
    first_axis: Vector3<f64>,
) -> TriMesh {
    let along = end - start;
    let length = along.norm();
    let z = along / length;
    let x = perpendicular(z, first_axis);
    let y = z.cross(&x);
    let rotation = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    let pose = IsometryMatrix3::from_parts(Translation3::from(start), rotation);
    elliptic_frustum(length, start_radii, end_radii, segments).transformed(&quaternion_pose(&pose))
}

/// A round cylinder of `length` centred on `centre` along `axis`.
pub(crate) fn cylinder_at(
    centre: Vector3<f64>,
    axis: Vector3<f64>,
    radius: f64,
    length: f64,
    segments: usize,
) -> TriMesh {
    let half = axis.normalize() * (length / 2.0);
    frustum_between(centre - half, centre + half, [radius; 2], [radius; 2], segments, Vector3::x())
}

/// An axis-aligned ellipsoid with semi-axes `radii`.
pub(crate) fn ellipsoid_at(centre: Vector3<f64>, radii: [f64; 3], rings: usize, segments: usize) -> TriMesh {
    let mut mesh = sphere(1.0, rings, segments);
    mesh.scale(Vector3::from(radii));
    mesh.transformed(&Isometry3::translation(centre.x, centre.y, centre.z))
}

/// An axis-aligned box.
pub(crate) fn box_at(centre: Vector3<f64>, size: [f64; 3]) -> TriMesh {
    cuboid(size).transformed(&Isometry3::translation(centre.x, centre.y, centre.z))
}

/// The mirror image about the x-z plane, still facing outwards.
pub(crate) fn mirrored_y(mut mesh: TriMesh) -> TriMesh {
    mesh.scale(Vector3::new(1.0, -1.0, 1.0));
    mesh
}

/// The same pose with a quaternion rotation, which is what meshes are moved with.
pub(crate) fn quaternion_pose(pose: &IsometryMatrix3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(pose.translation, UnitQuaternion::from_rotation_matrix(&pose.rotation))
}

/// The unit vector closest to `hint` that is perpendicular to the unit vector `axis`
/// (any perpendicular if `hint` is parallel to it).
fn perpendicular(axis: Vector3<f64>, hint: Vector3<f64>) -> Vector3<f64> {
    for candidate in [hint, Vector3::x(), Vector3::y()] {
        let v = candidate - axis * axis.dot(&candidate);
        if v.norm() > 1e-6 {
            return v.normalize();
        }
    }
    // Unreachable: x and y cannot both be parallel to a unit vector.
    Vector3::z()
}
