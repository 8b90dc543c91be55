//! The result files of the experiment commands, as typed records: what `calibrate` writes
//! and `evaluate` reads back, and the reports of `evaluate` and `servo-sim`. Each file
//! carries its `format` and `version`; a file of another format or a newer version is
//! refused on read with a message that says which.
//!
//! Angles are in degrees and lengths in the unit their names end with, as everywhere at the
//! edges of the product. Offsets are keyed by joint name.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use bodyschema_experiments::servo_experiment::ReachResult;
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The version of every result format written by this build.
pub const RESULT_VERSION: u32 = 2;

/// Offsets (or their spreads) by joint name, degrees.
pub type DegreesByJoint = BTreeMap<String, f64>;

/// A result file: its format name and the record's type.
pub trait ResultFile: Serialize + DeserializeOwned {
    /// The `format` field of files of this type.
    const FORMAT: &'static str;
    /// The format and version fields of the record.
    fn header(&self) -> (&str, u32);
}

/// `result.json` of `bodyschema calibrate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationResult {
    pub format: String,
    pub version: u32,
    /// The calibrated joints, in the filter's order.
    pub joints: Vec<String>,
    /// The offsets in force: the estimate (which one says `estimate`) when `state` is
    /// "converged", else the prior (zero offsets).
    pub offsets_deg: DegreesByJoint,
    /// "converged" (the estimate beat the prior on frames it was not fitted to, beyond the
    /// noise) or "not_converged" (the prior stays in force; `reason` says why).
    #[serde(default = "converged")]
    pub state: String,
    #[serde(default)]
    pub reason: Option<String>,
    /// The validation gate's evidence.
    #[serde(default)]
    pub validation: ValidationReport,
    /// What `offsets_deg` is: "online" (the online refinement's last estimate), "offline"
    /// (after the offline search and refinement) or "filter" (the filter's alone).
    pub estimate: String,
    /// The last estimate the calibration published frame by frame, before any offline pass:
    /// the online refinement's, or the filter's when the refinement is off.
    pub online_offsets_deg: DegreesByJoint,
    /// The particle filter's estimate after the last frame.
    pub filter_offsets_deg: DegreesByJoint,
    /// The estimate published after the last frame as a gRPC session publishes it
    /// (`CalibrationEstimate`): its offsets' spread, d̄ and the filter's confidence.
    #[serde(default)]
    pub published: Option<PublishedReport>,
    /// The online refinement after the last frame (none when it was off).
    pub online: Option<OnlineReport>,
    pub refine: Option<RefineReport>,
    pub search: Option<SearchReport>,
    /// The filter's weighted mean and spread after the last frame.
    pub mean_deg: DegreesByJoint,
    pub std_deg: DegreesByJoint,
    /// The filter's confidence in [0, 1] after the last frame.
    pub confidence: f64,
    pub frames_used: usize,
    pub frames_skipped: usize,
    pub adapter: String,
    pub settings: CalibrationSettingsReport,
    /// Wall time of the frames (the filter and the online refinement), per frame.
    pub seconds_per_frame: f64,
    /// Wall time of the whole command (seconds).
    pub seconds_total: f64,
    /// One entry per frame, in the set's order.
    pub history: Vec<FrameReport>,
}

fn converged() -> String {
    "converged".into()
}

/// The validation gate's evidence: validated frames, and the mean of prior d̄ − estimate d̄
/// over them with its standard error (pixels).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ValidationReport {
    pub frames: usize,
    pub gain_px: f64,
    pub noise_px: f64,
}

/// The estimate a calibration published after its last frame (before any offline pass).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PublishedReport {
    /// "online" or "filter".
    pub kind: String,
    /// "converged" or "not_converged", and why not.
    pub state: String,
    pub reason: Option<String>,
    /// In force: the estimate when converged, else the prior (zero offsets).
    pub offsets_deg: DegreesByJoint,
    /// The estimate, in force or not.
    pub candidate_offsets_deg: DegreesByJoint,
    /// Each offset's standard deviation; `std_source` says from what: "kept_frames" (the
    /// frames' disagreement: ±1.96 std is the 95 % interval), "search_spread" or "particles".
    pub std_deg: DegreesByJoint,
    #[serde(default)]
    pub std_source: String,
    pub chamfer_px: f64,
    pub confidence: f64,
    pub refine_generations: usize,
}

/// The settings a calibration ran with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationSettingsReport {
    pub particles: usize,
    pub cycles: usize,
    pub seed: u64,
    pub truncate_px: f64,
    pub truncate_start_px: f64,
    pub coarse_frames: usize,
    /// Canny's low and high thresholds.
    pub canny: [f64; 2],
    pub window: usize,
    pub window_spacing: usize,
    /// The filter scores at 1/this of the cameras' resolution.
    pub filter_downscale: u32,
    /// Kept frames scored per online generation once narrowed (0: no online refinement).
    pub online_frames: usize,
    pub online_population: usize,
    /// The same while the online search is wide.
    #[serde(default)]
    pub online_frames_wide: usize,
    #[serde(default)]
    pub online_population_wide: usize,
    /// The online refinement scores at 1/this of the resolution while its search is wide
    /// (1 in results from before it could).
    #[serde(default = "full_resolution")]
    pub online_wide_downscale: u32,
    /// Online generations per used frame once narrowed and while wide (0: not recorded).
    #[serde(default)]
    pub online_generations: usize,
    #[serde(default)]
    pub online_generations_wide: usize,
}

fn full_resolution() -> u32 {
    1
}

/// The online refinement's state after the last frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineReport {
    /// Generations run over the set.
    pub generations: usize,
    /// Frames the last generation scored.
    pub frames: usize,
    /// The estimate's charged d̄ on them (pixels).
    pub chamfer_px: f64,
    /// The search's spread at the end (degrees).
    pub step_deg: f64,
}

/// The refinement over the kept frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RefineReport {
    pub frames: usize,
    pub generations: usize,
    pub iterations: usize,
    pub start_chamfer_px: f64,
    pub chamfer_px: f64,
    pub seconds: f64,
}

/// The wide search over the kept frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SearchReport {
    pub offsets_deg: DegreesByJoint,
    pub generations: usize,
    pub chamfer_px: f64,
    /// The published estimate's d̄ (the online refinement's, else the filter's).
    pub estimate_chamfer_px: f64,
    /// The search's offsets fitted better and started the refinement.
    pub adopted: bool,
    pub seconds: f64,
}

/// The filter after one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    pub frame: usize,
    /// False when the hand was not visible enough and the frame changed nothing.
    pub used: bool,
    /// The filter's estimate, its spread and confidence, and its d̄ (none before the first estimate).
    pub offsets_deg: Option<Vec<f64>>,
    pub std_deg: Option<Vec<f64>>,
    pub confidence: Option<f64>,
    pub chamfer_px: Option<f64>,
    /// The online refinement's estimate after the frame, the one published (none before
    /// its first generation, or when it is off).
    pub online_offsets_deg: Option<Vec<f64>>,
    pub noise_deg: f64,
    /// The calibrated hand pose in the first camera.
    pub hand_in_camera: HandInCamera,
    /// Per camera, the fingertips projected before and after calibration.
    pub fingertips_px: BTreeMap<String, FingertipsPx>,
}

/// The hand pose in one camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandInCamera {
    pub camera: String,
    pub translation_m: [f64; 3],
    pub rotation_vector_rad: [f64; 3],
}

/// Fingertip pixels by fingertip link (none behind the camera).
pub type TipPixels = BTreeMap<String, Option<[f64; 2]>>;

/// One camera's fingertips before and after calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FingertipsPx {
    pub uncalibrated: TipPixels,
    pub calibrated: TipPixels,
}

/// The report of `bodyschema evaluate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvaluationReport {
    pub format: String,
    pub version: u32,
    /// The estimate scored: "online" (the last one published frame by frame), "offline"
    /// (after the offline pass) or "filter" (the filter's alone).
    pub estimate: String,
    /// The arm's joints.
    pub abs_error_deg: DegreesByJoint,
    /// The head parameters the set's truth or the result has (the result's 0 where it did
    /// not estimate one); empty when neither has any.
    #[serde(default)]
    pub head_abs_error_deg: DegreesByJoint,
    /// Per camera: the mean angle over the frames between its true orientation (in the
    /// profile's base frame, eye encoders' and mounting errors together) and the calibrated
    /// one; and with no offsets.
    #[serde(default)]
    pub camera_orientation_error_deg: DegreesByJoint,
    #[serde(default)]
    pub uncalibrated_camera_orientation_error_deg: DegreesByJoint,
    pub median_abs_error_deg: f64,
    pub max_abs_error_deg: f64,
    pub hand_position_error_mm: f64,
    pub uncalibrated_hand_position_error_mm: f64,
    pub fingertip_reprojection_px: f64,
    pub uncalibrated_fingertip_reprojection_px: f64,
    pub frames: usize,
    /// With `--score`: the charged d̄ over the set's images of the truth, the estimate and
    /// the prior (pixels).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chamfer_px: Option<ImageScores>,
}

/// How well offsets explain a set's images: charged d̄ (pixels) over all its frames.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ImageScores {
    pub truth: f64,
    pub estimate: f64,
    pub prior: f64,
}

/// The report of `bodyschema servo-sim`: the paper's Table I.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoSimReport {
    pub format: String,
    pub version: u32,
    pub seed: u64,
    pub open_loop_mm: ServoSummary,
    pub closed_loop_mm: ServoSummary,
    pub true_offsets_deg: DegreesByJoint,
    pub final_offsets_deg: DegreesByJoint,
    pub box_size_m: [f64; 3],
    pub particles: usize,
    pub warmup_frames: usize,
    pub adapter: String,
    pub seconds: f64,
}

/// Fingertip errors (mm) of every reach, and the mean and standard deviation of their means.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ServoSummary {
    pub poses: Vec<PoseError>,
    pub mean: f64,
    pub std: f64,
}

/// One reach's fingertip errors (mm) and how it ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseError {
    pub thumb: f64,
    pub index: f64,
    pub mean: f64,
    pub steps: usize,
    pub converged: bool,
}

impl ServoSummary {
    pub fn of(reaches: &[ReachResult]) -> ServoSummary {
        let means: Vec<f64> = reaches.iter().map(ReachResult::mean_mm).collect();
        let (mean, std) = mean_std(&means);
        let poses = reaches
            .iter()
            .map(|r| PoseError {
                thumb: r.thumb_mm,
                index: r.index_mm,
                mean: r.mean_mm(),
                steps: r.steps,
                converged: r.converged,
            })
            .collect();
        ServoSummary { poses, mean, std }
    }
}

/// The mean and the (population) standard deviation.
pub fn mean_std(values: &[f64]) -> (f64, f64) {
    let n = values.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / n;
    (mean, (values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt())
}

macro_rules! result_file {
    ($type:ty, $format:literal) => {
        impl ResultFile for $type {
            const FORMAT: &'static str = $format;
            fn header(&self) -> (&str, u32) {
                (&self.format, self.version)
            }
        }
    };
}

result_file!(CalibrationResult, "bodyschema-calibration-result");
result_file!(EvaluationReport, "bodyschema-evaluation");
result_file!(ServoSimReport, "bodyschema-servo-sim");

/// The `format` and `version` fields of a new record of type `T`.
pub fn header<T: ResultFile>() -> (String, u32) {
    (T::FORMAT.to_owned(), RESULT_VERSION)
}

/// Writes pretty JSON to `path` ("-" for stdout).
pub fn write_json(path: &Path, value: &impl Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value)? + "\n";
    if path == Path::new("-") {
        print!("{text}");
        return Ok(());
    }
    std::fs::write(path, text).with_context(|| format!("cannot write {}", path.display()))
}

/// Prints an experiment's figures beside the acceptance's targets: one row per (field of
/// `report`, target text), the field's value read from its JSON.
pub fn print_figures(report: &impl Serialize, targets: &[(&str, &str)]) {
    let value = serde_json::to_value(report).unwrap_or_default();
    let width = targets.iter().map(|(name, _)| name.len()).max().unwrap_or(6).max(6) + 2;
    println!("{:<width$} {:>12} {:>10}", "figure", "measured", "target");
    for (name, target) in targets {
        let measured = value.get(*name).and_then(|v| v.as_f64()).map_or("—".to_owned(), |v| format!("{v:.4}"));
        println!("{name:<width$} {measured:>12} {target:>10}");
    }
}

/// Writes an experiment's `report` as JSON to `path` with the fields every benchmark file
/// carries: `benchmark` (its name), `machine`, and `extra`'s fields (the seed, the arm, …).
pub fn write_benchmark(
    path: &Path,
    report: &impl Serialize,
    benchmark: &str,
    machine: &str,
    extra: serde_json::Value,
) -> Result<()> {
    let mut value = serde_json::to_value(report)?;
    value["benchmark"] = serde_json::json!(benchmark);
    value["machine"] = serde_json::json!(machine);
    if let (Some(fields), Some(extra)) = (value.as_object_mut(), extra.as_object()) {
        fields.extend(extra.clone());
    }
    write_json(path, &value)
}

/// Reads a result file, checking its format and version.
pub fn read<T: ResultFile>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let header: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("{} is not JSON", path.display()))?;
    let format = header.get("format").and_then(|f| f.as_str()).unwrap_or("");
    if format != T::FORMAT {
        bail!("{}: not a {} file (its format is '{format}')", path.display(), T::FORMAT);
    }
    let version = header.get("version").and_then(|v| v.as_u64()).unwrap_or(0);
    if version == 0 || version > u64::from(RESULT_VERSION) {
        bail!(
            "{}: version {version} of {}; this build reads version {RESULT_VERSION} (a newer bodyschema wrote it?)",
            path.display(),
            T::FORMAT
        );
    }
    let record: T = serde_json::from_value(header).with_context(|| format!("{}: {}", path.display(), T::FORMAT))?;
    debug_assert_eq!(record.header().0, T::FORMAT);
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn evaluation() -> EvaluationReport {
        let (format, version) = header::<EvaluationReport>();
        EvaluationReport {
            format,
            version,
            abs_error_deg: BTreeMap::from([("r_elbow".to_owned(), 0.25)]),
            median_abs_error_deg: 0.25,
            max_abs_error_deg: 0.25,
            hand_position_error_mm: 1.5,
            uncalibrated_hand_position_error_mm: 40.0,
            fingertip_reprojection_px: 0.5,
            uncalibrated_fingertip_reprojection_px: 9.0,
            frames: 3,
            estimate: "online".into(),
            head_abs_error_deg: BTreeMap::from([("left_camera_rx".to_owned(), 0.1)]),
            camera_orientation_error_deg: BTreeMap::from([("left".to_owned(), 0.2)]),
            uncalibrated_camera_orientation_error_deg: BTreeMap::from([("left".to_owned(), 1.0)]),
            chamfer_px: Some(ImageScores { truth: 1.2, estimate: 1.3, prior: 4.0 }),
        }
    }

    #[test]
    fn a_result_file_reads_back_as_written_and_others_are_refused_by_name() {
        let dir = tempfile::tempdir().expect("dir");
        let path = dir.path().join("evaluation.json");
        write_json(&path, &evaluation()).expect("write");
        assert_eq!(read::<EvaluationReport>(&path).expect("read"), evaluation());
        let error = read::<CalibrationResult>(&path).expect_err("another format").to_string();
        assert!(error.contains("bodyschema-calibration-result") && error.contains("bodyschema-evaluation"), "{error}");
        let newer = EvaluationReport { version: RESULT_VERSION + 1, ..evaluation() };
        write_json(&path, &newer).expect("write");
        let error = read::<EvaluationReport>(&path).expect_err("newer").to_string();
        assert!(error.contains(&format!("version {}", RESULT_VERSION + 1)), "{error}");
        std::fs::write(&path, "{").expect("write");
        assert!(read::<EvaluationReport>(&path).expect_err("not JSON").to_string().contains("not JSON"));
    }
}
