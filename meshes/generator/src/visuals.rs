//! What each link looks like: one low-poly mesh per link, in the link's own frame (metres).
//!
//! The calibration only sees silhouettes, so every calibrated joint must change one: arm
//! pieces have elliptic sections (rotation about their long axis shows), and nothing below a
//! joint is round about that joint's axis as a whole. Torso, head and the arm are designed in
//! root coordinates at q = 0, where the arm hangs straight down, and moved into their links;
//! the hand is designed in its link frames. The left side is the mirror image of the right,
//! made by mirroring in the root frame, so the two stay exact mirror images.

use std::collections::BTreeMap;

use bodyschema_model::mesh::TriMesh;
use nalgebra::{IsometryMatrix3, Vector3};

use crate::body::{LEFT, RIGHT, ROOT};
use crate::hand::{self, Digit, FINGERS, THUMB, THUMB_METACARPAL};
use crate::robot::Robot;
use crate::shapes::{box_at, cylinder_at, ellipsoid_at, frustum_between, mirrored_y, quaternion_pose};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Material {
    pub(crate) name: &'static str,
    pub(crate) rgba: [f64; 4],
}

const SHELL: Material = Material { name: "shell", rgba: [0.9, 0.9, 0.88, 1.0] };
const JOINT: Material = Material { name: "joint", rgba: [0.3, 0.3, 0.32, 1.0] };
const HAND: Material = Material { name: "hand", rgba: [0.62, 0.62, 0.64, 1.0] };
const EYE: Material = Material { name: "eye", rgba: [0.97, 0.97, 0.97, 1.0] };

#[derive(Debug, Clone)]
pub(crate) struct Visual {
    pub(crate) link: String,
    pub(crate) mesh: TriMesh,
    pub(crate) material: Material,
}

/// Segments around arm pieces and around phalanges: enough for an elliptic outline, few enough
/// that one arm with its hand stays near 1100 triangles.
const ARM_SEGMENTS: usize = 16;
const WRIST_SEGMENTS: usize = 12;
const DIGIT_SEGMENTS: usize = 8;

/// The visuals of `robot` (built by [`crate::body::robot`]), in the robot's link order.
pub(crate) fn visuals(robot: &Robot) -> Vec<Visual> {
    let rest = robot.root_from_links(|_| 0.0);
    let mut by_link: BTreeMap<String, (TriMesh, Material)> = BTreeMap::new();
    let mut add = |link: &str, mesh: TriMesh, material: Material| {
        by_link.entry(link.to_owned()).or_insert_with(|| (TriMesh::default(), material)).0.append(&mesh);
    };

    let link_from_root = |link: &str, mesh: TriMesh| mesh.transformed(&quaternion_pose(&pose(&rest, link).inverse()));
    for (link, mesh, material) in trunk_in_root(&rest) {
        add(link, link_from_root(link, mesh), material);
    }

    let p = RIGHT.prefix;
    let mut right: Vec<(String, TriMesh, Material)> = Vec::new();
    for (suffix, mesh, material) in arm_in_root(&rest, p) {
        let link = format!("{p}_{suffix}");
        let mesh = link_from_root(&link, mesh);
        right.push((link, mesh, material));
    }
    for (suffix, mesh) in hand_in_links(RIGHT.thumb_sign) {
        right.push((format!("{p}_{suffix}"), mesh, HAND));
    }
    for (link, mesh, material) in right {
        // Mirror the right link's mesh as it lies in the root at rest, then take it into the
        // left link.
        let left = format!("{}{}", LEFT.prefix, &link[p.len()..]);
        let in_root = mesh.clone().transformed(&quaternion_pose(pose(&rest, &link)));
        add(&left, link_from_root(&left, mirrored_y(in_root)), material);
        add(&link, mesh, material);
    }

    robot
        .links
        .iter()
        .filter_map(|link| by_link.remove(link).map(|(mesh, material)| Visual { link: link.clone(), mesh, material }))
        .collect()
}

fn pose<'a>(rest: &'a BTreeMap<String, IsometryMatrix3<f64>>, link: &str) -> &'a IsometryMatrix3<f64> {
    rest.get(link).expect("visuals only name links of the tree")
}

/// Pelvis, waist, chest, neck, head and eyes, in root coordinates at rest.
fn trunk_in_root(rest: &BTreeMap<String, IsometryMatrix3<f64>>) -> Vec<(&'static str, TriMesh, Material)> {
    let v = Vector3::new;
    let mut chest = frustum_between(
        v(-0.008, 0.0, 0.03),
        v(-0.008, 0.0, 0.125),
        [0.045, 0.052],
        [0.05, 0.06],
        ARM_SEGMENTS,
        Vector3::x(),
    );
    // Narrower than the gap between the shoulders (the arms' inner surfaces are at |y| > 0.07).
    chest.append(&box_at(v(-0.008, 0.0, 0.17), [0.105, 0.13, 0.12]));
    let eye = |link: &str| ellipsoid_at(pose(rest, link).translation.vector, [0.012; 3], 6, 12);
    vec![
        (ROOT, box_at(v(-0.005, 0.0, -0.055), [0.1, 0.14, 0.07]), JOINT),
        // The torso pitch axis crosses the root origin laterally.
        ("torso_1", cylinder_at(Vector3::zeros(), Vector3::y(), 0.04, 0.11, ARM_SEGMENTS), JOINT),
        ("chest", chest, SHELL),
        ("neck_1", cylinder_at(v(-0.0055, 0.0, 0.26), Vector3::z(), 0.02, 0.076, WRIST_SEGMENTS), JOINT),
        // Wholly behind the eyes' centres (x = −0.0564), so the cameras never look into it.
        ("head", ellipsoid_at(v(0.005, 0.0, 0.345), [0.05, 0.062, 0.06], 8, 16), SHELL),
        ("l_eye", eye("l_eye"), EYE),
        ("r_eye", eye("r_eye"), EYE),
    ]
}

/// The arm of side `p`, in root coordinates at rest, where it hangs down; lengths and
/// directions are those between the DH joint origins.
fn arm_in_root(rest: &BTreeMap<String, IsometryMatrix3<f64>>, p: &str) -> Vec<(&'static str, TriMesh, Material)> {
    let at = |link: &str| pose(rest, &format!("{p}_{link}")).translation.vector;
    let axis = |link: &str| pose(rest, &format!("{p}_{link}")).rotation * Vector3::z();
    let inside_chest = at("shoulder_1");
    let shoulder = at("shoulder_2");
    let elbow = at("elbow_1");
    let wrist = at("wrist_1");
    let outwards = (shoulder - inside_chest).normalize();
    vec![
        // The shoulder pitch shaft, from inside the chest out into the shoulder block.
        (
            "shoulder_1",
            frustum_between(
                inside_chest.lerp(&shoulder, 0.5),
                shoulder + 0.01 * outwards,
                [0.022, 0.019],
                [0.022, 0.019],
                ARM_SEGMENTS,
                Vector3::z(),
            ),
            JOINT,
        ),
        // The shoulder block, round about the shoulder roll axis.
        ("shoulder_2", cylinder_at(shoulder, axis("shoulder_2"), 0.03, 0.064, ARM_SEGMENTS), SHELL),
        // Deeper front to back than side to side, so shoulder yaw shows.
        (
            "upper_arm",
            frustum_between(shoulder, elbow, [0.028, 0.024], [0.024, 0.02], ARM_SEGMENTS, Vector3::x()),
            SHELL,
        ),
        ("elbow_1", cylinder_at(elbow, axis("elbow_1"), 0.024, 0.048, ARM_SEGMENTS), JOINT),
        // Wide where the palm is wide (root x at rest), so wrist pronation shows.
        (
            "forearm",
            frustum_between(at("forearm"), wrist, [0.027, 0.022], [0.02, 0.016], ARM_SEGMENTS, Vector3::x()),
            SHELL,
        ),
        ("wrist_1", cylinder_at(wrist, axis("wrist_1"), 0.014, 0.036, WRIST_SEGMENTS), JOINT),
    ]
}

/// The hand with thumb-side sign `s`, each piece in its own link frame (names without prefix).
fn hand_in_links(s: f64) -> Vec<(String, TriMesh)> {
    let v = Vector3::new;
    // Palm box on the dorsal side of the palm face (z < 0), knuckles at x = 0.025, and a
    // wrist piece from the wrist-yaw axis (x −0.0625, z −0.026) into the heel of the palm.
    let mut palm = box_at(v(-0.01, 0.0, -0.012), [0.07, 0.055, 0.024]);
    palm.append(&frustum_between(
        v(-0.066, 0.0, -0.026),
        v(-0.04, 0.0, -0.013),
        [0.012, 0.018],
        [0.011, 0.024],
        WRIST_SEGMENTS,
        Vector3::z(),
    ));
    let mut meshes = vec![("palm".to_owned(), palm)];

    // The thumb's metacarpal, across the opposition axis and out to the proximal flexion.
    let side = v(0.0, s, 0.0);
    let metacarpal = frustum_between(
        -0.006 * side,
        (THUMB_METACARPAL + 0.002) * side,
        [0.009, 0.008],
        [0.009, 0.008],
        DIGIT_SEGMENTS,
        Vector3::x(),
    );
    meshes.push(("thumb_0".to_owned(), metacarpal));

    for digit in std::iter::once(&THUMB).chain(FINGERS.iter().map(|f| &f.digit)) {
        meshes.extend(digit_meshes(digit));
    }
    meshes
}

/// A tapered elliptic frustum per phalanx along +x of its link, flatter than wide, each
/// reaching back a little into its predecessor so flexed joints show no gap, and a rounded tip.
fn digit_meshes(digit: &Digit) -> Vec<(String, TriMesh)> {
    let total: f64 = digit.phalanges.iter().sum();
    let (tip_width, tip_thickness) = hand::digit_radii(digit, 1.0);
    let mut start_fraction = 0.0;
    let mut meshes = Vec::new();
    for (k, length) in digit.phalanges.into_iter().enumerate() {
        let end_fraction = start_fraction + length / total;
        let (w0, t0) = hand::digit_radii(digit, start_fraction);
        let (w1, t1) = hand::digit_radii(digit, end_fraction);
        let back = if k == 0 { 0.004 } else { 0.003 };
        let last = k == digit.phalanges.len() - 1;
        let end = if last { length - tip_width } else { length };
        // First semi-axis along z (thickness), second along −y (width).
        let mut mesh = frustum_between(
            Vector3::new(-back, 0.0, 0.0),
            Vector3::new(end, 0.0, 0.0),
            [t0, w0],
            [t1, w1],
            DIGIT_SEGMENTS,
            Vector3::z(),
        );
        if last {
            mesh.append(&ellipsoid_at(
                Vector3::new(end, 0.0, 0.0),
                [tip_width, tip_width, tip_thickness],
                4,
                DIGIT_SEGMENTS,
            ));
        }
        meshes.push((format!("{}_{}", digit.name, k + 1), mesh));
        start_fraction = end_fraction;
    }
    meshes
}
