//! Generates bodyschema's bundled iCub-like robot description: `robot.urdf`, one binary STL
//! per link with geometry (`meshes/<link>.stl`, millimetres) and `profile.toml`.
//!
//! The kinematics are iKin's iCub v2 DH tables (see `dh`); the hand and all shapes are
//! modelled here, low-poly, so that every calibrated arm joint changes the arm's silhouette.
//! Output is a pure function of this source: the committed files are checked against it by
//! `tests/committed_files_match.rs`.

mod body;
mod couplings;
mod dh;
mod hand;
mod profile;
mod robot;
mod shapes;
mod stl;
mod urdf;
mod visuals;

use std::path::PathBuf;

pub use stl::triangle_count;

/// One generated file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GeneratedFile {
    /// Relative to the robot's folder (`meshes/icub-like`).
    pub path: PathBuf,
    pub bytes: Vec<u8>,
}

/// Every file of the robot description, deterministically: `robot.urdf`, `profile.toml`, then
/// the meshes in the URDF's link order.
pub fn generate() -> Vec<GeneratedFile> {
    let robot = body::robot();
    let visuals = visuals::visuals(&robot);
    let mut files = vec![
        GeneratedFile { path: PathBuf::from("robot.urdf"), bytes: urdf::urdf(&robot, &visuals).into_bytes() },
        GeneratedFile { path: PathBuf::from("profile.toml"), bytes: profile::profile().into_bytes() },
    ];
    files.extend(visuals.iter().map(|visual| GeneratedFile {
        path: PathBuf::from(urdf::mesh_path(&visual.link)),
        bytes: stl::binary_stl(&visual.mesh, &visual.link),
    }));
    files
}

/// `link` and every link below it in the generated tree, e.g. `subtree_links("r_shoulder_1")`
/// is the right arm with its hand.
pub fn subtree_links(link: &str) -> Vec<String> {
    let robot = body::robot();
    if robot.links.iter().any(|l| l == link) { robot.subtree(link) } else { Vec::new() }
}

#[cfg(test)]
mod tests;
