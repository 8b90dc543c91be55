//! Whole-body preparatory motion of Jamone et al. (RAS 2014): before reaching for a target
//! that is fixated but badly reachable, the body moves so that the gaze that fixates it climbs
//! the reachability map; when the neck and eyes cannot turn far enough to fixate it, the body
//! turns the head onto it.
//!
//! With the target fixated, the map's gradient J_RS gives the desired gaze velocity
//! q̇_gaze^d = J_RS⁺·(R_max − R), and the torso [yaw, pitch, roll] moves with
//! q̇_body = K_bh·q̇_gaze^d. K_bh is a constant, twice the transpose of ∂q_gaze/∂q_body (the
//! change of the fixating gaze per torso motion) taken once at the home posture: see
//! [`WholeBody::k_bh`] for why not its inverse. The gaze controller q̇_gaze = −G·x keeps the
//! target fixated meanwhile (with the gaze change the torso causes as feed-forward). When a
//! gaze joint is at its limit and x still pushes it there before the target is fixated, the
//! body takes over that part: q̇_body = −G_w·x with G_w = (∂q_gaze/∂q_body)ᵀ·S·G, S selecting
//! the saturated gaze joints.
//!
//! Two departures from the paper, both because the map is least accurate where it has seen
//! least: the climb is on the map's lower confidence bound R − κ·σ (σ LWPR's confidence)
//! rather than on R, and it stays a margin inside the gaze box the map was learnt on.
//!
//! Tuning: docs/RESULTS.md#whole-body-preparation.

use nalgebra::{Matrix3, Point3, Vector3};

use crate::control::gaze::{GazeError, GazeModel};
use crate::reach::lwpr::LwprError;
use crate::reach::map::{Estimate, ReachabilityMap};
use bodyschema_model::{ModelError, Robot};

/// An error of the whole-body preparation: the gaze, the model, the map, or a singular torso.
#[derive(Debug, thiserror::Error)]
pub enum WholeBodyError {
    /// The gaze geometry failed (a point the eyes cannot fixate).
    #[error(transparent)]
    Gaze(#[from] GazeError),
    /// The robot model failed (an unknown joint or link, wrong joint positions).
    #[error(transparent)]
    Model(#[from] ModelError),
    /// The reachability map could not be read.
    #[error(transparent)]
    Map(#[from] LwprError),
    /// The torso cannot move the gaze at the home posture; the message says so.
    #[error("{0}")]
    Singular(String),
}

/// The gaze and the torso that carries it.
#[derive(Debug, Clone)]
pub struct WholeBody {
    /// The gaze the torso carries.
    pub gaze: GazeModel,
    /// Variable indices of the torso joints [yaw, pitch, roll] and their limits.
    torso: [usize; 3],
    torso_lower: [f64; 3],
    torso_upper: [f64; 3],
    /// q̇_body = K_bh·q̇_gaze^d (rows: torso yaw, pitch, roll; columns: gaze yaw, pitch,
    /// vergence): [`CLIMB_GAIN`]·(∂q_gaze/∂q_body)ᵀ. The torso can barely change vergence by
    /// itself (∂q_gaze/∂q_body is nearly singular along it), and R
    /// changes fastest with vergence, so an inverse asks for large torso motion (mostly roll,
    /// to its limit) for a small vergence change and the climb stalls. With the transpose
    /// the gaze changes by ∂q_gaze/∂q_body·K_bh·q̇_gaze^d, positive semi-definite in
    /// q̇_gaze^d: every torso joint moves as far as it helps, and R never falls to first order.
    pub k_bh: Matrix3<f64>,
    /// ∂q_gaze/∂q_body at the home posture.
    pub gaze_per_body: Matrix3<f64>,
}

/// K_bh's gain over (∂q_gaze/∂q_body)ᵀ. Along vergence, the direction R rises fastest, the
/// torso moves the gaze slowly, and with gain 1 many climbs run out of their steps.
/// Tuning: docs/RESULTS.md#k-bh-gain.
const CLIMB_GAIN: f64 = 2.0;

/// When the climb on the bound stalls with R below this, it goes on climbing R itself (κ = 0).
/// Near the edge of the reachable space σ is smallest where the map has seen many attempts
/// fail, and the bound can hold the climb there. Tuning: docs/RESULTS.md#climb-fallback.
const CLIMB_R_BELOW: f64 = 0.7;

/// Gains and stopping rules of [`WholeBody::prepare`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PrepareConfig {
    /// Control period (s).
    pub period_s: f64,
    /// λ of the gaze controller G = λ·(∂x/∂q_gaze)⁻¹ (1/s).
    pub gaze_rate: f64,
    /// The R the preparation climbs towards.
    pub r_max: f64,
    /// Speed limits of the desired gaze motion and of each torso joint (rad/s).
    pub max_gaze_speed: f64,
    /// Speed limit of each torso joint (rad/s).
    pub max_body_speed: f64,
    /// The target counts as fixated within this stereo error |x| (pixels).
    pub fixated_px: f64,
    /// The preparation ends after this many steps.
    pub max_steps: usize,
    /// The preparation ends when R has not gained `min_gain` in this many steps.
    pub stall_steps: usize,
    /// The rise of the climbed bound that counts as a gain.
    pub min_gain: f64,
    /// κ of the lower confidence bound R − κ·σ the preparation climbs: a larger κ estimates R
    /// better where the climb ends but holds the gaze back from targets near the edge of the
    /// reachable space. Tuning: docs/RESULTS.md#kappa.
    pub std_weight: f64,
    /// How far inside the map's gaze box the climb stays, as a fraction of its extent.
    pub box_margin: f64,
}

impl Default for PrepareConfig {
    fn default() -> Self {
        PrepareConfig {
            period_s: 0.05,
            gaze_rate: 4.0,
            r_max: 1.0,
            max_gaze_speed: 0.3,
            max_body_speed: 0.4,
            fixated_px: 2.0,
            max_steps: 1500,
            stall_steps: 120,
            min_gain: 0.002,
            std_weight: 1.5,
            box_margin: 0.05,
        }
    }
}

/// Where a preparation ended.
#[derive(Debug, Clone, PartialEq)]
pub struct Prepared {
    /// Joint positions at the end (gaze and torso moved).
    pub q: Vec<f64>,
    /// q_gaze = [yaw, pitch, vergence] at the end (radians).
    pub gaze: [f64; 3],
    /// The map's R when the target was first fixated (`None` when the head alone could not).
    pub r_first_fixated: Option<f64>,
    /// The map's R at the end.
    pub r: f64,
    /// Whether the target was fixated at the last step.
    pub fixated: bool,
    /// Control steps run.
    pub steps: usize,
    /// Steps in which the body turned the head (a gaze joint at its limit).
    pub body_turning_steps: usize,
}

/// The lower confidence bound R − κ·σ of an estimate and its gradient; R and its gradient
/// where no field is active (σ infinite).
fn lower_bound(estimate: &Estimate, kappa: f64) -> (f64, Vector3<f64>) {
    let (r, grad) = (estimate.r, Vector3::from(estimate.gradient));
    if estimate.std.is_finite() {
        (r - kappa * estimate.std, grad - Vector3::from(estimate.std_gradient) * kappa)
    } else {
        (r, grad)
    }
}

fn limit_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.amax();
    if n > max { v * (max / n) } else { v }
}

impl WholeBody {
    /// The gaze of `robot` carried by the named torso joints [yaw, pitch, roll]; K_bh is
    /// taken at `home` fixating `reference`.
    pub fn new(
        robot: &Robot,
        gaze: GazeModel,
        torso: [&str; 3],
        home: &[f64],
        reference: &Point3<f64>,
    ) -> Result<WholeBody, WholeBodyError> {
        let torso = [robot.variable_index(torso[0])?, robot.variable_index(torso[1])?, robot.variable_index(torso[2])?];
        let limits = torso.map(|v| robot.variable_joint(v).limits);
        let mut body = WholeBody {
            gaze,
            torso,
            torso_lower: limits.map(|l| l.lower),
            torso_upper: limits.map(|l| l.upper),
            k_bh: Matrix3::zeros(),
            gaze_per_body: Matrix3::zeros(),
        };
        // ∂q_gaze/∂q_body: how the gaze that fixates a fixed point changes as the torso moves.
        let g0 = Vector3::from(body.gaze.fixate(home, reference)?);
        let h = 1e-4;
        let mut gaze_per_body = Matrix3::zeros();
        for k in 0..3 {
            let mut q = home.to_vec();
            q[body.torso[k]] += h;
            let gk = Vector3::from(body.gaze.fixate(&q, reference)?);
            gaze_per_body.set_column(k, &((gk - g0) / h));
        }
        if gaze_per_body.amax() < 1e-6 {
            return Err(WholeBodyError::Singular("the torso cannot move the gaze at the home posture".into()));
        }
        body.k_bh = gaze_per_body.transpose() * CLIMB_GAIN;
        body.gaze_per_body = gaze_per_body;
        Ok(body)
    }

    /// The torso joints [yaw, pitch, roll] at `q` (radians).
    pub fn torso(&self, q: &[f64]) -> [f64; 3] {
        self.torso.map(|v| q[v])
    }

    /// The torso joints' lower and upper limits (radians).
    pub fn torso_limits(&self) -> ([f64; 3], [f64; 3]) {
        (self.torso_lower, self.torso_upper)
    }

    /// `q` with the torso joints [yaw, pitch, roll] set to `torso`, clipped to their limits.
    pub fn with_torso(&self, q: &[f64], torso: &[f64; 3]) -> Vec<f64> {
        let mut q = q.to_vec();
        for k in 0..3 {
            q[self.torso[k]] = torso[k].clamp(self.torso_lower[k], self.torso_upper[k]);
        }
        q
    }

    /// The preparatory motion at `gaze` with the map's `estimate` there: the desired gaze
    /// velocity J⁺·(R_max − B) up the lower confidence bound B = R − κ·σ, J its gradient
    /// (back into the box less the margin when outside it, at most `max_gaze_speed`), and
    /// the torso velocity K_bh·q̇_gaze^d (at most `max_body_speed`).
    pub fn preparatory_motion(
        &self,
        map: &ReachabilityMap,
        gaze: &[f64; 3],
        estimate: &Estimate,
        config: &PrepareConfig,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let (bound, grad) = lower_bound(estimate, config.std_weight);
        // J⁺ of a 1 × 3 J is Jᵀ/|J|².
        let mut desired = if grad.norm_squared() > 1e-12 {
            grad * ((config.r_max - bound) / grad.norm_squared())
        } else {
            Vector3::zeros()
        };
        // Near and past the box's edges the map is extrapolating: outside the margin that axis
        // heads back in at full speed; on it, no further out.
        for k in 0..3 {
            let margin = config.box_margin * (map.upper[k] - map.lower[k]);
            let (lower, upper) = (map.lower[k] + margin, map.upper[k] - margin);
            if gaze[k] < lower {
                desired[k] = config.max_gaze_speed;
            } else if gaze[k] > upper {
                desired[k] = -config.max_gaze_speed;
            } else if (gaze[k] <= lower && desired[k] < 0.0) || (gaze[k] >= upper && desired[k] > 0.0) {
                desired[k] = 0.0;
            }
        }
        let desired = limit_norm(desired, config.max_gaze_speed);
        (desired, limit_norm(self.k_bh * desired, config.max_body_speed))
    }

    /// Moves gaze and torso from `q0` until `target` (root frame) is fixated and the map's
    /// lower confidence bound stops rising (or reaches `r_max`); if it stops with R below
    /// [`CLIMB_R_BELOW`], the climb goes on up R itself. Ends early, not fixated, when the
    /// target leaves an eye's view.
    pub fn prepare(
        &self,
        map: &ReachabilityMap,
        q0: &[f64],
        target: &Point3<f64>,
        config: &PrepareConfig,
    ) -> Result<Prepared, WholeBodyError> {
        let mut preparation = Preparation::new(q0, config);
        preparation.run(self, map, target, config.max_steps)?;
        preparation.result(self, map)
    }
}

/// A whole-body preparation in progress, advanced a number of control steps at a time (a
/// predictor runs it faster than real time, a few steps per control cycle of the robot).
#[derive(Debug, Clone, PartialEq)]
pub struct Preparation {
    q: Vec<f64>,
    r_first_fixated: Option<f64>,
    best_bound: f64,
    best_step: usize,
    /// The settings the climb runs with: κ drops to 0 if the bound traps it.
    climb: PrepareConfig,
    steps: usize,
    /// The step count when the target was last given ([`Preparation::retarget`]).
    target_given_at: usize,
    body_turning_steps: usize,
    fixated: bool,
    finished: bool,
}

impl Preparation {
    /// A preparation starting at `q0`.
    pub fn new(q0: &[f64], config: &PrepareConfig) -> Preparation {
        Preparation {
            q: q0.to_vec(),
            r_first_fixated: None,
            best_bound: f64::NEG_INFINITY,
            best_step: 0,
            climb: *config,
            steps: 0,
            target_given_at: 0,
            body_turning_steps: 0,
            fixated: false,
            finished: false,
        }
    }

    /// Whether it has ended (fixated with the bound no longer rising, out of steps, or the
    /// target out of sight).
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The joint positions it has reached.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Control steps run so far.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// Goes on towards a moved target from where it is: the climb's record and its step
    /// limit restart.
    pub fn retarget(&mut self) {
        self.best_bound = f64::NEG_INFINITY;
        self.best_step = self.steps;
        self.target_given_at = self.steps;
        self.finished = false;
    }

    /// Runs at most `budget` more control steps; returns whether it has finished.
    pub fn run(
        &mut self,
        body: &WholeBody,
        map: &ReachabilityMap,
        target: &Point3<f64>,
        budget: usize,
    ) -> Result<bool, WholeBodyError> {
        let (lower, upper) = body.gaze.limits();
        let config = self.climb;
        let dt = config.period_s;
        let mut q = std::mem::take(&mut self.q);
        let end = self.steps.saturating_add(budget);
        while !self.finished && self.steps < end {
            if self.steps - self.target_given_at >= config.max_steps {
                self.finished = true;
                break;
            }
            let gaze = body.gaze.gaze_of(&q);
            let Some(x) = body.gaze.stereo_error(&q, target)? else {
                self.finished = true;
                break;
            };
            let Some(jacobian) = body.gaze.stereo_jacobian(&q, &gaze, target)? else {
                self.finished = true;
                break;
            };
            let Some(inverse) = jacobian.try_inverse() else {
                self.finished = true;
                break;
            };
            self.fixated = x.norm() <= config.fixated_px;
            let mut gaze_velocity = -(inverse * x) * config.gaze_rate;
            let (mut body_velocity, mut preparing) = (Vector3::zeros(), false);
            // The part of the gaze velocity that a joint at its limit cannot follow.
            let saturated = Vector3::from_fn(|k, _| {
                let v = gaze_velocity[k];
                if (gaze[k] <= lower[k] + 1e-9 && v < 0.0) || (gaze[k] >= upper[k] - 1e-9 && v > 0.0) { v } else { 0.0 }
            });
            // Only before the target is fixated: once it is, the residual x still pushes a joint
            // that rests on its limit by a vanishing amount, which must not stop the climb.
            if !self.fixated && saturated != Vector3::zeros() {
                // The body moves the fixating gaze towards the one the joints hold:
                // q̇_body = −G_w·x with G_w = (∂q_gaze/∂q_body)ᵀ·S·G, S selecting the saturated
                // joints.
                body_velocity = -(body.gaze_per_body.transpose() * saturated);
                self.body_turning_steps += 1;
            } else if x.norm() <= 4.0 * config.fixated_px {
                // The map is read only here, where the preparation uses it.
                let estimate = map.estimate(&gaze)?;
                if self.fixated && self.r_first_fixated.is_none() {
                    self.r_first_fixated = Some(estimate.r);
                }
                let (bound, _) = lower_bound(&estimate, self.climb.std_weight);
                if bound > self.best_bound + config.min_gain {
                    (self.best_bound, self.best_step) = (bound, self.steps);
                }
                // It ends fixated, inside the map's box, with the bound no longer rising; once
                // it has stopped rising the body holds still so that the gaze settles on the
                // target.
                let mut stalled = self.steps - self.best_step >= config.stall_steps;
                if stalled && estimate.r < CLIMB_R_BELOW && self.climb.std_weight > 0.0 {
                    // The bound has trapped the climb short of a good R: it goes on up R.
                    self.climb.std_weight = 0.0;
                    (self.best_bound, self.best_step, stalled) = (f64::NEG_INFINITY, self.steps, false);
                }
                if self.fixated && estimate.inside && (bound >= config.r_max || stalled) {
                    self.finished = true;
                    break;
                }
                if !stalled || !estimate.inside {
                    (_, body_velocity) = body.preparatory_motion(map, &gaze, &estimate, &self.climb);
                    preparing = true;
                }
            }
            let body_velocity = limit_norm(body_velocity, config.max_body_speed);
            let before = body.torso(&q);
            for k in 0..3 {
                let v = body.torso[k];
                q[v] = (q[v] + body_velocity[k] * dt).clamp(body.torso_lower[k], body.torso_upper[k]);
            }
            if preparing {
                // Feed-forward of the gaze change the torso's actual motion causes (a torso at
                // its limit causes none), so that the fixation keeps up.
                let moved = Vector3::from(body.torso(&q)) - Vector3::from(before);
                gaze_velocity += body.gaze_per_body * moved / dt;
            }
            let next_gaze = [0, 1, 2].map(|k| (gaze[k] + gaze_velocity[k] * dt).clamp(lower[k], upper[k]));
            q = body.gaze.apply(&q, &next_gaze);
            self.steps += 1;
        }
        self.q = q;
        Ok(self.finished)
    }

    /// Where it stands, as a [`Prepared`].
    pub fn result(&self, body: &WholeBody, map: &ReachabilityMap) -> Result<Prepared, WholeBodyError> {
        let gaze = body.gaze.gaze_of(&self.q);
        Ok(Prepared {
            r: map.r(&gaze)?,
            q: self.q.clone(),
            gaze,
            r_first_fixated: self.r_first_fixated,
            fixated: self.fixated,
            steps: self.steps,
            body_turning_steps: self.body_turning_steps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reach::map::{Attempt, ReachabilityMap};

    #[test]
    fn the_body_turns_the_head_onto_a_target_the_neck_cannot_reach() {
        let (robot, _, gaze) = crate::bundled_gaze_for_tests();
        let home = robot.home_positions();
        let (lower, upper) = gaze.limits();
        let centre = [0, 1, 2].map(|k| 0.5 * (lower[k] + upper[k]));
        let start = gaze.apply(&home, &[0.0, centre[1], 0.25]);
        let reference = gaze.fixation(&start).expect("fixation").expect("the axes meet");
        let body = WholeBody::new(&robot, gaze.clone(), ["torso_yaw", "torso_pitch", "torso_roll"], &home, &reference)
            .expect("body");
        // K_bh ∝ (∂q_gaze/∂q_body)ᵀ; the torso turns the fixating gaze in yaw and pitch.
        assert_eq!(body.k_bh, body.gaze_per_body.transpose() * CLIMB_GAIN);
        let product = body.gaze_per_body * body.gaze_per_body.transpose();
        assert!(product[(0, 0)] > 0.5 && product[(1, 1)] > 0.5, "{product}");
        // A point the eyes see, past the neck's yaw limit: fixating it needs the torso.
        // (Which way of the torso adds to the neck's yaw depends on the joints' axes.)
        let yaw = robot.variable_index("torso_yaw").expect("torso yaw");
        let target = [0.5, -0.5]
            .into_iter()
            .filter_map(|torso_yaw| {
                let mut turned = home.clone();
                turned[yaw] = torso_yaw;
                gaze.fixation(&gaze.apply(&turned, &[upper[0], centre[1], 0.25])).expect("fixation")
            })
            .find(|p| gaze.fixate(&home, p).is_err())
            .expect("a point past the neck's limit");
        assert!(gaze.fixate(&home, &target).is_err(), "the head alone cannot fixate it");
        // An empty map (R = 0 everywhere, no gradient): only the fixation moves the body.
        let map = ReachabilityMap::new("right", lower, upper).expect("map");
        let prepared = body.prepare(&map, &start, &target, &PrepareConfig::default()).expect("prepare");
        assert!(prepared.fixated && prepared.body_turning_steps > 0, "{prepared:?}");
        let x = gaze.stereo_error(&prepared.q, &target).expect("x").expect("seen");
        assert!(x.norm() <= PrepareConfig::default().fixated_px, "{x}");
        assert!(body.torso(&prepared.q)[0].abs() > 0.05, "the torso turned: {:?}", body.torso(&prepared.q));
    }

    /// R highest at yaw −0.2, pitch −0.2, vergence 0.22, and falling fastest in vergence.
    fn bump(g: &[f64; 3]) -> f64 {
        0.95 * (-(4.0 * (g[0] + 0.2).powi(2) + 2.0 * (g[1] + 0.2).powi(2) + 60.0 * (g[2] - 0.22).powi(2))).exp()
    }

    /// A map learnt from 1 500 attempts labelled with [`bump`] over `lower`..`upper`.
    fn bump_map(lower: [f64; 3], upper: [f64; 3]) -> ReachabilityMap {
        use rand::{Rng, SeedableRng};
        let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for _ in 0..1500 {
            let g = [0, 1, 2].map(|k| rng.random_range(lower[k]..upper[k]));
            map.update(Attempt { gaze: g, r: bump(&g), reached: bump(&g) > 0.5 }).expect("update");
        }
        map
    }

    /// The bundled robot's gaze carried by its torso, K_bh taken fixating the bump's peak.
    fn bundled_body() -> (Robot, GazeModel, WholeBody) {
        let (robot, _, gaze) = crate::bundled_gaze_for_tests();
        let home = robot.home_positions();
        let reference = gaze.fixation(&gaze.apply(&home, &[-0.2, -0.2, 0.22])).expect("fixation").expect("meet");
        let body = WholeBody::new(&robot, gaze.clone(), ["torso_yaw", "torso_pitch", "torso_roll"], &home, &reference)
            .expect("body");
        (robot, gaze, body)
    }

    /// A climb on a [`bump_map`] from `lower`..[0.2, 0.1, 0.34] starting at `start_gaze`,
    /// fixating what the eyes see there: the gaze model, the body, the map, the start
    /// posture, the target and R at the start.
    fn climb_from(
        lower: [f64; 3],
        start_gaze: [f64; 3],
    ) -> (GazeModel, WholeBody, ReachabilityMap, Vec<f64>, Point3<f64>, f64) {
        let (robot, gaze, body) = bundled_body();
        let map = bump_map(lower, [0.2, 0.1, 0.34]);
        let start = gaze.apply(&robot.home_positions(), &start_gaze);
        let target = gaze.fixation(&start).expect("fixation").expect("the axes meet");
        let r_start = map.r(&start_gaze).expect("r");
        (gaze, body, map, start, target, r_start)
    }

    #[test]
    fn the_preparation_climbs_the_map_and_keeps_the_target_fixated() {
        let (gaze, body, map, start, target, r_start) = climb_from([-0.6, -0.5, 0.1], [0.1, -0.35, 0.15]);
        let prepared = body.prepare(&map, &start, &target, &PrepareConfig::default()).expect("prepare");
        assert!(prepared.fixated, "{prepared:?}");
        assert!(prepared.r > r_start + 0.2, "R {r_start} → {}: {prepared:?}", prepared.r);
        assert!((prepared.r - bump(&prepared.gaze)).abs() < 0.1, "the map is right where the climb ends");
        // Vergence is what the torso can barely change: an inverse of ∂q_gaze/∂q_body rolled
        // the torso by 0.54 rad here for it; the transpose moves each joint as far as it helps.
        let roll = body.torso(&prepared.q)[2];
        assert!(roll.abs() < 0.25, "torso roll {roll}");
        let x = gaze.stereo_error(&prepared.q, &target).expect("x").expect("seen");
        assert!(x.norm() <= PrepareConfig::default().fixated_px, "{x}");
    }

    #[test]
    fn a_climb_the_confidence_bound_traps_below_the_fallback_goes_on_up_r() {
        let (_, body, map, start, target, _) = climb_from([-0.6, -0.5, 0.1], [0.1, -0.35, 0.15]);
        // So heavy a κ that the bound R − κσ is all σ: it stalls where the map is surest,
        // whatever R is there; the climb then goes on up R itself.
        let config = PrepareConfig { std_weight: 1e3, ..PrepareConfig::default() };
        let prepared = body.prepare(&map, &start, &target, &config).expect("prepare");
        assert!(prepared.fixated, "{prepared:?}");
        assert!(prepared.r >= CLIMB_R_BELOW, "R {} at the end: {prepared:?}", prepared.r);
        assert!(bump(&prepared.gaze) >= CLIMB_R_BELOW, "and truly: {}", bump(&prepared.gaze));
    }

    #[test]
    fn a_target_fixated_with_the_neck_on_its_limit_is_still_climbed() {
        let (limits_lower, _) = crate::bundled_gaze_for_tests().2.limits();
        // The box reaches down to the neck's pitch limit, and the target is fixated there.
        let (_, body, map, start, target, r_start) =
            climb_from([-0.6, limits_lower[1], 0.1], [0.1, limits_lower[1], 0.17]);
        let prepared = body.prepare(&map, &start, &target, &PrepareConfig::default()).expect("prepare");
        // The stereo error left at a fixation pushes the neck into its limit by a vanishing
        // amount; that once held the body-turning branch on and the map was never read.
        assert!(prepared.fixated && prepared.body_turning_steps == 0, "{prepared:?}");
        assert!(prepared.r > r_start + 0.1, "R {r_start} → {}: {prepared:?}", prepared.r);
    }

    #[test]
    fn the_climb_stays_inside_the_box_margin() {
        let (_, _, body) = bundled_body();
        let (lower, upper) = ([-0.6, -0.5, 0.1], [0.2, 0.1, 0.34]);
        let map = ReachabilityMap::new("right", lower, upper).expect("map");
        let config = PrepareConfig::default();
        let edge = upper[0] - config.box_margin * (upper[0] - lower[0]);
        // R rising towards +yaw; no confidence, so the climb is on R.
        let estimate =
            Estimate { r: 0.5, gradient: [1.0, 0.0, 0.0], std: f64::INFINITY, std_gradient: [0.0; 3], inside: true };
        let yaw_velocity = |yaw: f64| body.preparatory_motion(&map, &[yaw, -0.2, 0.22], &estimate, &config).0[0];
        assert!(yaw_velocity(edge - 0.01) > 0.0, "inside the margin it climbs");
        assert_eq!(yaw_velocity(edge), 0.0, "on the margin, no further out");
        assert_eq!(yaw_velocity(edge + 0.01), -config.max_gaze_speed, "past it, back in at full speed");
        let falling = Estimate { gradient: [-1.0, 0.0, 0.0], ..estimate };
        let back = body.preparatory_motion(&map, &[edge, -0.2, 0.22], &falling, &config).0[0];
        assert!(back < 0.0, "on the margin it may climb back in");
    }
}
