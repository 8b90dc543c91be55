//! The committed robot description is exactly what the generator makes: nobody edits the
//! generated files by hand, and nobody changes the generator without regenerating.

use std::collections::BTreeSet;
use std::path::PathBuf;

const REGENERATE: &str = "run `cargo run -p bodyschema-meshgen` and commit";

fn robot_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../icub-like")
}

#[test]
fn every_generated_file_equals_the_committed_one() {
    for file in bodyschema_meshgen::generate() {
        let path = robot_dir().join(&file.path);
        let committed = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}; {REGENERATE}", path.display()));
        assert!(committed == file.bytes, "{} differs from the generator's output; {REGENERATE}", path.display());
    }
}

#[test]
fn no_other_meshes_are_committed() {
    let generated: BTreeSet<PathBuf> = bodyschema_meshgen::generate().into_iter().map(|f| f.path).collect();
    let meshes = robot_dir().join("meshes");
    let entries = std::fs::read_dir(&meshes).unwrap_or_else(|e| panic!("{}: {e}; {REGENERATE}", meshes.display()));
    for entry in entries {
        let path = entry.expect("a readable directory entry").path();
        let is_stl = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("stl"));
        let relative = PathBuf::from("meshes").join(path.file_name().unwrap_or_default());
        assert!(!is_stl || generated.contains(&relative), "{} is not generated any more; {REGENERATE}", path.display());
    }
}
