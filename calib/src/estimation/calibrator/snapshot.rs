//! A calibrator's one save format: the filter, the online refinement and the frames they
//! score (their edge maps; the distances are computed again), so a session restarted from
//! it goes on exactly as it would have.

use serde::{Deserialize, Serialize};

use super::{Calibrator, CalibratorError, FrameEdges, Result};
use crate::estimation::Validation;
use crate::estimation::{FilterSnapshot, OnlineSnapshot, ParticleFilter, WindowFrame};
use crate::vision::EdgeMap;

/// A frame as saved: the measured joints and each camera's edge map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SavedFrame {
    /// The measured joint positions, every robot variable (radians or metres).
    pub measured: Vec<f64>,
    /// Each camera's edges.
    pub edges: Vec<EdgeMap>,
}

/// A calibrator's whole state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibratorSnapshot {
    /// The particle filter.
    pub filter: FilterSnapshot,
    /// The online refinement.
    pub online: OnlineSnapshot,
    /// Every this many used frames one is kept (it doubles as the kept frames are thinned).
    pub keep_every: usize,
    /// The window's earlier frames, newest first.
    pub window: Vec<SavedFrame>,
    /// The kept frames, oldest first.
    pub kept: Vec<SavedFrame>,
    /// The validation gate's evidence (none in states saved before the gate).
    #[serde(default)]
    pub validation: Validation,
    /// The intervals as last updated (none in states saved before them).
    #[serde(default)]
    pub intervals: Option<Vec<f64>>,
}

fn saved(frame: &WindowFrame) -> SavedFrame {
    SavedFrame { measured: frame.measured.clone(), edges: frame.edges.clone() }
}

impl Calibrator {
    /// The whole state, for saving (see [`Calibrator::restore`]).
    pub fn snapshot(&self) -> CalibratorSnapshot {
        CalibratorSnapshot {
            filter: self.filter.snapshot(),
            online: self.online.snapshot(),
            keep_every: self.keep_every,
            window: self.window.recent().map(saved).collect(),
            kept: self.kept.iter().map(saved).collect(),
            validation: self.validation.clone(),
            intervals: self.intervals.clone(),
        }
    }

    /// The state as JSON: the [`CalibratorSnapshot`].
    pub fn to_json(&self) -> Result<String> {
        serde_json::to_string(&self.snapshot()).map_err(|e| CalibratorError::Input(format!("calibrator state: {e}")))
    }

    /// Goes on from a state saved with [`Calibrator::to_json`] by a calibrator with the same
    /// settings, joints and cameras (after a restart): the next frames give the estimates
    /// the saved calibrator would have given. Nothing changes when it fails.
    pub fn restore(&mut self, json: &str) -> Result<()> {
        let snapshot: CalibratorSnapshot =
            serde_json::from_str(json).map_err(|e| CalibratorError::Input(format!("calibrator state: {e}")))?;
        let filter = ParticleFilter::restore(snapshot.filter)?;
        if filter.config().particles != self.settings.filter.particles || filter.joints() != self.offsets.len() {
            return Err(CalibratorError::Input(format!(
                "the saved state has {} particles of {} joints, the session {} of {}",
                filter.config().particles,
                filter.joints(),
                self.settings.filter.particles,
                self.offsets.len()
            )));
        }
        if filter.prior_scale() != self.filter.prior_scale() {
            return Err(CalibratorError::Input(format!(
                "the saved state's prior scales {:?} are not the session's {:?}",
                filter.prior_scale(),
                self.filter.prior_scale()
            )));
        }
        let mut online = self.online.clone();
        online.restore(snapshot.online, self.offsets.len())?;
        let frame = |saved: SavedFrame| -> Result<(WindowFrame, WindowFrame)> {
            let distances = self.distances_of(&saved.edges)?;
            self.window_frames(saved.measured, FrameEdges { edges: saved.edges, distances })
        };
        let mut window = super::prior(&self.settings, filter.prior_scale())?.1;
        // Pushed oldest first, so the newest ends up in front.
        for saved in snapshot.window.into_iter().rev() {
            window.push(frame(saved)?.1);
        }
        let kept = snapshot.kept.into_iter().map(|s| Ok(frame(s)?.0)).collect::<Result<Vec<_>>>()?;
        if snapshot.keep_every == 0 && !kept.is_empty() {
            return Err(CalibratorError::Input("calibrator state: frames kept with keep_every 0".into()));
        }
        if snapshot.validation.frames().len() > self.settings.validation.frames.max(1) {
            return Err(CalibratorError::Input("calibrator state: more validated frames than the gate keeps".into()));
        }
        if snapshot
            .intervals
            .as_ref()
            .is_some_and(|i| i.len() != self.offsets.len() || i.iter().any(|v| !v.is_finite()))
        {
            return Err(CalibratorError::Input("calibrator state: intervals not one finite value per joint".into()));
        }
        (self.filter, self.online, self.window, self.kept, self.keep_every, self.validation, self.intervals) =
            (filter, online, window, kept, snapshot.keep_every, snapshot.validation, snapshot.intervals);
        Ok(())
    }
}
