//! The one error type of the robot model: every variant names the file, link, joint or
//! field at fault, so a user can fix the input without reading code.

use std::path::PathBuf;

/// An error of the robot model: loading a URDF, its meshes or a profile, or a bad argument.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    /// A file cannot be read; the path names it.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid URDF XML; the message says why.
    #[error("{}: not a valid URDF: {message}", path.display())]
    MalformedUrdf {
        /// The URDF file.
        path: PathBuf,
        /// What the parser found wrong.
        message: String,
    },
    /// The robot description or encoder mapping is inconsistent; the message says what.
    #[error("{}: {message}", path.display())]
    Structure {
        /// The URDF file, or the encoder port whose coupling is at fault.
        path: PathBuf,
        /// What is inconsistent.
        message: String,
    },
    /// A joint of the URDF is unusable (unknown link, bad origin, axis, type or limits).
    #[error("{}: joint '{joint}': {message}", path.display())]
    InvalidJoint {
        /// The URDF file.
        path: PathBuf,
        /// The joint's name.
        joint: String,
        /// What is wrong with it.
        message: String,
    },
    /// A link's visual mesh cannot be found, read or scaled; the reason says why.
    #[error("{}: link '{link}': mesh '{filename}': {reason}", urdf.display())]
    Mesh {
        /// The URDF file.
        urdf: PathBuf,
        /// The link whose visual it is.
        link: String,
        /// The mesh file name as the URDF gives it (`<visual>` for a bad origin).
        filename: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// A value of a settings file (a robot profile) that cannot work; `key` names it.
    #[error("{key}: {message}")]
    Invalid {
        /// Where the value is, e.g. `arms[0].hand`.
        key: String,
        /// What is wrong with it.
        message: String,
    },
    /// A joint value that measured encoders (couplings applied) put out of all reach.
    #[error("joint '{joint}' comes out at {value} (not finite or beyond ±{})", crate::MAX_JOINT_VALUE)]
    JointOutOfRange {
        /// The joint.
        joint: String,
        /// Its value (radians or metres).
        value: f64,
    },
    /// The profile has no arm of this name.
    #[error("unknown arm '{name}' (the profile's arms: {known})")]
    UnknownArm {
        /// The name asked for.
        name: String,
        /// The profile's arms.
        known: String,
    },
    /// No link of the robot has this name.
    #[error(
        "unknown link '{name}'{} (the robot has {count} links; `bodyschema model info` lists them)",
        suggestion_text(.suggestion)
    )]
    UnknownLink {
        /// The name asked for.
        name: String,
        /// Number of links the robot has.
        count: usize,
        /// A link with a close name, if any.
        suggestion: Option<String>,
    },
    /// No moving joint has this name; the suggestion is a close name, if any.
    #[error("unknown joint '{name}'{}", suggestion_text(.suggestion))]
    UnknownJoint {
        /// The name asked for.
        name: String,
        /// A moving joint with a close name, if any.
        suggestion: Option<String>,
    },
    /// The joint is fixed, so it has no position in `q`.
    #[error("joint '{name}' is fixed and has no position")]
    FixedJoint {
        /// The joint's name.
        name: String,
    },
    /// A list names the same joint twice.
    #[error("joint '{name}' is listed twice")]
    DuplicateJoint {
        /// The joint's name.
        name: String,
    },
    /// The joint is not on the chain, so it does not move what `moved` names.
    #[error("joint '{name}' does not move {moved}")]
    JointOffChain {
        /// The joint's name.
        name: String,
        /// What the chain moves.
        moved: String,
    },
    /// A list has the wrong number of values.
    #[error("{what}: expected {expected} values, got {got}")]
    Length {
        /// What the values are for.
        what: String,
        /// Number of values needed.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
    /// A value is not a finite number (or, for a camera's size or focal length, not above 0).
    #[error("{field} is not a finite number ({value})")]
    NotFinite {
        /// What the value is.
        field: String,
        /// The value given.
        value: f64,
    },
    /// The robot profile cannot be read or does not fit the robot; the message says why.
    #[error("{}: {message}", path.display())]
    Profile {
        /// The profile file (`<profile>` for one not read from a file).
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// No encoder port of the profile has this name.
    #[error("unknown encoder port '{name}' (known: {known})")]
    UnknownPort {
        /// The name asked for.
        name: String,
        /// The profile's ports, comma-separated.
        known: String,
    },
    /// No camera of the profile has this name.
    #[error("unknown camera '{name}' (known: {known})")]
    UnknownCamera {
        /// The name asked for.
        name: String,
        /// The profile's cameras, comma-separated.
        known: String,
    },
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
