//! Strategy selection with hysteresis, after the ASIMO whole-body interaction paper, for a
//! robot that does not walk: each arm alone, each arm with the torso's preparatory motion
//! (the paper's walking), or no reach at all. Every strategy has a predictor that says how
//! well it would reach the target and at what cost; the cheapest reachable one is chosen.
//!
//! A strategy's cost is
//!
//! c = (1 − B) + w_d·D + λ·[torso] + w_t·T
//!
//! - B: how well the arm reaches the target, on the reachability map's scale
//!   (R ≥ 0.5: reached, and the higher the more comfortably the arm does it): the map's lower
//!   confidence bound R − κ·σ at the gaze that fixates the target (for the torso strategies,
//!   the gaze where the whole-body preparation ends). Where the map's σ is high or the gaze
//!   is outside its box, the fast predictor decides instead: the project's IK on the
//!   calibrated model (encoders + β̂), clipped to the joint box, whose task error (the
//!   distance between the ideal solution, the target itself, and the clipped one) gives B
//!   by the map's own labels. The predictor also checks the strategies where the decision
//!   hinges on the map's few hundredths of error: the two cheapest when their costs are
//!   within `tie_band`, and any whose B lies within `edge_band` of the reached line.
//!   The torso strategies' predictors run the whole-body preparation ahead of the robot, a
//!   bounded number of steps per selection cycle (the paper's predictors run faster than
//!   real time), so that one cycle stays within a few milliseconds.
//! - D: discomfort of the joints the strategy moves besides the arm (torso and neck), the
//!   normalised squared distance from their range centres (the arm's is inside R already).
//! - λ: the laziness penalty on moving the body.
//! - T: time to target, the torso's largest joint travel over its speed limit.
//!
//! Hysteresis on the task error e = 1 − B: a strategy becomes reachable when e falls below
//! ξ1 and stays so until e rises above ξ2 > ξ1. The chosen strategy is kept until another
//! reachable one is cheaper by a margin, or it stops being reachable; once a torso strategy
//! is chosen it is kept until the torso has arrived (commit until done), unless it stops
//! being reachable. With no reachable strategy, or all above the cost band, none is chosen.

mod config;
mod cost;
mod error;
mod predictor;
mod selector;

pub use config::StrategyConfig;
pub use cost::{Decision, StrategyCost};
pub use error::StrategyError;
pub use predictor::{ArmView, MapPredictor, Reachability, Source};
pub use selector::Selector;

#[cfg(test)]
mod tests;
