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
    /// Kept frames scored per generation once the search has narrowed to
    /// `narrow_step_deg`, spread over all the kept frames (0: no online refinement; the
    /// filter's estimate is published). The renderer has this many frame slots.
    pub frames: usize,
    /// Kept frames scored per generation while the search is wider (at most `frames`).
    /// A generation whose frames fill only a part of the slots scores several candidates
    /// per hypothesis, one on each part, so it costs what its candidates × frames do.
    pub frames_wide: usize,
    /// The refinement starts once this many frames are kept: fitted to fewer, the search
    /// would narrow down on what one or two poses show before the others are seen, and
    /// until then the filter's estimate is published.
    pub min_frames: usize,
    /// CMA-ES candidates per generation once the search has narrowed.
    pub population: usize,
    /// CMA-ES candidates per generation while the search is wider.
    ///
    /// Why two layouts: while the search is wide, a larger population finds the basin
    /// (with 8 candidates a set with offsets of up to 15° ended 2.8° off); once it has
    /// narrowed, what is left is to follow a long, shallow valley floor, and there the
    /// noise of fitting a dozen frames rather than all of them is what stops it short:
    /// measured on the bundled robot, 8 candidates on 24 frames against 16 on 12 (the same
    /// cost) took the hardest sets from 0.50° to 0.29–0.39° median error.
    pub population_wide: usize,
    /// Generations per used frame once the search has narrowed to `narrow_step_deg`.
    pub generations_per_frame: usize,
    /// Generations per used frame while the search is wider than `narrow_step_deg`: the
    /// first frames of a set carry the most to find, and a short set would end before one
    /// generation a frame narrowed the search. Measured on the bundled robot's 10 benchmark
    /// sets with the wide search at half resolution: 3 left two sets at 0.52° and 0.60°
    /// median error, 5 all ten under 0.48°, for about what 3 at full resolution cost.
    pub generations_per_frame_wide: usize,
    /// The step (degrees) below which the search counts as narrowed.
    pub narrow_step_deg: f64,
    /// While the search is wider than `narrow_step_deg`, its candidates are rendered and
    /// scored at 1/`wide_downscale` of the cameras' resolution (1: full). Why: the wide
    /// search's steps are degrees, which move an outline by many pixels, so it finds the
    /// basin as well on pixels twice as wide, at about a third of the cost (so it can run
    /// more generations a frame); once it has narrowed, the last tenths of a degree need
    /// the full resolution.
    #[serde(default = "full_resolution")]
    pub wide_downscale: u32,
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
    /// The published offsets are the mean of the search's best over this many of the last
    /// used frames (1: the last best alone), counting only frames whose search step was at
    /// most `average_step_deg`. Why: once the search has found the valley, each frame's best
    /// of a few candidates on a sample of the frames is the minimum plus the noise of the
    /// sample and of the pixel-rough score; averaging the last bests removes much of that
    /// noise, as averaging the iterates of a stochastic descent does. Measured on the 28
    /// benchmark sets (bundled right and left arm, pyCub, iCubGenova04) from their
    /// published histories, with 16 candidates on 12 fixed frames: the worst median joint
    /// error fell from 0.56° (the last best) to 0.48° (10 frames).
    pub average_frames: usize,
    /// The search step (degrees) at or below which a frame's best joins the average; a
    /// wider step empties it, so the average never mixes a wide search's far-apart bests.
    pub average_step_deg: f64,
    /// Offsets are kept within ± this (degrees).
    pub max_offset_deg: f64,
    /// Seed of the search's random draws.
    pub seed: u64,
}

impl Default for OnlineConfig {
    fn default() -> Self {
        OnlineConfig {
            frames: 24,
            frames_wide: 12,
            min_frames: 6,
            population: 8,
            population_wide: 16,
            generations_per_frame: 1,
            generations_per_frame_wide: 5,
            narrow_step_deg: 0.5,
            wide_downscale: 2,
            initial_step_deg: 10.0,
            min_step_deg: 0.05,
            missing_edge_fraction: super::DEFAULT_MISSING_EDGE_FRACTION,
            average_frames: 10,
            average_step_deg: 1.0,
            max_offset_deg: 30.0,
            seed: 1,
        }
    }
}

fn full_resolution() -> u32 {
    1
}

impl OnlineConfig {
    /// Hypotheses a generation renders once the search has narrowed: each renders `frames`
    /// frame slots at full resolution.
    pub fn narrow_hypotheses(&self) -> usize {
        self.population
    }

    /// Hypotheses a generation renders while the search is wide: each renders `frames`
    /// frame slots at 1/`wide_downscale` of the resolution, several candidates on each.
    pub fn wide_hypotheses(&self) -> usize {
        let slots = self.frames.max(1);
        Packing::new(slots, self.frames_wide.clamp(1, slots)).hypotheses(self.population_wide)
    }

    /// Fails with the name of the first setting that cannot work.
    pub fn check(&self) -> Result<(), FilterError> {
        let positive = [
            ("initial_step_deg", self.initial_step_deg),
            ("min_step_deg", self.min_step_deg),
            ("narrow_step_deg", self.narrow_step_deg),
            ("average_step_deg", self.average_step_deg),
            ("max_offset_deg", self.max_offset_deg),
        ];
        if let Some(problem) = first_not_positive(&positive) {
            return Err(FilterError::Config(format!("online refinement: {problem}")));
        }
        if self.frames > 0 && self.average_frames == 0 {
            return Err(FilterError::Config("online refinement: average_frames must be at least 1, got 0".into()));
        }
        if self.frames > 0 && (self.population < 4 || self.population_wide < 4 || self.generations_per_frame == 0) {
            return Err(FilterError::Config(format!(
                "online refinement: population and population_wide must be at least 4 and generations_per_frame at least 1, got {}, {} and {}",
                self.population, self.population_wide, self.generations_per_frame
            )));
        }
        if self.frames > 0 && !(1..=self.frames).contains(&self.frames_wide) {
            return Err(FilterError::Config(format!(
                "online refinement: frames_wide must be 1 to frames ({}), got {}",
                self.frames, self.frames_wide
            )));
        }
        if !(1..=8).contains(&self.wide_downscale) {
            return Err(FilterError::Config(format!(
                "online refinement: wide_downscale must be 1 to 8, got {}",
                self.wide_downscale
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
    /// The offsets (radians), one per calibrated joint: the mean of the search's best over
    /// the last `averaged` used frames (see [`OnlineConfig::average_frames`]).
    pub offsets: Vec<f64>,
    /// The charged d̄ of the last generation's best over its frames (full-resolution pixels,
    /// scored at 1/[`OnlineConfig::wide_downscale`] of the resolution while the search is wide).
    pub chamfer_px: f64,
    /// Used frames whose search's best `offsets` averages (1: the last best alone).
    #[serde(default = "one")]
    pub averaged: usize,
    /// Frames the last generation scored.
    pub frames: usize,
    /// Generations run so far.
    pub generations: usize,
    /// The search's step size (degrees): how far from the estimate it still looks.
    pub step_deg: f64,
    /// Each offset's spread in the search (radians).
    pub spread: Vec<f64>,
}

fn one() -> usize {
    1
}

/// The online refinement's state: the CMA-ES run, its best so far and the estimate it publishes.
#[derive(Debug, Clone)]
pub struct OnlineRefiner {
    config: OnlineConfig,
    /// Each offset's prior width relative to `max_offset_deg` and the initial step (empty:
    /// 1 for every offset); see [`OnlineRefiner::set_prior_scale`].
    scale: Vec<f64>,
    cma: Option<Cma>,
    /// The search's best in its last generation, which competes in the next.
    best: Option<OnlineEstimate>,
    /// The search's best after each of the last used frames that join the average, oldest first.
    recent: Vec<Vec<f64>>,
    /// The search has narrowed: it runs with `population` on `frames` frames from here.
    narrowed: bool,
    /// What is published: `best` with the mean of `recent` as its offsets.
    estimate: Option<OnlineEstimate>,
}

/// Indices of `count` of `n` frames spread evenly over them, one in each of `count` equal
/// stretches, at a place within the stretches that moves with `turn` (all of them when
/// `n` ≤ `count`). Why it moves: over successive turns every kept frame is scored, so the
/// averaged estimate fits all of them, not the same dozen every time.
fn spread_indices(n: usize, count: usize, turn: usize) -> Vec<usize> {
    if n <= count {
        return (0..n).collect();
    }
    // The golden ratio's fraction: successive turns fill the stretches evenly.
    let phase = (turn as f64 * 0.618_033_988_749_895).fract();
    (0..count).map(|i| (((i as f64 + phase) * n as f64 / count as f64) as usize).min(n - 1)).collect()
}

/// How a generation's candidates share the renderer's frame slots: each hypothesis holds
/// `per_hypothesis` runs of the `used` chosen frames, one candidate on each run; slots
/// beyond the runs repeat the last frame and are left out of the sums.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Packing {
    slots: usize,
    used: usize,
    per_hypothesis: usize,
}

impl Packing {
    /// `used` (1 to `slots`) frames in `slots` slots.
    fn new(slots: usize, used: usize) -> Packing {
        Packing { slots, used, per_hypothesis: slots / used }
    }

    /// The chosen frame (index into the chosen frames) of slot `s`.
    fn frame(&self, s: usize) -> usize {
        if s < self.per_hypothesis * self.used { s % self.used } else { self.used - 1 }
    }

    /// Hypotheses that hold `lambda` candidates.
    fn hypotheses(&self, lambda: usize) -> usize {
        lambda.div_ceil(self.per_hypothesis)
    }

    /// The candidate (of `lambda`) slot `s` of hypothesis `h` scores; spare slots repeat one.
    fn candidate(&self, h: usize, s: usize, lambda: usize) -> usize {
        (h * self.per_hypothesis + (s / self.used).min(self.per_hypothesis - 1)).min(lambda - 1)
    }

    /// The slots (into all hypotheses' slots, hypothesis-major) whose sums make candidate `c`'s.
    fn slots_of(&self, c: usize) -> std::ops::Range<usize> {
        let (h, run) = (c / self.per_hypothesis, c % self.per_hypothesis);
        h * self.slots + run * self.used..h * self.slots + (run + 1) * self.used
    }
}

/// The online refinement's state between frames, for saving and restoring it bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OnlineSnapshot {
    /// The search (none before it started).
    pub search: Option<CmaSnapshot>,
    /// The search's best in its last generation (none before the first generation).
    pub estimate: Option<OnlineEstimate>,
    /// The search's bests the published estimate averages, oldest first.
    #[serde(default)]
    pub recent: Vec<Vec<f64>>,
    /// The search has narrowed and runs with `population` on `frames` frames.
    #[serde(default)]
    pub narrowed: bool,
}

/// The CMA-ES settings of the search, narrowed or wide.
fn cma_config(config: &OnlineConfig, narrowed: bool) -> CmaConfig {
    CmaConfig {
        population: if narrowed { config.population } else { config.population_wide },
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
        OnlineSnapshot {
            search: self.cma.as_ref().map(Cma::snapshot),
            estimate: self.best.clone(),
            recent: self.recent.clone(),
            narrowed: self.narrowed,
        }
    }

    /// Goes on from a saved state of a refinement with these settings over `joints` joints.
    pub fn restore(&mut self, snapshot: OnlineSnapshot, joints: usize) -> Result<(), FilterError> {
        let cma = match &snapshot.search {
            Some(search) => Some(
                Cma::restore(&cma_config(&self.config, snapshot.narrowed), &self.scale, search)
                    .filter(|c| c.mean().len() == joints)
                    .ok_or_else(|| FilterError::Input("the saved online refinement does not fit the session".into()))?,
            ),
            None => None,
        };
        let fits = |offsets: &[f64]| offsets.len() == joints && offsets.iter().all(|v| v.is_finite());
        if snapshot.estimate.as_ref().is_some_and(|e| !fits(&e.offsets))
            || !snapshot.recent.iter().all(|r| fits(r))
            || snapshot.recent.len() > self.config.average_frames
            || (snapshot.estimate.is_none() && !snapshot.recent.is_empty())
        {
            return Err(FilterError::Input("the saved online estimate does not fit the session".into()));
        }
        self.cma = cma;
        self.best = snapshot.estimate;
        self.recent = snapshot.recent;
        self.narrowed = snapshot.narrowed;
        self.estimate = self.published();
        Ok(())
    }

    /// A refinement that has not started: it starts on the first frame kept.
    pub fn new(config: OnlineConfig) -> Result<OnlineRefiner, FilterError> {
        config.check()?;
        Ok(OnlineRefiner {
            config,
            scale: Vec::new(),
            cma: None,
            best: None,
            recent: Vec::new(),
            narrowed: false,
            estimate: None,
        })
    }

    /// Each offset's prior width as a fraction of the arm joints' (its bound and initial step
    /// are `scale[i]` times `max_offset_deg` and `initial_step_deg`): head parameters are
    /// offsets of a few degrees where an arm's may be tens. Set before the first frame.
    pub fn set_prior_scale(&mut self, scale: Vec<f64>) {
        self.scale = scale;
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
        self.best = None;
        self.recent.clear();
        self.narrowed = false;
        self.estimate = None;
    }

    /// The estimate to publish: the search's best with the mean of the recent bests as its
    /// offsets (the best alone while none is recent).
    fn published(&self) -> Option<OnlineEstimate> {
        let best = self.best.as_ref()?;
        if self.recent.is_empty() {
            return Some(OnlineEstimate { averaged: 1, ..best.clone() });
        }
        let n = self.recent.len() as f64;
        let offsets = (0..best.offsets.len()).map(|k| self.recent.iter().map(|r| r[k]).sum::<f64>() / n).collect();
        Some(OnlineEstimate { offsets, averaged: self.recent.len(), ..best.clone() })
    }

    /// Runs this frame's generations over `kept` (the calibrator's kept frames, at full
    /// resolution) with the distances capped at `cap` pixels, through `narrow_scorer` once
    /// the search has narrowed and `wide_scorer` (at 1/[`OnlineConfig::wide_downscale`] of
    /// the resolution) before; the cameras of both are [`OnlineConfig::frames`] slots × the
    /// robot's cameras. `filter_offsets` is the filter's estimate, which starts the search
    /// and competes with its candidates. Does nothing when disabled or nothing is kept.
    #[allow(clippy::too_many_arguments)]
    pub fn after_frame(
        &mut self,
        narrow_scorer: &mut dyn Scorer,
        wide_scorer: &mut dyn Scorer,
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
        let j = filter_offsets.len();
        let slots = config.frames;
        let turn = self.best.as_ref().map_or(0, |e| e.generations);
        let scale = &self.scale;
        let cma = self.cma.get_or_insert_with(|| Cma::scaled(filter_offsets, &cma_config(&config, false), scale));
        // The frames of the slots' distance images (indices into `kept`) and whether they
        // were set on the narrow scorer, as last set.
        let mut layout: Option<(bool, Vec<usize>)> = None;
        let (mut slot_offsets, mut per_slot, mut slot_frames) = (Vec::new(), Vec::new(), Vec::new());
        let most = config.generations_per_frame.max(config.generations_per_frame_wide);
        for generation in 0..most {
            let narrow = cma.sigma().to_degrees() <= config.narrow_step_deg;
            if generation >= config.generations_per_frame && (narrow || generation >= config.generations_per_frame_wide)
            {
                break;
            }
            if narrow && !self.narrowed {
                // From here on the narrow layout: the same search with its own population.
                self.narrowed = true;
                *cma = Cma::restore(&cma_config(&config, true), scale, &cma.snapshot())
                    .ok_or_else(|| FilterError::Input("the online search's state is not finite".into()))?;
            }
            let count = if self.narrowed { slots } else { config.frames_wide.min(slots) };
            let chosen = spread_indices(kept.len(), count, turn);
            let used = chosen.len();
            let packing = Packing::new(slots, used);
            let wanted = (self.narrowed, (0..slots).map(|s| chosen[packing.frame(s)]).collect::<Vec<usize>>());
            let (scorer, downscale): (&mut dyn Scorer, u32) =
                if self.narrowed { (&mut *narrow_scorer, 1) } else { (&mut *wide_scorer, config.wide_downscale) };
            if layout.as_ref() != Some(&wanted) {
                slot_frames = wanted.1.iter().map(|&k| &kept[k]).collect::<Vec<&WindowFrame>>();
                // Downscaled distances stay in full-resolution pixels (block means), so
                // the cap and the charge for missing edges are the same at either resolution.
                let distances: Vec<DistanceImage> = slot_frames
                    .iter()
                    .flat_map(|f| f.distances.iter().map(|d| d.downscaled(downscale).truncated(cap as f32)))
                    .collect();
                scorer.set_distance_images(&distances)?;
                layout = Some(wanted);
            }
            let lambda = cma.ask().len() / j;
            // The estimate so far and the filter's compete in every generation, and pull the
            // search toward them when they win.
            cma.inject(lambda - 1, filter_offsets);
            if let Some(e) = &self.best {
                cma.inject(lambda - 2, &e.offsets);
            }
            let candidates = cma.candidates().to_vec();
            let hypotheses = packing.hypotheses(lambda);
            slot_offsets.clear();
            for h in 0..hypotheses {
                for s in 0..slots {
                    let c = packing.candidate(h, s, lambda);
                    slot_offsets.extend_from_slice(&candidates[c * j..(c + 1) * j]);
                }
            }
            per_slot.resize(hypotheses * slots, ChamferSum::default());
            scoring.score_slots(scorer, parts, offsets, &slot_frames, &slot_offsets, &mut per_slot)?;
            let sums: Vec<ChamferSum> =
                (0..lambda).map(|c| ChamferSum::total(&per_slot[packing.slots_of(c)])).collect();
            let typical = typical_counts(&sums);
            let values: Vec<f64> =
                sums.iter().map(|s| charged_mean(s, typical, cap, config.missing_edge_fraction)).collect();
            let best = cma.tell(&values);
            cma.hold_sigma_at_least(config.min_step_deg.to_radians());
            let generations = self.best.as_ref().map_or(0, |e| e.generations) + 1;
            self.best = Some(OnlineEstimate {
                offsets: candidates[best * j..(best + 1) * j].to_vec(),
                chamfer_px: values[best],
                averaged: 1,
                frames: used,
                generations,
                step_deg: cma.sigma().to_degrees(),
                spread: cma.spread(),
            });
        }
        self.average_best();
        Ok(())
    }

    /// After a frame's generations: the search's best joins the average when its step is
    /// narrow enough (the oldest drops out beyond `average_frames`), or empties it, and the
    /// published estimate follows.
    fn average_best(&mut self) {
        if let Some(best) = &self.best {
            if best.step_deg <= self.config.average_step_deg {
                self.recent.push(best.offsets.clone());
                let over = self.recent.len().saturating_sub(self.config.average_frames);
                self.recent.drain(..over);
            } else {
                self.recent.clear();
            }
        }
        self.estimate = self.published();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_spread_over_all_kept_frames_in_turn() {
        assert_eq!(spread_indices(5, 12, 7), vec![0, 1, 2, 3, 4]);
        assert_eq!(spread_indices(40, 4, 0), vec![0, 10, 20, 30]);
        assert_eq!(spread_indices(13, 12, 3).len(), 12);
        // Over turns, every frame is scored, each turn one from each stretch.
        let mut seen = [false; 40];
        for turn in 0..30 {
            let chosen = spread_indices(40, 4, turn);
            assert!(chosen.iter().enumerate().all(|(i, &k)| k / 10 == i), "turn {turn}: {chosen:?}");
            chosen.iter().for_each(|&k| seen[k] = true);
        }
        assert!(seen.iter().all(|&s| s), "every frame is scored over 30 turns");
    }

    #[test]
    fn the_published_estimate_averages_the_last_narrow_bests_and_forgets_them_when_the_step_widens() {
        let config = OnlineConfig { average_frames: 3, average_step_deg: 1.0, ..OnlineConfig::default() };
        let mut refiner = OnlineRefiner::new(config).expect("config");
        let best = |offset: f64, step_deg: f64| OnlineEstimate {
            offsets: vec![offset, -offset],
            chamfer_px: 1.0,
            averaged: 1,
            frames: 24,
            generations: 1,
            step_deg,
            spread: vec![0.0; 2],
        };
        let mut publish = |offset, step_deg| {
            refiner.best = Some(best(offset, step_deg));
            refiner.average_best();
            refiner.estimate().cloned().expect("published")
        };
        // Wide: the best alone.
        assert_eq!(publish(5.0, 3.0).offsets, vec![5.0, -5.0]);
        // Narrow: the mean of the last three.
        assert_eq!(publish(1.0, 0.5).offsets, vec![1.0, -1.0]);
        assert_eq!(publish(2.0, 0.5).offsets, vec![1.5, -1.5]);
        assert_eq!(publish(3.0, 0.5).offsets, vec![2.0, -2.0]);
        let four = publish(7.0, 0.5);
        assert_eq!((four.offsets, four.averaged), (vec![4.0, -4.0], 3), "the oldest dropped out");
        // Wide again: the average is emptied.
        let wide = publish(9.0, 2.0);
        assert_eq!((wide.offsets, wide.averaged), (vec![9.0, -9.0], 1));
    }

    #[test]
    fn each_candidate_is_scored_once_on_every_chosen_frame() {
        for (slots, used, lambda) in [(24, 12, 16), (24, 7, 16), (24, 24, 8), (6, 4, 12), (5, 5, 4)] {
            let packing = Packing::new(slots, used);
            let hypotheses = packing.hypotheses(lambda);
            for c in 0..lambda {
                let range = packing.slots_of(c);
                assert!(
                    range.end <= hypotheses * slots,
                    "{slots} slots, {used} frames: candidate {c} beyond the slots"
                );
                let frames: Vec<usize> = range
                    .clone()
                    .map(|k| {
                        let (h, s) = (k / slots, k % slots);
                        assert_eq!(packing.candidate(h, s, lambda), c, "{slots} slots, {used} frames, slot {k}");
                        packing.frame(s)
                    })
                    .collect();
                assert_eq!(frames, (0..used).collect::<Vec<_>>(), "{slots} slots, {used} frames, candidate {c}");
            }
        }
        assert!(OnlineConfig { population: 1, ..OnlineConfig::default() }.check().is_err());
        assert!(OnlineConfig { wide_downscale: 0, ..OnlineConfig::default() }.check().is_err());
        assert!(OnlineConfig { wide_downscale: 9, ..OnlineConfig::default() }.check().is_err());
    }
}
