//! The head calibrated with the arm (`calibrate --calibrate-head`): a set whose cameras are
//! turned in their eyes, calibrated with and without the cameras' rotations, scored by
//! `evaluate` against the truth `simulate` wrote.

mod common;

use std::path::Path;

use common::{bodyschema, stderr};

/// The cameras' true rotations (degrees about x, y, z): within the ±1° the benchmark draws.
const LEFT: &str = "left=0.8,-0.6,0.5";
const RIGHT: &str = "right=-0.5,0.7,-0.6";

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).expect("written")).expect("JSON")
}

/// Calibrates `set` (with the head when `head`) and evaluates the result: (result, evaluation).
fn calibrate_and_evaluate(set: &Path, name: &str, head: bool) -> (serde_json::Value, serde_json::Value) {
    let (result, evaluation) = (set.join(format!("result-{name}.json")), set.join(format!("evaluation-{name}.json")));
    let mut args = vec!["calibrate", set.to_str().expect("utf-8"), "--out", result.to_str().expect("utf-8")];
    if head {
        args.push("--calibrate-head");
    }
    let output = bodyschema(&args);
    assert!(output.status.success(), "{}", stderr(&output));
    let output = bodyschema(&[
        "evaluate",
        set.to_str().expect("utf-8"),
        result.to_str().expect("utf-8"),
        "--json",
        evaluation.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    (json(&result), json(&evaluation))
}

#[test]
fn calibrating_the_cameras_rotations_removes_the_error_an_arm_alone_absorbs() {
    let dir = tempfile::tempdir().expect("tempdir");
    let set = dir.path().join("turned");
    let set_arg = set.to_str().expect("utf-8");
    let output = bodyschema(&[
        "simulate",
        "--out",
        set_arg,
        "--frames",
        "40",
        "--seed",
        "4",
        "--head-motion",
        "scan",
        "--camera-rotation-deg",
        LEFT,
        "--camera-rotation-deg",
        RIGHT,
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let truth = json(&set.join("ground_truth.json"));
    assert_eq!(truth["offsets_deg"]["left_camera_rz"], 0.5, "the truth holds the cameras' rotations");

    let (result, with_head) = calibrate_and_evaluate(&set, "head", true);
    let cameras: Vec<String> =
        ["left", "right"].iter().flat_map(|c| ["rx", "ry", "rz"].map(|a| format!("{c}_camera_{a}"))).collect();
    let joints: Vec<&str> = result["joints"].as_array().expect("joints").iter().filter_map(|j| j.as_str()).collect();
    assert_eq!(
        joints[7..],
        cameras.iter().map(String::as_str).collect::<Vec<_>>(),
        "the arm's joints, then the head's"
    );
    assert_eq!(result["state"], "converged", "{result}");
    for camera in &cameras {
        let found = result["offsets_deg"][camera].as_f64().expect("a camera's rotation");
        assert!(found.abs() <= 5.0, "{camera}: {found}° is beyond the head's ±5° prior");
        assert!(with_head["head_abs_error_deg"][camera].is_number(), "evaluate scores {camera}");
    }

    let (_, arm_only) = calibrate_and_evaluate(&set, "arm", false);
    let hand = |e: &serde_json::Value| e["hand_position_error_mm"].as_f64().expect("hand");
    let median = |e: &serde_json::Value| e["median_abs_error_deg"].as_f64().expect("median");
    let max = |e: &serde_json::Value| e["max_abs_error_deg"].as_f64().expect("max");
    // Measured (AMD EPYC, llvmpipe): with the head 0.37° / 0.93° / 2.7 mm, the arm alone
    // 1.05° / 2.02° / 4.9 mm (its offsets absorb the cameras'). Margins for other CPUs'
    // rasterisation.
    assert!(
        median(&with_head) <= 0.5 && max(&with_head) <= 2.0 && hand(&with_head) <= 3.5,
        "with the head: {with_head}"
    );
    assert!(hand(&with_head) < 0.75 * hand(&arm_only), "with the head {with_head}\narm alone {arm_only}");
    assert!(arm_only["head_abs_error_deg"]["left_camera_rz"].as_f64() == Some(0.5), "the prior scored: {arm_only}");
}

#[test]
fn head_options_that_cannot_work_are_refused_with_the_name_at_fault() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("x");
    let out = out.to_str().expect("utf-8");
    let output = bodyschema(&["simulate", "--out", out, "--frames", "1", "--camera-rotation-deg", "middle=1,2,3"]);
    assert!(!output.status.success());
    assert!(stderr(&output).contains("camera 'middle' has no rotation joints"), "{}", stderr(&output));
    let output = bodyschema(&["simulate", "--out", out, "--frames", "1", "--camera-rotation-deg", "left=1,2"]);
    assert!(stderr(&output).contains("needs three finite angles"), "{}", stderr(&output));
    let output = bodyschema(&["simulate", "--out", out, "--frames", "1", "--head-offsets", "eyes_bogus=1"]);
    assert!(stderr(&output).contains("'eyes_bogus' is neither a value of the head's port"), "{}", stderr(&output));
    let output = bodyschema(&["simulate", "--out", out, "--frames", "1", "--head-offsets", "r_elbow=1"]);
    assert!(stderr(&output).contains("'r_elbow' is neither"), "an arm joint is no head offset: {}", stderr(&output));

    // A profile whose [head_calibration] names a joint the robot lacks.
    let bundled = Path::new(env!("CARGO_MANIFEST_DIR")).join("../meshes/icub-like");
    let text = std::fs::read_to_string(bundled.join("profile.toml")).expect("profile");
    assert!(text.contains("joints = []\ncamera_rotations"), "the bundled [head_calibration]");
    let profile = dir.path().join("profile.toml");
    std::fs::write(
        &profile,
        text.replacen("joints = []\ncamera_rotations", "joints = [\"eyes_tlit\"]\ncamera_rotations", 1),
    )
    .expect("written");
    let urdf = bundled.join("robot.urdf");
    let output =
        bodyschema(&["profile", "check", urdf.to_str().expect("utf-8"), "--profile", profile.to_str().expect("utf-8")]);
    assert!(!output.status.success());
    let report = format!("{}{}", String::from_utf8_lossy(&output.stdout), stderr(&output));
    assert!(report.contains("head_calibration.joints[0]") && report.contains("eyes_tlit"), "{report}");
}
