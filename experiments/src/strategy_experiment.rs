//! The experiments of `bodyschema reach strategy`: strategy selection over the robot's arms
//! and its torso on simulated targets, against an oracle that tries every strategy on the
//! true model.
//!
//! - targets: single decisions for targets drawn as in `reach wholebody` (some need the
//!   torso), plus targets the arm alone reaches and targets out of every strategy's reach;
//!   the chosen strategy is carried out on the true model.
//! - sweep: a target moving from the first arm's side to the second's, then away out of
//!   reach (the paper's figures 8–9), seen through the simulated stereo vision and the
//!   short-term memory; every control cycle's choice is compared with the oracle's.
//! - boundary hold: the target held where the choice changes from one arm to the other, with
//!   5 mm of noise, for 60 s, with and without hysteresis.
//! - occlusions: a still target hidden for 0.5 s every 2 s; the memory's error while hidden.
//! - search: the arbiter and the inhibition-of-return map find a target placed at random.

use std::time::Instant;

use nalgebra::{Point3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::detections::{DetectorConfig, SimObject, StereoDetector};
pub use super::strategy_report::{StrategyReport, SweepRow, TargetRow};
use bodyschema_calib::control::gaze::{GazeError, GazeModel};
use bodyschema_calib::decide::arbiter::{Arbiter, InhibitionOfReturn, TRACK};
use bodyschema_calib::decide::memory::{MemoryConfig, ObjectCriteria, ShortTermMemory};
use bodyschema_calib::decide::strategy::{
    ArmView, Decision, Reachability, Selector, Source, StrategyConfig, StrategyCost, StrategyError,
};
use bodyschema_calib::random::standard_normal;
use bodyschema_calib::reach::ReachSetup;
use bodyschema_calib::reach::attempt::{ReachConfig, attempt};
use bodyschema_calib::reach::map::ReachabilityMap;
use bodyschema_calib::reach::wholebody::WholeBody;

/// An error of the experiments.
#[derive(Debug, thiserror::Error)]
pub enum ExperimentError {
    /// The selection failed.
    #[error(transparent)]
    Strategy(#[from] StrategyError),
    /// The gaze failed.
    #[error(transparent)]
    Gaze(#[from] GazeError),
    /// An arm's reach setup failed (drawing a target).
    #[error(transparent)]
    Reach(#[from] bodyschema_calib::reach::ReachSetupError),
    /// The setup cannot run the experiment; the message says why.
    #[error("{0}")]
    Setup(String),
}

/// Settings of the experiments.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StrategyExperimentConfig {
    /// Single-decision targets.
    pub targets: usize,
    /// Control period of the simulated loops (s).
    pub period_s: f64,
    /// Duration of the sideways part of the sweep (s); the receding part takes half as long.
    pub sweep_s: f64,
    /// Duration of the boundary hold (s).
    pub hold_s: f64,
    /// Noise of the held target's position (m, per axis, per frame).
    pub hold_noise_m: f64,
    /// Duration of each occlusion (s).
    pub occlusion_s: f64,
    /// Searches for targets placed at random.
    pub searches: usize,
    /// Seed of every random draw.
    pub seed: u64,
}

impl Default for StrategyExperimentConfig {
    fn default() -> Self {
        StrategyExperimentConfig {
            targets: 125,
            period_s: 0.04,
            sweep_s: 16.0,
            hold_s: 60.0,
            hold_noise_m: 0.005,
            occlusion_s: 0.5,
            searches: 20,
            seed: 1,
        }
    }
}

/// One arm as the experiments use it: its reaching setup, torso model and learnt map.
#[derive(Debug, Clone)]
pub struct ExperimentArm {
    /// The arm's setup (gaze, reaching kinematics, rest posture, gaze box).
    pub setup: ReachSetup,
    /// The torso carrying the gaze.
    pub body: WholeBody,
    /// The arm's learnt map.
    pub map: ReachabilityMap,
}

impl ExperimentArm {
    fn view(&self) -> ArmView<'_> {
        ArmView { name: &self.setup.arm_name, model: &self.setup.arm, body: &self.body, map: &self.map }
    }
}

/// The oracle's predictor: an attempt on the true model from the strategy's posture.
struct AttemptOracle<'a> {
    arms: &'a [ExperimentArm],
}

impl Reachability for AttemptOracle<'_> {
    fn predict(
        &mut self,
        index: usize,
        arm: &ArmView,
        q: &[f64],
        _gaze: &[f64; 3],
        target: &Point3<f64>,
    ) -> Result<(f64, f64, Source), StrategyError> {
        let outcome = attempt(arm.model, &self.arms[index].setup.eyes, q, target, &ReachConfig::default())?;
        // B > 0.5 exactly when reached: a reached attempt's R is at least 0.5, and R = 0.5
        // (reached with every joint at a limit) is nudged above.
        let bound = if outcome.reached { outcome.r.max(0.5 + 1e-9) } else { outcome.r.min(0.5) };
        Ok((outcome.r, bound, Source::Attempt))
    }
}

/// The cheapest strategy that counts as reachable and lies within the band: the choice
/// without memory of the previous one.
fn cheapest(costs: &[StrategyCost], band: f64) -> Option<usize> {
    (0..costs.len())
        .filter(|&k| costs[k].reachable && costs[k].cost <= band)
        .min_by(|&a, &b| costs[a].cost.total_cmp(&costs[b].cost))
}

fn name_of(costs: &[StrategyCost], chosen: Option<usize>) -> String {
    chosen.map_or_else(|| "none".to_owned(), |k| costs[k].name.clone())
}

/// The experiments on `arms` (all of one robot, the first arm's rest posture used for all).
#[derive(Debug)]
pub struct StrategyExperiment<'a> {
    arms: &'a [ExperimentArm],
    config: StrategyExperimentConfig,
    strategy: StrategyConfig,
    /// Time spent in selection cycles and their count, for `select_us`.
    select_s: Vec<f64>,
}

impl<'a> StrategyExperiment<'a> {
    /// The experiments on `arms` with the selection settings `strategy`.
    pub fn new(
        arms: &'a [ExperimentArm],
        config: StrategyExperimentConfig,
        strategy: StrategyConfig,
    ) -> Result<StrategyExperiment<'a>, ExperimentError> {
        if arms.len() < 2 {
            return Err(ExperimentError::Setup(format!(
                "strategy selection needs two arms with gaze boxes in the profile, found {}",
                arms.len()
            )));
        }
        Ok(StrategyExperiment { arms, config, strategy, select_s: Vec::new() })
    }

    fn views(&self) -> Vec<ArmView<'a>> {
        self.arms.iter().map(ExperimentArm::view).collect()
    }

    fn gaze(&self) -> &'a GazeModel {
        &self.arms[0].body.gaze
    }

    fn rest(&self) -> &'a [f64] {
        &self.arms[0].setup.rest
    }

    /// The rest posture with the head fixating `target`, or at the first box's centre when it
    /// cannot.
    fn fixating(&self, q: &[f64], target: &Point3<f64>) -> Vec<f64> {
        match self.gaze().fixate(q, target) {
            Ok(g) => self.gaze().apply(q, &g),
            Err(_) => q.to_vec(),
        }
    }

    /// Runs every experiment; `progress` is told the name of each as it starts.
    pub fn run(&mut self, mut progress: impl FnMut(&str)) -> Result<StrategyReport, ExperimentError> {
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ 0x5717);
        progress("single-decision targets");
        let target_rows = self.targets(&mut rng)?;
        progress("sweep");
        let sweep = self.sweep()?;
        progress("boundary hold");
        let (boundary_m, boundary_cost_gap_std, boundary_switches, boundary_switches_without_hysteresis) =
            self.boundary_hold()?;
        progress("occlusions");
        let (occlusion_bridge_error_mm, occlusion_mean_error_mm) = self.occlusions()?;
        progress("search");
        let search_fixations = self.searches(&mut rng)?;

        let n = target_rows.len().max(1) as f64;
        let reachable: Vec<&TargetRow> = target_rows.iter().filter(|r| !r.reachable_by.is_empty()).collect();
        let executed: Vec<(f64, f64)> =
            target_rows.iter().filter_map(|r| Some((r.r_estimated?, r.r_actual?))).collect();
        let agree = sweep.iter().filter(|r| r.chosen == r.oracle).count();
        let select_us = 1e6 * self.select_s.iter().sum::<f64>() / self.select_s.len().max(1) as f64;
        let select_max_us = 1e6 * self.select_s.iter().copied().fold(0.0, f64::max);
        Ok(StrategyReport {
            success_rate: target_rows.iter().filter(|r| r.success).count() as f64 / n,
            reachable_targets: reachable.len(),
            reachable_reached: reachable.iter().filter(|r| r.chosen != "none" && r.success).count(),
            wrong_none_rate: reachable.iter().filter(|r| r.chosen == "none").count() as f64 / n,
            mean_abs_r_error: executed.iter().map(|(e, a)| (e - a).abs()).sum::<f64>() / executed.len().max(1) as f64,
            oracle_agreement: agree as f64 / sweep.len().max(1) as f64,
            boundary_switches,
            boundary_switches_without_hysteresis,
            boundary_m,
            boundary_cost_gap_std,
            occlusion_bridge_error_mm,
            occlusion_mean_error_mm,
            search_fixations_mean: search_fixations.iter().sum::<usize>() as f64 / search_fixations.len().max(1) as f64,
            search_fixations,
            select_us,
            select_max_us,
            targets: target_rows.len(),
            target_rows,
            sweep,
            strategies: self.strategy_names(),
            config: self.strategy,
        })
    }

    fn strategy_names(&self) -> Vec<String> {
        self.arms.iter().flat_map(|a| [a.setup.arm_name.clone(), format!("{}+torso", a.setup.arm_name)]).collect()
    }

    /// Carries out strategy `k` of `costs` on the true model from `q`: R and whether it reached.
    fn carry_out(
        &self,
        costs: &[StrategyCost],
        k: usize,
        q: &[f64],
        target: &Point3<f64>,
    ) -> Result<(f64, bool), ExperimentError> {
        let cost = &costs[k];
        if cost.source == Source::Unfixated {
            return Ok((0.0, false));
        }
        let arm = &self.arms[cost.arm];
        let posture = arm.body.with_torso(&self.gaze().apply(q, &cost.gaze), &cost.torso_joints);
        let outcome = attempt(&arm.setup.arm, &arm.setup.eyes, &posture, target, &ReachConfig::default())
            .map_err(StrategyError::from)?;
        Ok((outcome.r, outcome.reached))
    }

    /// The single-decision targets: a third each drawn as `reach wholebody` does, fixated
    /// from rest in an arm's gaze box, and pushed 0.3–0.6 m farther along the line of sight.
    fn targets(&mut self, rng: &mut ChaCha8Rng) -> Result<Vec<TargetRow>, ExperimentError> {
        let views = self.views();
        let mut rows = Vec::with_capacity(self.config.targets);
        while rows.len() < self.config.targets {
            let arm = &self.arms[rng.random_range(0..self.arms.len())];
            let kind = ["wholebody", "free", "far"][rows.len() % 3];
            let target = match kind {
                "wholebody" => match arm.setup.draw_torso_target(&arm.map, rng, 20_000)? {
                    Some(t) => t,
                    None => continue,
                },
                _ => {
                    let g = arm.setup.draw(rng);
                    let q = arm.setup.gaze.apply(&arm.setup.rest, &g);
                    let Some(p) = arm.setup.gaze.fixation(&q)? else { continue };
                    if kind == "far" { p + self.sight_direction(&q)? * rng.random_range(0.3..0.6) } else { p }
                }
            };
            let q0 = self.fixating(self.rest(), &target);
            // A fresh selector: nothing carried over from the previous target.
            let mut selector = Selector::new(self.strategy);
            let decision = selector.select_settled(&views, &q0, &target, &[])?;
            let mut oracle_selector = Selector::new(self.strategy);
            let oracle_costs =
                oracle_selector.settled_costs(&views, &q0, &target, &mut AttemptOracle { arms: self.arms }, false)?;
            let oracle = cheapest(&oracle_costs, self.strategy.cost_band);
            let reachable_by: Vec<String> =
                oracle_costs.iter().filter(|c| c.reachable).map(|c| c.name.clone()).collect();
            let (r_estimated, r_actual, success) = match decision.chosen {
                Some(k) => {
                    let (r, reached) = self.carry_out(&decision.costs, k, &q0, &target)?;
                    (Some(decision.costs[k].r), Some(r), reached)
                }
                None => (None, None, reachable_by.is_empty()),
            };
            rows.push(TargetRow {
                kind,
                target_m: [target.x, target.y, target.z],
                chosen: decision.name().to_owned(),
                oracle: name_of(&oracle_costs, oracle),
                reachable_by,
                r_estimated,
                r_actual,
                success,
                costs: decision.costs,
            });
        }
        Ok(rows)
    }

    /// The direction of the line of sight at `q`, away from the eyes: from the fixation
    /// point towards the one a slightly smaller vergence fixates.
    fn sight_direction(&self, q: &[f64]) -> Result<Vector3<f64>, ExperimentError> {
        let gaze = self.gaze().gaze_of(q);
        let near = self.gaze().fixation(q)?;
        let far = self.gaze().fixation(&self.gaze().apply(q, &[gaze[0], gaze[1], gaze[2] * 0.8]))?;
        match (near, far) {
            (Some(n), Some(f)) if (f - n).norm() > 1e-6 => Ok((f - n).normalize()),
            _ => Err(ExperimentError::Setup("the eyes' axes do not meet at the target".into())),
        }
    }

    /// The centre of the points an arm's map has seen reached.
    fn reached_centre(&self, arm: &ExperimentArm) -> Result<Point3<f64>, ExperimentError> {
        let mut sum = Vector3::zeros();
        let mut n = 0.0;
        for a in arm.map.attempts().iter().filter(|a| a.reached) {
            if let Some(p) = arm.setup.gaze.fixation(&arm.setup.gaze.apply(&arm.setup.rest, &a.gaze))? {
                sum += p.coords;
                n += 1.0;
            }
        }
        if n == 0.0 {
            return Err(ExperimentError::Setup(format!("the {} arm's map has no reached attempt", arm.setup.arm_name)));
        }
        Ok(Point3::from(sum / n))
    }

    /// The sweep's path: from beyond the first arm's reached centre to beyond the second's
    /// in `sweep_s`, then away from the eyes, out of reach, in half that time.
    fn sweep_path(&self) -> Result<impl Fn(f64) -> Point3<f64> + use<>, ExperimentError> {
        let (c0, c1) = (self.reached_centre(&self.arms[0])?, self.reached_centre(&self.arms[1])?);
        let across = c1 - c0;
        let (start, end) = (c0 - across * 0.3, c1 + across * 0.3);
        let away = self.sight_direction(&self.fixating(self.rest(), &end))?;
        let (sweep_s, recede_s) = (self.config.sweep_s, self.config.sweep_s / 2.0);
        Ok(move |t: f64| {
            if t <= sweep_s {
                start + (end - start) * (t / sweep_s)
            } else {
                end + away * (0.5 * ((t - sweep_s) / recede_s).min(1.0))
            }
        })
    }

    /// One selection cycle: the memory's target at `now_s`, then the decision for it.
    fn select_cycle(
        &self,
        selector: &mut Selector,
        memory: &mut ShortTermMemory,
        previous: &mut Option<u64>,
        q: &[f64],
        now_s: f64,
    ) -> Result<(Option<Point3<f64>>, Decision), ExperimentError> {
        memory.prune(now_s);
        let target = memory.target(*previous, &ObjectCriteria::default(), now_s);
        *previous = target.map(|t| t.id);
        let decision = match target {
            Some(t) => selector.select(&self.views(), q, &t.position, &[])?,
            None => selector.choose(Vec::new()),
        };
        Ok((target.map(|t| t.position), decision))
    }

    /// [`Self::select_cycle`], its time added to `select_us`.
    fn select_timed(
        &mut self,
        selector: &mut Selector,
        memory: &mut ShortTermMemory,
        previous: &mut Option<u64>,
        q: &[f64],
        now_s: f64,
    ) -> Result<(Option<Point3<f64>>, Decision), ExperimentError> {
        let start = Instant::now();
        let answer = self.select_cycle(selector, memory, previous, q, now_s)?;
        self.select_s.push(start.elapsed().as_secs_f64());
        Ok(answer)
    }

    /// The robot's motion for one cycle: the head fixates `target`, and the torso moves
    /// towards the chosen torso strategy's posture at its speed limit.
    fn move_robot(&self, q: &[f64], target: Option<&Point3<f64>>, decision: &Decision) -> Vec<f64> {
        let mut q = match target {
            Some(t) => self.fixating(q, t),
            None => q.to_vec(),
        };
        if let Some(chosen) = decision.strategy().filter(|c| c.torso) {
            let body = &self.arms[chosen.arm].body;
            let now = body.torso(&q);
            let step = self.strategy.prepare.max_body_speed * self.config.period_s;
            let next = [0, 1, 2].map(|k| now[k] + (chosen.torso_joints[k] - now[k]).clamp(-step, step));
            q = body.with_torso(&q, &next);
        }
        q
    }

    fn sweep(&mut self) -> Result<Vec<SweepRow>, ExperimentError> {
        let path = self.sweep_path()?;
        let views = self.views();
        let mut detector = StereoDetector::new(DetectorConfig::default(), self.config.seed ^ 0x5eed);
        let mut memory = ShortTermMemory::new(MemoryConfig::default());
        let mut selector = Selector::new(self.strategy);
        let mut oracle_selector = Selector::new(self.strategy);
        let mut previous = None;
        let mut q = self.fixating(self.rest(), &path(0.0));
        let cycles = (1.5 * self.config.sweep_s / self.config.period_s).round() as usize;
        let mut rows = Vec::with_capacity(cycles);
        for cycle in 0..=cycles {
            let t = cycle as f64 * self.config.period_s;
            let truth = path(t);
            for blob in detector.step(self.gaze(), &q, t, Some(&SimObject::ball(truth)))? {
                memory.observe(blob).map_err(|e| ExperimentError::Setup(e.to_string()))?;
            }
            let (remembered, decision) = self.select_timed(&mut selector, &mut memory, &mut previous, &q, t)?;
            let oracle_costs =
                oracle_selector.costs(&views, &q, &truth, &mut AttemptOracle { arms: self.arms }, false)?;
            let oracle = cheapest(&oracle_costs, self.strategy.cost_band);
            rows.push(SweepRow {
                t_s: t,
                target_m: [truth.x, truth.y, truth.z],
                remembered_m: remembered.map(|p| [p.x, p.y, p.z]),
                chosen: decision.name().to_owned(),
                oracle: name_of(&oracle_costs, oracle),
                costs: decision.costs.iter().map(|c| c.cost).collect(),
                oracle_costs: oracle_costs.iter().map(|c| c.cost).collect(),
            });
            q = self.move_robot(&q, remembered.as_ref(), &decision);
        }
        Ok(rows)
    }

    /// The point on the sweep's sideways segment where the choice (without hysteresis, from
    /// rest) changes from what it is at the start: 30 bisections.
    fn boundary(&self) -> Result<Point3<f64>, ExperimentError> {
        let path = self.sweep_path()?;
        let views = self.views();
        let choice_at = |s: f64| -> Result<String, ExperimentError> {
            let p = path(s * self.config.sweep_s);
            let q = self.fixating(self.rest(), &p);
            let mut selector = Selector::new(self.strategy);
            let mut predictor =
                bodyschema_calib::decide::strategy::MapPredictor { config: &self.strategy, offsets: &[] };
            let costs = selector.settled_costs(&views, &q, &p, &mut predictor, false)?;
            Ok(name_of(&costs, cheapest(&costs, self.strategy.cost_band)))
        };
        let first = choice_at(0.0)?;
        let (mut lo, mut hi) = (0.0, 1.0);
        if choice_at(hi)? == first {
            return Err(ExperimentError::Setup(format!("the choice is '{first}' along the whole sweep")));
        }
        for _ in 0..30 {
            let mid = 0.5 * (lo + hi);
            if choice_at(mid)? == first {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Ok(path(0.5 * (lo + hi) * self.config.sweep_s))
    }

    /// Holds the target on the boundary with noise; switches with and without hysteresis.
    fn boundary_hold(&mut self) -> Result<([f64; 3], f64, usize, usize), ExperimentError> {
        let boundary = self.boundary()?;
        let mut rng = ChaCha8Rng::seed_from_u64(self.config.seed ^ 0xb0de);
        let mut detector = StereoDetector::new(DetectorConfig::default(), self.config.seed ^ 0xde7e);
        let mut memory = ShortTermMemory::new(MemoryConfig::default());
        let mut with = Selector::new(self.strategy);
        let mut without = Selector::new(self.strategy.without_hysteresis());
        let (mut previous, mut previous_without) = (None, None);
        let (mut last, mut last_without) = (None::<String>, None::<String>);
        let (mut switches, mut switches_without) = (0, 0);
        let mut q = self.fixating(self.rest(), &boundary);
        let mut truth = boundary;
        let cycles = (self.config.hold_s / self.config.period_s).round() as usize;
        let frame = DetectorConfig::default().frame_period_s;
        let mut next_jitter = 0.0;
        let mut gaps = Vec::with_capacity(cycles);
        for cycle in 0..=cycles {
            let t = cycle as f64 * self.config.period_s;
            if t >= next_jitter {
                let noise = Vector3::from_fn(|_, _| standard_normal(&mut rng) * self.config.hold_noise_m);
                truth = boundary + noise;
                next_jitter += frame;
            }
            for blob in detector.step(self.gaze(), &q, t, Some(&SimObject::ball(truth)))? {
                memory.observe(blob).map_err(|e| ExperimentError::Setup(e.to_string()))?;
            }
            let (remembered, decision) = self.select_timed(&mut with, &mut memory, &mut previous, &q, t)?;
            let mut open: Vec<f64> = decision.costs.iter().filter(|c| c.reachable).map(|c| c.cost).collect();
            open.sort_by(f64::total_cmp);
            if let [first, second, ..] = open[..] {
                gaps.push(second - first);
            }
            let mut memory_copy = memory.clone();
            let (_, plain) = self.select_cycle(&mut without, &mut memory_copy, &mut previous_without, &q, t)?;
            for (name, last, count) in
                [(decision.name(), &mut last, &mut switches), (plain.name(), &mut last_without, &mut switches_without)]
            {
                // Counted from the first strategy chosen: none until the first blob arrives
                // is not a switch.
                if last.as_deref().is_some_and(|l| l != name) {
                    *count += 1;
                }
                if last.is_some() || name != "none" {
                    *last = Some(name.to_owned());
                }
            }
            q = self.move_robot(&q, remembered.as_ref(), &decision);
        }
        let mean = gaps.iter().sum::<f64>() / gaps.len().max(1) as f64;
        let gap_std = (gaps.iter().map(|g| (g - mean).powi(2)).sum::<f64>() / gaps.len().max(1) as f64).sqrt();
        Ok(([boundary.x, boundary.y, boundary.z], gap_std, switches, switches_without))
    }

    /// A still target at the first arm's reached centre, hidden for `occlusion_s` every 2 s
    /// over 20 s: the largest and the mean error of the memory's target while hidden (mm).
    fn occlusions(&mut self) -> Result<(f64, f64), ExperimentError> {
        let truth = self.reached_centre(&self.arms[0])?;
        let mut detector = StereoDetector::new(DetectorConfig::default(), self.config.seed ^ 0x0cc1);
        let mut memory = ShortTermMemory::new(MemoryConfig::default());
        let mut previous = None;
        let q = self.fixating(self.rest(), &truth);
        let (mut worst, mut sum, mut hidden_cycles) = (0.0_f64, 0.0, 0usize);
        let cycles = (20.0 / self.config.period_s).round() as usize;
        for cycle in 0..=cycles {
            let t = cycle as f64 * self.config.period_s;
            let phase = t % 2.0;
            let hidden = t >= 2.0 && phase < self.config.occlusion_s;
            let object = SimObject::ball(truth);
            for blob in detector.step(self.gaze(), &q, t, (!hidden).then_some(&object))? {
                memory.observe(blob).map_err(|e| ExperimentError::Setup(e.to_string()))?;
            }
            memory.prune(t);
            let target = memory.target(previous, &ObjectCriteria::default(), t);
            previous = target.map(|p| p.id);
            if hidden {
                let error = target.map_or(f64::INFINITY, |p| (p.position - truth).norm());
                worst = worst.max(error);
                sum += error;
                hidden_cycles += 1;
            }
        }
        Ok((worst * 1e3, sum / hidden_cycles.max(1) as f64 * 1e3))
    }

    /// Searches for targets placed at random where the head can see them: the arbiter hands
    /// the head to the search until the target is tracked; each search fixation goes to the
    /// inhibition-of-return map's lowest cell and dwells 0.4 s. The fixations of each search
    /// (at most 200).
    fn searches(&mut self, rng: &mut ChaCha8Rng) -> Result<Vec<usize>, ExperimentError> {
        let gaze = self.gaze();
        let (lower, upper) = gaze.limits();
        let rest = self.rest().to_vec();
        let vergence = 0.5 * (self.arms[0].setup.lower[2] + self.arms[0].setup.upper[2]);
        let ior_for = |seed| InhibitionOfReturn::new([lower[0], upper[0]], [lower[1], upper[1]], seed);
        let template = ior_for(0);
        let cells = template.shape().0 * template.shape().1;
        let mut fixations = Vec::with_capacity(self.config.searches);
        let dwell_cycles = (0.4 / self.config.period_s).round().max(1.0) as usize;
        for search in 0..self.config.searches {
            // A target some search fixation sees in both eyes.
            let target = loop {
                let g = [0, 1, 2].map(|k| {
                    let (lo, hi) = if k == 2 {
                        (self.arms[0].setup.lower[2], self.arms[0].setup.upper[2])
                    } else {
                        (lower[k], upper[k])
                    };
                    rng.random_range(lo..hi)
                });
                let Some(p) = gaze.fixation(&gaze.apply(&rest, &g))? else { continue };
                let mut seen = false;
                for k in 0..cells {
                    let [pan, tilt] = template.centre(k);
                    if let Some(px) = gaze.stereo_pixels(&gaze.apply(&rest, &[pan, tilt, vergence]), &p)? {
                        seen |= px.iter().all(|(px, i, _)| i.contains(px));
                    }
                }
                if seen {
                    break p;
                }
            };
            let seed = self.config.seed.wrapping_mul(1000).wrapping_add(search as u64);
            let mut ior = ior_for(seed);
            let mut arbiter = Arbiter::head();
            let mut detector = StereoDetector::new(DetectorConfig::default(), seed ^ 0x5ea7c4);
            let mut memory = ShortTermMemory::new(MemoryConfig::default());
            let (mut t, mut count) = (0.0, 0usize);
            let mut q = gaze.apply(&rest, &[0.0, 0.0, vergence]);
            let object = SimObject::ball(target);
            'search: while count < 200 {
                let [pan, tilt] = ior.next();
                q = gaze.apply(&q, &[pan, tilt, vergence]);
                ior.visit(pan, tilt);
                count += 1;
                for _ in 0..dwell_cycles {
                    t += self.config.period_s;
                    for blob in detector.step(gaze, &q, t, Some(&object))? {
                        memory.observe(blob).map_err(|e| ExperimentError::Setup(e.to_string()))?;
                    }
                    memory.prune(t);
                    ior.relax(self.config.period_s);
                    let tracking = memory.target(None, &ObjectCriteria::default(), t).is_some();
                    if arbiter.step(&[if tracking { 1.0 } else { 0.0 }, 1.0], self.config.period_s) == TRACK {
                        break 'search;
                    }
                }
            }
            fixations.push(count);
        }
        Ok(fixations)
    }
}
