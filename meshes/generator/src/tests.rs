//! Checks on the generated robot as a whole: it parses, it is consistent, it looks right.

use std::collections::{BTreeMap, BTreeSet};

use bodyschema_model::ProfileSpec;
use bodyschema_model::mesh::TriMesh;
use nalgebra::{Rotation3, Vector3};

use crate::body::{self, ARM_JOINTS};
use crate::robot::Motion;
use crate::shapes::quaternion_pose;
use crate::visuals::{Visual, visuals};

fn text(path: &str) -> String {
    let file = crate::generate().into_iter().find(|f| f.path.to_str() == Some(path));
    String::from_utf8(file.map(|f| f.bytes).unwrap_or_default()).unwrap_or_default()
}

/// Signed volume by the divergence theorem: positive when the triangles face outwards.
fn volume(mesh: &TriMesh) -> f64 {
    let p = |i: u32| Vector3::from(mesh.vertices[i as usize].map(f64::from));
    mesh.triangles.iter().map(|t| p(t[0]).dot(&p(t[1]).cross(&p(t[2]))) / 6.0).sum()
}

/// Each visual's vertices in the root frame at joint positions `q`.
fn in_root(q: impl Fn(&str) -> f64) -> BTreeMap<String, Vec<Vector3<f64>>> {
    let robot = body::robot();
    let poses = robot.root_from_links(q);
    visuals(&robot)
        .into_iter()
        .map(|Visual { link, mesh, .. }| {
            let pose = quaternion_pose(&poses[&link]);
            let vertices =
                mesh.vertices.iter().map(|v| (pose * nalgebra::Point3::from(v.map(f64::from))).coords).collect();
            (link, vertices)
        })
        .collect()
}

#[test]
fn generation_is_deterministic() {
    assert_eq!(crate::generate(), crate::generate());
}

#[test]
fn the_urdf_parses_and_names_every_mesh_file() {
    let urdf = urdf_rs::read_from_string(&text("robot.urdf")).expect("valid URDF");
    assert_eq!(urdf.name, "icub-like");
    let files: BTreeSet<String> =
        crate::generate().into_iter().map(|f| f.path.to_string_lossy().into_owned()).collect();
    let links: BTreeSet<&str> = urdf.links.iter().map(|l| l.name.as_str()).collect();
    assert_eq!(links.len(), urdf.links.len(), "link names are unique");
    let joints: BTreeSet<&str> = urdf.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(joints.len(), urdf.joints.len(), "joint names are unique");
    assert_eq!(urdf.joints.len() + 1, urdf.links.len(), "a tree");
    for link in &urdf.links {
        for visual in &link.visual {
            match &visual.geometry {
                urdf_rs::Geometry::Mesh { filename, scale } => {
                    assert!(files.contains(filename), "{filename}");
                    assert_eq!(scale.map(|s| s.0), Some([0.001; 3]));
                }
                other => panic!("{}: unexpected geometry {other:?}", link.name),
            }
        }
    }
    for joint in &urdf.joints {
        if joint.joint_type == urdf_rs::JointType::Revolute {
            assert!(joint.limit.lower < joint.limit.upper, "{}", joint.name);
        }
    }
    for camera in
        ["l_eye_camera", "r_eye_camera", "r_eye", "r_index_tip", "r_thumb_tip", "l_little_tip", "r_hand", "l_palm"]
    {
        assert!(links.contains(camera), "{camera}");
    }
    for link in ["l_eye_camera", "r_eye_camera", "r_hand", "r_index_tip"] {
        assert!(!files.contains(&format!("meshes/{link}.stl")), "{link} has no geometry");
    }
}

#[test]
fn printed_origins_reproduce_the_rotations() {
    for joint in body::robot().joints {
        let (roll, pitch, yaw) = joint.origin.rotation.euler_angles();
        let again = Rotation3::from_euler_angles(roll, pitch, yaw);
        assert!((again.matrix() - joint.origin.rotation.matrix()).norm() < 1e-14, "{}", joint.name);
    }
}

#[test]
fn the_profile_parses_and_refers_to_the_urdf() {
    let profile: ProfileSpec = toml::from_str(&text("profile.toml")).expect("valid profile");
    let robot = body::robot();
    let joint = |name: &str| robot.joints.iter().find(|j| j.name == name && j.motion != Motion::Fixed);
    assert_eq!(profile.name.as_deref(), Some("icub-like"));
    assert!(profile.calibrated_joints.is_empty(), "the first arm's joints are calibrated by default");
    assert_eq!(profile.arms.len(), 2);
    assert_eq!(profile.arms[0].joints, ARM_JOINTS.map(|j| format!("r_{j}")));
    assert_eq!(profile.arms[1].joints, ARM_JOINTS.map(|j| format!("l_{j}")));
    for arm in &profile.arms {
        for link in std::iter::once(&arm.hand).chain(&arm.fingertips).chain(&arm.render_from) {
            assert!(robot.links.contains(link), "arm {}: unknown link {link}", arm.name);
        }
    }
    let gaze = profile.gaze.as_ref().expect("[gaze]");
    for name in [&gaze.neck_yaw, &gaze.neck_pitch, &gaze.left_eye_pan, &gaze.right_eye_pan] {
        assert!(joint(name).is_some(), "gaze joint {name}");
    }
    // The gaze boxes in degrees are exactly the boxes in radians.
    assert_eq!(gaze.boxes["right"].yaw_deg.map(f64::to_radians), [-0.6, 0.2]);
    assert_eq!(gaze.boxes["left"].vergence_deg.map(f64::to_radians), [0.15, 0.34]);
    assert_eq!(profile.cameras.len(), 2);
    for camera in &profile.cameras {
        assert!(robot.links.contains(&camera.link));
        assert_eq!((camera.width, camera.height, camera.fx, camera.cx), (320, 240, 257.34, 160.0));
    }
    let coupled: BTreeSet<&str> = profile.couplings.iter().map(|c| c.joint.as_str()).collect();
    let fed: BTreeSet<&str> = profile.couplings.iter().flat_map(|c| c.terms.keys().map(String::as_str)).collect();
    for c in &profile.couplings {
        assert!(joint(&c.joint).is_some(), "coupling drives unknown joint {}", c.joint);
    }
    for port in &profile.ports {
        for value in &port.values {
            let direct = joint(value).is_some() && !coupled.contains(value.as_str());
            assert!(direct || fed.contains(value.as_str()), "{}: {value} drives nothing", port.name);
        }
    }
    // Every revolute joint is reached from some port.
    let ported: BTreeSet<&str> = profile.ports.iter().flat_map(|p| p.values.iter().map(String::as_str)).collect();
    for j in robot.joints.iter().filter(|j| j.motion != Motion::Fixed) {
        assert!(ported.contains(j.name.as_str()) || coupled.contains(j.name.as_str()), "{} is not driven", j.name);
    }
}

#[test]
fn every_mesh_is_closed_and_faces_outwards() {
    for visual in visuals(&body::robot()) {
        assert!(!visual.mesh.triangles.is_empty(), "{}", visual.link);
        assert!(volume(&visual.mesh) > 0.0, "{} faces inwards", visual.link);
    }
}

#[test]
fn one_arm_with_its_hand_stays_low_poly() {
    let robot = body::robot();
    let arm: BTreeSet<String> = robot.subtree("r_shoulder_1").into_iter().collect();
    let triangles: usize =
        visuals(&robot).iter().filter(|v| arm.contains(&v.link)).map(|v| v.mesh.triangles.len()).sum();
    assert!(triangles <= 1200, "{triangles} triangles");
}

#[test]
fn the_left_arm_and_hand_mirror_the_right_for_equal_angles() {
    // Any angles will do, as long as both sides get the same ones and the torso stays still.
    let q = |joint: &str| -> f64 {
        if !(joint.starts_with("r_") || joint.starts_with("l_")) || joint.contains("eye") {
            return 0.0;
        }
        let h = joint[2..].bytes().fold(7u32, |h, b| h.wrapping_mul(31).wrapping_add(u32::from(b)));
        (h % 1000) as f64 / 1000.0 * 1.6 - 0.3
    };
    let meshes = in_root(q);
    let mut compared = 0;
    for (link, right) in meshes.iter().filter(|(l, _)| l.starts_with("r_") && !l.contains("eye")) {
        let left = &meshes[&format!("l_{}", &link[2..])];
        assert_eq!(left.len(), right.len(), "{link}");
        for (l, r) in left.iter().zip(right) {
            assert!((l - Vector3::new(r.x, -r.y, r.z)).norm() < 1e-5, "{link}: {l:?} vs {r:?}");
        }
        compared += 1;
    }
    assert!(compared > 20, "{compared} links compared");
}

#[test]
fn the_hanging_arm_clears_the_torso() {
    let meshes = in_root(|_| 0.0);
    let bounds = |link: &str| {
        meshes[link].iter().fold((Vector3::repeat(f64::INFINITY), Vector3::repeat(f64::NEG_INFINITY)), |(lo, hi), v| {
            (lo.inf(v), hi.sup(v))
        })
    };
    let robot = body::robot();
    for trunk in ["root_link", "torso_1", "chest"] {
        let (tlo, thi) = bounds(trunk);
        // The shoulder shaft is meant to enter the chest; everything below it must stay out.
        for link in robot.subtree("r_shoulder_2").iter().filter(|l| meshes.contains_key(*l)) {
            let (lo, hi) = bounds(link);
            let apart = (0..3).any(|k| lo[k] > thi[k] + 0.005 || hi[k] < tlo[k] - 0.005);
            assert!(apart, "{link} ({lo:?}..{hi:?}) touches {trunk} ({tlo:?}..{thi:?})");
        }
    }
}

#[test]
fn the_head_stays_behind_the_eyes() {
    let meshes = in_root(|_| 0.0);
    let front = meshes["head"].iter().map(|v| v.x).fold(f64::INFINITY, f64::min);
    assert!(front > -0.0564 + 0.005, "head front at x = {front}");
}
