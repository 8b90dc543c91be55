//! The estimate a calibration publishes after each frame — the one the CLI writes, a gRPC
//! session answers with and stores, servoing corrects the arm with — assembled in one place.

use super::{Calibrator, Estimate};

/// Which estimator the published offsets come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PublishedKind {
    /// The particle filter's (before the online refinement has run, or with it off).
    Filter,
    /// The online refinement's, over the frames kept across the run.
    Online,
}

impl PublishedKind {
    /// The name result files use.
    pub fn name(self) -> &'static str {
        match self {
            PublishedKind::Filter => "filter",
            PublishedKind::Online => "online",
        }
    }
}

/// What a calibration publishes now.
#[derive(Debug, Clone, PartialEq)]
pub struct PublishedEstimate {
    /// Which estimator the offsets come from.
    pub kind: PublishedKind,
    /// The offsets (radians), one per calibrated joint; empty before the first used frame.
    pub offsets: Vec<f64>,
    /// Each offset's spread (radians): the refinement's search spread or the particle cloud's.
    pub std: Vec<f64>,
    /// d̄ of the estimate (pixels): over the frames the refinement's last generation scored,
    /// or over the filter's last window.
    pub chamfer_px: f64,
    /// The filter's confidence in [0, 1] (0 before the first used frame).
    pub confidence: f64,
    /// The filter's estimate, whichever the published one is.
    pub filter: Option<Estimate>,
    /// Generations the online refinement has run.
    pub refine_generations: usize,
}

impl Calibrator {
    /// The estimate this calibration publishes now: the online refinement's once it has run,
    /// the filter's before.
    pub fn published(&self) -> PublishedEstimate {
        let filter = self.estimate().cloned();
        let online = self.online_estimate();
        let (kind, offsets, std, chamfer_px) = match (online, &filter) {
            (Some(o), _) => (PublishedKind::Online, o.offsets.clone(), o.spread.clone(), o.chamfer_px),
            (None, Some(f)) => (PublishedKind::Filter, f.offsets.clone(), f.std.clone(), f.chamfer_px),
            (None, None) => (PublishedKind::Filter, Vec::new(), Vec::new(), 0.0),
        };
        PublishedEstimate {
            kind,
            offsets,
            std,
            chamfer_px,
            confidence: filter.as_ref().map_or(0.0, |f| f.confidence),
            refine_generations: online.map_or(0, |o| o.generations),
            filter,
        }
    }
}
