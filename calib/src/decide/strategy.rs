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

use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::reach::attempt::{ReachConfig, ReachModel};
use crate::reach::lwpr::LwprError;
use crate::reach::map::ReachabilityMap;
use crate::reach::wholebody::{Preparation, PrepareConfig, WholeBody, WholeBodyError};
use bodyschema_model::ModelError;

/// An error of a selection: the model, the gaze or the map failed.
#[derive(Debug, thiserror::Error)]
pub enum StrategyError {
    /// The whole-body preparation (gaze, model or map) failed.
    #[error(transparent)]
    WholeBody(#[from] WholeBodyError),
    /// The robot model failed.
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The map could not be read.
    #[error(transparent)]
    Map(#[from] LwprError),
    /// The request does not fit the model; the message says how.
    #[error("{0}")]
    Input(String),
}

/// What one arm brings to the selection.
#[derive(Debug, Clone, Copy)]
pub struct ArmView<'a> {
    /// The arm's name in the robot profile.
    pub name: &'a str,
    /// Its reaching kinematics (the fast predictor's IK).
    pub model: &'a ReachModel,
    /// The gaze and the torso that carries it.
    pub body: &'a WholeBody,
    /// The arm's reachability map.
    pub map: &'a ReachabilityMap,
}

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

/// Where a strategy's B came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Source {
    /// The reachability map.
    Map,
    /// The fast predictor (IK on the calibrated model).
    Predictor,
    /// An attempt on the true model (the oracle).
    Attempt,
    /// The target cannot be fixated (or the preparation lost it): B = 0.
    Unfixated,
}

/// One strategy's prediction and cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StrategyCost {
    /// "right", "left+torso", … (arm name, "+torso" for the torso strategies).
    pub name: String,
    /// Index of the arm in the selection's arms.
    pub arm: usize,
    /// Whether the torso moves.
    pub torso: bool,
    /// Predicted R (the map's mean, the predictor's label, or the attempt's).
    pub r: f64,
    /// B, the bound the decision uses.
    pub bound: f64,
    /// Where B came from.
    pub source: Source,
    /// D of torso and neck at the predicted posture.
    pub discomfort: f64,
    /// λ when the torso moves, else 0.
    pub laziness: f64,
    /// T (s).
    pub time_to_target_s: f64,
    /// The hysteresis' verdict (for the oracle: the attempt reached).
    pub reachable: bool,
    /// c.
    pub cost: f64,
    /// The gaze that fixates the target at the predicted posture (radians).
    pub gaze: [f64; 3],
    /// The torso joints [yaw, pitch, roll] at the predicted posture (radians).
    pub torso_joints: [f64; 3],
}

/// The outcome of one selection cycle.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// Index of the chosen strategy in `costs`; `None`: no reach.
    pub chosen: Option<usize>,
    /// Every strategy's cost, in the order arm 0, arm 0 + torso, arm 1, …
    pub costs: Vec<StrategyCost>,
    /// Whether the choice is held by the commit-until-done rule.
    pub committed: bool,
}

impl Decision {
    /// The chosen strategy's name, "none" when none is chosen.
    pub fn name(&self) -> &str {
        self.chosen.map_or("none", |k| self.costs[k].name.as_str())
    }

    /// The chosen strategy, if any.
    pub fn strategy(&self) -> Option<&StrategyCost> {
        self.chosen.map(|k| &self.costs[k])
    }
}

/// The predictor of a torso strategy: a whole-body preparation run ahead of the robot, a
/// bounded number of steps per selection cycle, towards the target it was last given.
#[derive(Debug, Clone)]
struct TorsoPredictor {
    target: Point3<f64>,
    preparation: Preparation,
}

/// The stateful selector: the hysteresis flags, the current choice, the commitment and the
/// cached whole-body predictions.
#[derive(Debug, Clone)]
pub struct Selector {
    config: StrategyConfig,
    reachable: Vec<bool>,
    chosen: Option<usize>,
    committed: bool,
    predictors: Vec<Option<TorsoPredictor>>,
}

/// The predictor of one strategy: given the posture it would reach from, B and where it came
/// from. The selector's uses the map and the fast IK; the oracle's an attempt on the true model.
pub trait Reachability {
    /// (R, B, source) of reaching `target` with `arm` (the `index`th of the selection's
    /// arms) from `q` (gaze already fixating).
    fn predict(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        gaze: &[f64; 3],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError>;

    /// A closer look where the decision hinges on it: (R, B, source) from a finer predictor,
    /// or `None` when this one has none (its first answer stands).
    fn check(
        &mut self,
        _index: usize,
        _arm: &ArmView,
        _q: &[f64],
        _target: &Point3<f64>,
    ) -> Result<Option<(f64, f64, Source)>, StrategyError> {
        Ok(None)
    }
}

/// The selector's predictor: the map where it is confident, the fast IK elsewhere.
#[derive(Debug, Clone)]
pub struct MapPredictor<'a> {
    /// The selection's settings.
    pub config: &'a StrategyConfig,
    /// β̂ of each arm's joints (radians, the model's joint order; empty: none), added to the
    /// encoders before the IK.
    pub offsets: &'a [Vec<f64>],
}

impl Reachability for MapPredictor<'_> {
    fn predict(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        gaze: &[f64; 3],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError> {
        let estimate = arm.map.estimate(gaze)?;
        if estimate.inside && estimate.std.is_finite() && estimate.std <= self.config.predictor_above_std {
            return Ok((estimate.r, estimate.r - self.config.std_weight * estimate.std, Source::Map));
        }
        self.ik(index, arm, q, target)
    }

    fn check(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        target: &Point3<f64>,
    ) -> Result<Option<(f64, f64, Source)>, StrategyError> {
        self.ik(index, arm, q, target).map(Some)
    }
}

impl MapPredictor<'_> {
    /// The fast predictor: IK from `q` with β̂ added to the arm's joints, clipped to the joint
    /// box; its task error (from the ideal solution, the target itself) gives R by the labels
    /// of the attempts.
    fn ik(
        &self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError> {
        let mut start = q.to_vec();
        if let Some(offsets) = self.offsets.get(index).filter(|o| !o.is_empty()) {
            if offsets.len() != arm.model.variables().len() {
                return Err(StrategyError::Input(format!(
                    "{} offsets for the {} arm's {} joints",
                    offsets.len(),
                    arm.name,
                    arm.model.variables().len()
                )));
            }
            for (&v, b) in arm.model.variables().iter().zip(offsets) {
                start[v] += b;
            }
        }
        let config = ReachConfig::default();
        let (q_ik, distance) = arm.model.solve(&start, target, &config)?;
        let r = if distance <= config.epsilon_m {
            (1.0 + (1.0 - arm.model.joint_cost(&q_ik).0).clamp(0.0, 1.0)) / 2.0
        } else {
            (1.0 - (distance / self.config.predictor_error_scale_m).min(1.0)) / 2.0
        };
        Ok((r, r, Source::Predictor))
    }
}

/// Normalised squared distance of the torso and the neck from their range centres.
fn discomfort(body: &WholeBody, q: &[f64]) -> f64 {
    let torso = body.torso(q);
    let (torso_lower, torso_upper) = body.torso_limits();
    let gaze = body.gaze.gaze_of(q);
    let (gaze_lower, gaze_upper) = body.gaze.limits();
    let term = |v: f64, lo: f64, hi: f64| {
        if hi > lo { ((v - 0.5 * (lo + hi)) / (0.5 * (hi - lo))).powi(2) } else { 0.0 }
    };
    let mut sum = 0.0;
    for k in 0..3 {
        sum += term(torso[k], torso_lower[k], torso_upper[k]);
    }
    for k in 0..2 {
        sum += term(gaze[k], gaze_lower[k], gaze_upper[k]);
    }
    sum / 5.0
}

/// What one strategy predicts before its cost: the posture it would reach from and how far
/// the torso travels there; `None`: the target cannot be fixated.
struct Posture {
    q: Vec<f64>,
    gaze: [f64; 3],
    travel: f64,
}

impl Selector {
    /// A selector with no choice yet.
    pub fn new(config: StrategyConfig) -> Selector {
        Selector { config, reachable: Vec::new(), chosen: None, committed: false, predictors: Vec::new() }
    }

    /// The settings.
    pub fn config(&self) -> &StrategyConfig {
        &self.config
    }

    /// The posture strategy (`arm`, `torso`) reaches from at `q`: the head alone fixating
    /// the target, or the whole-body preparation's end (cached while target and torso stay).
    fn posture(
        &mut self,
        slot: usize,
        arm: &ArmView,
        torso: bool,
        q: &[f64],
        target: &Point3<f64>,
    ) -> Result<Option<Posture>, StrategyError> {
        if !torso {
            return Ok(match arm.body.gaze.fixate(q, target) {
                Ok(gaze) => Some(Posture { q: arm.body.gaze.apply(q, &gaze), gaze, travel: 0.0 }),
                Err(_) => None,
            });
        }
        let now = arm.body.torso(q);
        let config = &self.config;
        match &mut self.predictors[slot] {
            // A target that has moved a little: the preparation goes on from where it is.
            Some(p) if (p.target - target).norm() <= config.restart_beyond_m => {
                if (p.target - target).norm() > config.reuse_within_m {
                    p.target = *target;
                    p.preparation.retarget();
                }
            }
            // A new target, or one that jumped: it starts again from the robot's posture.
            predictor => {
                *predictor = Some(TorsoPredictor { target: *target, preparation: Preparation::new(q, &config.prepare) })
            }
        }
        let predictor = self.predictors[slot].as_mut().expect("set above");
        predictor.preparation.run(arm.body, arm.map, target, config.predictor_steps_per_cycle)?;
        let prepared = predictor.preparation.result(arm.body, arm.map)?;
        if !prepared.fixated {
            return Ok(None);
        }
        let end = arm.body.torso(&prepared.q);
        let travel = (0..3).map(|k| (end[k] - now[k]).abs()).fold(0.0, f64::max);
        Ok(Some(Posture { q: prepared.q.clone(), gaze: prepared.gaze, travel }))
    }

    /// Every strategy's cost for `target` (base frame) at posture `q`, B from `predictor`;
    /// `hysteresis` false gives each the plain verdict B > 0.5 (as the oracle does).
    pub fn costs(
        &mut self,
        arms: &[ArmView],
        q: &[f64],
        target: &Point3<f64>,
        predictor: &mut impl Reachability,
        hysteresis: bool,
    ) -> Result<Vec<StrategyCost>, StrategyError> {
        let slots = 2 * arms.len();
        if self.reachable.len() != slots {
            self.reachable = vec![false; slots];
            self.predictors = vec![None; slots];
            self.chosen = None;
            self.committed = false;
        }
        let config = self.config;
        let mut costs = Vec::with_capacity(slots);
        let mut postures = Vec::with_capacity(slots);
        for (a, arm) in arms.iter().enumerate() {
            for torso in [false, true] {
                let slot = 2 * a + torso as usize;
                let name = if torso { format!("{}+torso", arm.name) } else { arm.name.to_string() };
                let posture = self.posture(slot, arm, torso, q, target)?;
                let (r, bound, source, discomfort, travel, gaze, torso_joints) = match &posture {
                    Some(p) => {
                        let (r, bound, source) = predictor.predict(a, arm, &p.q, &p.gaze, target)?;
                        (r, bound, source, discomfort(arm.body, &p.q), p.travel, p.gaze, arm.body.torso(&p.q))
                    }
                    None => (0.0, 0.0, Source::Unfixated, 0.0, 0.0, arm.body.gaze.gaze_of(q), arm.body.torso(q)),
                };
                let laziness = if torso { config.laziness } else { 0.0 };
                let time_to_target_s = travel / config.prepare.max_body_speed;
                let extra = config.discomfort_weight * discomfort + laziness + config.time_weight * time_to_target_s;
                costs.push(StrategyCost {
                    name,
                    arm: a,
                    torso,
                    r,
                    bound,
                    source,
                    discomfort,
                    laziness,
                    time_to_target_s,
                    reachable: false,
                    cost: 1.0 - bound + extra,
                    gaze,
                    torso_joints,
                });
                postures.push(posture);
            }
        }
        // Where the decision hinges on the map's few hundredths of error (the two cheapest
        // strategies within `tie_band`, or a strategy's bound within `edge_band` of the
        // reached line), the fast predictor checks those strategies instead.
        let mut check = vec![false; slots];
        let mut open: Vec<usize> = (0..slots).filter(|&k| postures[k].is_some()).collect();
        open.sort_by(|&x, &y| costs[x].cost.total_cmp(&costs[y].cost));
        if let [first, second, ..] = open[..]
            && costs[second].cost - costs[first].cost < config.tie_band
        {
            (check[first], check[second]) = (true, true);
        }
        for &k in &open {
            check[k] |= (costs[k].bound - 0.5).abs() < config.edge_band;
        }
        for k in 0..slots {
            let (Some(p), true) = (&postures[k], check[k]) else { continue };
            let c = &mut costs[k];
            if let Some((r, bound, source)) = predictor.check(c.arm, &arms[c.arm], &p.q, target)? {
                (c.cost, c.r, c.bound, c.source) = (c.cost + c.bound - bound, r, bound, source);
            }
        }
        for (slot, c) in costs.iter_mut().enumerate() {
            let error = 1.0 - c.bound;
            let seen = c.source != Source::Unfixated;
            c.reachable = if !hysteresis {
                seen && c.bound > 0.5
            } else if self.reachable[slot] {
                seen && error <= config.leave_error
            } else {
                seen && error <= config.enter_error
            };
            if hysteresis {
                self.reachable[slot] = c.reachable;
            }
        }
        Ok(costs)
    }

    /// The costs once the torso predictors have finished for this target and posture: what
    /// [`Selector::costs`] gives after enough cycles (at most 100) with both held still.
    pub fn settled_costs(
        &mut self,
        arms: &[ArmView],
        q: &[f64],
        target: &Point3<f64>,
        predictor: &mut impl Reachability,
        hysteresis: bool,
    ) -> Result<Vec<StrategyCost>, StrategyError> {
        let mut costs = self.costs(arms, q, target, predictor, hysteresis)?;
        for _ in 0..100 {
            if self.predictions_settled() {
                break;
            }
            costs = self.costs(arms, q, target, predictor, hysteresis)?;
        }
        Ok(costs)
    }

    /// One selection cycle for a target that has just appeared and stays still: the choice
    /// once the torso predictors have finished ([`Selector::settled_costs`]).
    pub fn select_settled(
        &mut self,
        arms: &[ArmView],
        q: &[f64],
        target: &Point3<f64>,
        offsets: &[Vec<f64>],
    ) -> Result<Decision, StrategyError> {
        self.select_on_map(arms, q, target, offsets, true)
    }

    /// One selection cycle: the costs (B from the map and the fast predictor with β̂
    /// `offsets`), then the choice with hysteresis, the switching margin and the commitment.
    pub fn select(
        &mut self,
        arms: &[ArmView],
        q: &[f64],
        target: &Point3<f64>,
        offsets: &[Vec<f64>],
    ) -> Result<Decision, StrategyError> {
        self.select_on_map(arms, q, target, offsets, false)
    }

    /// The choice with B from the map and the fast predictor; the costs settled first when
    /// `settle`.
    fn select_on_map(
        &mut self,
        arms: &[ArmView],
        q: &[f64],
        target: &Point3<f64>,
        offsets: &[Vec<f64>],
        settle: bool,
    ) -> Result<Decision, StrategyError> {
        let config = self.config;
        let mut predictor = MapPredictor { config: &config, offsets };
        let costs = if settle {
            self.settled_costs(arms, q, target, &mut predictor, true)?
        } else {
            self.costs(arms, q, target, &mut predictor, true)?
        };
        Ok(self.choose(costs))
    }

    /// The choice among `costs` (from [`Selector::costs`]) with the switching rules.
    pub fn choose(&mut self, costs: Vec<StrategyCost>) -> Decision {
        let candidates = |k: &usize| costs[*k].reachable && costs[*k].cost <= self.config.cost_band;
        let best = (0..costs.len()).filter(candidates).min_by(|a, b| costs[*a].cost.total_cmp(&costs[*b].cost));
        let current = self.chosen.filter(candidates);
        let arrived =
            |k: usize| costs[k].time_to_target_s * self.config.prepare.max_body_speed <= self.config.arrived_rad;
        let (chosen, committed) = match (current, best) {
            // Commit until done: a torso strategy on its way is kept while it stays reachable.
            (Some(c), _) if self.committed && costs[c].torso && !arrived(c) => (Some(c), true),
            (Some(c), Some(b)) if costs[b].cost < costs[c].cost - self.config.switch_margin => (Some(b), false),
            (Some(c), _) => (Some(c), false),
            (None, b) => (b, false),
        };
        self.committed = chosen.is_some_and(|k| costs[k].torso && !arrived(k));
        self.chosen = chosen;
        Decision { chosen, costs, committed: committed || self.committed }
    }

    /// Whether every torso predictor has finished its preparation for the target it was
    /// last given (a decision for a target that has just appeared waits for this).
    pub fn predictions_settled(&self) -> bool {
        self.predictors.iter().flatten().all(|p| p.preparation.finished())
    }

    /// Forgets the choice, the hysteresis and the predictors (a new target).
    pub fn reset(&mut self) {
        self.reachable.clear();
        self.predictors.clear();
        self.chosen = None;
        self.committed = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reach::ReachSetup;

    /// B given by the test, the same for every strategy of an arm.
    struct Fixed(Vec<f64>);

    impl Reachability for Fixed {
        fn predict(
            &mut self,
            index: usize,
            _arm: &ArmView,
            _q: &[f64],
            _gaze: &[f64; 3],
            _target: &Point3<f64>,
        ) -> Result<(f64, f64, Source), StrategyError> {
            Ok((self.0[index], self.0[index], Source::Map))
        }
    }

    type TestArm = (ReachSetup, WholeBody, ReachabilityMap);

    /// The bundled robot's two arms with empty maps, and a target both eyes fixate at rest.
    fn arms() -> (Vec<TestArm>, Vec<f64>, Point3<f64>) {
        let (robot, profile) = crate::bundled_for_tests();
        let arms: Vec<_> = ["right", "left"]
            .iter()
            .map(|name| {
                let setup = ReachSetup::new(&robot, &profile, name).expect("setup");
                let body = setup.whole_body().expect("body");
                let map = ReachabilityMap::new(name, setup.lower, setup.upper).expect("map");
                (setup, body, map)
            })
            .collect();
        let q = arms[0].0.start();
        let target = arms[0].0.gaze.fixation(&q).expect("fixation").expect("the axes meet");
        (arms, q, target)
    }

    fn views(arms: &[TestArm]) -> Vec<ArmView<'_>> {
        arms.iter().map(|(s, b, m)| ArmView { name: &s.arm_name, model: &s.arm, body: b, map: m }).collect()
    }

    #[test]
    fn a_strategy_enters_below_xi1_and_is_lost_only_above_xi2() {
        let (arms, q, target) = arms();
        let views = views(&arms);
        let mut selector = Selector::new(StrategyConfig::default());
        let mut reachable_after = |bound: f64| {
            let costs = selector.costs(&views, &q, &target, &mut Fixed(vec![bound, 0.0]), true).expect("costs");
            costs[0].reachable
        };
        // e = 1 − B: 0.48 is not below ξ1 = 0.45; 0.44 is; 0.52 stays within ξ2 = 0.55; 0.56 not.
        assert!(!reachable_after(0.52));
        assert!(reachable_after(0.56));
        assert!(reachable_after(0.48));
        assert!(!reachable_after(0.44));
        assert!(!reachable_after(0.52), "lost, it must enter again below ξ1");
    }

    #[test]
    fn the_choice_changes_only_for_a_margin_and_none_when_nothing_is_reachable() {
        let (arms, q, target) = arms();
        let views = views(&arms);
        let mut selector = Selector::new(StrategyConfig::default());
        let mut decide = |right: f64, left: f64| {
            let costs = selector.costs(&views, &q, &target, &mut Fixed(vec![right, left]), true).expect("costs");
            selector.choose(costs).name().to_owned()
        };
        assert_eq!(decide(0.9, 0.8), "right");
        // Left cheaper, but by less than the margin (0.005): the right arm stays.
        assert_eq!(decide(0.9, 0.903), "right");
        assert_eq!(decide(0.9, 0.95), "left");
        assert_eq!(decide(0.3, 0.3), "none");
        // Without hysteresis the same small difference switches at once.
        let mut plain = Selector::new(StrategyConfig::default().without_hysteresis());
        let costs = plain.costs(&views, &q, &target, &mut Fixed(vec![0.9, 0.8]), false).expect("costs");
        assert_eq!(plain.choose(costs).name(), "right");
        let costs = plain.costs(&views, &q, &target, &mut Fixed(vec![0.9, 0.903]), false).expect("costs");
        assert_eq!(plain.choose(costs).name(), "left");
    }

    #[test]
    fn the_fast_predictor_adds_the_offsets_and_refuses_the_wrong_number() {
        let (arms, q, target) = arms();
        let views = views(&arms);
        let config = StrategyConfig::default();
        let gaze = views[0].body.gaze.gaze_of(&q);
        let plain = MapPredictor { config: &config, offsets: &[] }.ik(0, &views[0], &q, &target).expect("ik");
        // A shoulder pitch 40° off starts the IK elsewhere: a different answer.
        let mut offsets = vec![0.0; views[0].model.variables().len()];
        offsets[0] = 40f64.to_radians();
        let offsets = vec![offsets];
        let shifted = MapPredictor { config: &config, offsets: &offsets }.ik(0, &views[0], &q, &target).expect("ik");
        assert_eq!((plain.2, shifted.2), (Source::Predictor, Source::Predictor));
        assert!((plain.0 - shifted.0).abs() > 1e-6, "{plain:?} {shifted:?}");
        let wrong = vec![vec![0.0; 2]];
        let mut predictor = MapPredictor { config: &config, offsets: &wrong };
        // An empty map has no active field: the predictor answers, and finds the length wrong.
        let error = predictor.predict(0, &views[0], &q, &gaze, &target).expect_err("2 offsets for 7 joints");
        assert!(error.to_string().contains("2 offsets for the right arm's 7 joints"), "{error}");
    }

    fn cost(name: &str, arm: usize, torso: bool, cost: f64, travel_s: f64) -> StrategyCost {
        StrategyCost {
            name: name.into(),
            arm,
            torso,
            r: 0.8,
            bound: 0.8,
            source: Source::Map,
            discomfort: 0.0,
            laziness: if torso { 0.15 } else { 0.0 },
            time_to_target_s: travel_s,
            reachable: true,
            cost,
            gaze: [0.0; 3],
            torso_joints: [0.0; 3],
        }
    }

    #[test]
    fn a_torso_strategy_is_kept_until_the_torso_has_arrived() {
        let mut selector = Selector::new(StrategyConfig::default());
        let first = selector.choose(vec![cost("right", 0, false, 0.5, 0.0), cost("right+torso", 0, true, 0.3, 1.0)]);
        assert_eq!((first.name(), first.committed), ("right+torso", true));
        // On its way, a cheaper arm-only strategy does not take over.
        let moving = selector.choose(vec![cost("right", 0, false, 0.2, 0.0), cost("right+torso", 0, true, 0.3, 0.5)]);
        assert_eq!((moving.name(), moving.committed), ("right+torso", true));
        // Arrived: the arm alone, without the laziness penalty, is cheaper by more than the margin.
        let arrived = selector.choose(vec![cost("right", 0, false, 0.1, 0.0), cost("right+torso", 0, true, 0.25, 0.0)]);
        assert_eq!((arrived.name(), arrived.committed), ("right", false));
        // A committed strategy that stops being reachable is dropped at once.
        let mut selector = Selector::new(StrategyConfig::default());
        selector.choose(vec![cost("right", 0, false, 0.5, 0.0), cost("right+torso", 0, true, 0.3, 1.0)]);
        let mut lost = cost("right+torso", 0, true, 0.3, 0.8);
        lost.reachable = false;
        assert_eq!(selector.choose(vec![cost("right", 0, false, 0.5, 0.0), lost]).name(), "right");
    }
}
