//! The selection's weights and thresholds, each with the reason for its value.

use serde::{Deserialize, Serialize};

use crate::reach::wholebody::PrepareConfig;

/// Weights and thresholds of the selection. The paper gives none; each value says why.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StrategyConfig {
    /// κ of the map's bound R − κ·σ. 1: one σ, so a target the map has seen reached only
    /// nearby is not trusted as much as one in the middle of its reached attempts, while the
    /// bound of a well-learnt region (σ ≈ 0.02–0.05) stays within a few hundredths of R.
    pub std_weight: f64,
    /// Above this σ (or outside the map's box, or where no field is active) the fast
    /// predictor decides instead of the map: 0.15 is where the map's bound would move by more
    /// than the hysteresis band ξ2 − ξ1.
    pub predictor_above_std: f64,
    /// ξ1: a strategy becomes reachable when e = 1 − B falls below it. 0.45 (B ≥ 0.55):
    /// R ≥ 0.5 means reached, and 0.05 above it keeps out the attempts that would end just on
    /// the edge.
    pub enter_error: f64,
    /// ξ2: a reachable strategy is lost when e rises above it. 0.55 (B < 0.45): 0.05 below
    /// the reached line, so that noise of ±0.05 in B (a few millimetres of target noise near
    /// the edge of the reachable space) does not flip it.
    pub leave_error: f64,
    /// The chosen strategy is replaced only by one cheaper by this much. 0.005: about five
    /// times the spread (σ ≈ 0.001) of the cost difference of two strategies for a target held
    /// still on their boundary with 5 mm noise (`reach strategy` reports it; its largest
    /// excursion over a minute is about 0.0035), yet small enough that a target crossing the
    /// boundary at 3 cm/s (the gap grows by about 0.011/s) changes arm within half a second
    /// of where the oracle does.
    pub switch_margin: f64,
    /// w_d. 0.2: a torso and neck at their limits (D = 1) cost as much as 0.2 of R, a
    /// strongly bent arm.
    pub discomfort_weight: f64,
    /// λ. 0.15: the torso moves only when that raises B by more than 0.15 (plus its travel
    /// time), i.e. from an awkward reach (R ≈ 0.6) to a comfortable one (R ≈ 0.8).
    pub laziness: f64,
    /// w_t, cost per second of torso travel. 0.1: a full second of travel (0.4 rad) counts
    /// less than the laziness penalty.
    pub time_weight: f64,
    /// No strategy above this cost is chosen. 1.0: a reachable strategy costs at most about
    /// 0.55 + 0.2 + 0.15 + a second of travel.
    pub cost_band: f64,
    /// The fast predictor checks the two cheapest strategies when their costs are closer
    /// than this: 0.05, about twice the map's mean error in R (0.024 in the paper, 0.01–0.02
    /// here), so where the map cannot tell them apart the kinematics decide.
    pub tie_band: f64,
    /// The fast predictor checks a strategy whose bound lies within this of the reached line
    /// B = 0.5: 0.1, the band where the map's error can flip reached and not reached.
    pub edge_band: f64,
    /// The predictor's task error that halves R (m): 0.1 m, the distance of the attempt
    /// labels' 80 px visual error scale at 0.3 m.
    pub predictor_error_scale_m: f64,
    /// The torso counts as arrived within this travel (rad).
    pub arrived_rad: f64,
    /// A torso predictor keeps its target while the target moves less than this (m): 1 cm
    /// moves the gaze that fixates it by about 2°, where the map changes little.
    pub reuse_within_m: f64,
    /// A torso predictor given a target farther than this from its last one starts again from
    /// the robot's posture; nearer, it goes on from where its preparation stands (m).
    pub restart_beyond_m: f64,
    /// Control steps each torso predictor runs per selection cycle. A full preparation runs up
    /// to 1 500 steps of 50 ms and takes up to a few hundred milliseconds where the map has no
    /// active field; 40 steps (2 s of the robot's time) per cycle of 40 ms runs it 50× faster
    /// than real time, as the paper's predictors run ahead of the robot, and bounds a cycle.
    pub predictor_steps_per_cycle: usize,
    /// The whole-body preparation the torso strategies predict with.
    pub prepare: PrepareConfig,
}

impl Default for StrategyConfig {
    fn default() -> Self {
        StrategyConfig {
            std_weight: 1.0,
            predictor_above_std: 0.15,
            enter_error: 0.45,
            leave_error: 0.55,
            switch_margin: 0.005,
            discomfort_weight: 0.2,
            laziness: 0.15,
            time_weight: 0.1,
            cost_band: 1.0,
            tie_band: 0.05,
            edge_band: 0.1,
            predictor_error_scale_m: 0.1,
            arrived_rad: 0.02,
            reuse_within_m: 0.01,
            restart_beyond_m: 0.1,
            predictor_steps_per_cycle: 40,
            prepare: PrepareConfig::default(),
        }
    }
}

impl StrategyConfig {
    /// The same selection with no hysteresis: ξ1 = ξ2 = 0.5 and no switching margin (the
    /// commit-until-done rule stays).
    pub fn without_hysteresis(self) -> StrategyConfig {
        StrategyConfig { enter_error: 0.5, leave_error: 0.5, switch_margin: 0.0, ..self }
    }
}
