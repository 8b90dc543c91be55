//! The James protocol on the simulated robot, whose arm carries joint offsets the model does
//! not know: the head tracks the babbling hand and the forward map f_arm (encoders of the
//! shoulder and elbow → the gaze code fixating the hand) is learnt; at fixated
//! configurations small perturbations give the image Jacobian, and a model of J⁺ over the
//! configurations is learnt; then reaches: fixate the target, move open loop to the inverted
//! map's posture, and close the loop with q̇ = −k·Ĵ⁺·u_hand on the hand's stereo projections.
//! Beside it, the model-based open-loop reach (IK) with the nominal and with the true
//! kinematics.
//!
//! The hand is seen at its link's projection in each camera with Gaussian pixel noise; the
//! head's tracker ends at the geometric gaze code (`control::gaze`'s test, to 0.1°), so a
//! babbling sample's gaze code is the geometric one plus the noise the tracker sees.

use nalgebra::Point3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use bodyschema_calib::learn::forward::{ForwardMap, ForwardMapConfig, Redundancy};
use bodyschema_calib::learn::jacobian::{InverseJacobianMap, Learns, fit_jacobian, pseudo_inverse};
use bodyschema_calib::learn::maps::{BABBLE_RAD, babbling_box};
use bodyschema_calib::random::standard_normal;
use bodyschema_calib::reach::attempt::ReachConfig;
use bodyschema_calib::reach::setup::{ReachSetup, ReachSetupError};

pub use bodyschema_calib::learn::maps::LEARNT_JOINTS;

/// Draws allowed per Jacobian configuration or reach target before the experiment gives up
/// (a robot whose hand the head cannot fixate from rest).
pub(crate) const MAX_DRAWS_PER_ITEM: usize = 100;

/// Mixed into the seed for the perturbations' own random stream.
const PERTURBATION_STREAM: u64 = 0x007e_570f_5eed;

/// Settings of the experiment; sample counts are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearnArmConfig {
    /// Seed of every draw.
    pub seed: u64,
    /// Babbling samples f_arm learns from (the paper: about 2 168).
    pub train_samples: usize,
    /// Held-out samples its MSE is measured on (the paper: 725).
    pub test_samples: usize,
    /// Configurations the Jacobian is measured at, and how many of them train J⁺ (the
    /// paper: 210, 158; the other 52 test it).
    pub jacobian_positions: usize,
    /// Of those, the ones J⁺ learns from.
    pub jacobian_train: usize,
    /// Perturbations per configuration (the paper: 10), made as symmetric pairs q ± δ·s:
    /// 5 pairs whose sign patterns s are the rows of a 4 × 4 Hadamard matrix (the fifth
    /// repeats the first), each joint's sign flipped at random per configuration. Against
    /// 10 draws uniform in ±δ measured from the held posture, the orthogonal ±δ signs give
    /// each joint 3× the excursion variance, the pairs' differences cancel J's second-order
    /// change, and no observation is shared between moves: on the same configurations J⁺'s
    /// held-out MSE fell from 1.6–8.9 to 0.42–1.41 (deg/px)² on seeds 1–5
    /// (docs/RESULTS.md#learned-reaching). An odd count leaves its last move out.
    pub perturbations: usize,
    /// δ, each joint's move in a perturbation (rad): 0.1. J's least singular value, the
    /// direction in which the eyes see depth, is 0.3–1 px/° on the bundled robot
    /// (`Reaching.ReportPerturbations` returns them); a pair's difference must move the hand
    /// along it several times its noise (√2·0.3 px): 2δ = 0.2 rad does; at δ = 0.05 the
    /// labels of near-singular configurations were mostly noise (MSE up to 12.6).
    pub perturbation_rad: f64,
    /// Passes over the J⁺ samples (few configurations in a four-joint box).
    pub jacobian_passes: usize,
    /// Reaches to measure.
    pub reaches: usize,
    /// The babbling box: the rest posture ± this per joint (rad), within the joint limits.
    pub babble_rad: f64,
    /// Pixel noise of the hand's and the target's detection (px).
    pub pixel_noise_px: f64,
    /// Gain k of the closed loop (1/s).
    pub gain: f64,
    /// Control period (s).
    pub period_s: f64,
    /// The closed loop gives up after this long (s).
    pub max_closed_loop_s: f64,
    /// The true offsets of the arm's joints (rad; the encoders read true − offset).
    pub offsets: Vec<f64>,
    /// The forward map's learner.
    pub forward: ForwardMapConfig,
    /// What the model of J⁺ learns.
    pub jacobian_learns: Learns,
}

impl LearnArmConfig {
    /// The paper's counts, 50 reaches, for an arm whose true offsets are `offsets`.
    pub fn new(seed: u64, offsets: Vec<f64>) -> LearnArmConfig {
        LearnArmConfig {
            seed,
            train_samples: 2168,
            test_samples: 725,
            jacobian_positions: 210,
            jacobian_train: 158,
            perturbations: 10,
            perturbation_rad: 0.1,
            jacobian_passes: 20,
            reaches: 50,
            babble_rad: BABBLE_RAD,
            pixel_noise_px: 0.3,
            gain: 5.0,
            period_s: 0.02,
            max_closed_loop_s: 4.0,
            offsets,
            forward: ForwardMapConfig::default(),
            jacobian_learns: Learns::PseudoInverse,
        }
    }
}

/// One reach.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReachRow {
    /// The target (m, base frame).
    pub target_m: [f64; 3],
    /// Hand error after the open-loop move to the inverted map's posture (mm).
    pub open_loop_error_mm: f64,
    /// Hand error at the end of the closed loop (mm).
    pub final_error_mm: f64,
    /// Mean |[u_R, u_L, v_L]| of the hand relative to the target at the end (px, noise free).
    pub final_stereo_error_px: f64,
    /// The image path's length over its chord, [u_R, u_L, v_L] from the loop's start to its end.
    pub path_ratio: f64,
    /// Closed-loop time (s).
    pub closed_loop_s: f64,
    /// The model-based open-loop reach with the nominal kinematics (mm).
    pub uncalibrated_error_mm: f64,
    /// The model-based open-loop reach with the true kinematics (mm).
    pub calibrated_error_mm: f64,
    /// The left image's hand path over the closed loop (px), for the plot.
    pub left_path_px: Vec<[f64; 2]>,
}

/// What the experiment measured (the acceptance's names).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LearnArmReport {
    /// Test MSE of f_arm per gaze value, mean over the three (deg²).
    pub forward_map_mse_deg2: f64,
    /// The three values' MSE (yaw, pitch, vergence; deg²).
    pub forward_map_mse_per_output_deg2: [f64; 3],
    /// Their sum (deg²).
    pub forward_map_mse_sum_deg2: f64,
    /// Test MSE of Ĵ⁺'s coefficients ((deg/px)²).
    pub jacobian_mse: f64,
    /// The same over the coefficients' variance (unit free).
    pub jacobian_nmse: f64,
    /// Ĵ⁺'s MSE against the J⁺ the same perturbations give with noise-free pixels
    /// ((deg/px)²): how well the model knows the Jacobian, apart from the labels' noise.
    pub jacobian_mse_noise_free: f64,
    /// Share of the reaches ending within 1 px mean stereo error and 5 mm.
    pub reached_fraction: f64,
    /// Median open-loop error of the learnt reach (mm).
    pub open_loop_median_error_mm: f64,
    /// Median final error (mm).
    pub final_median_error_mm: f64,
    /// Median image path / chord.
    pub path_ratio_median: f64,
    /// Median open-loop error of the model-based reach, nominal kinematics (mm).
    pub uncalibrated_median_error_mm: f64,
    /// The same with the true kinematics (mm).
    pub calibrated_median_error_mm: f64,
    /// Samples f_arm learnt from.
    pub train_samples: usize,
    /// f_arm's test MSE (mean over outputs, deg²) after each 10 % of the training samples.
    pub learning_curve: Vec<(usize, f64)>,
    /// Every reach.
    pub reaches: Vec<ReachRow>,
    /// The settings.
    pub config: LearnArmConfig,
}

/// An error of the experiment.
#[derive(Debug, thiserror::Error)]
pub enum LearnArmError {
    /// The robot cannot serve the experiment; the message says why.
    #[error("{0}")]
    Setup(String),
    /// The reach setup failed.
    #[error(transparent)]
    Reach(#[from] ReachSetupError),
}

pub(crate) fn setup_error(e: impl std::fmt::Display) -> LearnArmError {
    LearnArmError::Setup(e.to_string())
}

pub(crate) fn median(mut values: Vec<f64>) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// The simulated arm and head.
pub(crate) struct Arm<'a> {
    pub(crate) setup: &'a ReachSetup,
    variables: Vec<usize>,
    config: &'a LearnArmConfig,
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Arm<'_> {
    /// The robot's variables with the learnt joints at encoder values `q_arm`, the rest of
    /// the arm at rest, and the head at `head` (the rest when `None`).
    pub(crate) fn posture(&self, q_arm: &[f64], head: Option<&[f64]>) -> Vec<f64> {
        let mut q = head.map_or_else(|| self.setup.rest.clone(), <[f64]>::to_vec);
        for (k, v) in q_arm.iter().enumerate() {
            q[self.variables[k]] = *v;
        }
        q
    }

    /// Where the true hand is for encoder values `q` (every arm joint's offset added).
    pub(crate) fn true_hand(&self, q: &[f64]) -> Result<Point3<f64>, LearnArmError> {
        let mut q = q.to_vec();
        for (&v, offset) in self.setup.arm.variables().iter().zip(&self.config.offsets) {
            q[v] += offset;
        }
        self.setup.arm.hand(&q).map_err(setup_error)
    }

    /// [u_R, u_L, v_L] of `point` at posture `q` (px), noise free; `None` unless both see it.
    pub(crate) fn stereo(&self, q: &[f64], point: &Point3<f64>) -> Result<Option<[f64; 3]>, LearnArmError> {
        let seen = self.setup.gaze.stereo_pixels(q, point).map_err(setup_error)?;
        Ok(seen.filter(|px| px.iter().all(|(p, i, _)| i.contains(p))).map(|[(l, _, _), (r, _, _)]| [r.x, l.x, l.y]))
    }

    pub(crate) fn noisy(&self, u: [f64; 3], rng: &mut ChaCha8Rng) -> [f64; 3] {
        u.map(|v| v + standard_normal(rng) * self.config.pixel_noise_px)
    }

    /// A babbling posture (encoders) whose true hand the head fixates inside the arm's gaze
    /// box, with the gaze code the tracker ends at.
    pub(crate) fn babble(&self, rng: &mut ChaCha8Rng) -> Result<(Vec<f64>, [f64; 3]), LearnArmError> {
        let gaze_noise = self.config.pixel_noise_px / self.setup.gaze.focal_px();
        for _ in 0..10_000 {
            let q_arm: Vec<f64> = (0..LEARNT_JOINTS).map(|k| rng.random_range(self.lower[k]..self.upper[k])).collect();
            let q = self.posture(&q_arm, None);
            let hand = self.true_hand(&q)?;
            let Ok(gaze) = self.setup.gaze.fixate(&q, &hand) else { continue };
            if (0..3).all(|k| gaze[k] >= self.setup.lower[k] && gaze[k] <= self.setup.upper[k]) {
                return Ok((q_arm, gaze.map(|g| g + standard_normal(rng) * gaze_noise)));
            }
        }
        Err(LearnArmError::Setup("no babbling posture puts the hand inside the arm's gaze box".into()))
    }
}

/// The maps the protocol learnt, with the simulated arm they were learnt on.
pub(crate) struct Learnt<'a> {
    pub(crate) arm: Arm<'a>,
    /// The learnt joints' rest (rad) and position limits.
    pub(crate) rest: Vec<f64>,
    pub(crate) limits: Vec<(f64, f64)>,
    pub(crate) forward: ForwardMap,
    pub(crate) inverse_map: InverseJacobianMap,
    pub(crate) rng: ChaCha8Rng,
    mse: [f64; 3],
    learning_curve: Vec<(usize, f64)>,
    train_samples: usize,
    jacobian_mse: f64,
    jacobian_nmse: f64,
    jacobian_mse_noise_free: f64,
}

/// Steps 1 and 2 of the protocol: the forward map from babbling, the inverse Jacobian from
/// perturbations.
pub(crate) fn learn<'a>(
    setup: &'a ReachSetup,
    config: &'a LearnArmConfig,
    progress: &mut impl FnMut(&str),
) -> Result<Learnt<'a>, LearnArmError> {
    let variables = setup.arm.variables().to_vec();
    if variables.len() < LEARNT_JOINTS {
        return Err(LearnArmError::Setup(format!(
            "the arm has {} joints; the maps need {LEARNT_JOINTS}",
            variables.len()
        )));
    }
    if config.offsets.len() != variables.len() {
        return Err(LearnArmError::Setup(format!(
            "{} offsets for the arm's {} joints",
            config.offsets.len(),
            variables.len()
        )));
    }
    let rest: Vec<f64> = variables[..LEARNT_JOINTS].iter().map(|&v| setup.rest[v]).collect();
    let limits: Vec<(f64, f64)> = variables[..LEARNT_JOINTS]
        .iter()
        .map(|&v| {
            let l = setup.robot.variable_joint(v).limits;
            (l.lower, l.upper)
        })
        .collect();
    let (lower, upper) = babbling_box(&rest, &limits, config.babble_rad);
    let arm = Arm { setup, variables: variables.clone(), config, lower: lower.clone(), upper: upper.clone() };
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);

    // 1. The forward map from babbling.
    progress("babbling: the forward map");
    let samples =
        (0..config.train_samples + config.test_samples).map(|_| arm.babble(&mut rng)).collect::<Result<Vec<_>, _>>()?;
    let (train, test) = samples.split_at(config.train_samples);
    let scale = [0, 1, 2].map(|k| setup.upper[k] - setup.lower[k]);
    let mut forward = ForwardMap::new(&lower, &upper, scale, &config.forward).map_err(setup_error)?;
    let test_mse = |map: &ForwardMap| -> Result<[f64; 3], LearnArmError> {
        let mut mse = [0.0; 3];
        for (q, gaze) in test {
            let (predicted, _) = map.predict(q).map_err(setup_error)?;
            for k in 0..3 {
                mse[k] += (predicted[k] - gaze[k]).to_degrees().powi(2) / test.len().max(1) as f64;
            }
        }
        Ok(mse)
    };
    let mut learning_curve = Vec::new();
    let tenth = (train.len() / 10).max(1);
    for (k, (q, gaze)) in train.iter().enumerate() {
        forward.update(q, gaze).map_err(setup_error)?;
        if (k + 1) % tenth == 0 || k + 1 == train.len() {
            learning_curve.push((k + 1, test_mse(&forward)?.iter().sum::<f64>() / 3.0));
        }
    }
    let mse = test_mse(&forward)?;

    // 2. The image Jacobian at fixated configurations, and J⁺ over them.
    progress("perturbations: the inverse Jacobian");
    let mut measured = Vec::with_capacity(config.jacobian_positions);
    // The perturbations draw from a stream of their own, so that the configurations and the
    // reaches are the same whatever the perturbation design.
    let mut perturbation_rng = ChaCha8Rng::seed_from_u64(config.seed ^ PERTURBATION_STREAM);
    for _ in 0..MAX_DRAWS_PER_ITEM * config.jacobian_positions {
        if measured.len() == config.jacobian_positions {
            break;
        }
        let (q_arm, _) = arm.babble(&mut rng)?;
        let q = arm.posture(&q_arm, None);
        let hand = arm.true_hand(&q)?;
        let gaze = setup.gaze.fixate(&q, &hand).map_err(setup_error)?;
        let head = setup.gaze.apply(&q, &gaze);
        if arm.stereo(&head, &hand)?.is_none() {
            continue;
        }
        let mut perturbations = Vec::with_capacity(config.perturbations);
        let mut noise_free = Vec::with_capacity(config.perturbations);
        // Symmetric pairs: q ± δ·s, with the signs s of orthogonal rows (each joint's sign
        // flipped at random per configuration); J·2δs ≈ u(q + δs) − u(q − δs) up to J's third-
        // order change, and the held posture's own observation is not needed.
        let flips: Vec<f64> =
            (0..LEARNT_JOINTS).map(|_| if perturbation_rng.random_bool(0.5) { 1.0 } else { -1.0 }).collect();
        for pair in 0..config.perturbations / 2 {
            let step: Vec<f64> =
                (0..LEARNT_JOINTS).map(|j| config.perturbation_rad * flips[j] * hadamard_sign(pair, j)).collect();
            let seen_at = |sign: f64| -> Result<Option<[f64; 3]>, LearnArmError> {
                let moved: Vec<f64> = q_arm.iter().zip(&step).map(|(q, d)| q + sign * d).collect();
                arm.stereo(&head, &arm.true_hand(&arm.posture(&moved, Some(&head)))?)
            };
            let (Some(plus), Some(minus)) = (seen_at(1.0)?, seen_at(-1.0)?) else { continue };
            let (p, m) = (arm.noisy(plus, &mut perturbation_rng), arm.noisy(minus, &mut perturbation_rng));
            let dq: Vec<f64> = step.iter().map(|d| 2.0 * d).collect();
            noise_free.push((dq.clone(), [0, 1, 2].map(|k| plus[k] - minus[k])));
            perturbations.push((dq, [0, 1, 2].map(|k| p[k] - m[k])));
        }
        let fit = |p: &[(Vec<f64>, [f64; 3])]| fit_jacobian(p).and_then(|j| Some((pseudo_inverse(&j)?, j)));
        if let (Some((seen, jacobian)), Some((exact, _))) = (fit(&perturbations), fit(&noise_free)) {
            measured.push((q_arm, jacobian, seen, exact));
        }
    }
    if measured.len() < config.jacobian_positions {
        return Err(LearnArmError::Setup(format!(
            "only {} of {} configurations gave a Jacobian (the hand left the images)",
            measured.len(),
            config.jacobian_positions
        )));
    }
    let (j_train, j_test) = measured.split_at(config.jacobian_train.min(measured.len()));
    // LWPR's output scale: the largest learnt coefficient.
    let coefficient_scale = j_train
        .iter()
        .flat_map(|(_, j, inverse, _)| match config.jacobian_learns {
            Learns::PseudoInverse => inverse.iter(),
            Learns::Jacobian => j.iter(),
        })
        .fold(0.0_f64, |m, v| m.max(v.abs()))
        .max(1e-9);
    let mut inverse_map =
        InverseJacobianMap::new(&lower, &upper, coefficient_scale, config.jacobian_learns).map_err(setup_error)?;
    for _ in 0..config.jacobian_passes.max(1) {
        for (q, jacobian, _, _) in j_train {
            inverse_map.update(q, jacobian).map_err(setup_error)?;
        }
    }
    let (mut squared, mut squared_exact, mut values) = (Vec::new(), Vec::new(), Vec::new());
    for (q, _, inverse, exact) in j_test {
        let predicted = inverse_map.predict(q).map_err(setup_error)?;
        for ((p, t), e) in predicted.iter().zip(inverse.iter()).zip(exact.iter()) {
            squared.push((p - t).to_degrees().powi(2));
            squared_exact.push((p - e).to_degrees().powi(2));
            values.push(t.to_degrees());
        }
    }
    let jacobian_mse = squared.iter().sum::<f64>() / squared.len().max(1) as f64;
    let mean = values.iter().sum::<f64>() / values.len().max(1) as f64;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / values.len().max(1) as f64;

    Ok(Learnt {
        arm,
        rest,
        limits,
        forward,
        inverse_map,
        rng,
        mse,
        learning_curve,
        train_samples: train.len(),
        jacobian_mse,
        jacobian_nmse: if variance > 0.0 { jacobian_mse / variance } else { f64::NAN },
        jacobian_mse_noise_free: squared_exact.iter().sum::<f64>() / squared_exact.len().max(1) as f64,
    })
}

/// The sign of joint `joint` in perturbation pair `pair`: a 4 × 4 Sylvester–Hadamard matrix's
/// entry, rows taken in turn, so that four pairs move the joints along orthogonal directions.
fn hadamard_sign(pair: usize, joint: usize) -> f64 {
    if ((pair % 4) & joint).count_ones().is_multiple_of(2) { 1.0 } else { -1.0 }
}

/// Runs the protocol on the arm of `setup`.
pub fn run(
    setup: &ReachSetup,
    config: &LearnArmConfig,
    mut progress: impl FnMut(&str),
) -> Result<LearnArmReport, LearnArmError> {
    let learnt = learn(setup, config, &mut progress)?;
    let Learnt { arm, rest, limits, forward, inverse_map, rng, .. } = &learnt;
    let mut rng = rng.clone();
    let variables = setup.arm.variables().to_vec();

    // 3. Reaches to targets the true arm can reach.
    progress("reaches");
    let redundancy = Redundancy { joint: 1, value: rest[1], weight: 1e-3 };
    let mut reaches = Vec::with_capacity(config.reaches);
    for _ in 0..MAX_DRAWS_PER_ITEM * config.reaches {
        if reaches.len() == config.reaches {
            break;
        }
        let (q_target, _) = arm.babble(&mut rng)?;
        let target = arm.true_hand(&arm.posture(&q_target, None))?;
        let Ok(gaze) = setup.gaze.fixate(&setup.rest, &target) else { continue };
        let head = setup.gaze.apply(&setup.rest, &gaze);
        let Some(target_px) = arm.stereo(&head, &target)? else { continue };
        // Open loop: the inverted map's posture for the fixating gaze code.
        let found = forward.invert(&gaze, rest, &redundancy).map_err(setup_error)?;
        let mut q_arm = found.q.clone();
        let open_loop_error_mm = (arm.true_hand(&arm.posture(&q_arm, Some(&head)))? - target).norm() * 1e3;
        // Closed loop on the hand's stereo projections.
        let (mut path, mut left_path, mut start, mut last) = (0.0, Vec::new(), None, None);
        let (mut t, mut settled) = (0.0, 0);
        while t < config.max_closed_loop_s {
            let hand = arm.true_hand(&arm.posture(&q_arm, Some(&head)))?;
            let Some(hand_px) = arm.stereo(&head, &hand)? else { break };
            let error = [0, 1, 2].map(|k| hand_px[k] - target_px[k]);
            if let Some(previous) = last {
                path += distance(&error, &previous);
            }
            start.get_or_insert(error);
            last = Some(error);
            left_path.push([hand_px[1], hand_px[2]]);
            let seen = arm.noisy(error, &mut rng);
            settled = if seen.iter().map(|v| v.abs()).sum::<f64>() / 3.0 < 0.5 { settled + 1 } else { 0 };
            if settled >= 5 {
                break;
            }
            let velocity = inverse_map.velocity(&q_arm, &seen, config.gain).map_err(setup_error)?;
            for k in 0..LEARNT_JOINTS {
                q_arm[k] = (q_arm[k] + velocity[k] * config.period_s).clamp(limits[k].0, limits[k].1);
            }
            t += config.period_s;
        }
        let hand = arm.true_hand(&arm.posture(&q_arm, Some(&head)))?;
        let final_px = arm.stereo(&head, &hand)?;
        let final_stereo_error_px =
            final_px.map_or(f64::INFINITY, |px| (0..3).map(|k| (px[k] - target_px[k]).abs()).sum::<f64>() / 3.0);
        let chord = match (start, last) {
            (Some(a), Some(b)) => distance(&a, &b),
            _ => 0.0,
        };
        // Model-based open loop: IK on the nominal model, and on the true one.
        let ik = |offsets: bool| -> Result<f64, LearnArmError> {
            let (solution, _) = setup.arm.solve(&head, &target, &ReachConfig::default()).map_err(setup_error)?;
            let mut commanded = solution;
            if offsets {
                for (&v, o) in variables.iter().zip(&config.offsets) {
                    commanded[v] -= o;
                }
            }
            Ok((arm.true_hand(&commanded)? - target).norm() * 1e3)
        };
        reaches.push(ReachRow {
            target_m: [target.x, target.y, target.z],
            open_loop_error_mm,
            final_error_mm: (hand - target).norm() * 1e3,
            final_stereo_error_px,
            path_ratio: if chord > 1.0 { path / chord } else { 1.0 },
            closed_loop_s: t,
            uncalibrated_error_mm: ik(false)?,
            calibrated_error_mm: ik(true)?,
            left_path_px: left_path,
        });
    }
    if reaches.len() < config.reaches {
        return Err(LearnArmError::Setup(format!(
            "only {} of {} targets could be fixated from rest",
            reaches.len(),
            config.reaches
        )));
    }
    let reached = reaches.iter().filter(|r| r.final_stereo_error_px <= 1.0 && r.final_error_mm <= 5.0).count();
    Ok(LearnArmReport {
        forward_map_mse_deg2: learnt.mse.iter().sum::<f64>() / 3.0,
        forward_map_mse_per_output_deg2: learnt.mse,
        forward_map_mse_sum_deg2: learnt.mse.iter().sum(),
        jacobian_mse: learnt.jacobian_mse,
        jacobian_nmse: learnt.jacobian_nmse,
        jacobian_mse_noise_free: learnt.jacobian_mse_noise_free,
        reached_fraction: reached as f64 / reaches.len().max(1) as f64,
        open_loop_median_error_mm: median(reaches.iter().map(|r| r.open_loop_error_mm).collect()),
        final_median_error_mm: median(reaches.iter().map(|r| r.final_error_mm).collect()),
        path_ratio_median: median(reaches.iter().map(|r| r.path_ratio).collect()),
        uncalibrated_median_error_mm: median(reaches.iter().map(|r| r.uncalibrated_error_mm).collect()),
        calibrated_median_error_mm: median(reaches.iter().map(|r| r.calibrated_error_mm).collect()),
        train_samples: learnt.train_samples,
        learning_curve: learnt.learning_curve.clone(),
        reaches,
        config: config.clone(),
    })
}

fn distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt()
}
