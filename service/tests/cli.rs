//! The `bodyschema` binary as a user runs it: reports, JSON, and errors instead of panics.

mod common;

use std::process::Command;

use common::{bodyschema, stderr};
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
    // Camera -> hand runs up through the camera's three rotation joints (the profile's
    // [head_calibration]), the eye pan, tilt and neck (5) and down the arm (7).
    let joints: Vec<&str> = fk["joints"].as_array().expect("joints").iter().filter_map(|j| j.as_str()).collect();
    assert_eq!(joints.len(), 15, "{joints:?}");
    assert_eq!(joints[..3], ["left_camera_rz", "left_camera_ry", "left_camera_rx"], "{joints:?}");
    assert_eq!(fk["jacobian"].as_array().expect("rows").len(), 6);
}

#[test]
fn bad_input_gives_one_clear_error_line_and_a_failure_status() {
    let cases: [(&[&str], &str); 8] = [
        (&["model", "info", "/nonexistent/robot.urdf"], "/nonexistent/robot.urdf"),
        (
            &["calibrate", ".", "--online-frames", "4", "--online-frames-wide", "6"],
            "--online-frames-wide must be 1 to the online frames (4), got 6",
        ),
        (&["calibrate", ".", "--filter-triangles", "0"], "--filter-triangles must be at least 1 triangle, got 0"),
        (&["calibrate", ".", "--online-wide-downscale", "0"], "--online-wide-downscale must be 1 to 8, got 0"),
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

#[test]
fn simulate_calibrate_and_evaluate_run_end_to_end_on_a_small_set() {
    let dir = tempfile::tempdir().expect("tempdir");
    let set = dir.path().join("sim");
    let set_arg = set.to_str().expect("utf-8");
    let output = bodyschema(&["simulate", "--out", set_arg, "--frames", "3", "--seed", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    for file in ["manifest.json", "frames.jsonl", "ground_truth.json", "frames/000002-right.png"] {
        assert!(set.join(file).is_file(), "{file} written");
    }
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(set.join("ground_truth.json")).expect("truth")).expect("JSON");
    assert_eq!(truth["offsets_deg"]["r_wrist_pitch"], -20.0);

    let result = dir.path().join("result.json");
    let output = bodyschema(&[
        "calibrate",
        set_arg,
        "--out",
        result.to_str().expect("utf-8"),
        "--particles",
        "20",
        "--window",
        "2",
        "--window-spacing",
        "1",
        "--overlay",
        dir.path().join("overlay").to_str().expect("utf-8"),
        "--overlay-every",
        "2",
        "--offline",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let overlays: Vec<_> = std::fs::read_dir(dir.path().join("overlay")).expect("overlay dir").collect();
    assert_eq!(overlays.len(), 2, "frames 0 and 2 get a picture");
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&result).expect("result")).expect("JSON");
    for key in [
        "joints",
        "offsets_deg",
        "online_offsets_deg",
        "seconds_total",
        "std_deg",
        "confidence",
        "frames_used",
        "frames_skipped",
        "adapter",
        "history",
    ] {
        assert!(value.get(key).is_some(), "result.json lacks {key}");
    }
    assert_eq!(value["joints"].as_array().map(Vec::len), Some(7));
    assert_eq!(value["history"].as_array().map(Vec::len), Some(3));
    assert!(value["search"]["adopted"].is_boolean(), "the wide search is reported: {}", value["search"]);
    assert_eq!(value["estimate"], "offline", "--offline makes the offline pass's estimate the result");
    let last = &value["history"][2];
    assert_eq!(last["hand_in_camera"]["translation_m"].as_array().map(Vec::len), Some(3));
    for camera in ["left", "right"] {
        for when in ["uncalibrated", "calibrated"] {
            assert!(last["fingertips_px"][camera][when]["r_index_tip"].is_array(), "{camera} {when} index tip");
        }
    }

    let report = dir.path().join("evaluation.json");
    let (csv, plot) = (dir.path().join("errors.csv"), dir.path().join("errors.png"));
    let output = bodyschema(&[
        "evaluate",
        set_arg,
        result.to_str().expect("utf-8"),
        "--json",
        report.to_str().expect("utf-8"),
        "--csv",
        csv.to_str().expect("utf-8"),
        "--plot",
        plot.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let csv = std::fs::read_to_string(csv).expect("csv");
    assert!(csv.starts_with("frame,r_shoulder_pitch,"), "{csv}");
    assert_eq!(csv.lines().count(), 4, "a header and a line per frame");
    assert!(plot.is_file());
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("JSON");
    for key in [
        "abs_error_deg",
        "median_abs_error_deg",
        "max_abs_error_deg",
        "hand_position_error_mm",
        "fingertip_reprojection_px",
    ] {
        assert!(value[key].is_number() || value[key].is_object(), "evaluation lacks {key}");
    }
}

#[test]
fn broken_recorded_sets_give_errors_naming_the_frame_and_field() {
    let dir = tempfile::tempdir().expect("tempdir");
    let set = dir.path().join("sim");
    let set_arg = set.to_str().expect("utf-8").to_owned();
    assert!(bodyschema(&["simulate", "--out", &set_arg, "--frames", "2"]).status.success());
    let calibrate = |expected: &str| {
        let output = bodyschema(&["calibrate", &set_arg, "--out", "/dev/null", "--particles", "4", "--cycles", "1"]);
        let message = stderr(&output);
        assert!(!output.status.success(), "should fail with {expected}");
        assert!(message.contains(expected), "expected '{expected}' in: {message}");
        assert!(!message.contains("panicked"), "{message}");
    };
    let frames = std::fs::read_to_string(set.join("frames.jsonl")).expect("frames");
    let manifest = std::fs::read_to_string(set.join("manifest.json")).expect("manifest");

    std::fs::remove_file(set.join("frames/000001-left.png")).expect("remove");
    calibrate("frame 1: camera 'left'");
    std::fs::write(set.join("frames/000001-left.png"), b"not a png").expect("write");
    calibrate("000001-left.png: not a PNG");
    std::fs::copy(set.join("frames/000000-left.png"), set.join("frames/000001-left.png")).expect("copy");

    std::fs::write(set.join("frames.jsonl"), frames.replacen("\"head\":[", "\"head\":[NaN,", 1)).expect("write");
    calibrate("frames.jsonl: line 1");
    let nan_encoder = frames.replacen("\"torso\":[0.0,0.0,0.0]", "\"torso\":[0.0,1e999,0.0]", 1);
    std::fs::write(set.join("frames.jsonl"), nan_encoder).expect("write");
    calibrate("frames.jsonl: line 1");
    std::fs::write(set.join("frames.jsonl"), &frames).expect("restore");

    std::fs::write(set.join("manifest.json"), manifest.replacen("\"r_elbow\"", "\"r_elbw\"", 1)).expect("write");
    calibrate("did you mean 'r_elbow'");
    std::fs::write(set.join("manifest.json"), manifest.replacen("\"width\": 320", "\"width\": 640", 1)).expect("write");
    calibrate("camera 0 is 640×240");
    std::fs::write(set.join("manifest.json"), &manifest).expect("restore");
    let output = bodyschema(&["calibrate", &set_arg, "--canny-low", "100", "--canny-high", "50"]);
    assert!(stderr(&output).contains("--canny-low 100, canny_high 50"), "{}", stderr(&output));
    let output = bodyschema(&["calibrate", "/nonexistent/set"]);
    assert!(stderr(&output).contains("'/nonexistent/set': no such file or folder"), "{}", stderr(&output));
}

#[test]
fn servo_sim_calibrates_while_it_reaches_and_writes_the_table_and_the_trace() {
    let dir = tempfile::tempdir().expect("tempdir");
    let json = dir.path().join("servo.json");
    let out = dir.path().join("trace");
    let output = bodyschema(&[
        "servo-sim",
        "--poses",
        "1",
        "--particles",
        "32",
        "--warmup-frames",
        "16",
        "--max-steps",
        "20",
        "--json",
        json.to_str().expect("utf-8"),
        "--out",
        out.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    assert!(String::from_utf8_lossy(&output.stdout).contains("closed loop [mm]"));
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    for key in ["open_loop_mm", "closed_loop_mm"] {
        let poses = value[key]["poses"].as_array().expect("poses");
        assert_eq!(poses.len(), 1);
        for field in ["thumb", "index", "mean"] {
            assert!(poses[0][field].as_f64().is_some_and(f64::is_finite), "{key} {field}");
        }
        assert!(value[key]["mean"].is_number() && value[key]["std"].is_number());
    }
    // The uncalibrated kinematics put the fingertips centimetres off with the default offsets;
    // 16 babbling frames calibrate the arm well enough for the closed loop to do far better
    // (seed 1: 34.7 mm open, 8.3 mm closed after 20 steps, every offset within 1°).
    let open_mm = value["open_loop_mm"]["mean"].as_f64().expect("mean");
    let closed_mm = value["closed_loop_mm"]["mean"].as_f64().expect("mean");
    assert!(open_mm > 10.0, "open loop {open_mm} mm");
    assert!(closed_mm < 0.5 * open_mm, "closed loop {closed_mm} mm, open loop {open_mm} mm");
    let truth = value["true_offsets_deg"].as_object().expect("truth");
    for (joint, found) in value["final_offsets_deg"].as_object().expect("offsets") {
        let error = found.as_f64().expect("deg") - truth[joint].as_f64().expect("deg");
        assert!(error.abs() < 2.0, "{joint}: {error:.2}° off");
    }
    let steps = value["closed_loop_mm"]["poses"][0]["steps"].as_u64().expect("steps") as usize;
    let csv = std::fs::read_to_string(out.join("pose1_trace.csv")).expect("trace");
    assert_eq!(csv.lines().count(), 1 + steps, "a header and a line per control step");
    assert!(out.join("pose1_error.png").is_file() && out.join("pose1_velocities.png").is_file());
    let bad = bodyschema(&["servo-sim", "--poses", "7"]);
    assert!(!bad.status.success() && stderr(&bad).contains("--poses"));
}

#[test]
fn a_yarpdatadumper_dump_calibrates_like_a_recorded_set() {
    // A dump written from a simulated set: PNG image ports and numeric encoder ports.
    let dir = tempfile::tempdir().expect("tempdir");
    let set = dir.path().join("sim");
    let output = bodyschema(&["simulate", "--out", set.to_str().expect("utf-8"), "--frames", "3", "--seed", "4"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let dump = dir.path().join("dump");
    let frames = std::fs::read_to_string(set.join("frames.jsonl")).expect("frames");
    let mut logs: std::collections::BTreeMap<&str, String> = Default::default();
    for (k, line) in frames.lines().enumerate() {
        let frame: serde_json::Value = serde_json::from_str(line).expect("frame");
        let t = 50.0 + k as f64 * 0.1;
        for (camera, folder) in [("left", "images/left"), ("right", "images/right")] {
            std::fs::create_dir_all(dump.join(folder)).expect("dir");
            let file = format!("{k:08}.png");
            std::fs::copy(set.join(frame["images"][camera].as_str().expect("image")), dump.join(folder).join(&file))
                .expect("copy");
            *logs.entry(folder).or_default() += &format!("{k} {t:.3} {file} [rgb]\n");
        }
        for (port, folder) in [("head", "head"), ("right_arm", "rightArm"), ("torso", "torso")] {
            let values: Vec<String> =
                frame["encoders"][port].as_array().expect("values").iter().map(|v| v.to_string()).collect();
            *logs.entry(folder).or_default() += &format!("{k} {:.3} {}\n", t + 0.004, values.join(" "));
        }
    }
    *logs.entry("rightArm").or_default() += "garbage line\n";
    for (folder, text) in &logs {
        std::fs::create_dir_all(dump.join(folder)).expect("dir");
        std::fs::write(dump.join(folder).join("data.log"), text).expect("log");
        std::fs::write(dump.join(folder).join("info.log"), "Type: Bottle;\n").expect("info");
    }
    let result = dir.path().join("result.json");
    let output = bodyschema(&[
        "calibrate",
        dump.to_str().expect("utf-8"),
        "--out",
        result.to_str().expect("utf-8"),
        "--particles",
        "12",
        "--window",
        "1",
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&result).expect("result")).expect("JSON");
    assert_eq!(value["frames_used"].as_u64().unwrap_or(0) + value["frames_skipped"].as_u64().unwrap_or(0), 3);
    let bad = bodyschema(&["calibrate", dir.path().to_str().expect("utf-8"), "--format", "yarp"]);
    assert!(!bad.status.success() && stderr(&bad).contains("left image port"), "{}", stderr(&bad));
}

#[test]
fn reach_learn_and_bench_lwpr_write_their_json() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (json, map) = (dir.path().join("reach.json"), dir.path().join("map.json"));
    let output = bodyschema(&[
        "reach",
        "learn",
        "--trials",
        "200",
        "--test",
        "60",
        "--json",
        json.to_str().expect("utf-8"),
        "--map-out",
        map.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let nmse = |key: &str| value["nmse_after"][key].as_f64().filter(|v| v.is_finite() && *v >= 0.0);
    let (a, b, c) = (nmse("25").expect("25"), nmse("50").expect("50"), nmse("200").expect("200"));
    // The map improves with experience: monotone at the checkpoints within 0.05, and better
    // after 200 trials than after 25 (seed 1, on these 60 held-out attempts: 0.061, 0.074,
    // 0.027).
    assert!(b <= a + 0.05 && c <= b + 0.05 && c < a, "NMSE after 25, 50, 200 trials: {a:.3}, {b:.3}, {c:.3}");
    assert_eq!(value["trials"], 200);
    assert!(value["update_us"].is_number() && value["query_us"].is_number());
    let fraction = value["test_reachable_fraction"].as_f64().expect("fraction");
    assert!(fraction > 0.1 && fraction < 0.9, "both reachable and unreachable targets: {fraction}");
    let learnt = bodyschema_calib::reach::map::ReachabilityMap::from_json(&std::fs::read_to_string(&map).expect("map"))
        .expect("a reachability map");
    assert_eq!((learnt.arm.as_str(), learnt.attempts().len()), ("right", 200));

    // The map's slice: a picture with a colour bar; a pitch outside the map is refused.
    let slice = dir.path().join("slice.png");
    let map_arg = map.to_str().expect("utf-8");
    let output =
        bodyschema(&["reach", "slice", "--map", map_arg, "--pitch", "-15", "--out", slice.to_str().expect("utf-8")]);
    assert!(output.status.success(), "{}", stderr(&output));
    let picture = bodyschema::recording::read_png(&slice).expect("a PNG");
    assert_eq!((picture.width, picture.height), (960, 600));
    let output = bodyschema(&["reach", "slice", "--map", map_arg, "--pitch", "80", "--out", "/dev/null"]);
    assert!(
        !output.status.success() && stderr(&output).contains("outside the map's pitch range"),
        "{}",
        stderr(&output)
    );

    // Whole-body reaching with that map: the body makes hard targets reachable.
    let wholebody = dir.path().join("wholebody.json");
    let output = bodyschema(&[
        "reach",
        "wholebody",
        "--map",
        map_arg,
        "--targets",
        "6",
        "--json",
        wholebody.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&wholebody).expect("json")).expect("JSON");
    assert_eq!(value["attempts"], 6);
    let final_r: Vec<f64> = value["final_r"].as_array().expect("final_r").iter().filter_map(|v| v.as_f64()).collect();
    assert_eq!(final_r.len(), 6);
    assert!(final_r.iter().all(|r| (0.0..=1.0).contains(r)), "{final_r:?}");
    // Seed 1 with this map: 6 of 6 reached (each started with R < 0.5 or unfixatable).
    let reached = value["reached"].as_u64().expect("reached");
    assert!(reached >= 4, "{reached} of 6 reached: {final_r:?}");
    assert!(value["mean_abs_r_error"].as_f64().is_some_and(|e| e.is_finite() && e < 0.3));
    let output = bodyschema(&["reach", "wholebody", "--map", map_arg, "--arm", "left", "--targets", "1"]);
    assert!(!output.status.success() && stderr(&output).contains("not the left arm"), "{}", stderr(&output));

    let output = bodyschema(&["bench", "lwpr", "--samples", "3000", "--runs", "1", "--json", "-"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value = serde_json::from_slice(&output.stdout).expect("JSON");
    for key in ["nmse", "receptive_fields", "update_us", "predict_us"] {
        assert!(value[key].is_number(), "{key}");
    }
}

#[test]
fn bench_render_scores_in_the_place_asked_for_and_says_so() {
    for scoring in ["gpu", "host"] {
        let args = ["bench", "render", "--particles", "4", "--seconds", "0.05", "--naive-limit", "1"];
        let output = bodyschema(&[&args[..], &["--scoring", scoring, "--json", "-"]].concat());
        assert!(output.status.success(), "{}", stderr(&output));
        let value: serde_json::Value = serde_json::from_slice(&output.stdout).expect("JSON");
        assert_eq!(value["scoring"], scoring);
        let run = &value["runs"][0];
        assert_eq!(run["particles"], 4);
        for key in ["batched_views_per_s", "naive_views_per_s", "speedup"] {
            assert!(run[key].as_f64().is_some_and(|v| v.is_finite() && v > 0.0), "{scoring}: {key} = {}", run[key]);
        }
    }
    let output = bodyschema(&["bench", "render", "--scoring", "tpu"]);
    assert!(!output.status.success() && stderr(&output).contains("--scoring"), "{}", stderr(&output));
}

// --- `bodyschema profile init` and `bodyschema profile check` -------------------------

/// The bundled robot's folder.

#[test]
fn reach_learn_arm_learns_the_forward_map_and_reaches_better_than_the_uncalibrated_model() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (json, plots) = (dir.path().join("learn-arm.json"), dir.path().join("plots"));
    let output = bodyschema(&[
        "reach",
        "learn-arm",
        "--train",
        "800",
        "--reaches",
        "8",
        "--seed",
        "1",
        "--json",
        json.to_str().expect("utf-8"),
        "--plots",
        plots.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let figure = |key: &str| value[key].as_f64().unwrap_or_else(|| panic!("{key} missing: {value}"));
    // Seed 1 with the paper's 2 168 samples and 50 reaches gives MSE 0.59 deg², J⁺ MSE 0.28,
    // every reach within 1 px and 5 mm, open loop 7.4 mm against 40 mm for the uncalibrated
    // model, path ratio 1.08 (docs/RESULTS.md#learned-reaching); 800 samples and 8 reaches
    // give 1.39 deg², 0.94, 8 of 8, 15 mm against 47 mm, 1.08.
    assert_eq!(value["train_samples"], 800);
    assert!(figure("forward_map_mse_deg2") <= 5.7, "forward MSE {}", figure("forward_map_mse_deg2"));
    assert!(figure("jacobian_mse") <= 2.0, "J⁺ MSE {}", figure("jacobian_mse"));
    assert!(figure("reached_fraction") >= 0.95, "reached {}", figure("reached_fraction"));
    assert!(figure("open_loop_median_error_mm") <= 30.0, "open loop {}", figure("open_loop_median_error_mm"));
    assert!(
        figure("open_loop_median_error_mm") < figure("uncalibrated_median_error_mm") / 2.0,
        "the learnt map absorbs the offsets the nominal model does not know"
    );
    assert!(figure("path_ratio_median") <= 1.15, "path ratio {}", figure("path_ratio_median"));
    for name in ["learning_curve.png", "reach_image_path.png"] {
        bodyschema::recording::read_png(&plots.join(name)).expect("a PNG");
    }
    // The RFWR mode (full local regressions) learns the same map, and the closed loop on the
    // inverted model of J reaches as well (seed 1, 800 samples: 2.5 deg², 4 of 4, path 1.02).
    let other = dir.path().join("rfwr.json");
    let path = other.to_str().expect("utf-8");
    let args = ["reach", "learn-arm", "--rfwr", "--learn-jacobian", "--train", "800", "--reaches", "4", "--json", path];
    let output = bodyschema(&args);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&other).expect("json")).expect("JSON");
    assert_eq!(value["config"]["forward"]["rfwr"], true);
    assert_eq!(value["config"]["jacobian_learns"], "Jacobian");
    let mse = value["forward_map_mse_deg2"].as_f64().expect("mse");
    assert!(mse <= 5.7, "RFWR forward MSE {mse}");
    let reached = value["reached_fraction"].as_f64().expect("reached");
    assert!(reached >= 0.75, "reached {reached} with Ĵ⁺ = pinv(Ĵ)");
}

#[test]
fn reach_occlusion_learns_the_som_online_and_bridges_occlusions() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (json, plots) = (dir.path().join("occlusion.json"), dir.path().join("plots"));
    let output = bodyschema(&[
        "reach",
        "occlusion",
        "--train",
        "800",
        "--learn-s",
        "30",
        "--reaches",
        "6",
        "--seed",
        "1",
        "--json",
        json.to_str().expect("utf-8"),
        "--plots",
        plots.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let figure = |key: &str| value[key].as_f64().unwrap_or_else(|| panic!("{key} missing: {value}"));
    // Seed 1 with 30 s of online learning and 6 targets gives coverage 1.0 (0.13 before),
    // hand occluded 6.4 mm (forward map) and 17 mm (SOM), hand and eye 13 mm, blend 0.13;
    // 120 s and 30 targets: docs/RESULTS.md#learned-reaching.
    assert!(figure("som_coverage") >= 0.9, "coverage {}", figure("som_coverage"));
    let curve = value["coverage_curve"].as_array().expect("curve");
    assert!(curve[0][1].as_f64().expect("share") < 0.5, "the SOM starts without the hand in view: {curve:?}");
    let hidden = &value["hand_occluded_median_error_mm"];
    let (lwpr, som) = (hidden["lwpr"].as_f64().expect("lwpr"), hidden["som"].as_f64().expect("som"));
    assert!(lwpr <= 30.0 && som <= 50.0, "hand occluded: {lwpr} mm (forward map), {som} mm (SOM)");
    let eye = figure("hand_and_eye_occluded_median_error_mm");
    assert!(eye <= 60.0, "hand and eye occluded: {eye} mm");
    assert!(figure("all_visible_median_error_mm") <= 5.0, "all visible {}", figure("all_visible_median_error_mm"));
    assert!(figure("blend_peak_accel_ratio") <= 0.5, "blend {}", figure("blend_peak_accel_ratio"));
    bodyschema::recording::read_png(&plots.join("som_coverage.png")).expect("a PNG");
}

#[test]
fn reach_strategy_chooses_as_the_oracle_does_and_holds_a_boundary_target() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (json, plots) = (dir.path().join("strategy.json"), dir.path().join("plots"));
    let output = bodyschema(&[
        "reach",
        "strategy",
        "--targets",
        "18",
        "--searches",
        "4",
        "--hold-s",
        "15",
        "--seed",
        "1",
        "--json",
        json.to_str().expect("utf-8"),
        "--plots",
        plots.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let value: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    let figure = |key: &str| value[key].as_f64().unwrap_or_else(|| panic!("{key} missing: {value}"));
    assert_eq!(value["targets"], 18);
    // Seed 1, 500 attempts per map (this run gives success 1, wrong none 0, |ΔR| 0.025,
    // agreement 0.967, 0 switches in 15 s and 19 without hysteresis, occlusions within
    // 7.3 mm; the 125-target benchmark's figures are in docs/RESULTS.md#strategy-selection):
    // the choice succeeds, matches the oracle along the sweep, the boundary target does not
    // chatter, and the memory bridges the occlusions.
    assert!(figure("success_rate") >= 0.9, "success {}", figure("success_rate"));
    assert!(figure("wrong_none_rate") <= 0.06, "wrong none {}", figure("wrong_none_rate"));
    assert!(figure("mean_abs_r_error") <= 0.04, "|ΔR| {}", figure("mean_abs_r_error"));
    assert!(figure("oracle_agreement") >= 0.95, "agreement {}", figure("oracle_agreement"));
    // Without hysteresis the same hold chatters.
    let (with, without) = (figure("boundary_switches"), figure("boundary_switches_without_hysteresis"));
    assert!(with == 0.0 && without >= 10.0, "{with} switches with hysteresis, {without} without");
    assert!(figure("occlusion_bridge_error_mm") <= 10.0, "occlusion {}", figure("occlusion_bridge_error_mm"));
    assert!(figure("search_fixations_mean") <= 35.0);
    assert!(figure("select_us") > 0.0);
    // Both arms and their torso strategies are weighed and chosen somewhere along the sweep.
    let chosen: std::collections::BTreeSet<&str> =
        value["sweep"].as_array().expect("sweep").iter().filter_map(|r| r["chosen"].as_str()).collect();
    assert!(chosen.contains("right") && chosen.contains("left") && chosen.contains("none"), "{chosen:?}");
    for name in ["sweep_strategy.png", "sweep_costs.png"] {
        let picture = bodyschema::recording::read_png(&plots.join(name)).expect("a PNG");
        assert_eq!((picture.width, picture.height), (900, 540));
    }
}

/// Runs `calibrate` on `set` with a small filter, returning the exit status and the result.
fn calibrate_small(set: &std::path::Path, out: &std::path::Path, strict: bool) -> (bool, serde_json::Value) {
    let (set, out) = (set.to_str().expect("utf-8"), out.to_str().expect("utf-8"));
    let mut args = vec!["calibrate", set, "--out", out, "--particles", "60", "--kept-frames", "16"];
    if strict {
        args.push("--strict");
    }
    let output = bodyschema(&args);
    let result = serde_json::from_str(&std::fs::read_to_string(out).expect("the result is written")).expect("JSON");
    (output.status.success(), result)
}

#[test]
fn the_validation_gate_keeps_the_prior_where_there_is_nothing_to_calibrate_and_publishes_a_real_fit() {
    let dir = tempfile::tempdir().expect("tempdir");
    let simulate = |name: &str, offsets: &[&str]| {
        let set = dir.path().join(name);
        let mut args = vec!["simulate", "--out", set.to_str().expect("utf-8"), "--frames", "16", "--seed", "2"];
        args.extend_from_slice(offsets);
        assert!(bodyschema(&args).status.success());
        set
    };
    // Built to be ambiguous: the true offsets are zero, so the prior is the truth and no
    // estimate can beat it on the frames it was not fitted to.
    let zeros = "r_shoulder_pitch=0,r_shoulder_roll=0,r_shoulder_yaw=0,r_elbow=0,r_wrist_prosup=0,r_wrist_pitch=0,r_wrist_yaw=0";
    let nothing = simulate("zero", &["--offsets", zeros]);
    let (ok, result) = calibrate_small(&nothing, &dir.path().join("zero.json"), false);
    assert!(ok, "without --strict a kept prior is no failure");
    assert_eq!(result["state"], "not_converged", "{}", result["reason"]);
    assert!(result["reason"].as_str().is_some_and(|r| !r.is_empty()));
    let in_force = result["offsets_deg"].as_object().expect("offsets");
    assert!(in_force.values().all(|v| v.as_f64() == Some(0.0)), "the prior stays in force: {in_force:?}");
    assert!(
        result["online_offsets_deg"].as_object().expect("candidate").values().any(|v| v.as_f64() != Some(0.0)),
        "the estimate itself is still reported"
    );
    let output = bodyschema(&[
        "evaluate",
        nothing.to_str().expect("utf-8"),
        dir.path().join("zero.json").to_str().expect("utf-8"),
    ]);
    let report = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success() && report.contains("the result is not_converged"), "{report}");
    let (ok, _) = calibrate_small(&nothing, &dir.path().join("zero-strict.json"), true);
    assert!(!ok, "--strict fails when the prior stays in force");

    // The bundled robot's default offsets (up to 20°): the estimate beats the prior clearly.
    let offsets = simulate("offsets", &[]);
    let (ok, result) = calibrate_small(&offsets, &dir.path().join("offsets.json"), true);
    assert!(ok, "converged: --strict passes");
    assert_eq!(result["state"], "converged");
    assert!(result["reason"].is_null());
    assert!(
        result["validation"]["gain_px"].as_f64().expect("gain")
            > 2.0 * result["validation"]["noise_px"].as_f64().expect("noise")
    );
    assert_eq!(result["offsets_deg"], result["online_offsets_deg"], "the estimate is in force");
}

#[test]
fn logs_to_a_pipe_carry_no_colour_codes() {
    let dir = tempfile::tempdir().expect("tempdir");
    let set = dir.path().join("set");
    let output = bodyschema(&["simulate", "--out", set.to_str().expect("utf-8"), "--frames", "1"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let log = stderr(&output);
    assert!(log.contains("INFO"), "the command logs: {log}");
    assert!(!log.contains('\u{1b}'), "stderr is a pipe here, so no ANSI escapes: {log:?}");
}
