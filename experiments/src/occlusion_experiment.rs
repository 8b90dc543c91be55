//! The occlusion experiments of Gaskett and Cheng on the simulated robot (arm with offsets
//! the model does not know), after the James protocol has learnt the forward map and Ĵ⁺
//! ([`crate::learn_arm`]):
//!
//! - 120 s of reaching to random fixated targets, the command blended from the closed loop
//!   (q̇ = −k·Ĵ⁺·u) and the open loop towards the inverted forward map's posture by the
//!   hand's visibility confidence; the SOM motor map learns online from every frame in which
//!   the hand is seen. Its coverage (the share of its 400 postures that put the hand inside
//!   both images) is measured every 20 s.
//! - reaches with everything visible (the SOM as the open loop), with the hand occluded
//!   (open loop alone: the forward map's posture, or the SOM's unit re-selected every
//!   cycle), and with the hand and the right eye occluded (the target moved from the last
//!   fixated one; the left eye re-fixates it keeping the last vergence).
//! - the hand appearing 0.3 s into an open-loop reach, while the arm still moves fast: the
//!   arm's peak joint acceleration from then on with the confidence ramp against a hard
//!   switch, with noise-free detections (the pixel noise's jitter would otherwise set both
//!   peaks).

use nalgebra::Point3;
use serde::Serialize;

use crate::learn_arm::{
    LEARNT_JOINTS, LearnArmConfig, LearnArmError, Learnt, MAX_DRAWS_PER_ITEM, learn, median, setup_error,
};
use bodyschema_calib::learn::forward::Redundancy;
use bodyschema_calib::learn::som::{Confidence, MotorMap, SomConfig, StepGains, blended_velocity};
use bodyschema_calib::reach::setup::ReachSetup;

/// Settings besides the protocol's ([`LearnArmConfig`]).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OcclusionConfig {
    /// Online learning time (s): 120, the paper's two minutes.
    pub learn_s: f64,
    /// Each learning reach lasts this long (s).
    pub reach_s: f64,
    /// Frames per second of the vision the SOM learns from (12.5).
    pub frame_period_s: f64,
    /// Gain of the open loop q̇ = k_o·(q_open − q) (1/s).
    pub open_gain: f64,
    /// Speed limit of each arm joint (rad/s).
    pub max_speed: f64,
    /// Targets of the occlusion reaches.
    pub reaches: usize,
    /// When the hand appears in the blending test (s): 0.3, while the open loop still moves
    /// the arm fast, so the two loops' commands differ (by 1 s the open loop has arrived and
    /// a switch changes little).
    pub appear_s: f64,
}

impl Default for OcclusionConfig {
    fn default() -> Self {
        OcclusionConfig {
            learn_s: 120.0,
            reach_s: 3.0,
            frame_period_s: 0.08,
            open_gain: 4.0,
            max_speed: 1.5,
            reaches: 30,
            appear_s: 0.3,
        }
    }
}

/// Median final errors of the two open-loop maps (mm).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ByMap {
    /// The inverted forward map (LWPR).
    pub lwpr: f64,
    /// The SOM alone.
    pub som: f64,
}

/// What the experiments measured (the acceptance's names).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct OcclusionReport {
    /// Share of the SOM's units whose posture puts the hand inside both images.
    pub som_coverage: f64,
    /// Coverage over the online learning, every 20 s (s, share).
    pub coverage_curve: Vec<(f64, f64)>,
    /// Frames the SOM learnt from.
    pub som_samples: u64,
    /// Everything visible, SOM open loop blended with the closed loop (mm).
    pub all_visible_median_error_mm: f64,
    /// Hand occluded: open loop only (mm).
    pub hand_occluded_median_error_mm: ByMap,
    /// Hand and one eye occluded, last vergence kept (mm; the forward map).
    pub hand_and_eye_occluded_median_error_mm: f64,
    /// The same with the SOM (mm).
    pub hand_and_eye_occluded_som_median_error_mm: f64,
    /// Median over the reaches of the peak joint acceleration after the hand appears,
    /// blended over its 0.5 s confidence ramp, over that of a hard switch.
    pub blend_peak_accel_ratio: f64,
    /// The settings.
    pub config: OcclusionConfig,
}

/// How the command is weighted between the loops.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Weighting {
    /// The confidence ramp.
    Ramp,
    /// 1 while the hand is seen, else 0.
    Hard,
}

/// Which open loop a reach uses.
enum OpenLoop<'m> {
    /// A fixed posture (the inverted forward map's).
    Posture(Vec<f64>),
    /// The SOM's best-matching unit, re-selected every cycle.
    Som(&'m MotorMap),
}

struct Reach<'r> {
    head: &'r [f64],
    gaze: [f64; 3],
    target: Point3<f64>,
}

/// A target drawn for a reach: where it is, the head fixating it, and its gaze code.
struct Target {
    position: Point3<f64>,
    head: Vec<f64>,
    gaze: [f64; 3],
}

/// What a reach hands each frame in which the hand is seen: the posture [gaze code, arm]
/// and the hand's mean distance from the image centres (px).
type Learner<'f> = dyn FnMut(&[f64], f64) -> Result<(), LearnArmError> + 'f;

/// How a simulated reach ended.
struct Ended {
    q_arm: Vec<f64>,
    error_mm: f64,
    /// Peak |q̈| (rad/s²) after the hand first became visible.
    peak_accel_after_seen: f64,
}

struct Experiment<'a> {
    learnt: Learnt<'a>,
    config: OcclusionConfig,
    period_s: f64,
    gain: f64,
    /// Whether the hand's detection is noisy (off for the switching test, whose peak would
    /// otherwise be the noise's cycle-to-cycle jitter in both weightings alike).
    pixel_noise: bool,
}

impl Experiment<'_> {
    fn gains(&self) -> StepGains {
        StepGains { closed: self.gain, open: self.config.open_gain, max_speed: self.config.max_speed }
    }

    fn setup(&self) -> &ReachSetup {
        self.learnt.arm.setup
    }

    /// A target the true arm reaches, fixated from rest; `None` when the eyes do not see it.
    fn draw_target(&mut self) -> Result<Option<Target>, LearnArmError> {
        let arm = &self.learnt.arm;
        let (q_target, _) = arm.babble(&mut self.learnt.rng)?;
        let position = arm.true_hand(&arm.posture(&q_target, None))?;
        let setup = arm.setup;
        let Ok(gaze) = setup.gaze.fixate(&setup.rest, &position) else { return Ok(None) };
        let head = setup.gaze.apply(&setup.rest, &gaze);
        Ok(arm.stereo(&head, &position)?.map(|_| Target { position, head, gaze }))
    }

    fn inverted(&self, gaze: &[f64; 3]) -> Result<Vec<f64>, LearnArmError> {
        let redundancy = Redundancy { joint: 1, value: self.learnt.rest[1], weight: 1e-3 };
        Ok(self.learnt.forward.invert(gaze, &self.learnt.rest, &redundancy).map_err(setup_error)?.q)
    }

    /// Simulates one reach from `q_arm` for `seconds`. The hand counts as seen when
    /// `hand_visible(t)` and both eyes see it; `learn` is handed each frame's posture and the
    /// hand's mean distance from the image centres while it is seen.
    #[allow(clippy::too_many_arguments)]
    fn reach(
        &mut self,
        reach: &Reach,
        mut q_arm: Vec<f64>,
        open: &OpenLoop,
        weighting: Weighting,
        hand_visible: impl Fn(f64) -> bool,
        seconds: f64,
        learn: &mut Learner,
    ) -> Result<Ended, LearnArmError> {
        let arm = &self.learnt.arm;
        let Some(target_px) = arm.stereo(reach.head, &reach.target)? else {
            return Err(LearnArmError::Setup("the target left the images".into()));
        };
        let centre = match self.setup().gaze.stereo_pixels(reach.head, &reach.target).map_err(setup_error)? {
            Some([(_, left, _), (_, right, _)]) => [right.cx, left.cx, left.cy],
            None => return Err(LearnArmError::Setup("the target left the images".into())),
        };
        let mut confidence = Confidence::default();
        let (mut previous_velocity, mut peak, mut seen_once) = (vec![0.0; LEARNT_JOINTS], 0.0_f64, false);
        let frame_every = (self.config.frame_period_s / self.period_s).round().max(1.0) as usize;
        let cycles = (seconds / self.period_s).round() as usize;
        for cycle in 0..cycles {
            let t = cycle as f64 * self.period_s;
            let hand = arm.true_hand(&arm.posture(&q_arm, Some(reach.head)))?;
            let hand_px = if hand_visible(t) { arm.stereo(reach.head, &hand)? } else { None };
            let c = match weighting {
                Weighting::Ramp => confidence.step(hand_px.is_some(), self.period_s),
                Weighting::Hard => f64::from(u8::from(hand_px.is_some())),
            };
            let closed = match hand_px {
                Some(px) => {
                    if cycle % frame_every == 0 {
                        let mut posture = reach.gaze.to_vec();
                        posture.extend_from_slice(&q_arm);
                        let distance = (0..3).map(|k| (px[k] - centre[k]).abs()).sum::<f64>() / 3.0;
                        learn(&posture, distance)?;
                    }
                    let error = [0, 1, 2].map(|k| px[k] - target_px[k]);
                    let seen = if self.pixel_noise { arm.noisy(error, &mut self.learnt.rng) } else { error };
                    self.learnt.inverse_map.velocity(&q_arm, &seen, self.gain).map_err(setup_error)?
                }
                None => vec![0.0; LEARNT_JOINTS],
            };
            let goal = match open {
                OpenLoop::Posture(q) => q.clone(),
                OpenLoop::Som(map) => map.open_loop(&reach.gaze, &q_arm).map_err(setup_error)?.to_vec(),
            };
            let velocity = blended_velocity(c, &closed, &goal, &q_arm, &self.gains());
            // From the cycle the hand is first seen on, the switch's own step included.
            seen_once |= hand_px.is_some();
            if seen_once {
                let accel = velocity.iter().zip(&previous_velocity).map(|(a, b)| ((a - b) / self.period_s).abs());
                peak = accel.fold(peak, f64::max);
            }
            for k in 0..LEARNT_JOINTS {
                q_arm[k] =
                    (q_arm[k] + velocity[k] * self.period_s).clamp(self.learnt.limits[k].0, self.learnt.limits[k].1);
            }
            previous_velocity = velocity;
        }
        let hand = arm.true_hand(&arm.posture(&q_arm, Some(reach.head)))?;
        Ok(Ended { error_mm: (hand - reach.target).norm() * 1e3, q_arm, peak_accel_after_seen: peak })
    }

    /// A reach from rest for the configured time, learning nothing (the occlusion tests).
    fn test_reach(
        &mut self,
        reach: &Reach,
        open: &OpenLoop,
        weighting: Weighting,
        hand_visible: impl Fn(f64) -> bool,
    ) -> Result<Ended, LearnArmError> {
        let rest = self.learnt.rest.clone();
        self.reach(reach, rest, open, weighting, hand_visible, self.config.reach_s, &mut |_: &[f64], _: f64| Ok(()))
    }

    /// The share of the SOM's units whose posture puts the true hand inside both images.
    fn coverage(&self, map: &MotorMap) -> Result<f64, LearnArmError> {
        let arm = &self.learnt.arm;
        let mut covered = 0;
        for unit in map.units() {
            let head = self.setup().gaze.apply(&self.setup().rest, &[unit[0], unit[1], unit[2]]);
            let hand = arm.true_hand(&arm.posture(&unit[3..], Some(&head)))?;
            covered += usize::from(arm.stereo(&head, &hand)?.is_some());
        }
        Ok(covered as f64 / map.units().len().max(1) as f64)
    }

    /// The gaze that fixates `target` with the left eye alone, the vergence held at
    /// `vergence`: Newton steps on the left pixel's offset from the principal point.
    fn fixate_left_eye(&self, from: &[f64; 3], target: &Point3<f64>) -> Result<Option<[f64; 3]>, LearnArmError> {
        let gaze = &self.setup().gaze;
        let rest = &self.setup().rest;
        let left = |g: &[f64; 3]| -> Result<Option<[f64; 2]>, LearnArmError> {
            Ok(gaze
                .stereo_pixels(&gaze.apply(rest, g), target)
                .map_err(setup_error)?
                .map(|[(l, i, _), _]| [l.x - i.cx, l.y - i.cy]))
        };
        let mut g = *from;
        for _ in 0..30 {
            let Some(r) = left(&g)? else { return Ok(None) };
            if r[0].abs() + r[1].abs() < 1e-3 {
                return Ok(Some(g));
            }
            let h = 1e-6;
            let mut jacobian = nalgebra::Matrix2::zeros();
            for k in 0..2 {
                let mut moved = g;
                moved[k] += h;
                let Some(rk) = left(&moved)? else { return Ok(None) };
                jacobian[(0, k)] = (rk[0] - r[0]) / h;
                jacobian[(1, k)] = (rk[1] - r[1]) / h;
            }
            let Some(step) = jacobian.lu().solve(&nalgebra::Vector2::new(-r[0], -r[1])) else { return Ok(None) };
            g[0] += step[0].clamp(-0.2, 0.2);
            g[1] += step[1].clamp(-0.2, 0.2);
        }
        Ok(None)
    }
}

/// Runs the protocol's learning, then the experiments, on the arm of `setup`.
pub fn run(
    setup: &ReachSetup,
    protocol: &LearnArmConfig,
    config: &OcclusionConfig,
    mut progress: impl FnMut(&str),
) -> Result<OcclusionReport, LearnArmError> {
    let learnt = learn(setup, protocol, &mut progress)?;
    let mut experiment = Experiment {
        learnt,
        config: config.clone(),
        period_s: protocol.period_s,
        gain: protocol.gain,
        pixel_noise: true,
    };
    let range: Vec<f64> = experiment.learnt.limits.iter().map(|(l, u)| u - l).collect();
    let mut som = MotorMap::new(SomConfig::default(), setup.lower, setup.upper, &experiment.learnt.rest, &range)
        .map_err(setup_error)?;

    // Online learning: reaches blended from the closed loop and the forward map's posture.
    progress("online SOM learning");
    let mut coverage_curve = vec![(0.0, experiment.coverage(&som)?)];
    let (mut t, mut next_check) = (0.0, 20.0);
    let mut q_arm = experiment.learnt.rest.clone();
    let mut draws = 0;
    while t < config.learn_s {
        draws += 1;
        if draws > MAX_DRAWS_PER_ITEM * 1000 {
            return Err(LearnArmError::Setup("no target could be fixated for the online learning".into()));
        }
        let Some(drawn) = experiment.draw_target()? else { continue };
        let open = OpenLoop::Posture(experiment.inverted(&drawn.gaze)?);
        let reach = Reach { head: &drawn.head, gaze: drawn.gaze, target: drawn.position };
        let mut train = |posture: &[f64], distance: f64| -> Result<(), LearnArmError> {
            som.train(posture, distance).map(|_| ()).map_err(setup_error)
        };
        let ended = experiment.reach(&reach, q_arm, &open, Weighting::Ramp, |_| true, config.reach_s, &mut train)?;
        q_arm = ended.q_arm;
        t += config.reach_s;
        if t >= next_check {
            coverage_curve.push((t, experiment.coverage(&som)?));
            next_check += 20.0;
        }
    }
    let som_coverage = experiment.coverage(&som)?;

    // The occlusion reaches, each from rest.
    progress("occlusion reaches");
    let (mut visible, mut lwpr, mut som_only, mut eye_lwpr, mut eye_som, mut ratios) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut last: Option<[f64; 3]> = None;
    let som_loop = OpenLoop::Som(&som);
    for _ in 0..MAX_DRAWS_PER_ITEM * config.reaches {
        if visible.len() == config.reaches {
            break;
        }
        let Some(drawn) = experiment.draw_target()? else { continue };
        let (target, gaze) = (drawn.position, drawn.gaze);
        let reach = Reach { head: &drawn.head, gaze, target };
        let posture = OpenLoop::Posture(experiment.inverted(&gaze)?);
        visible.push(experiment.test_reach(&reach, &som_loop, Weighting::Ramp, |_| true)?.error_mm);
        lwpr.push(experiment.test_reach(&reach, &posture, Weighting::Ramp, |_| false)?.error_mm);
        som_only.push(experiment.test_reach(&reach, &som_loop, Weighting::Ramp, |_| false)?.error_mm);
        // The hand appears after `appear_s`: the ramp against a hard switch.
        let appear = config.appear_s;
        experiment.pixel_noise = false;
        let ramp = experiment.test_reach(&reach, &posture, Weighting::Ramp, |t| t >= appear)?;
        let hard = experiment.test_reach(&reach, &posture, Weighting::Hard, |t| t >= appear)?;
        experiment.pixel_noise = true;
        if hard.peak_accel_after_seen > 0.0 {
            ratios.push(ramp.peak_accel_after_seen / hard.peak_accel_after_seen);
        }
        // Hand and right eye occluded: the target has moved here from the last one, which
        // the eyes fixated; the left eye re-fixates, the vergence stays.
        if let Some(previous) = last
            && let Some(g) = experiment.fixate_left_eye(&[previous[0], previous[1], previous[2]], &target)?
        {
            let one_eye_head = setup.gaze.apply(&setup.rest, &g);
            let one_eye = Reach { head: &one_eye_head, gaze: g, target };
            let posture = OpenLoop::Posture(experiment.inverted(&g)?);
            eye_lwpr.push(experiment.test_reach(&one_eye, &posture, Weighting::Ramp, |_| false)?.error_mm);
            eye_som.push(experiment.test_reach(&one_eye, &som_loop, Weighting::Ramp, |_| false)?.error_mm);
        }
        last = Some(gaze);
    }
    if visible.len() < config.reaches {
        return Err(LearnArmError::Setup(format!(
            "only {} of {} targets could be fixated",
            visible.len(),
            config.reaches
        )));
    }
    Ok(OcclusionReport {
        som_coverage,
        coverage_curve,
        som_samples: som.samples(),
        all_visible_median_error_mm: median(visible),
        hand_occluded_median_error_mm: ByMap { lwpr: median(lwpr), som: median(som_only) },
        hand_and_eye_occluded_median_error_mm: median(eye_lwpr),
        hand_and_eye_occluded_som_median_error_mm: median(eye_som),
        blend_peak_accel_ratio: median(ratios),
        config: config.clone(),
    })
}
