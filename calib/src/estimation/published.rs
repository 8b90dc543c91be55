//! The estimate a calibration publishes after each frame — the one the CLI writes, a gRPC
//! session answers with and stores, servoing corrects the arm with — assembled in one place.

use super::{CalibrationState, Calibrator, Estimate, Verdict};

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

/// Where a published estimate's standard deviations come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StdSource {
    /// The sandwich intervals over the kept frames: the 95 % interval is ±1.96 std.
    KeptFrames,
    /// The online refinement's search spread (before the first intervals): a step size, not
    /// an uncertainty.
    SearchSpread,
    /// The particle cloud's spread.
    Particles,
}

impl StdSource {
    /// The name result files use.
    pub fn name(self) -> &'static str {
        match self {
            StdSource::KeptFrames => "kept_frames",
            StdSource::SearchSpread => "search_spread",
            StdSource::Particles => "particles",
        }
    }
}

/// What a calibration publishes now.
#[derive(Debug, Clone, PartialEq)]
pub struct PublishedEstimate {
    /// Which estimator the offsets come from.
    pub kind: PublishedKind,
    /// The offsets in force (radians), one per calibrated joint: the estimate once the
    /// validation gate passed it (`verdict.state` converged), else the prior (zero offsets);
    /// empty before the first used frame.
    pub offsets: Vec<f64>,
    /// The calibration's estimate, whether in force or not.
    pub candidate: Vec<f64>,
    /// The validation gate's verdict on `candidate`.
    pub verdict: Verdict,
    /// Each offset's standard deviation (radians): from the kept frames' disagreement
    /// ([`Calibrator::intervals`]) once computed, else the refinement's search spread or the
    /// particle cloud's (`std_source` says which).
    pub std: Vec<f64>,
    /// Where `std` comes from.
    pub std_source: StdSource,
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
    /// the filter's before, in force once the validation gate passed it.
    pub fn published(&self) -> PublishedEstimate {
        let filter = self.estimate().cloned();
        let online = self.online_estimate();
        let (kind, offsets, (std, std_source), chamfer_px) = match (online, &filter) {
            (Some(o), _) => {
                let std = match self.intervals() {
                    Some(i) => (i.to_vec(), StdSource::KeptFrames),
                    None => (o.spread.clone(), StdSource::SearchSpread),
                };
                (PublishedKind::Online, o.offsets.clone(), std, o.chamfer_px)
            }
            (None, Some(f)) => {
                (PublishedKind::Filter, f.offsets.clone(), (f.std.clone(), StdSource::Particles), f.chamfer_px)
            }
            (None, None) => (PublishedKind::Filter, Vec::new(), (Vec::new(), StdSource::Particles), 0.0),
        };
        let verdict = self.verdict();
        let in_force = match verdict.state {
            CalibrationState::Converged => offsets.clone(),
            CalibrationState::NotConverged => vec![0.0; offsets.len()],
        };
        PublishedEstimate {
            kind,
            offsets: in_force,
            candidate: offsets,
            verdict,
            std,
            std_source,
            chamfer_px,
            confidence: filter.as_ref().map_or(0.0, |f| f.confidence),
            refine_generations: online.map_or(0, |o| o.generations),
            filter,
        }
    }
}
