//! The one error type of the robot model: every variant names the file, link, joint or
//! field at fault, so a user can fix the input without reading code.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: not a valid URDF: {message}", path.display())]
    MalformedUrdf { path: PathBuf, message: String },
    #[error("{}: {message}", path.display())]
    Structure { path: PathBuf, message: String },
    #[error("{}: joint '{joint}': {message}", path.display())]
    InvalidJoint { path: PathBuf, joint: String, message: String },
    #[error("{}: link '{link}': mesh '{filename}': {reason}", urdf.display())]
    Mesh { urdf: PathBuf, link: String, filename: String, reason: String },
    #[error("unknown link '{name}' (the robot has {count} links; `bodyschema model info` lists them)")]
    UnknownLink { name: String, count: usize },
    #[error("unknown joint '{name}'{}", suggestion_text(.suggestion))]
    UnknownJoint { name: String, suggestion: Option<String> },
    #[error("joint '{name}' is fixed and has no position")]
    FixedJoint { name: String },
    #[error("joint '{name}' is listed twice")]
    DuplicateJoint { name: String },
    #[error("joint '{name}' does not move {moved}")]
    JointOffChain { name: String, moved: String },
    #[error("{what}: expected {expected} values, got {got}")]
    Length { what: String, expected: usize, got: usize },
    #[error("{field} is not a finite number ({value})")]
    NotFinite { field: String, value: f64 },
    #[error("{}: {message}", path.display())]
    Profile { path: PathBuf, message: String },
    #[error("unknown encoder port '{name}' (known: {known})")]
    UnknownPort { name: String, known: String },
    #[error("unknown camera '{name}' (known: {known})")]
    UnknownCamera { name: String, known: String },
}

fn suggestion_text(suggestion: &Option<String>) -> String {
    match suggestion {
        Some(s) => format!(" (did you mean '{s}'?)"),
        None => String::new(),
    }
}

/// Fails with [`ModelError::NotFinite`] naming `field` unless `value` is finite.
pub(crate) fn ensure_finite(field: impl FnOnce() -> String, value: f64) -> Result<f64, ModelError> {
    if value.is_finite() { Ok(value) } else { Err(ModelError::NotFinite { field: field(), value }) }
}

/// The closest of `candidates` to `name` by edit distance, if it is close enough to be a typo.
pub(crate) fn closest<'a>(name: &str, candidates: impl Iterator<Item = &'a str>) -> Option<String> {
    candidates
        .map(|c| (edit_distance(name, c), c))
        .filter(|(d, c)| *d <= 1 + c.len() / 4)
        .min_by_key(|(d, _)| *d)
        .map(|(_, c)| c.to_owned())
}

fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut diagonal = row[0];
        row[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let substitution = diagonal + usize::from(ca != cb);
            diagonal = row[j + 1];
            row[j + 1] = substitution.min(row[j] + 1).min(row[j + 1] + 1);
        }
    }
    row[b.len()]
}
