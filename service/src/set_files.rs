//! How recorded sets are read from disk: names taken from a set's own files (image files,
//! dump folders) must be relative and stay inside the set, every file read is a regular file
//! of bounded size, and a server's `Replay` reads only under the operator's `--sets-dir`
//! (canonicalised; symbolic links refused, also those a set's folders hold).
//!
//! Errors of the access checks are [`SetFileError`]s: they name the path relative to the set
//! or the sets folder and the problem, never what a file holds, so the server can show them to
//! its clients (other errors go to its log).

use std::fs::File;
use std::io::Read;
use std::path::{Component, Path, PathBuf};

/// A path that may not be read, and why; safe to show to a client.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{path}': {problem}")]
pub struct SetFileError {
    /// The path as it was given, or relative to the sets folder.
    pub path: String,
    /// What is wrong with it.
    pub problem: String,
}

impl SetFileError {
    fn new(path: impl std::fmt::Display, problem: impl Into<String>) -> SetFileError {
        SetFileError { path: path.to_string(), problem: problem.into() }
    }

    /// The error for a path that does not exist.
    pub fn missing(path: impl std::fmt::Display) -> SetFileError {
        SetFileError::new(path, MISSING)
    }

    /// True when the path does not exist (rather than being refused).
    pub fn is_missing(&self) -> bool {
        self.problem == MISSING
    }
}

const MISSING: &str = "no such file or folder";

/// The largest file a recorded set may hold by default (manifests, frame lists, logs, images).
pub const DEFAULT_MAX_FILE_BYTES: u64 = 256 << 20;

/// Where and how much a reader of recorded sets may read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SetFiles {
    /// Every file read must be below this folder (canonical), without symbolic links.
    root: Option<PathBuf>,
    /// The largest file read (bytes).
    max_file_bytes: u64,
    /// The most pixels one image may declare.
    max_image_pixels: u64,
}

impl SetFiles {
    /// The command line's own files: anywhere, symbolic links followed, files of at most
    /// [`DEFAULT_MAX_FILE_BYTES`].
    pub fn anywhere() -> SetFiles {
        SetFiles {
            root: None,
            max_file_bytes: DEFAULT_MAX_FILE_BYTES,
            max_image_pixels: crate::image_decode::DEFAULT_MAX_PIXELS,
        }
    }

    /// Only below `root` (which must be a folder), without symbolic links, files of at most
    /// `max_file_bytes`, images of at most `max_image_pixels`.
    pub fn under(root: &Path, max_file_bytes: u64, max_image_pixels: u64) -> anyhow::Result<SetFiles> {
        let canonical = root.canonicalize().map_err(|e| anyhow::anyhow!("{}: {e}", root.display()))?;
        if !canonical.is_dir() {
            anyhow::bail!("{} is not a folder", root.display());
        }
        Ok(SetFiles { root: Some(canonical), max_file_bytes, max_image_pixels })
    }

    /// The most pixels an image read through this may declare.
    pub fn max_image_pixels(&self) -> u64 {
        self.max_image_pixels
    }

    /// `name` (relative, `/`-separated, no `..`, not empty) below `base`: how a set's own files
    /// name other files of the set.
    pub fn join(base: &Path, name: &str) -> Result<PathBuf, SetFileError> {
        Ok(base.join(relative(name)?))
    }

    /// The path a client names (relative to the sets folder) when confined, else as given.
    pub fn resolve(&self, name: &str) -> Result<PathBuf, SetFileError> {
        match &self.root {
            Some(root) => Ok(root.join(relative(name)?)),
            None if name.is_empty() => Err(SetFileError::new(name, "empty")),
            None => Ok(PathBuf::from(name)),
        }
    }

    /// How `path` is named in errors: relative to the sets folder when confined.
    pub fn shown(&self, path: &Path) -> String {
        match &self.root {
            Some(root) => path.strip_prefix(root).unwrap_or(path).display().to_string(),
            None => path.display().to_string(),
        }
    }

    /// Checks that `path` is below the sets folder and that no component from there down is a
    /// symbolic link (when confined); returns its metadata (`None` when it does not exist).
    fn inspect(&self, path: &Path) -> Result<Option<std::fs::Metadata>, SetFileError> {
        let Some(root) = &self.root else { return Ok(std::fs::metadata(path).ok()) };
        let inside = path.strip_prefix(root).map_err(|_| SetFileError::new(self.shown(path), OUTSIDE))?;
        let mut walked = root.clone();
        let mut metadata = std::fs::symlink_metadata(root).ok();
        for component in inside.components() {
            let Component::Normal(part) = component else {
                return Err(SetFileError::new(self.shown(path), OUTSIDE));
            };
            walked.push(part);
            metadata = match std::fs::symlink_metadata(&walked) {
                Ok(m) if m.file_type().is_symlink() => {
                    return Err(SetFileError::new(self.shown(path), "symbolic links are not followed"));
                }
                Ok(m) => Some(m),
                Err(_) => return Ok(None),
            };
        }
        Ok(metadata)
    }

    /// `path` is a folder that may be read, or why not.
    pub fn check_dir(&self, path: &Path) -> Result<(), SetFileError> {
        match self.inspect(path)? {
            None => Err(SetFileError::missing(self.shown(path))),
            Some(m) if !m.is_dir() => Err(SetFileError::new(self.shown(path), "not a folder")),
            Some(_) => Ok(()),
        }
    }

    /// True when `path` is a folder that may be read.
    pub fn is_dir(&self, path: &Path) -> bool {
        matches!(self.inspect(path), Ok(Some(m)) if m.is_dir())
    }

    /// True when `path` is a regular file that may be read.
    pub fn is_file(&self, path: &Path) -> bool {
        matches!(self.inspect(path), Ok(Some(m)) if m.is_file())
    }

    /// The folders in `dir` that may be read.
    pub fn subfolders(&self, dir: &Path) -> Vec<PathBuf> {
        let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
        entries.flatten().map(|e| e.path()).filter(|p| self.is_dir(p)).take(MAX_FOLDER_ENTRIES).collect()
    }

    /// Opens a regular file of at most `max_bytes` (and the reader's own limit): never a
    /// folder, a device, a FIFO or a socket (opened without blocking, then checked), never
    /// through a symbolic link when confined.
    pub fn open(&self, path: &Path, max_bytes: u64) -> Result<(File, u64), SetFileError> {
        let shown = || self.shown(path);
        match self.inspect(path)? {
            None => return Err(SetFileError::new(shown(), MISSING)),
            Some(m) if !m.is_file() => return Err(SetFileError::new(shown(), "not a regular file")),
            Some(_) => {}
        }
        let file = open_nonblocking(path, self.root.is_some())
            .map_err(|e| SetFileError::new(shown(), format!("cannot be opened ({})", e.kind())))?;
        let metadata = file.metadata().map_err(|e| SetFileError::new(shown(), format!("{}", e.kind())))?;
        if !metadata.is_file() {
            return Err(SetFileError::new(shown(), "not a regular file"));
        }
        if let Some(root) = &self.root
            && !opened_below(&file, root)
        {
            return Err(SetFileError::new(shown(), OUTSIDE));
        }
        let cap = max_bytes.min(self.max_file_bytes);
        if metadata.len() > cap {
            return Err(SetFileError::new(shown(), format!("{} bytes is over the limit of {cap}", metadata.len())));
        }
        Ok((file, cap))
    }

    /// The bytes of a regular file of at most `max_bytes` (see [`SetFiles::open`]).
    pub fn read(&self, path: &Path, max_bytes: u64) -> Result<Vec<u8>, SetFileError> {
        let (file, cap) = self.open(path, max_bytes)?;
        let mut bytes = Vec::new();
        file.take(cap + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| SetFileError::new(self.shown(path), format!("cannot be read ({})", e.kind())))?;
        if bytes.len() as u64 > cap {
            return Err(SetFileError::new(self.shown(path), format!("grew over the limit of {cap} bytes")));
        }
        Ok(bytes)
    }

    /// A UTF-8 text file of at most `max_bytes`.
    pub fn read_text(&self, path: &Path, max_bytes: u64) -> Result<String, SetFileError> {
        String::from_utf8(self.read(path, max_bytes)?)
            .map_err(|_| SetFileError::new(self.shown(path), "is not UTF-8 text"))
    }
}

const OUTSIDE: &str = "outside the sets folder (--sets-dir)";

/// Folders of a set looked through at most (a dump's port folders).
const MAX_FOLDER_ENTRIES: usize = 1000;

/// `name` as a relative path of normal components only.
fn relative(name: &str) -> Result<PathBuf, SetFileError> {
    if name.is_empty() {
        return Err(SetFileError::new(name, "empty"));
    }
    if name.len() > 4096 || name.contains('\0') {
        return Err(SetFileError::new("(a path)", "too long or not a path"));
    }
    let path = Path::new(name);
    if !path.components().all(|c| matches!(c, Component::Normal(_) | Component::CurDir)) {
        return Err(SetFileError::new(name, "must be a relative path without '..'"));
    }
    Ok(path.to_owned())
}

/// Opens for reading without blocking on a FIFO or a device, and without following a final
/// symbolic link when `no_follow`.
fn open_nonblocking(path: &Path, no_follow: bool) -> std::io::Result<File> {
    use std::os::unix::fs::OpenOptionsExt;
    let flags = libc::O_NONBLOCK | if no_follow { libc::O_NOFOLLOW } else { 0 };
    std::fs::OpenOptions::new().read(true).custom_flags(flags).open(path)
}

/// Where the open file really is (`/proc/self/fd`) lies below `root`: a folder swapped for a
/// link between the checks and the open is caught here.
fn opened_below(file: &File, root: &Path) -> bool {
    use std::os::fd::AsRawFd;
    match std::fs::read_link(format!("/proc/self/fd/{}", file.as_raw_fd())) {
        Ok(real) => real.starts_with(root),
        // Without /proc the component checks stand alone.
        Err(_) => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confined_reads_stay_below_the_root_and_refuse_links_devices_and_large_files() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().join("sets");
        std::fs::create_dir_all(root.join("a")).expect("dir");
        std::fs::write(root.join("a/file.txt"), "hello").expect("write");
        std::fs::write(dir.path().join("secret.txt"), "secret").expect("write");
        std::os::unix::fs::symlink(dir.path().join("secret.txt"), root.join("a/link.txt")).expect("link");
        std::os::unix::fs::symlink(dir.path(), root.join("up")).expect("link");
        let files = SetFiles::under(&root, 1 << 20, 1 << 20).expect("root");
        let ok = files.resolve("a/file.txt").expect("inside");
        assert_eq!(files.read_text(&ok, 100).expect("read"), "hello");
        for name in ["../secret.txt", "/etc/passwd", "a/../../secret.txt", ""] {
            assert!(files.resolve(name).is_err(), "{name}");
        }
        for name in ["a/link.txt", "up/secret.txt"] {
            let error = files.read(&files.resolve(name).expect("lexically fine"), 100).expect_err(name);
            assert!(error.problem.contains("symbolic link"), "{name}: {error}");
        }
        let missing = files.read(&files.resolve("a/none").expect("name"), 100).expect_err("missing");
        assert!(missing.is_missing());
        assert!(files.read(&files.resolve("a").expect("name"), 100).expect_err("folder").problem.contains("regular"));
        assert!(files.read(&ok, 3).expect_err("cap").problem.contains("over the limit"));
        assert!(!files.is_dir(&root.join("up")));
        assert!(files.is_dir(&root.join("a")));
        // Devices are not regular files, read anywhere or not.
        let zero = SetFiles::anywhere().read(Path::new("/dev/zero"), 100).expect_err("device");
        assert!(zero.problem.contains("regular"), "{zero}");
    }

    #[test]
    fn a_fifo_is_refused_without_blocking() {
        let dir = tempfile::tempdir().expect("tempdir");
        let fifo = dir.path().join("fifo");
        let status = std::process::Command::new("mkfifo").arg(&fifo).status().expect("mkfifo");
        assert!(status.success());
        let files = SetFiles::under(dir.path(), 1 << 20, 1 << 20).expect("root");
        let error = files.read(&fifo, 100).expect_err("fifo");
        assert!(error.problem.contains("regular"), "{error}");
    }

    #[test]
    fn names_inside_a_set_are_relative() {
        assert!(SetFiles::join(Path::new("/set"), "images/left/0001.ppm").is_ok());
        for name in ["/etc/passwd", "../x", "a/../../x", ""] {
            assert!(SetFiles::join(Path::new("/set"), name).is_err(), "{name}");
        }
    }
}
