//! `bodyschema-meshgen [--out DIR]`: writes the iCub-like robot description (default: the
//! workspace's `meshes/icub-like`), removes meshes it no longer generates, and prints what it
//! wrote.

use std::collections::BTreeSet;
use std::io;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use bodyschema_meshgen::{generate, subtree_links, triangle_count};

const USAGE: &str = "usage: bodyschema-meshgen [--out DIR]\n\
    Writes robot.urdf, profile.toml and meshes/*.stl of the bundled iCub-like robot into DIR\n\
    (default: meshes/icub-like of the workspace).";

fn main() -> ExitCode {
    let out = match parse_args(std::env::args().skip(1)) {
        Ok(Some(out)) => out,
        Ok(None) => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(message) => {
            eprintln!("{message}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match write_all(&out) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("bodyschema-meshgen: writing {}: {e}", out.display());
            ExitCode::FAILURE
        }
    }
}

/// The output folder, or `None` when help was asked for.
fn parse_args(mut args: impl Iterator<Item = String>) -> Result<Option<PathBuf>, String> {
    let mut out = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../icub-like");
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--out" => out = PathBuf::from(args.next().ok_or("--out needs a folder")?),
            "-h" | "--help" => return Ok(None),
            other => return Err(format!("unknown argument '{other}'")),
        }
    }
    Ok(Some(out))
}

fn write_all(out: &Path) -> io::Result<()> {
    let files = generate();
    for file in &files {
        let path = out.join(&file.path);
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)?;
        }
        std::fs::write(&path, &file.bytes)?;
        match triangle_count(&file.bytes).filter(|_| is_stl(&file.path)) {
            Some(triangles) => println!("{:<32} {triangles:>5} triangles", file.path.display()),
            None => println!("{:<32} {:>5} bytes", file.path.display(), file.bytes.len()),
        }
    }
    remove_stale_meshes(out, &files)?;

    let triangles_below = |link: &str| -> u32 {
        let links: BTreeSet<String> = subtree_links(link).into_iter().collect();
        files
            .iter()
            .filter(|f| is_stl(&f.path) && f.path.file_stem().is_some_and(|s| links.contains(&*s.to_string_lossy())))
            .filter_map(|f| triangle_count(&f.bytes))
            .sum()
    };
    for (side, shoulder) in [("right", "r_shoulder_1"), ("left", "l_shoulder_1")] {
        println!("{side} arm + hand: {} triangles", triangles_below(shoulder));
    }
    Ok(())
}

/// Meshes of links that no longer have geometry would otherwise linger beside the URDF.
fn remove_stale_meshes(out: &Path, files: &[bodyschema_meshgen::GeneratedFile]) -> io::Result<()> {
    let generated: BTreeSet<PathBuf> = files.iter().map(|f| out.join(&f.path)).collect();
    let meshes = out.join("meshes");
    for entry in std::fs::read_dir(&meshes)? {
        let path = entry?.path();
        if is_stl(&path) && !generated.contains(&path) {
            std::fs::remove_file(&path)?;
            println!("removed stale {}", path.display());
        }
    }
    Ok(())
}

fn is_stl(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("stl"))
}
