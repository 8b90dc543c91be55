//! The walls between the crates (ARCHITECTURE.md): which workspace crate may depend on
//! which, and what the renderer may take from the robot model.

use std::path::Path;

use bodyschema_tests::workspace_root;

/// The workspace crates a crate's Cargo.toml depends on (normal dependencies).
fn workspace_dependencies(manifest: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(manifest).expect("manifest");
    let value: toml::Table = toml::from_str(&text).expect("TOML");
    let mut names: Vec<String> = value
        .get("dependencies")
        .and_then(|d| d.as_table())
        .map(|d| d.keys().filter(|k| k.starts_with("bodyschema")).cloned().collect())
        .unwrap_or_default();
    names.sort();
    names
}

#[test]
fn each_crate_depends_only_on_the_crates_below_it() {
    let root = workspace_root();
    for (folder, allowed) in [
        ("model", &[][..]),
        ("renderer", &["bodyschema-model"][..]),
        ("calib", &["bodyschema-model", "bodyschema-renderer"][..]),
        ("experiments", &["bodyschema-calib", "bodyschema-model", "bodyschema-renderer"][..]),
        ("proto", &[][..]),
        ("meshes/generator", &["bodyschema-model"][..]),
        (
            "service",
            &[
                "bodyschema-calib",
                "bodyschema-experiments",
                "bodyschema-model",
                "bodyschema-proto",
                "bodyschema-renderer",
            ][..],
        ),
    ] {
        let found = workspace_dependencies(&root.join(folder).join("Cargo.toml"));
        for name in &found {
            assert!(allowed.contains(&name.as_str()), "{folder} depends on {name}; it may depend on {allowed:?}");
        }
    }
    // Nothing but the binary's own crate knows the service.
    for folder in ["model", "renderer", "calib", "experiments", "proto", "meshes/generator", "tests"] {
        let found = workspace_dependencies(&root.join(folder).join("Cargo.toml"));
        assert!(!found.contains(&"bodyschema".to_owned()), "{folder} depends on the service");
    }
}

#[test]
fn the_renderer_takes_only_geometry_from_the_model_and_no_opencv_is_below_calib() {
    let root = workspace_root();
    for entry in std::fs::read_dir(root.join("renderer/src")).expect("renderer/src") {
        let path = entry.expect("entry").path();
        let text = std::fs::read_to_string(&path).expect("source");
        for (n, line) in text.lines().enumerate() {
            let Some(start) = line.find("bodyschema_model::") else { continue };
            let used = &line[start + "bodyschema_model::".len()..];
            assert!(
                used.starts_with("TriMesh")
                    || used.starts_with("Intrinsics")
                    || used.starts_with("{Intrinsics, TriMesh}"),
                "{}:{}: the renderer uses `{}` of the robot model; it may use TriMesh and Intrinsics only",
                path.display(),
                n + 1,
                line.trim()
            );
        }
    }
    for folder in ["model", "renderer", "meshes/generator"] {
        let text = std::fs::read_to_string(root.join(folder).join("Cargo.toml")).expect("manifest");
        assert!(!text.contains("opencv"), "{folder} must build without OpenCV");
    }
}

/// The source of `text` without comments and without `#[cfg(test)]` items (test modules and
/// test helpers), line by line.
fn code_outside_tests(text: &str) -> Vec<(usize, String)> {
    let depth_change = |code: &str| {
        code.chars()
            .map(|c| match c {
                '{' | '[' | '(' => 1,
                '}' | ']' | ')' => -1,
                _ => 0,
            })
            .sum::<i32>()
    };
    let mut out = Vec::new();
    // Inside a test item: its bracket depth so far.
    let mut skipping: Option<i32> = None;
    let mut test_item_next = false;
    for (n, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let trimmed = code.trim();
        if test_item_next && !trimmed.is_empty() && !trimmed.starts_with("#[") {
            test_item_next = false;
            skipping = Some(0);
        }
        if let Some(depth) = skipping.as_mut() {
            *depth += depth_change(code);
            if *depth <= 0 && (trimmed.ends_with(';') || trimmed.ends_with('}')) {
                skipping = None;
            }
            continue;
        }
        if trimmed.starts_with("#[cfg(test)]") {
            test_item_next = true;
            continue;
        }
        out.push((n + 1, code.to_owned()));
    }
    out
}

/// `profile init` drafts a profile by the iCub ecosystem's naming conventions (neck_yaw,
/// root_link, ...): guesses the user reviews, which the rest then reads from the profile;
/// `profile check` names the profile's own keys, which are iCub's joint names (`gaze.neck_yaw`).
const NAMES_PROFILE_KEYS: [&str; 2] = ["service/src/cli/profile_init.rs", "service/src/cli/profile_check.rs"];

#[test]
fn no_link_or_joint_name_of_the_bundled_robot_is_written_into_the_maths_or_the_service() {
    let root = workspace_root();
    let urdf = std::fs::read_to_string(root.join("meshes/icub-like/robot.urdf")).expect("urdf");
    let names: std::collections::BTreeSet<String> = ["<link name=\"", "<joint name=\""]
        .iter()
        .flat_map(|tag| urdf.split(tag).skip(1).filter_map(|rest| rest.split('"').next()))
        .map(str::to_owned)
        .collect();
    assert!(names.contains("r_hand") && names.contains("neck_yaw"), "the URDF's names are read");
    let mut found = Vec::new();
    let mut stack = vec![root.join("calib/src"), root.join("experiments/src"), root.join("service/src")];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).expect("source folder") {
            let path = entry.expect("entry").path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            // A module's tests in a file of their own (`tests.rs`) are test code too.
            if path.extension().is_none_or(|e| e != "rs")
                || path.ends_with("tests.rs")
                || NAMES_PROFILE_KEYS.iter().any(|f| path.ends_with(f))
            {
                continue;
            }
            let text = std::fs::read_to_string(&path).expect("source");
            for (line, code) in code_outside_tests(&text) {
                for quoted in code.split('"').skip(1).step_by(2) {
                    if names.contains(quoted) {
                        found.push(format!("{}:{line}: \"{quoted}\"", path.display()));
                    }
                }
            }
        }
    }
    assert!(found.is_empty(), "robot-specific names belong in the robot profile:\n{}", found.join("\n"));
}

#[test]
fn the_scan_skips_comments_and_test_items_but_not_code_after_them() {
    let text = "#[cfg(test)]\nconst A: &str = \"r_hand\";\n// \"r_hand\"\nfn f() {}\n#[cfg(test)]\nmod tests {\n    fn g() { \"r_hand\" }\n}\nconst B: &str = \"r_hand\";\n";
    let lines = code_outside_tests(text);
    let kept: Vec<usize> = lines.iter().filter(|(_, c)| c.contains("r_hand")).map(|(n, _)| *n).collect();
    assert_eq!(kept, vec![9]);
}
