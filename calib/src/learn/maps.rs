//! One arm's learnt reaching maps as the `Reaching` service keeps them and saves them with its
//! state: the eye–arm forward map, the model of J⁺, the SOM motor map, and the learnt joints'
//! rest and limits. What the robot reports teaches them (fixations of the hand, perturbations
//! at a held head); they answer with an open-loop posture for a fixated target and with the
//! blended command of one control cycle. JSON, versioned, checked when read back.

use serde::{Deserialize, Serialize};

use crate::learn::forward::{ForwardMap, ForwardMapConfig, Redundancy};
use crate::learn::jacobian::{InverseJacobianMap, Learns, fit_jacobian, pseudo_inverse};
use crate::learn::som::{Confidence, MotorMap, SomConfig, StepGains, blended_velocity};
use crate::reach::setup::ReachSetup;

const VERSION: u32 = 1;

/// Joints the learnt maps drive: the shoulder's three and the elbow, as in the paper.
pub const LEARNT_JOINTS: usize = 4;

/// The babbling box's half width about the rest posture (rad), within the joint limits.
pub const BABBLE_RAD: f64 = 0.6;

/// The hand counts as fixated, and the gaze code then teaches the forward map, when its mean
/// pixel offset from the image centres is within this (px): where the head's tracker ends,
/// a few times a detector's noise, and a fraction of a degree of gaze.
pub const FIXATED_PX: f64 = 2.0;

/// The automatic open loop takes the forward map where the inverted posture's nearest
/// receptive field is active at least this much (it has learnt there), else the SOM.
pub const MIN_ACTIVATION: f64 = 0.1;

/// Weight of the inversion's redundancy term, holding the second joint near its rest (so an
/// arm has at least two learnt joints)
/// ([`Redundancy::weight`]).
const REDUNDANCY_WEIGHT: f64 = 1e-3;

/// The open loop a posture comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum OpenLoopSource {
    /// The inverted forward map (the James paper).
    ForwardMap,
    /// The SOM's best-matching unit (Gaskett and Cheng).
    Som,
}

/// Why the maps refused a report or a question.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LearnedMapsError {
    /// A value of the request is wrong; the message names it.
    #[error("{0}")]
    Input(String),
    /// The map asked for has not learnt yet; the message says what teaches it.
    #[error("{0}")]
    NotLearnt(String),
    /// Saved maps that do not read back.
    #[error("learned maps: {0}")]
    Format(String),
}

fn input(e: impl std::fmt::Display) -> LearnedMapsError {
    LearnedMapsError::Input(e.to_string())
}

/// The babbling box of the learnt joints: `rest` ± `half_width` (rad), inside the `limits`.
pub fn babbling_box(rest: &[f64], limits: &[(f64, f64)], half_width: f64) -> (Vec<f64>, Vec<f64>) {
    let lower = rest.iter().zip(limits).map(|(r, (lo, _))| (r - half_width).max(*lo)).collect();
    let upper = rest.iter().zip(limits).map(|(r, (_, hi))| (r + half_width).min(*hi)).collect();
    (lower, upper)
}

/// What one observation taught.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learned {
    /// Whether the forward map learnt (the hand was fixated).
    pub forward_map: bool,
    /// The SOM's learning rate for it (0: the hand was not seen, or too far from the centres).
    pub som_rate: f64,
}

/// An open-loop posture.
#[derive(Debug, Clone, PartialEq)]
pub struct OpenLoop {
    /// The learnt joints (rad), inside their limits.
    pub q: Vec<f64>,
    /// The map it came from.
    pub source: OpenLoopSource,
    /// The forward map's gaze code at `q` (rad), when it has learnt.
    pub predicted_gaze: Option<[f64; 3]>,
    /// The least activation of the forward map's models at `q` (0 where it has not learnt).
    pub activation: f64,
}

/// One control cycle's command.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// q̇ (rad/s), each joint within the speed limit.
    pub velocity: Vec<f64>,
    /// The closed loop's weight C.
    pub confidence: f64,
    /// The closed loop's q̇ = −k·Ĵ⁺·u (zero when the hand is not seen).
    pub closed: Vec<f64>,
    /// The open loop's posture.
    pub open: OpenLoop,
}

/// One arm's learnt maps.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LearnedMaps {
    version: u32,
    /// The arm's name.
    pub arm: String,
    rest: Vec<f64>,
    limits: Vec<(f64, f64)>,
    forward: ForwardMap,
    /// Made by the first perturbations, whose J⁺ sets its coefficients' scale.
    inverse_jacobian: Option<InverseJacobianMap>,
    som: MotorMap,
}

impl LearnedMaps {
    /// Empty maps for the learnt joints at `rest` within `limits` (rad): the forward map over
    /// the babbling box `rest` ± `babble_rad`, the SOM laid over the gaze box.
    pub fn new(
        arm: &str,
        rest: &[f64],
        limits: &[(f64, f64)],
        babble_rad: f64,
        gaze_lower: [f64; 3],
        gaze_upper: [f64; 3],
    ) -> Result<LearnedMaps, LearnedMapsError> {
        if rest.len() != limits.len() || rest.len() < 2 {
            return Err(input("one limit per learnt joint, at least two joints"));
        }
        let (lower, upper) = babbling_box(rest, limits, babble_rad);
        let scale = [0, 1, 2].map(|k| gaze_upper[k] - gaze_lower[k]);
        let forward = ForwardMap::new(&lower, &upper, scale, &ForwardMapConfig::default()).map_err(input)?;
        let range: Vec<f64> = limits.iter().map(|(l, u)| u - l).collect();
        let som = MotorMap::new(SomConfig::default(), gaze_lower, gaze_upper, rest, &range).map_err(input)?;
        Ok(LearnedMaps {
            version: VERSION,
            arm: arm.to_owned(),
            rest: rest.to_vec(),
            limits: limits.to_vec(),
            forward,
            inverse_jacobian: None,
            som,
        })
    }

    /// Empty maps for the arm of `setup`: its first [`LEARNT_JOINTS`] joints (shoulder and
    /// elbow), babbled over rest ± [`BABBLE_RAD`] as `reach learn-arm` does; with the joints'
    /// names.
    pub fn for_arm(setup: &ReachSetup) -> Result<(LearnedMaps, Vec<String>), LearnedMapsError> {
        let variables = setup.arm.variables();
        if variables.len() < LEARNT_JOINTS {
            return Err(input(format!("the arm has {} joints; the maps need {LEARNT_JOINTS}", variables.len())));
        }
        let learnt = &variables[..LEARNT_JOINTS];
        let rest: Vec<f64> = learnt.iter().map(|&v| setup.rest[v]).collect();
        let limits: Vec<(f64, f64)> = learnt
            .iter()
            .map(|&v| {
                let l = setup.robot.variable_joint(v).limits;
                (l.lower, l.upper)
            })
            .collect();
        let names = learnt.iter().map(|&v| setup.robot.variable_joint(v).name.clone()).collect();
        let maps = LearnedMaps::new(&setup.arm_name, &rest, &limits, BABBLE_RAD, setup.lower, setup.upper)?;
        Ok((maps, names))
    }

    /// Learnt joints.
    pub fn joints(&self) -> usize {
        self.rest.len()
    }

    /// The learnt joints' rest (rad).
    pub fn rest(&self) -> &[f64] {
        &self.rest
    }

    /// The eye–arm forward map.
    pub fn forward_map(&self) -> &ForwardMap {
        &self.forward
    }

    /// The model of J⁺, once perturbations were reported.
    pub fn inverse_jacobian(&self) -> Option<&InverseJacobianMap> {
        self.inverse_jacobian.as_ref()
    }

    /// The SOM motor map.
    pub fn som(&self) -> &MotorMap {
        &self.som
    }

    fn check_joints(&self, q: &[f64], field: &str) -> Result<(), LearnedMapsError> {
        if q.len() != self.joints() {
            return Err(input(format!("{field}: {} values, the arm's learnt joints are {}", q.len(), self.joints())));
        }
        if let Some(k) = q.iter().position(|v| !v.is_finite() || v.abs() > 4.0 * std::f64::consts::PI) {
            return Err(input(format!("{field}[{k}]: not finite or beyond ±720°")));
        }
        Ok(())
    }

    /// The robot's report: the learnt joints at `q`, the head with gaze code `gaze`, and the
    /// hand's offset from the image centres [u_R, u_L, v_L] (px) when both eyes see it. The
    /// SOM learns whenever the hand is seen; the forward map when it is fixated
    /// ([`FIXATED_PX`]).
    pub fn observe(
        &mut self,
        q: &[f64],
        gaze: &[f64; 3],
        hand_offset_px: Option<[f64; 3]>,
    ) -> Result<Learned, LearnedMapsError> {
        self.check_joints(q, "arm")?;
        if gaze.iter().any(|g| !g.is_finite()) {
            return Err(input("gaze: not finite"));
        }
        let Some(offset) = hand_offset_px else { return Ok(Learned { forward_map: false, som_rate: 0.0 }) };
        if offset.iter().any(|v| !v.is_finite() || v.abs() > 1e5) {
            return Err(input("hand_offset_px: not finite or beyond ±10⁵ px"));
        }
        let distance = offset.iter().map(|v| v.abs()).sum::<f64>() / 3.0;
        let mut posture = gaze.to_vec();
        posture.extend_from_slice(q);
        let som_rate = self.som.train(&posture, distance).map_err(input)?;
        let forward_map = distance <= FIXATED_PX;
        if forward_map {
            self.forward.update(q, gaze).map_err(input)?;
        }
        Ok(Learned { forward_map, som_rate })
    }

    /// The perturbations `(Δq, Δu)` (rad, px) measured at `q` with the head held: J by least
    /// squares, J⁺ learnt there. Returns J's singular values (px/rad, largest first).
    pub fn perturbed(
        &mut self,
        q: &[f64],
        perturbations: &[(Vec<f64>, [f64; 3])],
    ) -> Result<Vec<f64>, LearnedMapsError> {
        self.check_joints(q, "arm")?;
        for (k, (dq, du)) in perturbations.iter().enumerate() {
            self.check_joints(dq, &format!("perturbations[{k}].delta_arm"))?;
            if du.iter().any(|v| !v.is_finite() || v.abs() > 1e5) {
                return Err(input(format!("perturbations[{k}].delta_px: not finite or beyond ±10⁵ px")));
            }
        }
        let jacobian = fit_jacobian(perturbations).ok_or_else(|| {
            input(format!(
                "perturbations: {} of them do not span the {} joints (at least {} moving every joint)",
                perturbations.len(),
                self.joints(),
                self.joints()
            ))
        })?;
        let inverse = pseudo_inverse(&jacobian).ok_or_else(|| input("perturbations: J has no pseudo-inverse"))?;
        if inverse.iter().any(|v| !v.is_finite()) {
            return Err(input("perturbations: J⁺ is not finite"));
        }
        if self.inverse_jacobian.is_none() {
            // LWPR normalises the coefficients by their scale: twice the first J⁺'s largest.
            let scale = 2.0 * inverse.iter().fold(0.0_f64, |m, v| m.max(v.abs())).max(1e-9);
            let (lower, upper) = self.forward.joint_box();
            self.inverse_jacobian =
                Some(InverseJacobianMap::new(lower, upper, scale, Learns::PseudoInverse).map_err(input)?);
        }
        if let Some(map) = self.inverse_jacobian.as_mut() {
            map.update(q, &jacobian).map_err(input)?;
        }
        Ok(jacobian.singular_values().iter().copied().collect())
    }

    /// The open-loop posture for the eyes fixating a target with `gaze`, the arm now at `q`:
    /// from `source`, or (`None`) the forward map where it has learnt ([`MIN_ACTIVATION`]),
    /// else the SOM.
    pub fn open_loop(
        &self,
        gaze: &[f64; 3],
        q: &[f64],
        source: Option<OpenLoopSource>,
    ) -> Result<OpenLoop, LearnedMapsError> {
        self.check_joints(q, "arm")?;
        if gaze.iter().any(|g| !g.is_finite() || g.abs() > 4.0 * std::f64::consts::PI) {
            return Err(input("gaze: not finite or beyond ±720°"));
        }
        let forward_learnt = self.forward.updates() > 0;
        let som_learnt = self.som.samples() > 0;
        let inverted = if forward_learnt && source != Some(OpenLoopSource::Som) {
            let redundancy = Redundancy { joint: 1, value: self.rest[1], weight: REDUNDANCY_WEIGHT };
            // From rest, so that every cycle of a reach gets the same posture.
            Some(self.forward.invert(gaze, &self.rest, &redundancy).map_err(input)?.q)
        } else {
            None
        };
        let predict = |q: &[f64]| -> Result<(Option<[f64; 3]>, f64), LearnedMapsError> {
            if !forward_learnt {
                return Ok((None, 0.0));
            }
            let (g, activation) = self.forward.predict(q).map_err(input)?;
            Ok((Some(g), activation))
        };
        let chosen = match (source, inverted) {
            (Some(OpenLoopSource::ForwardMap) | None, Some(q_open)) => {
                let (predicted_gaze, activation) = predict(&q_open)?;
                if source.is_none() && activation < MIN_ACTIVATION && som_learnt {
                    None
                } else {
                    Some(OpenLoop { q: q_open, source: OpenLoopSource::ForwardMap, predicted_gaze, activation })
                }
            }
            (Some(OpenLoopSource::ForwardMap), None) => {
                return Err(LearnedMapsError::NotLearnt(
                    "the forward map has not learnt: report fixations of the hand first".into(),
                ));
            }
            _ => None,
        };
        if let Some(open) = chosen {
            return Ok(open);
        }
        if !som_learnt {
            return Err(LearnedMapsError::NotLearnt(
                "no open-loop map has learnt: report observations of the hand first".into(),
            ));
        }
        let q_open: Vec<f64> = self.som.open_loop(gaze, q).map_err(input)?.to_vec();
        let q_open = q_open.iter().zip(&self.limits).map(|(v, (l, u))| v.clamp(*l, *u)).collect::<Vec<_>>();
        let (predicted_gaze, activation) = predict(&q_open)?;
        Ok(OpenLoop { q: q_open, source: OpenLoopSource::Som, predicted_gaze, activation })
    }

    /// One control cycle: the arm at `q`, the eyes fixating the target with `gaze`, the hand's
    /// image error relative to the target [u_R, u_L, v_L] (px) when both eyes see it, seen
    /// for the last `seen_for_s` without a break. The command is C·closed + (1 − C)·open, C
    /// the 0.5 s confidence ramp (0 until Ĵ⁺ has learnt: the loop cannot close without it).
    pub fn step(
        &self,
        q: &[f64],
        gaze: &[f64; 3],
        hand_error_px: Option<[f64; 3]>,
        seen_for_s: f64,
        source: Option<OpenLoopSource>,
        gains: &StepGains,
    ) -> Result<Step, LearnedMapsError> {
        let open = self.open_loop(gaze, q, source)?;
        let (confidence, closed) = match (hand_error_px, &self.inverse_jacobian) {
            (Some(error), Some(map)) => {
                if error.iter().any(|v| !v.is_finite() || v.abs() > 1e5) {
                    return Err(input("hand_error_px: not finite or beyond ±10⁵ px"));
                }
                let closed = map.velocity(q, &error, gains.closed).map_err(input)?;
                (Confidence::after(seen_for_s, Confidence::default().ramp_s), closed)
            }
            _ => (0.0, vec![0.0; self.joints()]),
        };
        let velocity = blended_velocity(confidence, &closed, &open.q, q, gains);
        if velocity.iter().any(|v| !v.is_finite()) {
            return Err(input("the maps' command there is not finite"));
        }
        Ok(Step { velocity, confidence, closed, open })
    }

    /// The maps as JSON (versioned).
    pub fn to_json(&self) -> Result<String, LearnedMapsError> {
        serde_json::to_string(self).map_err(|e| LearnedMapsError::Format(e.to_string()))
    }

    /// Maps written by [`LearnedMaps::to_json`], checked part by part.
    pub fn from_json(text: &str) -> Result<LearnedMaps, LearnedMapsError> {
        let format = |e: &dyn std::fmt::Display| LearnedMapsError::Format(e.to_string());
        let maps: LearnedMaps = serde_json::from_str(text).map_err(|e| format(&e))?;
        if maps.version != VERSION {
            return Err(format(&format!("version {}; this build reads version {VERSION}", maps.version)));
        }
        let n = maps.rest.len();
        let limits_ok = maps.limits.len() == n
            && maps
                .limits
                .iter()
                .zip(&maps.rest)
                .all(|((l, u), r)| l.is_finite() && u.is_finite() && l < u && (l..=u).contains(&r));
        if n < 2 || maps.arm.is_empty() || !limits_ok {
            return Err(format(&"the arm's name, rest and limits (lower ≤ rest ≤ upper, one per joint) do not agree"));
        }
        let forward = maps.forward.checked().map_err(|e| format(&e))?;
        let inverse_jacobian = maps.inverse_jacobian.map(|m| m.checked()).transpose().map_err(|e| format(&e))?;
        let som = maps.som.checked().map_err(|e| format(&e))?;
        if forward.joint_box().0.len() != n
            || som.arm_joints() != n
            || inverse_jacobian.as_ref().is_some_and(|m| m.joints() != n)
        {
            return Err(format(&format!("the forward map, J⁺ and SOM are not all over the arm's {n} joints")));
        }
        Ok(LearnedMaps { forward, inverse_jacobian, som, ..maps })
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    /// A posture of the babbling box whose hand the head fixates inside the gaze box, with
    /// the robot's variables for it.
    fn fixated(setup: &ReachSetup, maps: &LearnedMaps, rng: &mut ChaCha8Rng) -> (Vec<f64>, [f64; 3], Vec<f64>) {
        let (lower, upper) = maps.forward_map().joint_box();
        loop {
            let q_arm: Vec<f64> = (0..LEARNT_JOINTS).map(|k| rng.random_range(lower[k]..upper[k])).collect();
            let mut q = setup.rest.clone();
            for (k, &v) in setup.arm.variables()[..LEARNT_JOINTS].iter().enumerate() {
                q[v] = q_arm[k];
            }
            let hand = setup.arm.hand(&q).expect("fk");
            let Ok(gaze) = setup.gaze.fixate(&q, &hand) else { continue };
            if (0..3).all(|k| (setup.lower[k]..=setup.upper[k]).contains(&gaze[k])) {
                return (q_arm, gaze, q);
            }
        }
    }

    #[test]
    fn reported_fixations_teach_both_open_loops_and_the_maps_restore_exactly() {
        let (robot, profile) = crate::bundled_for_tests();
        let setup = ReachSetup::new(&robot, &profile, "right").expect("setup");
        let (mut maps, joints) = LearnedMaps::for_arm(&setup).expect("maps");
        assert_eq!(joints.len(), LEARNT_JOINTS);
        assert!(matches!(maps.open_loop(&[0.0; 3], maps.rest(), None), Err(LearnedMapsError::NotLearnt(_))));
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..1500 {
            let (q_arm, gaze, _) = fixated(&setup, &maps, &mut rng);
            let learned = maps.observe(&q_arm, &gaze, Some([0.5, -0.4, 0.3])).expect("observe");
            assert!(learned.forward_map && learned.som_rate > 0.0);
        }
        // Not seen: nothing learnt; seen far from the centres: the SOM only.
        let (q_arm, gaze, _) = fixated(&setup, &maps, &mut rng);
        assert_eq!(maps.observe(&q_arm, &gaze, None).expect("observe"), Learned { forward_map: false, som_rate: 0.0 });
        assert!(!maps.observe(&q_arm, &gaze, Some([30.0, 30.0, 0.0])).expect("observe").forward_map);
        assert_eq!(maps.forward_map().updates(), 1500);
        // For held-out fixations, the forward map's posture puts the hand where the eyes look.
        let mut misses = Vec::new();
        for _ in 0..20 {
            let (_, gaze, q) = fixated(&setup, &maps, &mut rng);
            let target = setup.arm.hand(&q).expect("fk");
            let open = maps.open_loop(&gaze, maps.rest(), None).expect("open loop");
            assert_eq!(open.source, OpenLoopSource::ForwardMap);
            let mut reached = setup.rest.clone();
            for (k, &v) in setup.arm.variables()[..LEARNT_JOINTS].iter().enumerate() {
                reached[v] = open.q[k];
            }
            misses.push((setup.arm.hand(&reached).expect("fk") - target).norm());
            let som = maps.open_loop(&gaze, maps.rest(), Some(OpenLoopSource::Som)).expect("som");
            assert_eq!(som.source, OpenLoopSource::Som);
        }
        misses.sort_by(f64::total_cmp);
        assert!(misses[10] < 0.03, "median open-loop miss {} m", misses[10]);
        let json = maps.to_json().expect("json");
        let back = LearnedMaps::from_json(&json).expect("restores");
        assert_eq!(back.to_json().expect("json"), json);
        assert!(LearnedMaps::from_json(&json.replace("\"version\":1", "\"version\":7")).is_err());
        let wrong_arm = maps.observe(&[0.0; 3], &gaze, None);
        assert!(matches!(wrong_arm, Err(LearnedMapsError::Input(m)) if m.contains("3 values")));
    }

    #[test]
    fn the_step_blends_the_closed_loop_in_over_half_a_second_of_seeing_the_hand() {
        let rest = [0.0, 0.3, 0.0, 0.8];
        let limits = [(-1.5, 1.5); 4];
        let mut maps =
            LearnedMaps::new("right", &rest, &limits, 0.6, [-0.5, -0.5, 0.1], [0.5, 0.5, 0.6]).expect("maps");
        let (mut rng, q) = (ChaCha8Rng::seed_from_u64(1), [0.1, 0.2, -0.1, 0.9]);
        // Without Ĵ⁺ the loop cannot close: the open loop alone, whatever the hand.
        for _ in 0..200 {
            let q_arm: Vec<f64> = (0..4).map(|k| rest[k] + rng.random_range(-0.5..0.5)).collect();
            let gaze = [q_arm[0] * 0.5, q_arm[1] * 0.4 - 0.1, 0.3 + 0.1 * q_arm[3]];
            maps.observe(&q_arm, &gaze, Some([0.0; 3])).expect("observe");
        }
        let gains = StepGains { closed: 5.0, open: 4.0, max_speed: 1.5 };
        let target = [0.05, 0.0, 0.38];
        let open_only = maps.step(&q, &target, Some([10.0, 8.0, -3.0]), 1.0, None, &gains).expect("step");
        assert_eq!(open_only.confidence, 0.0);
        // A constant J over the box: J⁺ is learnt exactly.
        let jacobian = DMatrix::from_row_slice(
            3,
            4,
            &[400.0, -50.0, 10.0, 30.0, 380.0, 20.0, -40.0, 5.0, 0.0, 300.0, 60.0, -90.0],
        );
        for _ in 0..30 {
            let at: Vec<f64> = (0..4).map(|k| rest[k] + rng.random_range(-0.5..0.5)).collect();
            let perturbations: Vec<(Vec<f64>, [f64; 3])> = (0..10)
                .map(|_| {
                    let dq: Vec<f64> = (0..4).map(|_| rng.random_range(-0.1..0.1)).collect();
                    let du = &jacobian * DVector::from_row_slice(&dq);
                    (dq, [du[0], du[1], du[2]])
                })
                .collect();
            let singular = maps.perturbed(&at, &perturbations).expect("perturbed");
            assert!(singular[0] >= singular[2] && singular[2] > 0.0);
        }
        let error = [10.0, 8.0, -3.0];
        let exact = jacobian.clone().pseudo_inverse(1e-12).expect("pinv") * DVector::from_row_slice(&error) * -5.0;
        let seen = |for_s: f64| maps.step(&q, &target, Some(error), for_s, None, &gains).expect("step");
        let (half, full, hidden) =
            (seen(0.25), seen(2.0), maps.step(&q, &target, None, 2.0, None, &gains).expect("step"));
        assert_eq!((half.confidence, full.confidence, hidden.confidence), (0.5, 1.0, 0.0));
        for k in 0..4 {
            assert!((full.closed[k] - exact[k]).abs() < 1e-3 * exact.amax(), "closed {:?} vs {exact:?}", full.closed);
            let open = gains.open * (half.open.q[k] - q[k]);
            let blended = (0.5 * full.closed[k] + 0.5 * open).clamp(-1.5, 1.5);
            assert!((half.velocity[k] - blended).abs() < 1e-9);
            assert!((hidden.velocity[k] - open.clamp(-1.5, 1.5)).abs() < 1e-9);
        }
        let too_few = maps.perturbed(&q, &[(vec![0.01, 0.0, 0.0, 0.0], [1.0; 3])]);
        assert!(matches!(too_few, Err(LearnedMapsError::Input(m)) if m.contains("do not span")));
    }
}
