//! One frame of a recorded set as every reader gives it: its time, its encoder readings and
//! its image files.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// One line of `frames.jsonl`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameRecord {
    pub index: usize,
    pub timestamp: f64,
    /// Encoder readings per port, degrees.
    pub encoders: BTreeMap<String, Vec<f64>>,
    /// Image file per camera, relative to the set.
    pub images: BTreeMap<String, String>,
}
