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
        ("proto", &[][..]),
        ("meshes/generator", &["bodyschema-model"][..]),
        ("service", &["bodyschema-calib", "bodyschema-model", "bodyschema-proto", "bodyschema-renderer"][..]),
    ] {
        let found = workspace_dependencies(&root.join(folder).join("Cargo.toml"));
        for name in &found {
            assert!(allowed.contains(&name.as_str()), "{folder} depends on {name}; it may depend on {allowed:?}");
        }
    }
    // Nothing but the binary's own crate knows the service.
    for folder in ["model", "renderer", "calib", "proto", "meshes/generator", "tests"] {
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
                used.starts_with("TriMesh") || used.starts_with("Intrinsics") || used.starts_with("{Intrinsics, TriMesh}"),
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
