//! A fixed-seed slice of the foreign-image benchmark (scripts/bench-foreign.sh): one set of
//! the bundled robot in each image configuration, its pixels drawn by PyBullet's
//! TinyRenderer and its truth kept out of the set, calibrated by this build's binary and
//! scored with PyBullet's kinematics (scripts/foreign/score.py). The whole benchmark is not
//! part of `make test`; this slice keeps its result from regressing unseen.

use std::path::Path;
use std::process::Command;

use serde_json::Value;

/// The slice's sets, one JSON object each (scripts/foreign/bench.py's lines).
fn run_slice(configurations: &str) -> Vec<Value> {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = repo.join(".venv-foreign/bin/python");
    assert!(
        python.exists(),
        "{} is missing: run `make deps` (scripts/install-deps.sh) to install the benchmark's renderer",
        python.display()
    );
    let dir = tempfile::tempdir().expect("a temporary folder");
    let output = Command::new(&python)
        .arg(repo.join("scripts/foreign/bench.py"))
        .args(["--bodyschema", env!("CARGO_BIN_EXE_bodyschema")])
        .arg("--dir")
        .arg(dir.path())
        .args(["--robots", "icub-like", "--configurations", configurations, "--arms", "right", "--offsets", "default"])
        .args(["--frames", "40"])
        .env("XDG_RUNTIME_DIR", std::env::var_os("XDG_RUNTIME_DIR").unwrap_or_else(|| "/tmp".into()))
        .output()
        .expect("the benchmark starts");
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(output.status.success(), "bench.py failed:\n{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    let lines: Vec<Value> = stdout.lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    let sets: Vec<Value> = lines.iter().filter(|v| v.get("set").is_some()).cloned().collect();
    for set in &sets {
        assert!(set.get("error").is_none(), "a set did not run: {set}");
        eprintln!("{set}");
    }
    sets
}

fn number(set: &Value, key: &str) -> f64 {
    set[key].as_f64().unwrap_or_else(|| panic!("{key} missing in {set}"))
}

#[test]
fn a_fixed_seed_set_of_each_image_configuration_is_calibrated_or_keeps_the_prior() {
    let sets = run_slice("shaded,cluttered,occluded,camera");
    assert_eq!(sets.len(), 4, "{sets:?}");
    for set in &sets {
        let name = set["set"].as_str().unwrap_or_default();
        // Never worse than not calibrating, whatever the configuration.
        assert!(
            number(set, "hand_mm") <= number(set, "hand_uncalibrated_mm"),
            "{name}: the hand in force is further from the truth than with no calibration: {set}"
        );
        match set["configuration"].as_str() {
            Some("shaded" | "cluttered") => {
                assert_eq!(set["state"], "converged", "{name}: {set}");
                assert!(set["meets_targets"] == true, "{name} misses median <= 0.5°, max <= 2°, hand <= 3 mm: {set}");
            }
            // Fingers off their encoders and a box in front of the forearm; cameras up to 1.5°
            // off their frames. Neither meets the targets yet (docs/RESULTS.md has the
            // figures): the arm's offsets absorb what they can, the hand ends far closer than
            // uncalibrated, and the intervals say which joints are uncertain.
            _ => {
                assert!(number(set, "hand_mm") < 0.5 * number(set, "hand_uncalibrated_mm"), "{name}: {set}");
                assert!(number(set, "inside_95") >= 6.0, "{name}: the intervals miss the true errors: {set}");
            }
        }
    }
    // The 95 % intervals hold the true errors of these sets' joints.
    let inside: f64 = sets.iter().map(|s| number(s, "inside_95")).sum();
    let intervals: f64 = sets.iter().map(|s| number(s, "intervals")).sum();
    assert!(
        intervals == 28.0 && inside / intervals >= 0.85,
        "{inside} of {intervals} true errors inside the 95 % intervals"
    );
}
