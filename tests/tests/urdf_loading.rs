//! Loading robot descriptions the way real ones come: `package://` meshes in mixed formats,
//! hundreds of fixed frames, and broken inputs that must give errors naming what is wrong.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use bodyschema_model::{Chain, EncoderMap, JointOffsets, LoadOptions, ModelError, PackagePath, PortSpec, Robot, mesh};
use nalgebra::{Isometry3, Vector3};

fn write_binary_stl(path: &Path, m: &mesh::TriMesh, scale: f32) {
    let mut bytes = vec![0u8; 80];
    bytes.extend((m.triangles.len() as u32).to_le_bytes());
    for t in &m.triangles {
        bytes.extend([0f32; 3].iter().flat_map(|v| v.to_le_bytes()));
        for &i in t {
            bytes.extend(m.vertices[i as usize].iter().flat_map(|v| (v * scale).to_le_bytes()));
        }
        bytes.extend([0u8; 2]);
    }
    std::fs::write(path, bytes).expect("write stl");
}

fn write_ascii_stl(path: &Path, m: &mesh::TriMesh) {
    let mut text = String::from("solid part\n");
    for t in &m.triangles {
        text += "facet normal 0 0 0\nouter loop\n";
        for &i in t {
            let v = m.vertices[i as usize];
            let _ = writeln!(text, "vertex {} {} {}", v[0], v[1], v[2]);
        }
        text += "endloop\nendfacet\n";
    }
    text += "endsolid part\n";
    std::fs::write(path, text).expect("write stl");
}

/// A triangle with 10-unit legs in a COLLADA file whose unit is the centimetre.
const COLLADA_TRIANGLE_CM: &str = r##"<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="centimeter" meter="0.01"/><up_axis>Z_UP</up_axis></asset>
  <library_geometries>
    <geometry id="tri-mesh" name="tri">
      <mesh>
        <source id="tri-positions">
          <float_array id="tri-positions-array" count="9">0 0 0 10 0 0 0 10 0</float_array>
          <technique_common>
            <accessor source="#tri-positions-array" count="3" stride="3">
              <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/>
            </accessor>
          </technique_common>
        </source>
        <vertices id="tri-vertices"><input semantic="POSITION" source="#tri-positions"/></vertices>
        <triangles count="1"><input semantic="VERTEX" source="#tri-vertices" offset="0"/><p>0 1 2</p></triangles>
      </mesh>
    </geometry>
  </library_geometries>
  <library_visual_scenes>
    <visual_scene id="Scene" name="Scene">
      <node id="tri" name="tri"><instance_geometry url="#tri-mesh"/></node>
    </visual_scene>
  </library_visual_scenes>
  <scene><instance_visual_scene url="#Scene"/></scene>
</COLLADA>
"##;

const OBJ_TETRAHEDRON: &str = "v 0 0 0\nv 0.01 0 0\nv 0 0.01 0\nv 0 0 0.01\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";

const SKIN_PATCHES: usize = 300;

/// A 3-joint arm in package `my_robot` with a mesh of each format, 300 fixed skin patches
/// (each a reused OBJ) and a chain of fixed sensor frames. Returns (package root, URDF path).
fn write_robot(dir: &Path) -> (PathBuf, PathBuf) {
    let packages = dir.join("ws");
    let meshes = packages.join("my_robot/meshes");
    std::fs::create_dir_all(&meshes).expect("mkdir");
    write_binary_stl(&meshes.join("upper.stl"), &mesh::cuboid([0.1, 0.1, 0.1]), 1000.0); // millimetres
    write_ascii_stl(&meshes.join("lower.stl"), &mesh::cuboid([0.04, 0.04, 0.04]));
    std::fs::write(meshes.join("hand.dae"), COLLADA_TRIANGLE_CM).expect("write dae");
    std::fs::write(meshes.join("finger.obj"), OBJ_TETRAHEDRON).expect("write obj");
    let urdf = dir.join("description/robot.urdf");
    std::fs::create_dir_all(urdf.parent().expect("parent")).expect("mkdir");
    std::fs::write(&urdf, robot_xml("package://my_robot/meshes/upper.stl")).expect("write urdf");
    (packages, urdf)
}

fn robot_xml(upper_mesh: &str) -> String {
    let mut xml = String::from("<robot name=\"many_frames\">\n<link name=\"base\"/>\n");
    let _ = write!(
        xml,
        r#"<link name="upper"><visual><geometry><mesh filename="{upper_mesh}" scale="0.001 0.001 0.001"/></geometry></visual></link>
<link name="lower"><visual><origin xyz="0 0 0.2" rpy="0 0 0"/><geometry><mesh filename="package://my_robot/meshes/lower.stl"/></geometry></visual></link>
<link name="hand"><visual><geometry><mesh filename="package://my_robot/meshes/hand.dae"/></geometry></visual></link>
<link name="finger"><visual><geometry><mesh filename="package://my_robot/meshes/finger.obj"/></geometry></visual>
  <visual><origin xyz="0.05 0 0"/><geometry><box size="0.01 0.02 0.03"/></geometry></visual></link>
<joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/><origin xyz="0 0 0.1"/><axis xyz="0 0 1"/><limit lower="-1.5" upper="1.5" effort="1" velocity="1"/></joint>
<joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/><origin xyz="0.3 0 0" rpy="0 0.5 0"/><axis xyz="0 1 0"/><limit lower="0" upper="2" effort="1" velocity="1"/></joint>
<joint name="wrist" type="continuous"><parent link="lower"/><child link="hand"/><origin xyz="0.25 0 0"/><axis xyz="1 0 0"/></joint>
<joint name="finger_mount" type="fixed"><parent link="hand"/><child link="finger"/><origin xyz="0.08 0 0"/></joint>
"#
    );
    for i in 0..SKIN_PATCHES {
        let parent = ["upper", "lower", "hand"][i % 3];
        let _ = writeln!(
            xml,
            r#"<link name="skin_{i}"><visual><geometry><mesh filename="package://my_robot/meshes/finger.obj"/></geometry></visual></link>
<joint name="skin_{i}_fixed" type="fixed"><parent link="{parent}"/><child link="skin_{i}"/><origin xyz="0.001 {} 0" rpy="0.1 0 0"/></joint>"#,
            i as f64 * 1e-4
        );
    }
    // A chain of fixed sensor frames hanging off the hand.
    let mut parent = "hand".to_owned();
    for i in 0..20 {
        let _ = writeln!(
            xml,
            r#"<link name="sensor_{i}"/><joint name="sensor_{i}_fixed" type="fixed"><parent link="{parent}"/><child link="sensor_{i}"/><origin xyz="0.01 0 0" rpy="0 0 0.05"/></joint>"#
        );
        parent = format!("sensor_{i}");
    }
    xml + "</robot>\n"
}

fn options(packages: &Path) -> LoadOptions {
    LoadOptions { package_path: PackagePath { dirs: vec![packages.to_owned()] }, meshes: true, attachments: Vec::new() }
}

fn bounds(robot: &Robot, link: &str) -> ([f32; 3], [f32; 3]) {
    let index = robot.link_index(link).expect("link");
    let m = robot.meshes().iter().find(|m| m.link == index).unwrap_or_else(|| panic!("{link} has a mesh"));
    m.mesh.bounds().expect("non-empty")
}

fn close(a: [f32; 3], b: [f32; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5)
}

#[test]
fn a_description_with_package_meshes_in_four_formats_and_hundreds_of_fixed_joints_loads() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (packages, urdf) = write_robot(dir.path());
    let robot = Robot::load(&urdf, &options(&packages)).expect("loads");
    assert_eq!(robot.dof(), 3);
    assert_eq!(robot.joints().len(), 3 + 1 + SKIN_PATCHES + 20);
    assert_eq!(robot.body_count(), 4, "fixed joints fold into the three moving bodies and the root");
    assert_eq!(robot.links().len(), 5 + SKIN_PATCHES + 20);

    // Binary STL in millimetres with scale 0.001: a 0.1 m cube.
    assert!(close(bounds(&robot, "upper").0, [-0.05; 3]) && close(bounds(&robot, "upper").1, [0.05; 3]));
    // ASCII STL moved by its visual origin.
    let (lo, hi) = bounds(&robot, "lower");
    assert!(close(lo, [-0.02, -0.02, 0.18]) && close(hi, [0.02, 0.02, 0.22]), "{lo:?} {hi:?}");
    // COLLADA in centimetres: the 10-unit triangle is 0.1 m.
    assert!(close(bounds(&robot, "hand").1, [0.1, 0.1, 0.0]), "{:?}", bounds(&robot, "hand"));
    // OBJ tetrahedron merged with a URDF box primitive on the same link.
    let (lo, hi) = bounds(&robot, "finger");
    assert!(close(lo, [0.0, -0.01, -0.015]) && close(hi, [0.055, 0.01, 0.015]), "{lo:?} {hi:?}");
    assert_eq!(robot.meshes().len(), 4 + SKIN_PATCHES);

    // Joint limits are read; the continuous joint has none.
    let elbow = robot.variable_joint(robot.variable_index("elbow").expect("elbow"));
    assert_eq!((elbow.limits.lower, elbow.limits.upper), (0.0, 2.0));
    assert!(robot.variable_joint(robot.variable_index("wrist").expect("wrist")).limits.upper.is_infinite());

    // The deepest sensor frame, through 21 collapsed fixed joints, against the plain product.
    let q = [0.3, 1.1, -0.7];
    let motion = |axis: Vector3<f64>, angle: f64| Isometry3::rotation(axis * angle);
    let mut expected = Isometry3::translation(0.0, 0.0, 0.1) * motion(Vector3::z(), q[0]);
    expected *= Isometry3::new(Vector3::new(0.3, 0.0, 0.0), Vector3::new(0.0, 0.5, 0.0)) * motion(Vector3::y(), q[1]);
    expected *= Isometry3::translation(0.25, 0.0, 0.0) * motion(Vector3::x(), q[2]);
    for _ in 0..20 {
        expected *= Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.0, 0.05));
    }
    let chain = Chain::new(&robot, "base", "sensor_19").expect("chain");
    assert_eq!(chain.len(), 3);
    let actual = chain.forward(&q).expect("fk");
    assert!((actual.to_homogeneous() - expected.to_homogeneous()).norm() < 1e-12);
    // And a chain between two fixed frames on different bodies, through their common parent.
    let across = Chain::new(&robot, "skin_0", "sensor_19").expect("chain");
    assert_eq!(across.len(), 2, "elbow and wrist lie between skin_0 (on upper) and the hand");
}

fn load_error(xml: &str) -> String {
    let dir = tempfile::tempdir().expect("tempdir");
    let (packages, _) = write_robot(dir.path());
    let path = dir.path().join("description/broken.urdf");
    std::fs::write(&path, xml).expect("write");
    match Robot::load(&path, &options(&packages)) {
        Ok(_) => panic!("the broken description loaded"),
        Err(e) => e.to_string(),
    }
}

#[test]
fn broken_descriptions_give_errors_that_name_the_file_link_or_joint() {
    let missing = load_error(&robot_xml("package://my_robot/meshes/missing.stl"));
    assert!(
        missing.contains("broken.urdf") && missing.contains("'upper'") && missing.contains("missing.stl"),
        "{missing}"
    );
    let unknown_package = load_error(&robot_xml("package://other_robot/meshes/upper.stl"));
    assert!(
        unknown_package.contains("package 'other_robot'") && unknown_package.contains("--package-path"),
        "{unknown_package}"
    );
    let relative = load_error(&robot_xml("meshes/nowhere.stl"));
    assert!(relative.contains("nowhere.stl") && relative.contains("does not exist"), "{relative}");

    let malformed = load_error("<robot name=\"x\"><link name=\"a\"></robot>");
    assert!(malformed.contains("broken.urdf") && malformed.contains("not a valid URDF"), "{malformed}");
    let not_a_mesh = {
        let dir = tempfile::tempdir().expect("tempdir");
        let (packages, _) = write_robot(dir.path());
        std::fs::write(packages.join("my_robot/meshes/upper.stl"), b"this is not an STL").expect("write");
        let path = dir.path().join("description/robot.urdf");
        Robot::load(&path, &options(&packages)).expect_err("garbage mesh").to_string()
    };
    assert!(not_a_mesh.contains("upper.stl") && not_a_mesh.contains("'upper'"), "{not_a_mesh}");

    let two_link = |joint: &str| {
        format!("<robot name=\"x\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>{joint}</robot>")
    };
    let nan_origin = load_error(&two_link(
        r#"<joint name="bad_origin" type="revolute"><parent link="a"/><child link="b"/><origin xyz="NaN 0 0"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
           <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>"#,
    ));
    assert!(nan_origin.contains("'bad_origin'") && nan_origin.contains("origin xyz"), "{nan_origin}");
    let zero_axis = load_error(&two_link(
        r#"<joint name="no_axis" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
           <joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>"#,
    ));
    assert!(zero_axis.contains("'no_axis'") && zero_axis.contains("axis"), "{zero_axis}");
    let two_roots =
        load_error(&two_link(r#"<joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>"#));
    assert!(two_roots.contains("2 root links") && two_roots.contains("a, c"), "{two_roots}");
    let two_parents = load_error(&two_link(
        r#"<joint name="j1" type="fixed"><parent link="a"/><child link="b"/></joint><joint name="j2" type="fixed"><parent link="c"/><child link="b"/></joint>"#,
    ));
    assert!(two_parents.contains("'b'") && two_parents.contains("j1") && two_parents.contains("j2"), "{two_parents}");
    let unknown_link =
        load_error(&two_link(r#"<joint name="j" type="fixed"><parent link="a"/><child link="zz"/></joint>"#));
    assert!(unknown_link.contains("'j'") && unknown_link.contains("'zz'"), "{unknown_link}");
    let floating = load_error(&two_link(
        r#"<joint name="free" type="floating"><parent link="a"/><child link="b"/></joint><joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>"#,
    ));
    assert!(floating.contains("'free'") && floating.contains("not supported"), "{floating}");
    let inverted = load_error(&two_link(
        r#"<joint name="upside_down" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="1" upper="-1" effort="1" velocity="1"/></joint><joint name="j2" type="fixed"><parent link="b"/><child link="c"/></joint>"#,
    ));
    assert!(inverted.contains("'upside_down'") && inverted.contains("limits"), "{inverted}");
    for garbage in
        ["", "garbage", "<robot name=\"x\"/>", "<robot><link name=\"a\"/><link name=\"a\"/></robot>", "\u{0}\u{1}<<>>"]
    {
        let message = load_error(garbage);
        assert!(message.contains("broken.urdf"), "{garbage:?}: {message}");
    }
    let self_loop = load_error(
        r#"<robot name="x"><link name="a"/><joint name="j" type="fixed"><parent link="a"/><child link="a"/></joint></robot>"#,
    );
    assert!(self_loop.contains("cycle"), "{self_loop}");
    let missing_file = Robot::load(Path::new("/nonexistent/robot.urdf"), &LoadOptions::default()).expect_err("no file");
    assert!(missing_file.to_string().contains("/nonexistent/robot.urdf"));
}

#[test]
fn bad_runtime_input_is_an_error_naming_the_joint_port_or_value() {
    let robot = bodyschema_tests::bundled_robot(false);
    let typo = JointOffsets::new(&robot, &["r_shoulder_pitch", "r_elbw"]).expect_err("typo");
    assert!(matches!(&typo, ModelError::UnknownJoint { name, .. } if name == "r_elbw"));
    assert!(typo.to_string().contains("did you mean 'r_elbow'"), "{typo}");
    let fixed = JointOffsets::new(&robot, &["r_hand_joint"]).expect_err("fixed joint");
    assert!(fixed.to_string().contains("'r_hand_joint' is fixed"), "{fixed}");
    let twice = JointOffsets::new(&robot, &["r_elbow", "r_elbow"]).expect_err("duplicate");
    assert!(twice.to_string().contains("'r_elbow' is listed twice"));

    let offsets = JointOffsets::new(&robot, &["r_elbow", "r_wrist_yaw"]).expect("valid");
    let mut q = vec![0.1; robot.dof()];
    offsets.apply(&mut q, &[0.05, -0.02]).expect("apply");
    assert!((q[robot.variable_index("r_elbow").expect("joint")] - 0.15).abs() < 1e-15);
    assert!((q[robot.variable_index("r_wrist_yaw").expect("joint")] - 0.08).abs() < 1e-15);
    assert!(offsets.apply(&mut q, &[0.05]).is_err(), "wrong number of offsets");
    assert!(offsets.apply(&mut q[..3], &[0.0, 0.0]).is_err(), "short q");

    let chain = Chain::new(&robot, "root_link", "r_hand").expect("chain");
    assert!(chain.forward(&q[..5]).is_err());
    assert!(Chain::new(&robot, "root_link", "r_hnd").expect_err("unknown link").to_string().contains("'r_hnd'"));
    let mut nan = robot.home_positions();
    nan[robot.variable_index("neck_yaw").expect("joint")] = f64::NAN;
    assert!(robot.check_positions(&nan).expect_err("NaN").to_string().contains("'neck_yaw'"));

    let encoders = EncoderMap::new(
        &robot,
        &[PortSpec {
            name: "head".into(),
            values: ["neck_pitch", "neck_roll", "neck_yaw", "eyes_tilt", "_", "_"].map(String::from).to_vec(),
        }],
        &[],
    )
    .expect("map");
    let error = encoders.apply("head", &[0.0, 0.0, f64::NAN, 0.0, 0.0, 0.0], &mut q).expect_err("NaN encoder");
    assert!(error.to_string().contains("port 'head' value 2 ('neck_yaw')"), "{error}");
    assert!(encoders.apply("head", &[0.0; 5], &mut q).expect_err("short").to_string().contains("expected 6"));
    assert!(
        encoders
            .apply("torso", &[0.0; 3], &mut q)
            .expect_err("port")
            .to_string()
            .contains("unknown encoder port 'torso'")
    );
    let unknown_value =
        EncoderMap::new(&robot, &[PortSpec { name: "p".into(), values: vec!["not_a_joint".into()] }], &[])
            .expect_err("value that drives nothing");
    assert!(unknown_value.to_string().contains("'not_a_joint'"), "{unknown_value}");
}

#[test]
fn package_references_resolve_through_the_search_path_and_the_enclosing_package() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (packages, _) = write_robot(dir.path());
    let expected = packages.join("my_robot/meshes/upper.stl");
    let elsewhere = dir.path().join("elsewhere");
    // A folder holding packages, and a folder that is the package itself (ROS_PACKAGE_PATH style).
    for path in [
        PackagePath { dirs: vec![elsewhere.clone(), packages.clone()] },
        PackagePath { dirs: vec![packages.join("my_robot")] },
    ] {
        assert_eq!(path.resolve("package://my_robot/meshes/upper.stl", &elsewhere), Ok(expected.clone()));
    }
    // With nothing on the path, a URDF inside the package still finds its meshes.
    let urdf_dir = packages.join("my_robot/urdf");
    std::fs::create_dir_all(&urdf_dir).expect("mkdir");
    assert_eq!(PackagePath::default().resolve("package://my_robot/meshes/upper.stl", &urdf_dir), Ok(expected.clone()));
    assert_eq!(PackagePath::default().resolve("../meshes/upper.stl", &urdf_dir).map(|p| p.is_file()), Ok(true));
    let absolute = format!("file://{}", expected.display());
    assert_eq!(PackagePath::default().resolve(&absolute, &elsewhere), Ok(expected));
    assert!(PackagePath::default().resolve("package://my_robot", &elsewhere).is_err());
    assert_eq!(
        PackagePath::parse_list("/a:/b::/c"),
        vec![PathBuf::from("/a"), PathBuf::from("/b"), PathBuf::from("/c")]
    );
}
