//! The stateful selector: every strategy's posture and cost, the fast predictor's checks
//! where the decision hinges on the map's error, the hysteresis on the task error, and the
//! choice with the switching margin and commit-until-done.

use nalgebra::Point3;

use super::cost::discomfort;
use super::{ArmView, Decision, MapPredictor, Reachability, Source, StrategyConfig, StrategyCost, StrategyError};
use crate::reach::wholebody::Preparation;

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
