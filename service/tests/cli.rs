//! The `bodyschema` binary as a user runs it: reports, JSON, and errors instead of panics.

use std::process::{Command, Output};

fn bodyschema(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_bodyschema"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .env_remove("BODYSCHEMA_PACKAGE_PATH")
        .env_remove("ROS_PACKAGE_PATH")
        .output()
        .expect("the binary runs")
}

fn stderr(output: &Output) -> String {
    String::from_utf8_lossy(&output.stderr).into_owned()
}

#[test]
fn model_info_describes_the_bundled_robot_in_text_and_json() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json_path = dir.path().join("info.json");
    let output = bodyschema(&["model", "info", "--json", json_path.to_str().expect("utf-8")]);
    assert!(output.status.success(), "{}", stderr(&output));
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.contains("r_shoulder_pitch") && text.contains("cameras:"), "{text}");

    let info: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).expect("written")).expect("JSON");
    for key in ["links", "joints", "meshes", "triangles", "cameras"] {
        assert!(info.get(key).is_some(), "missing key {key}");
    }
    let joints = info["joints"].as_array().expect("joints list");
    let elbow = joints.iter().find(|j| j["name"] == "r_elbow").expect("r_elbow listed");
    assert_eq!(elbow["type"], "revolute");
    assert!((elbow["lower_deg"].as_f64().expect("lower") - 5.5).abs() < 1e-9);
    assert!((elbow["upper_deg"].as_f64().expect("upper") - 106.0).abs() < 1e-9);
    assert!(info["triangles"].as_u64().expect("count") > 1000);
    let cameras = info["cameras"].as_array().expect("cameras");
    assert_eq!(cameras.len(), 2);
    assert_eq!(cameras[0]["width"], 320);
}

#[test]
fn model_fk_reports_the_hand_in_the_left_camera_and_where_it_projects() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json_path = dir.path().join("fk.json");
    let output = bodyschema(&[
        "model",
        "fk",
        "--from",
        "camera:left",
        "--to",
        "r_hand",
        "--encoders",
        "right_arm=-40,30,20,60,0,-10,0,10,30,10,20,30,20,30,20,40",
        "--jacobian",
        "--json",
        json_path.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let fk: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json_path).expect("written")).expect("JSON");
    let z = fk["position_m"][2].as_f64().expect("z");
    assert!(z > 0.1 && z < 0.6, "the hand is in front of the camera: z = {z}");
    // Camera -> hand runs up through the eye pan, tilt and neck (5) and down the arm (7).
    assert_eq!(fk["joints"].as_array().expect("joints").len(), 12);
    assert_eq!(fk["jacobian"].as_array().expect("rows").len(), 6);
}

#[test]
fn bad_input_gives_one_clear_error_line_and_a_failure_status() {
    let cases: [(&[&str], &str); 5] = [
        (&["model", "info", "/nonexistent/robot.urdf"], "/nonexistent/robot.urdf"),
        (&["model", "fk", "--joint", "r_elbw=10"], "did you mean 'r_elbow'"),
        (&["model", "fk", "--joint", "r_elbow=ten"], "'ten' is not a number"),
        (&["model", "fk", "--encoders", "head=0,0,nan,0,0,0"], "port 'head' value 2 ('neck_yaw')"),
        (&["model", "fk", "--from", "camera:middle"], "unknown camera 'middle'"),
    ];
    for (args, expected) in cases {
        let output = bodyschema(args);
        assert!(!output.status.success(), "{args:?} should fail");
        let message = stderr(&output);
        assert!(message.contains(expected), "{args:?}: {message}");
        assert!(!message.contains("panicked"), "{args:?}: {message}");
    }
}

#[test]
fn render_writes_the_images_people_look_at() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("render");
    let output = bodyschema(&[
        "render",
        "--encoders",
        "head=-25,0,-20,-10,0,5",
        "--encoders",
        "right_arm=-50,25,30,70,-20,-10,0,10,30,10,20,30,20,30,20,40",
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    for camera in ["left", "right"] {
        for kind in ["shaded", "silhouette", "edges", "depth", "ids"] {
            let path = out.join(format!("{camera}-{kind}.png"));
            let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            assert_eq!(&bytes[1..4], b"PNG", "{} is a PNG", path.display());
        }
    }
    let text = String::from_utf8_lossy(&output.stdout);
    assert!(text.contains("edge pixels"), "{text}");
}

#[test]
fn a_forced_adapter_that_is_missing_says_what_to_install() {
    let output = Command::new(env!("CARGO_BIN_EXE_bodyschema"))
        .args(["render", "--out", "/nonexistent/never-written"])
        .env("BODYSCHEMA_ADAPTER", "hardware")
        .output()
        .expect("runs");
    // On a machine with a GPU this succeeds up to the output folder; without one it must
    // name the packages to install.
    let message = stderr(&output);
    assert!(!output.status.success());
    assert!(message.contains("mesa-vulkan-drivers") || message.contains("/nonexistent"), "{message}");
    let bad = Command::new(env!("CARGO_BIN_EXE_bodyschema"))
        .args(["render"])
        .env("BODYSCHEMA_ADAPTER", "quantum")
        .output()
        .expect("runs");
    assert!(stderr(&bad).contains("BODYSCHEMA_ADAPTER=quantum"), "{}", stderr(&bad));
}
