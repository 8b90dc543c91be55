//! The frame window: earlier frames the hand was seen in, scored with the newest one.

use bodyschema_renderer::DistanceImage;

use super::FilterError;
use crate::vision::EdgeMap;

/// One frame as the filter scores it: the measured joints and a distance image per camera.
#[derive(Debug, Clone)]
pub struct WindowFrame {
    /// The measured joint positions, every robot variable, before offsets (radians or metres).
    pub measured: Vec<f64>,
    /// One distance image per camera, in the cameras' order.
    pub distances: Vec<DistanceImage>,
    /// The edge maps the distances were computed from (empty when not known): what a saved
    /// calibration stores of the frame.
    pub edges: Vec<EdgeMap>,
}

/// Earlier frames in which the hand was seen, scored together with the newest one. One arm
/// pose leaves some offsets nearly unseen (a wrist roll barely moves the outline), and
/// clutter that happens to fit one pose rarely fits another: poses several frames apart pin
/// the offsets down where one pose cannot, so the window keeps the used frames `spacing`,
/// 2·`spacing`, … frames back.
#[derive(Debug, Clone)]
pub struct FrameWindow {
    slots: usize,
    spacing: usize,
    /// The used frames, newest first, as many as the oldest slot reaches back.
    recent: std::collections::VecDeque<WindowFrame>,
}

impl FrameWindow {
    /// A window of `slots` frames, the newest included (1: the newest frame alone), the
    /// earlier ones `spacing` used frames apart.
    pub fn new(slots: usize, spacing: usize) -> Result<FrameWindow, FilterError> {
        if slots == 0 || spacing == 0 {
            return Err(FilterError::Config(format!(
                "the frame window needs at least 1 slot and a spacing of at least 1, got {slots} and {spacing}"
            )));
        }
        Ok(FrameWindow { slots, spacing, recent: std::collections::VecDeque::new() })
    }

    /// Number of frames scored together, the newest included.
    pub fn slots(&self) -> usize {
        self.slots
    }

    /// The frames to score with `newest`: it first, then the kept frames `spacing` apart,
    /// newest first. Until enough frames are kept, `newest` fills the remaining slots, so
    /// the renderer always sees the same number of views.
    pub fn with_newest<'a>(&'a self, newest: &'a WindowFrame) -> Vec<&'a WindowFrame> {
        let earlier = (1..self.slots).filter_map(|k| self.recent.get(k * self.spacing - 1));
        let mut frames: Vec<&WindowFrame> = std::iter::once(newest).chain(earlier).collect();
        frames.resize(self.slots, newest);
        frames
    }

    /// Keeps a frame the filter used, forgetting those beyond the oldest slot.
    pub fn push(&mut self, frame: WindowFrame) {
        self.recent.push_front(frame);
        self.recent.truncate((self.slots - 1) * self.spacing);
    }

    /// The frames kept, newest first.
    pub fn recent(&self) -> impl Iterator<Item = &WindowFrame> {
        self.recent.iter()
    }
}
#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_window_keeps_frames_spacing_apart_and_pads_with_the_newest() {
        let frame = |i: usize| WindowFrame {
            measured: vec![i as f64],
            distances: vec![DistanceImage::new(1, 1, vec![0.0]).expect("image")],
            edges: Vec::new(),
        };
        let mut window = FrameWindow::new(3, 2).expect("window");
        let ids = |window: &FrameWindow, newest: &WindowFrame| -> Vec<f64> {
            window.with_newest(newest).iter().map(|f| f.measured[0]).collect()
        };
        assert_eq!(ids(&window, &frame(0)), [0.0, 0.0, 0.0], "padded with the newest");
        for i in 0..5 {
            window.push(frame(i));
        }
        // Kept: 4 3 2 1 (newest first); slots reach back 2 and 4 used frames.
        assert_eq!(ids(&window, &frame(5)), [5.0, 3.0, 1.0]);
        assert!(FrameWindow::new(0, 1).is_err() && FrameWindow::new(2, 0).is_err());
    }
}
