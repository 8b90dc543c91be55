//! `bodyschema profile init` and `profile check` as a user runs them.

mod common;

use std::process::Output;

use common::{bodyschema, stderr};

const BUNDLED_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../meshes/icub-like");

fn bundled(file: &str) -> String {
    format!("{BUNDLED_DIR}/{file}")
}

/// What a run printed, stdout then stderr.
fn all_output(output: &Output) -> String {
    format!("{}{}", String::from_utf8_lossy(&output.stdout), stderr(output))
}

/// `profile check URDF --profile FILE`.
fn profile_check(urdf: &str, profile: &std::path::Path) -> Output {
    bodyschema(&["profile", "check", urdf, "--profile", profile.to_str().expect("utf-8")])
}

/// The bundled profile with `from` replaced by `to` once, written into `dir`.
fn bundled_profile_with(dir: &std::path::Path, from: &str, to: &str) -> std::path::PathBuf {
    let text = std::fs::read_to_string(bundled("profile.toml")).expect("bundled profile");
    assert!(text.contains(from), "the bundled profile has no {from:?}");
    let path = dir.join("edited.toml");
    std::fs::write(&path, text.replacen(from, to, 1)).expect("written");
    path
}

fn toml_table(path: &std::path::Path) -> toml::Table {
    toml::from_str(&std::fs::read_to_string(path).expect("readable")).expect("TOML")
}

/// The keys of each table of `list` that `profile init` must reproduce.
fn entries(table: &toml::Table, list: &str, keys: &[&str]) -> Vec<Vec<Option<toml::Value>>> {
    let items = table.get(list).and_then(|v| v.as_array()).cloned().unwrap_or_default();
    items.iter().map(|item| keys.iter().map(|k| item.get(*k).cloned()).collect()).collect()
}

#[test]
fn profile_init_drafts_the_bundled_robots_arms_gaze_and_cameras_and_the_draft_checks() {
    let dir = tempfile::tempdir().expect("tempdir");
    // The bundled URDF, and a copy without profile.toml beside it.
    let copy = dir.path().join("robot.urdf");
    std::fs::copy(bundled("robot.urdf"), &copy).expect("copied");
    let expected = toml_table(std::path::Path::new(&bundled("profile.toml")));
    for (k, urdf) in [bundled("robot.urdf"), copy.to_str().expect("utf-8").to_owned()].iter().enumerate() {
        let draft = dir.path().join(format!("draft{k}.toml"));
        let output = bodyschema(&["profile", "init", urdf, "--out", draft.to_str().expect("utf-8")]);
        assert!(output.status.success(), "{}", all_output(&output));
        let text = std::fs::read_to_string(&draft).expect("draft written");
        assert!(text.contains("# guess:") && text.contains("# TODO:"), "{text}");
        let to_stdout = bodyschema(&["profile", "init", urdf]);
        assert_eq!(String::from_utf8_lossy(&to_stdout.stdout), text, "stdout and --out differ");

        let output = profile_check(urdf, &draft);
        let report = all_output(&output);
        assert!(output.status.success() && report.contains("profile OK"), "{report}\n{text}");
        assert!(report.contains("home positions"), "arms without a simulation pose say so: {report}");

        let drafted = toml_table(&draft);
        let arm_keys = ["name", "joints", "hand", "fingertips", "render_from", "port"];
        assert_eq!(entries(&drafted, "arms", &arm_keys), entries(&expected, "arms", &arm_keys));
        let camera_keys = ["name", "link", "xyz", "rpy_deg", "width", "height", "fx", "fy", "cx", "cy"];
        assert_eq!(entries(&drafted, "cameras", &camera_keys), entries(&expected, "cameras", &camera_keys));
        for key in ["neck_yaw", "neck_pitch", "left_eye_pan", "right_eye_pan", "eyes_tilt", "port"] {
            assert_eq!(drafted["gaze"].get(key), expected["gaze"].get(key), "gaze.{key}");
        }
        for key in ["base", "torso"] {
            assert_eq!(drafted.get(key), expected.get(key), "{key}");
        }
    }
}

#[test]
fn profile_init_drafts_ros_names_and_comments_out_a_gaze_without_eyes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut links = vec!["base_link".to_owned(), "neck".into(), "head".into()];
    let mut joints = vec![
        ros_joint("neck_yaw_joint", "revolute", "base_link", "neck", "0 0 0.5", "0 0 1"),
        ros_joint("neck_pitch_joint", "revolute", "neck", "head", "0 0 0.1", "0 1 0"),
    ];
    for (side, y) in [("left", 0.03), ("right", -0.03)] {
        let camera = format!("{side}_camera_optical_frame");
        let origin = format!("0.05 {y} 0.05\" rpy=\"-1.5708 0 -1.5708");
        joints.push(ros_joint(&format!("{side}_camera_joint"), "fixed", "head", &camera, &origin, ""));
        links.push(camera);
    }
    for (side, y) in [("right", -0.2), ("left", 0.2)] {
        let names = ["shoulder_link", "upper_link", "forearm_link", "gripper", "finger_link", "finger_tip"]
            .map(|n| format!("{side}_{n}"));
        let steps = [
            ("shoulder_pan_joint", "revolute", "base_link", &names[0], format!("0 {y} 0.45"), "0 0 1"),
            ("shoulder_lift_joint", "revolute", &names[0], &names[1], "0 0 0".into(), "0 1 0"),
            ("elbow_joint", "revolute", &names[1], &names[2], "0.25 0 0".into(), "0 1 0"),
            ("gripper_joint", "fixed", &names[2], &names[3], "0.2 0 0".into(), ""),
            ("gripper_finger_joint", "prismatic", &names[3], &names[4], "0 0 0".into(), "0 1 0"),
            ("finger_tip_joint", "fixed", &names[4], &names[5], "0.04 0 0".into(), ""),
        ];
        for (name, kind, parent, child, origin, axis) in steps {
            joints.push(ros_joint(&format!("{side}_{name}"), kind, parent, child, &origin, axis));
        }
        links.extend(names);
    }
    let links: Vec<String> = links.iter().map(|l| format!("<link name=\"{l}\"/>")).collect();
    let urdf = dir.path().join("robot.urdf");
    let xml = format!("<robot name=\"ros_arms\">\n{}\n{}\n</robot>\n", links.join("\n"), joints.join("\n"));
    std::fs::write(&urdf, xml).expect("written");
    let urdf = urdf.to_str().expect("utf-8");

    let draft = dir.path().join("draft.toml");
    let output = bodyschema(&["profile", "init", urdf, "--out", draft.to_str().expect("utf-8")]);
    assert!(output.status.success(), "{}", all_output(&output));
    let text = std::fs::read_to_string(&draft).expect("draft written");
    assert!(text.contains("base = \"base_link\""), "{text}");
    assert!(text.contains("hand = \"right_gripper\"") && text.contains("fingertips = [\"left_finger_tip\"]"), "{text}");
    assert!(text.contains("# guess: the child link of the arm's second joint"), "{text}");
    assert!(text.contains("render_from = [\"right_upper_link\"]"), "{text}");
    assert!(text.contains("link = \"left_camera_optical_frame\""), "{text}");
    assert!(text.contains("# [gaze]") && text.contains("[[attach]]"), "the gaze is commented out: {text}");
    let arms = entries(&toml_table(&draft), "arms", &["joints"]);
    let right_joints = arms[0][0].as_ref().and_then(|j| j.as_array()).map(Vec::len);
    assert_eq!(right_joints, Some(3), "the finger's prismatic joint is below the hand: {text}");
    let output = profile_check(urdf, &draft);
    assert!(output.status.success(), "{}\n{text}", all_output(&output));
}

/// One URDF joint with unit limits; `origin` may close its `xyz` and add an `rpy`.
fn ros_joint(name: &str, kind: &str, parent: &str, child: &str, origin: &str, axis: &str) -> String {
    let moving = if kind == "fixed" {
        String::new()
    } else {
        format!("<axis xyz=\"{axis}\"/><limit lower=\"-1.5\" upper=\"1.5\" effort=\"1\" velocity=\"1\"/>")
    };
    format!(
        "<joint name=\"{name}\" type=\"{kind}\"><parent link=\"{parent}\"/><child link=\"{child}\"/>\
         <origin xyz=\"{origin}\"/>{moving}</joint>"
    )
}

#[test]
fn profile_check_passes_on_the_bundled_robot_with_its_profile() {
    let output = profile_check(&bundled("robot.urdf"), std::path::Path::new(&bundled("profile.toml")));
    let report = all_output(&output);
    assert!(output.status.success(), "{report}");
    assert!(report.contains("right (7 joints, hand r_hand, 3 fingertips)"), "{report}");
    assert!(report.contains("cameras: left on l_eye_camera 320x240, right on r_eye_camera"), "{report}");
    assert!(report.contains("head (6), torso (3), right_arm (16), left_arm (16)"), "{report}");
    assert!(report.contains("at its reference pose: hand 'r_hand' seen by left"), "{report}");
    assert!(report.trim_end().ends_with("profile OK"), "{report}");
}

#[test]
fn profile_check_names_the_key_and_the_suggestion_for_a_typo_in_the_hand() {
    let dir = tempfile::tempdir().expect("tempdir");
    let profile = bundled_profile_with(dir.path(), "hand = \"r_hand\"", "hand = \"r_hnd\"");
    let output = profile_check(&bundled("robot.urdf"), &profile);
    let report = all_output(&output);
    assert!(!output.status.success(), "{report}");
    let line = report.lines().find(|l| l.starts_with("arms[0].hand: ")).unwrap_or_else(|| panic!("{report}"));
    assert!(line.contains("unknown link 'r_hnd' (did you mean 'r_hand'?)"), "{line}");
}

#[test]
fn profile_check_names_the_arm_and_the_camera_when_the_head_turns_away_from_the_hand() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Neck yaw +60° in the right arm's reference pose (the head port is pitch, roll, yaw, ...).
    let profile = bundled_profile_with(dir.path(), "head = [-25.0, 0.0, -20.0,", "head = [-25.0, 0.0, 60.0,");
    let output = profile_check(&bundled("robot.urdf"), &profile);
    let report = all_output(&output);
    assert!(!output.status.success(), "{report}");
    let problems: Vec<&str> = report.lines().filter(|l| l.starts_with("arms[0].simulation.pose_deg: ")).collect();
    for camera in ["left", "right"] {
        assert!(
            problems.iter().any(|l| l.contains("arm 'right'") && l.contains(&format!("camera '{camera}'"))),
            "{report}"
        );
    }
    assert!(!report.lines().any(|l| l.starts_with("arms[1]")), "the left arm still sees its hand: {report}");
}

#[test]
fn profile_check_gathers_the_problems_of_many_keys_and_names_the_line_of_a_parse_error() {
    let dir = tempfile::tempdir().expect("tempdir");
    let text = std::fs::read_to_string(bundled("profile.toml")).expect("bundled profile");
    let broken = text
        .replacen("\"l_thumb_tip\"", "\"l_thumbtip\"", 1)
        .replacen("link = \"r_eye_camera\"", "link = \"r_eye_camra\"", 1)
        .replacen("\"eyes_vergence\"]", "\"eyes_vergnce\"]", 1)
        .replacen("[gaze.box.left]", "[gaze.box.lft]", 1);
    let profile = dir.path().join("broken.toml");
    std::fs::write(&profile, broken).expect("written");
    let output = profile_check(&bundled("robot.urdf"), &profile);
    let report = all_output(&output);
    assert!(!output.status.success(), "{report}");
    for expected in [
        "arms[1].fingertips[0]: unknown link 'l_thumbtip' (did you mean 'l_thumb_tip'?)",
        "cameras[1].link: unknown link 'r_eye_camra' (did you mean 'r_eye_camera'?)",
        "ports[0].values[5]: ",
        "couplings[0].terms.eyes_vergence: no port reports 'eyes_vergence'",
        "gaze.box.lft: no arm named 'lft'",
    ] {
        assert!(report.lines().any(|l| l.starts_with(expected)), "missing {expected:?} in\n{report}");
    }

    // The bundled profile sets the filter's budget: set it to 0.
    let zero_budget: Vec<&str> =
        text.lines().map(|l| if l.starts_with("filter_triangles =") { "filter_triangles = 0" } else { l }).collect();
    assert!(zero_budget.contains(&"filter_triangles = 0"), "the bundled profile sets filter_triangles");
    std::fs::write(&profile, zero_budget.join("\n")).expect("written");
    let output = profile_check(&bundled("robot.urdf"), &profile);
    let report = all_output(&output);
    assert!(
        !output.status.success() && report.contains("filter_triangles: a triangle budget must be at least 1"),
        "{report}"
    );

    let unquoted = text.replacen("hand = \"r_hand\"", "hand = r_hand", 1);
    let line = 1 + unquoted.lines().position(|l| l == "hand = r_hand").expect("edited line");
    std::fs::write(&profile, unquoted).expect("written");
    let output = profile_check(&bundled("robot.urdf"), &profile);
    let report = all_output(&output);
    assert!(!output.status.success() && report.contains(&format!("line {line}, column 8: ")), "{report}");
}
