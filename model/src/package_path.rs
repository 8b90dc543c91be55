//! Where `package://NAME/...` mesh references are looked up, as ROS tools do.

use std::path::{Path, PathBuf};

/// The folders searched for ROS-style packages. A folder on the path either holds package
/// folders (`DIR/NAME/meshes/...`) or is itself the package folder named `NAME`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PackagePath {
    /// The folders, searched in order.
    pub dirs: Vec<PathBuf>,
}

impl PackagePath {
    /// `cli` (from `--package-path DIR[:DIR...]`) first, then `BODYSCHEMA_PACKAGE_PATH`, or
    /// `ROS_PACKAGE_PATH` when that is unset.
    pub fn from_cli_and_env(cli: &[PathBuf]) -> PackagePath {
        let env = std::env::var_os("BODYSCHEMA_PACKAGE_PATH")
            .or_else(|| std::env::var_os("ROS_PACKAGE_PATH"))
            .unwrap_or_default();
        let mut dirs: Vec<PathBuf> = cli.to_vec();
        dirs.extend(std::env::split_paths(&env).filter(|d| !d.as_os_str().is_empty()));
        PackagePath { dirs }
    }

    /// Splits a `DIR[:DIR...]` list as given on the command line.
    pub fn parse_list(list: &str) -> Vec<PathBuf> {
        std::env::split_paths(list).filter(|d| !d.as_os_str().is_empty()).collect()
    }

    /// Resolves a URDF file reference: `package://NAME/REST` through the search path (and,
    /// when NAME is not on it, the enclosing folder of the URDF named NAME, since a URDF
    /// usually lives inside its own package); `file://` and absolute paths as they are;
    /// anything else relative to the URDF's folder.
    pub fn resolve(&self, reference: &str, urdf_dir: &Path) -> Result<PathBuf, String> {
        if let Some(rest) = reference.strip_prefix("package://") {
            let (package, relative) =
                rest.split_once('/').ok_or_else(|| format!("'{reference}' has no path after the package name"))?;
            let candidates = self.dirs.iter().flat_map(|dir| {
                let inside = dir.join(package).join(relative);
                let is_package = dir.file_name().is_some_and(|n| n == package);
                [Some(inside), is_package.then(|| dir.join(relative))]
            });
            let enclosing =
                urdf_dir.ancestors().find(|a| a.file_name().is_some_and(|n| n == package)).map(|a| a.join(relative));
            return candidates.flatten().chain(enclosing).find(|p| p.is_file()).ok_or_else(|| {
                let searched: Vec<String> = self.dirs.iter().map(|d| d.display().to_string()).collect();
                format!(
                    "package '{package}' with '{relative}' not found in the package path [{}] \
                         (add its parent folder with --package-path or BODYSCHEMA_PACKAGE_PATH)",
                    searched.join(", ")
                )
            });
        }
        let path = match reference.strip_prefix("file://") {
            Some(absolute) => PathBuf::from(absolute),
            None if Path::new(reference).is_absolute() => PathBuf::from(reference),
            None => urdf_dir.join(reference),
        };
        if path.is_file() { Ok(path) } else { Err(format!("file {} does not exist", path.display())) }
    }
}
