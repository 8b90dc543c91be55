//! Refinement while the frames arrive: after each frame the filter uses, a CMA-ES
//! generation over a sample of the kept frames, so the published estimate is a fit to many
//! arm poses at once, not only the filter's few-frame window.
//!
//! Why: the filter weighs each particle on a window of a few frames, and after a set its
//! cloud still leaves a wrist several degrees off along the directions those few poses do
//! not pin down. A fit to frames spread over the whole run pins them down (the offline
//! search and refinement showed it), and one generation per frame costs less than the
//! filter's own step. Each generation scores the search's candidates together with the
//! estimate it publishes and the filter's estimate, on the same frames: the published
//! estimate changes only to one that fits the current frames better, and the filter's
//! estimate joins the race whenever it is ahead.

use bodyschema_model::{JointOffsets, PartSet};
use bodyschema_renderer::{ChamferSum, DistanceImage, Scorer};
use serde::{Deserialize, Serialize};

use super::charge::{charged_mean, typical_counts};
use super::cmaes::{Cma, CmaConfig, CmaSnapshot};
use super::{FilterError, ParticleScoring, WindowFrame};
use crate::settings::first_not_positive;

/// Settings of the online refinement.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OnlineConfig {
    /// Kept frames scored per generation, spread over all the kept frames (0: no online
    /// refinement; the filter's estimate is published).
    pub frames: usize,
    /// The refinement starts once this many frames are kept: fitted to fewer, the search
    /// would narrow down on what one or two poses show before the others are seen, and
    /// until then the filter's estimate is published.
    pub min_frames: usize,
    /// CMA-ES candidates per generation.
    pub population: usize,
    /// Generations per used frame once the search has narrowed to `narrow_step_deg`.
    pub generations_per_frame: usize,
    /// Generations per used frame while the search is wider than `narrow_step_deg`: the
    /// first frames of a set carry the most to find, and a short set would end before one
    /// generation a frame narrowed the search.
    pub generations_per_frame_wide: usize,
    /// The step (degrees) below which the search counts as narrowed.
    pub narrow_step_deg: f64,
    /// The search starts at the filter's estimate with this spread (degrees): the prior's,
    /// so it also searches away from the filter's estimate, which a few frames can put in
    /// a wrong basin.
    pub initial_step_deg: f64,
    /// The spread never falls below this (degrees): frames keep arriving, and a search
    /// narrowed to nothing could not follow what they show.
    pub min_step_deg: f64,
    /// A candidate that shows fewer than this fraction of the generation's median edge
    /// pixels is charged for the missing ones (see [`charged_mean`]).
    pub missing_edge_fraction: f64,
    /// Offsets are kept within ± this (degrees).
    pub max_offset_deg: f64,
    /// Seed of the search's random draws.
    pub seed: u64,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            frames: 12,
            min_frames: 6,
            population: 16,
            generations_per_frame: 1,
            generations_per_frame_wide: 3,
            narrow_step_deg: 0.5,
            initial_step_deg: 10.0,
            min_step_deg: 0.05,
            missing_edge_fraction: super::DEFAULT_MISSING_EDGE_FRACTION,
            max_offset_deg: 30.0,
            seed: 1,
        }
    }
}

impl OnlineConfig {
    /// Fails with the name of the first setting that cannot work.
    pub fn check(&self) -> Result<(), FilterError> {
        let positive = [
            ("initial_step_deg", self.initial_step_deg),
            ("min_step_deg", self.min_step_deg),
            ("narrow_step_deg", self.narrow_step_deg),
            ("max_offset_deg", self.max_offset_deg),
        ];
        if let Some(problem) = first_not_positive(&positive) {
            return Err(FilterError::Config(format!("online refinement: {problem}")));
        }
        if self.frames > 0 && (self.population < 4 || self.generations_per_frame == 0) {
            return Err(FilterError::Config(format!(
                "online refinement: population must be at least 4 and generations_per_frame at least 1, got {} and {}",
                self.population, self.generations_per_frame
            )));
        }
        if !(0.0..=1.0).contains(&self.missing_edge_fraction) {
            return Err(FilterError::Config(format!(
                "online refinement: missing_edge_fraction must be in [0, 1], got {}",
                self.missing_edge_fraction
            )));
        }
        Ok(())
    }
}

/// The online refinement's estimate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineEstimate {
    /// The offsets (radians), one per calibrated joint.
    pub offsets: Vec<f64>,
    /// Their charged d̄ over the frames of the last generation (pixels).
    pub chamfer_px: f64,
    /// Frames the last generation scored.
    pub frames: usize,
    /// Generations run so far.
    pub generations: usize,
    /// The search's step size (degrees): how far from the estimate it still looks.
    pub step_deg: f64,
    /// Each offset's spread in the search (radians).
    pub spread: Vec<f64>,
}

/// The online refinement's state: the CMA-ES run and the estimate it publishes.
#[derive(Debug, Clone)]
pub struct OnlineRefiner {
    config: OnlineConfig,
    cma: Option<Cma>,
    estimate: Option<OnlineEstimate>,
}

/// Indices of `count` of `n` frames spread evenly from the first to the last (all of them
/// when `n` ≤ `count`).
fn spread_indices(n: usize, count: usize) -> Vec<usize> {
    if n <= count || count < 2 {
        return (0..n.min(count.max(1))).collect();
    }
    (0..count).map(|i| i * (n - 1) / (count - 1)).collect()
}

/// The online refinement's state between frames, for saving and restoring it bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineSnapshot {
    /// The search (none before it started).
    pub search: Option<CmaSnapshot>,
    /// The estimate published (none before the first generation).
    pub estimate: Option<OnlineEstimate>,
}

/// The CMA-ES settings of the search.
fn cma_config(config: &OnlineConfig) -> CmaConfig {
    CmaConfig {
        population: config.population,
        initial_sigma: config.initial_step_deg.to_radians(),
        min_sigma: 0.0,
        generations: usize::MAX,
        bound: config.max_offset_deg.to_radians(),
        seed: config.seed,
    }
}

impl OnlineRefiner {
    /// The state, for saving.
    pub fn snapshot(&self) -> OnlineSnapshot {
        OnlineSnapshot { search: self.cma.as_ref().map(Cma::snapshot), estimate: self.estimate.clone() }
    }

    /// Goes on from a saved state of a refinement with these settings over `joints` joints.
    pub fn restore(&mut self, snapshot: OnlineSnapshot, joints: usize) -> Result<(), FilterError> {
        let cma = match &snapshot.search {
            Some(search) => Some(
                Cma::restore(&cma_config(&self.config), search)
                    .filter(|c| c.mean().len() == joints)
                    .ok_or_else(|| FilterError::Input("the saved online refinement does not fit the session".into()))?,
            ),
            None => None,
        };
        if let Some(e) = &snapshot.estimate
            && (e.offsets.len() != joints || e.offsets.iter().any(|v| !v.is_finite()))
        {
            return Err(FilterError::Input("the saved online estimate does not fit the session".into()));
        }
        self.cma = cma;
        self.estimate = snapshot.estimate;
        Ok(())
    }

    /// A refinement that has not started: it starts on the first frame kept.
    pub fn new(config: OnlineConfig) -> Result<OnlineRefiner, FilterError> {
        config.check()?;
        Ok(OnlineRefiner { config, cma: None, estimate: None })
    }

    /// The settings.
    pub fn config(&self) -> &OnlineConfig {
        &self.config
    }

    /// The estimate published; `None` before the first generation.
    pub fn estimate(&self) -> Option<&OnlineEstimate> {
        self.estimate.as_ref()
    }

    /// Starts again: the search and its estimate are dropped.
    pub fn reset(&mut self) {
        self.cma = None;
        self.estimate = None;
    }

    /// Runs this frame's generations over `kept` (the calibrator's kept frames) with the
    /// distances capped at `cap` pixels, through `scorer`, whose cameras are
    /// [`OnlineConfig::frames`] slots × the robot's cameras; `filter_offsets` is the
    /// filter's estimate, which starts the search and competes with its candidates. Does
    /// nothing when disabled or nothing is kept.
    #[allow(clippy::too_many_arguments)]
    pub fn after_frame(
        &mut self,
        scorer: &mut dyn Scorer,
        parts: &PartSet,
        offsets: &JointOffsets,
        kept: &[WindowFrame],
        filter_offsets: &[f64],
        cap: f64,
        scoring: &mut ParticleScoring,
    ) -> Result<(), FilterError> {
        let config = self.config;
        if config.frames == 0 || kept.len() < config.min_frames.max(1) {
            return Ok(());
        }
        let chosen: Vec<&WindowFrame> =
            spread_indices(kept.len(), config.frames).into_iter().map(|i| &kept[i]).collect();
        // Every slot of the renderer gets a frame; slots beyond the chosen frames repeat the
        // last and are left out of the sums.
        let slots: Vec<&WindowFrame> = (0..config.frames).map(|i| chosen[i.min(chosen.len() - 1)]).collect();
        let distances: Vec<DistanceImage> =
            slots.iter().flat_map(|f| f.distances.iter().map(|d| d.clone().truncated(cap as f32))).collect();
        scorer.set_distance_images(&distances)?;
        let cma = self.cma.get_or_insert_with(|| Cma::new(filter_offsets, &cma_config(&config)));
        let j = filter_offsets.len();
        let used = chosen.len();
        let mut per_frame = Vec::new();
        let most = config.generations_per_frame.max(config.generations_per_frame_wide);
        for generation in 0..most {
            let narrow = cma.sigma().to_degrees() <= config.narrow_step_deg;
            if generation >= config.generations_per_frame && (narrow || generation >= config.generations_per_frame_wide)
            {
                break;
            }
            let lambda = cma.ask().len() / j;
            // The estimate so far and the filter's compete in every generation, and pull the
            // search toward them when they win.
            cma.inject(lambda - 1, filter_offsets);
            if let Some(e) = &self.estimate {
                cma.inject(lambda - 2, &e.offsets);
            }
            let candidates = cma.candidates().to_vec();
            per_frame.resize(lambda * slots.len(), ChamferSum::default());
            scoring.score(scorer, parts, offsets, &slots, &candidates, &mut per_frame)?;
            let sums: Vec<ChamferSum> =
                per_frame.chunks_exact(slots.len()).map(|frames| ChamferSum::total(&frames[..used])).collect();
            let typical = typical_counts(&sums);
            let values: Vec<f64> =
                sums.iter().map(|s| charged_mean(s, typical, cap, config.missing_edge_fraction)).collect();
            let best = cma.tell(&values);
            cma.hold_sigma_at_least(config.min_step_deg.to_radians());
            let generations = self.estimate.as_ref().map_or(0, |e| e.generations) + 1;
            self.estimate = Some(OnlineEstimate {
                offsets: candidates[best * j..(best + 1) * j].to_vec(),
                chamfer_px: values[best],
                frames: used,
                generations,
                step_deg: cma.sigma().to_degrees(),
                spread: cma.spread(),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_spread_from_the_first_to_the_last() {
        assert_eq!(spread_indices(5, 12), vec![0, 1, 2, 3, 4]);
        assert_eq!(spread_indices(40, 4), vec![0, 13, 26, 39]);
        assert_eq!(spread_indices(13, 12).len(), 12);
        assert!(OnlineConfig { population: 1, ..OnlineConfig::default() }.check().is_err());
    }
}
