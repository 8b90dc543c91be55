//! A calibration as it runs, per frame and per camera (entity paths under the view's root):
//!
//! | path | what |
//! |---|---|
//! | `cameras/<camera>` | the camera image in gray, as the calibration sees it (its children are drawn over it) |
//! | `cameras/<camera>/edges` | its edges, the ones the score measures distances to (blue points) |
//! | `cameras/<camera>/model/uncalibrated`, `…/calibrated` | the model's outline at the encoders' angles (red) and with the estimate now published (green) |
//! | `particles/<joint>` | the particle cloud's histogram of the joint's offset (degrees) |
//! | `estimate/<joint>` | the published offset and its 95 % interval (degrees), over time |
//! | `score/chamfer_px`, `filter/noise_deg`, `filter/confidence`, `frames/used` | the filter's state |
//! | `hand/uncalibrated`, `hand/calibrated`, `hand/truth` | the hand in the first camera's frame (m); truth only for simulated sets |
//! | `log` | frames skipped and why, the final state |
//! | `result` | the final state and reason (a text document) |
//!
//! Images, edges and outlines may be thinned to at most one frame per interval (the
//! server's `--viewer` limit); the scalars are logged for every frame.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Result;
use bodyschema_calib::estimation::{Calibrator, FrameOutcome};
use bodyschema_calib::vision::{EdgeMap, Image8};
use bodyschema_model::{Camera, HandGeometry, JointOffsets, PartSet};
use bodyschema_renderer::Gpu;

use super::LiveView;
use crate::overlay::{AFTER, BEFORE, IMAGE_EDGES, ModelOutlines};

/// The hand's marker in 3-D, in screen points (a size in metres would hide a path of
/// millimetres).
fn hand_radius() -> rerun::Radius {
    rerun::Radius::new_ui_points(6.0)
}

/// Points of the hand's path drawn at most (the latest ones).
const HAND_PATH_POINTS: usize = 300;

/// Bins of a joint's particle histogram.
const HISTOGRAM_BINS: usize = 24;

/// One frame as the calibration saw it.
#[derive(Debug, Clone, Copy)]
pub struct ViewedFrame<'a> {
    pub index: u64,
    pub time_s: f64,
    pub images: &'a [Image8],
    pub edges: &'a [EdgeMap],
    /// The joint positions the encoders gave (radians or metres, the model's variables).
    pub measured: &'a [f64],
    pub outcome: &'a FrameOutcome,
}

/// Logs a calibration: the model's outlines need a renderer of their own.
#[derive(Debug)]
pub struct CalibrationView {
    view: LiveView,
    geometry: HandGeometry,
    outlines: ModelOutlines,
    parts: PartSet,
    offsets: JointOffsets,
    cameras: Vec<String>,
    truth: Option<Vec<f64>>,
    /// Pictures at most once per this interval (`None`: every frame).
    picture_interval: Option<Duration>,
    last_picture: Option<Instant>,
    hand_path: Vec<[f32; 3]>,
}

impl CalibrationView {
    pub fn new(
        view: LiveView,
        gpu: Arc<Gpu>,
        parts: &PartSet,
        cameras: &[Camera],
        geometry: HandGeometry,
        offsets: JointOffsets,
    ) -> Result<CalibrationView> {
        let outlines = ModelOutlines::new(gpu, parts, cameras)?;
        let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
        for joint in offsets.names() {
            view.log_static(
                &format!("estimate/{joint}"),
                &rerun::SeriesLines::new().with_names(["estimate", "95 % low", "95 % high"]).with_colors([
                    [64, 255, 96],
                    [140, 140, 140],
                    [140, 140, 140],
                ]),
            );
        }
        Ok(CalibrationView {
            view,
            geometry,
            outlines,
            parts: parts.clone(),
            offsets,
            cameras: names,
            truth: None,
            picture_interval: None,
            last_picture: None,
            hand_path: Vec::new(),
        })
    }

    /// The true offsets (radians), for simulated sets: the hand where it really is. The
    /// calibration never sees them.
    pub fn with_truth(mut self, truth: Vec<f64>) -> CalibrationView {
        self.truth = Some(truth);
        self
    }

    /// Pictures (images, edges, outlines) at most once per `interval`.
    pub fn with_picture_interval(mut self, interval: Duration) -> CalibrationView {
        self.picture_interval = Some(interval);
        self
    }

    /// Logs `frame` after the calibrator has observed it.
    pub fn frame(&mut self, frame: ViewedFrame<'_>, calibrator: &Calibrator) -> Result<()> {
        self.view.at_frame(frame.index, frame.time_s);
        let zero = vec![0.0; self.offsets.len()];
        let published = calibrator.published_offsets().unwrap_or(&zero);
        let mut calibrated = frame.measured.to_vec();
        self.offsets.apply(&mut calibrated, published)?;
        if self.pictures_due() {
            let view = &self.view;
            let outlines = self.outlines.render(&self.parts, &[frame.measured, &calibrated])?;
            for (c, name) in self.cameras.iter().enumerate() {
                let Some(image) = frame.images.get(c) else { continue };
                view.log(&format!("cameras/{name}"), &image_archetype(image));
                if let Some(mask) = frame.edges.get(c).and_then(|e| e.to_mask()) {
                    view.log(&format!("cameras/{name}/edges"), &mask_points(&mask, image.width, IMAGE_EDGES));
                }
                for (layer, colour, mask) in
                    [("uncalibrated", BEFORE, &outlines[0][c]), ("calibrated", AFTER, &outlines[1][c])]
                {
                    view.log(&format!("cameras/{name}/model/{layer}"), &mask_points(mask, image.width, colour));
                }
            }
        }
        self.log_filter(frame, calibrator, published);
        self.log_hand(frame.measured, &calibrated)?;
        if !frame.outcome.used {
            self.view.text(
                rerun::TextLogLevel::WARN,
                format!(
                    "frame {} skipped: the hand is not visible enough ({:.0} model edge pixels)",
                    frame.index, frame.outcome.best_edge_pixels
                ),
            );
        }
        Ok(())
    }

    /// The calibration's end: `state` (`converged` or `not_converged`) and its reason.
    pub fn finish(&self, state: &str, reason: Option<&str>) {
        let text = match reason {
            Some(reason) => format!("{state}: {reason}"),
            None => state.to_owned(),
        };
        let level = if reason.is_some() { rerun::TextLogLevel::WARN } else { rerun::TextLogLevel::INFO };
        self.view.text(level, format!("calibration ended: {text}"));
        self.view
            .log("result", &rerun::TextDocument::new(format!("state: {state}\nreason: {}", reason.unwrap_or("-"))));
        self.view.flush();
    }

    fn pictures_due(&mut self) -> bool {
        let Some(interval) = self.picture_interval else { return true };
        let now = Instant::now();
        if self.last_picture.is_some_and(|last| now.duration_since(last) < interval) {
            return false;
        }
        self.last_picture = Some(now);
        true
    }

    fn log_filter(&self, frame: ViewedFrame<'_>, calibrator: &Calibrator, published: &[f64]) {
        let view = &self.view;
        view.log("frames/used", &rerun::Scalars::single(if frame.outcome.used { 1.0 } else { 0.0 }));
        view.log("filter/noise_deg", &rerun::Scalars::single(frame.outcome.noise_deg));
        let Some(estimate) = calibrator.estimate() else { return };
        view.log("filter/confidence", &rerun::Scalars::single(estimate.confidence));
        view.log("score/chamfer_px", &rerun::Scalars::single(estimate.chamfer_px));
        let joints = self.offsets.len();
        let particles = calibrator.filter().particles();
        for (j, joint) in self.offsets.names().iter().enumerate() {
            let (offset, std) = (published[j].to_degrees(), estimate.std[j].to_degrees());
            view.log(
                &format!("estimate/{joint}"),
                &rerun::Scalars::new([offset, offset - 1.96 * std, offset + 1.96 * std]),
            );
            let values: Vec<f64> = particles.iter().skip(j).step_by(joints.max(1)).map(|v| v.to_degrees()).collect();
            let (centres, counts) = histogram(&values, HISTOGRAM_BINS);
            view.log(&format!("particles/{joint}"), &rerun::BarChart::new(counts).with_abscissa(centres));
        }
    }

    fn log_hand(&mut self, measured: &[f64], calibrated: &[f64]) -> Result<()> {
        let position = |q: &[f64]| -> Result<[f32; 3]> {
            let views = self.geometry.views(q)?;
            let t = views.first().map(|v| v.camera_from_hand.translation.vector).unwrap_or_default();
            Ok([t.x as f32, t.y as f32, t.z as f32])
        };
        let (before, after) = (position(measured)?, position(calibrated)?);
        self.view.log(
            "hand/uncalibrated",
            &rerun::Points3D::new([before]).with_colors([BEFORE]).with_radii([hand_radius()]),
        );
        self.view
            .log("hand/calibrated", &rerun::Points3D::new([after]).with_colors([AFTER]).with_radii([hand_radius()]));
        // A server session may run for hours: the path shown is the latest stretch of it.
        if self.hand_path.len() == HAND_PATH_POINTS {
            self.hand_path.remove(0);
        }
        self.hand_path.push(after);
        self.view.log("hand/calibrated_path", &rerun::LineStrips3D::new([self.hand_path.clone()]).with_colors([AFTER]));
        if let Some(truth) = &self.truth {
            let mut q = measured.to_vec();
            self.offsets.apply(&mut q, truth)?;
            let at = position(&q)?;
            self.view.log(
                "hand/truth",
                &rerun::Points3D::new([at]).with_colors([[255, 255, 255]]).with_radii([hand_radius()]),
            );
        }
        Ok(())
    }
}

/// The image in gray, as the calibration sees it (a third of an RGB picture's bytes).
pub(super) fn image_archetype(image: &Image8) -> rerun::Image {
    rerun::Image::from_l8(image.to_gray(), [image.width, image.height])
}

/// The non-zero pixels of a mask `width` wide as points at the pixels' centres.
fn mask_points(mask: &[u8], width: u32, colour: [u8; 3]) -> rerun::Points2D {
    rerun::Points2D::new(mask_pixels(mask, width)).with_colors([colour]).with_radii([0.5])
}

/// The centres of the non-zero pixels of a mask `width` wide.
fn mask_pixels(mask: &[u8], width: u32) -> Vec<[f32; 2]> {
    let width = width.max(1) as usize;
    mask.iter()
        .enumerate()
        .filter(|(_, v)| **v > 0)
        .map(|(i, _)| [(i % width) as f32 + 0.5, (i / width) as f32 + 0.5])
        .collect()
}

/// Bin centres and counts of `values` over their own range in `bins` bins.
fn histogram(values: &[f64], bins: usize) -> (Vec<f64>, Vec<f64>) {
    let (lo, hi) = values.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(l, h), v| (l.min(*v), h.max(*v)));
    if !(lo.is_finite() && hi.is_finite()) || bins == 0 {
        return (Vec::new(), Vec::new());
    }
    // A cloud collapsed to one value still gets a bin of some width around it.
    let width = ((hi - lo) / bins as f64).max(1e-6);
    let mut counts = vec![0.0; bins];
    for v in values {
        counts[(((v - lo) / width) as usize).min(bins - 1)] += 1.0;
    }
    let centres = (0..bins).map(|b| lo + (b as f64 + 0.5) * width).collect();
    (centres, counts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_counts_every_value_once_within_its_range() {
        let values = [-2.0, -1.0, 0.0, 0.0, 3.0];
        let (centres, counts) = histogram(&values, 5);
        assert_eq!(counts.iter().sum::<f64>(), 5.0);
        assert_eq!(counts[4], 1.0, "the largest value lands in the last bin");
        assert!((centres[0] - (-2.0 + 0.5)).abs() < 1e-12);
        let (_, same) = histogram(&[1.0, 1.0], 3);
        assert_eq!(same.iter().sum::<f64>(), 2.0, "a collapsed cloud keeps its count");
        assert!(histogram(&[], 4).0.is_empty());
    }

    #[test]
    fn mask_points_sit_at_the_pixel_centres() {
        let mask = [0, 255, 0, 0, 0, 7];
        // 3 wide: (1, 0) and (2, 1).
        assert_eq!(mask_pixels(&mask, 3), vec![[1.5, 0.5], [2.5, 1.5]]);
    }
}
