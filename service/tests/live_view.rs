//! `calibrate --rerun`: the recording, read back with rerun's own decoder, holds every item of
//! the live view for every frame (the browser test of `serve --viewer` is
//! tests/python/test_viewer.py).

mod common;

use std::collections::{BTreeMap, BTreeSet};

use common::{bodyschema, stderr};
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

/// Per entity path, the `frame` timeline's values it was logged at (static entries: none),
/// and the recordings' application ids.
fn decode(path: &std::path::Path) -> (BTreeMap<String, BTreeSet<i64>>, BTreeSet<String>) {
    let file = std::fs::File::open(path).expect("the recording exists");
    let mut entities: BTreeMap<String, BTreeSet<i64>> = BTreeMap::new();
    let mut applications = BTreeSet::new();
    for message in DecoderApp::decode_eager(std::io::BufReader::new(file)).expect("an .rrd") {
        let message = message.expect("a message rerun decodes");
        applications.insert(message.store_id().application_id().to_string());
        if let LogMsg::ArrowMsg(_, arrow) = &message {
            let chunk = Chunk::from_arrow_msg(arrow).expect("a chunk");
            let frames = entities.entry(chunk.entity_path().to_string()).or_default();
            if let Some(column) = chunk.timelines().get(&"frame".into()) {
                frames.extend(column.times_raw());
            }
        }
    }
    (entities, applications)
}

#[test]
fn calibrate_records_every_item_of_the_live_view_for_every_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let set = dir.path().join("set");
    let set_arg = set.to_str().expect("utf-8");
    let frames = 5;
    let output = bodyschema(&["simulate", "--out", set_arg, "--frames", &frames.to_string(), "--seed", "2"]);
    assert!(output.status.success(), "{}", stderr(&output));
    let recording = dir.path().join("views/calibration.rrd");
    let result = dir.path().join("result.json");
    let output = bodyschema(&[
        "calibrate",
        set_arg,
        "--out",
        result.to_str().expect("utf-8"),
        "--particles",
        "40",
        "--window",
        "2",
        "--rerun",
        recording.to_str().expect("utf-8"),
    ]);
    assert!(output.status.success(), "{}", stderr(&output));
    let result: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&result).expect("result")).expect("JSON");
    let (entities, applications) = decode(&recording);
    assert!(applications.contains("bodyschema_calibrate"), "{applications:?}");

    let every: BTreeSet<i64> = (0..frames).collect();
    let mut per_frame = vec![
        "/frames/used".to_owned(),
        "/filter/noise_deg".to_owned(),
        "/hand/uncalibrated".to_owned(),
        "/hand/calibrated".to_owned(),
        "/hand/truth".to_owned(),
    ];
    for camera in ["left", "right"] {
        per_frame.push(format!("/cameras/{camera}"));
        for layer in ["edges", "model/uncalibrated", "model/calibrated"] {
            per_frame.push(format!("/cameras/{camera}/{layer}"));
        }
    }
    for path in &per_frame {
        assert_eq!(entities.get(path), Some(&every), "{path}: logged at every frame ({entities:?})");
    }
    // The filter's estimate exists from the first used frame on.
    let used = result["frames_used"].as_u64().expect("frames_used");
    assert!(used >= 3, "the hand is in view in most of the simulated frames: {used}");
    let joints: Vec<&str> = result["joints"].as_array().expect("joints").iter().filter_map(|j| j.as_str()).collect();
    assert_eq!(joints.len(), 7);
    for joint in &joints {
        for kind in ["estimate", "particles"] {
            let path = format!("/{kind}/{joint}");
            let logged = entities.get(&path).map_or(0, |f| f.len()) as u64;
            assert!(logged >= used, "{path}: {logged} frames, {used} used");
        }
    }
    assert!(entities.contains_key("/result"), "the final state");
    assert!(entities.contains_key("/log"), "the text log");
}

#[test]
fn rerun_flags_are_checked_before_the_set_is_read() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("a.rrd");
    let output = bodyschema(&[
        "calibrate",
        "no-such-set",
        "--rerun",
        file.to_str().expect("utf-8"),
        "--rerun-connect",
        "rerun+http://127.0.0.1:1/proxy",
    ]);
    assert!(!output.status.success());
    assert!(stderr(&output).contains("not both"), "{}", stderr(&output));
    let output = bodyschema(&["calibrate", "no-such-set", "--rerun-connect", "http://example.invalid"]);
    assert!(!output.status.success());
    assert!(stderr(&output).contains("--rerun-connect"), "{}", stderr(&output));
    // No viewer there: refused at once, not waited for at the end of the run.
    let output = bodyschema(&["calibrate", "no-such-set", "--rerun-connect", "rerun+http://127.0.0.1:1/proxy"]);
    assert!(!output.status.success());
    assert!(stderr(&output).contains("nothing listens there"), "{}", stderr(&output));
}

#[test]
fn serve_refuses_a_viewer_it_cannot_guard_before_loading_anything() {
    let dir = tempfile::tempdir().expect("tempdir");
    let data = dir.path().join("data");
    let token = dir.path().join("token");
    std::fs::write(&token, "secret\n").expect("token");
    let (data, token) = (data.to_str().expect("utf-8"), token.to_str().expect("utf-8"));
    let guarded =
        ["serve", "--listen", "0.0.0.0:0", "--insecure", "--data-dir", data, "--token-file", token, "--viewer"];
    let output = bodyschema(&guarded);
    assert!(!output.status.success());
    assert!(stderr(&output).contains("cannot check --token-file"), "{}", stderr(&output));
    let output = bodyschema(&["serve", "--data-dir", data, "--viewer", "65535"]);
    assert!(!output.status.success());
    assert!(stderr(&output).contains("the next port"), "{}", stderr(&output));
    let output = bodyschema(&["serve", "--data-dir", data, "--viewer", "--viewer-memory", "1000"]);
    assert!(stderr(&output).contains("--viewer-memory"), "{}", stderr(&output));
}
