//! The short-term memory of proto-objects of the ASIMO whole-body interaction paper: every
//! observed blob (a 3-D centre, a principal axis and two spreads, time-stamped with the
//! posture it was seen from) joins the proto-object whose prediction is nearest, each
//! object's prediction is a low-pass filter of its blobs weighted by age and accuracy (first
//! order in position, so that a moving object's prediction at the present time does not lag
//! by the 150–210 ms of latency: a departure from the paper's plain average), old
//! blobs are pruned, objects without blobs deleted, and a prediction from stale blobs only is
//! labelled memorised.

use std::collections::VecDeque;

use nalgebra::{Matrix3, Point3, Vector3};
use serde::{Deserialize, Serialize};

/// One observation of an object, in the robot's base frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob {
    /// When the images were taken (s), not when the blob arrived.
    pub time_s: f64,
    /// The blob's centre (m).
    pub position: Point3<f64>,
    /// Its principal axis (unit; its sign carries no meaning).
    pub axis: Vector3<f64>,
    /// Spreads along the principal axis and across it, σ1 ≥ σ2 (m).
    pub spread: [f64; 2],
    /// False when the region touched an image border, so its centre and spread are cut.
    pub accurate: bool,
}

/// Settings of the memory. Timing follows the paper's vision (12.5 frames/s, 150–210 ms
/// latency); the values are ours, the paper gives none.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MemoryConfig {
    /// τ of the weights exp(−age/τ) of the low-pass prediction and of its velocity's fit (s).
    /// 1 s averages about twelve frames: a still target's 1 px stereo noise (≈ 7 mm in depth at
    /// 0.3 m) falls to about 2 mm, and the fitted velocity's noise, which an occlusion carries
    /// on, falls as τ^−1.5. The first-order part removes the lag of a target moving steadily;
    /// one that turns or stops is followed with a lag of about τ in its velocity. (0.4 s, with
    /// its noisier velocity, bridged occlusions with up to 12 mm error and switched strategy
    /// once in a minute at the boundary; `docs/RESULTS.md` has the comparison.)
    pub time_constant_s: f64,
    /// Weight of a blob labelled inaccurate (cut by the image border) relative to one that is
    /// not: it still says where the object is, but its centre is biased inwards.
    pub inaccurate_weight: f64,
    /// Metres of association distance per radian between a blob's axis and the prediction's.
    pub metres_per_radian: f64,
    /// A blob farther than this from every prediction starts a new object (m): several times
    /// the depth noise, less than the spacing of objects a hand picks between.
    pub gate_m: f64,
    /// Blobs older than this are pruned (s); an object left without blobs is deleted. Long
    /// enough to bridge occlusions of a second.
    pub retain_s: f64,
    /// A prediction whose newest blob is older than this is memorised (s): the latency's
    /// upper end (0.21 s) plus one frame period (0.08 s) and a margin.
    pub memorised_after_s: f64,
    /// The prediction follows the blobs' weighted velocity at most this far past the newest
    /// blob (s); 0 gives the plain weighted mean. 0.3 s covers the latency (up to 0.21 s)
    /// and a frame; beyond it, in an occlusion, the object is held where the line ends
    /// rather than carried on by a velocity that the noise makes uncertain.
    pub max_extrapolation_s: f64,
}

impl Default for MemoryConfig {
    fn default() -> Self {
        MemoryConfig {
            time_constant_s: 1.0,
            inaccurate_weight: 0.25,
            metres_per_radian: 0.05,
            gate_m: 0.1,
            retain_s: 2.0,
            memorised_after_s: 0.35,
            max_extrapolation_s: 0.3,
        }
    }
}

/// What the memory predicts for one object now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prediction {
    /// The object's identity, kept while it stays in memory.
    pub id: u64,
    /// The predicted centre (m, base frame).
    pub position: Point3<f64>,
    /// The predicted principal axis (unit).
    pub axis: Vector3<f64>,
    /// Predicted spreads σ1, σ2 (m).
    pub spread: [f64; 2],
    /// The newest blob's time (s).
    pub last_seen_s: f64,
    /// Only stale blobs remain: the object is remembered, not seen.
    pub memorised: bool,
    /// Blobs held.
    pub observations: usize,
}

impl Prediction {
    /// Elongation (σ1 − σ2)/σ1 of the prediction, 0 for a round object.
    pub fn elongation(&self) -> f64 {
        if self.spread[0] > 0.0 { (self.spread[0] - self.spread[1]) / self.spread[0] } else { 0.0 }
    }

    /// The diameter along the principal axis, 4σ1 (a uniform disc of radius ρ has σ = ρ/2).
    pub fn diameter_m(&self) -> f64 {
        4.0 * self.spread[0]
    }
}

/// Which objects a behaviour may act on: the paper's elongation, diameter and distance tests.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectCriteria {
    /// Most elongation (σ1 − σ2)/σ1.
    pub max_elongation: f64,
    /// Diameter window (m).
    pub diameter_m: [f64; 2],
    /// Farthest distance from the base frame's origin (m).
    pub max_distance_m: f64,
}

impl Default for ObjectCriteria {
    /// Graspable things: not rods (elongation ≤ 0.8), 2–15 cm across (a hand of iCub's size
    /// closes on 2 cm and spans about 15), within 1.5 m.
    fn default() -> Self {
        ObjectCriteria { max_elongation: 0.8, diameter_m: [0.02, 0.15], max_distance_m: 1.5 }
    }
}

impl ObjectCriteria {
    /// Whether `prediction` meets every criterion.
    pub fn accepts(&self, prediction: &Prediction) -> bool {
        let d = prediction.diameter_m();
        prediction.elongation() <= self.max_elongation
            && (self.diameter_m[0]..=self.diameter_m[1]).contains(&d)
            && prediction.position.coords.norm() <= self.max_distance_m
    }
}

/// Blobs an object needs before its velocity is used: half a second of frames at 12.5/s. A
/// line through fewer is mostly the stereo noise.
const MIN_BLOBS_FOR_VELOCITY: usize = 6;

/// The velocity is shrunk by 1 − k/m², m its Mahalanobis distance from zero. 25: a still
/// object's m² would be χ² with three degrees of freedom, but the covariance is estimated from
/// a dozen effective blobs, and 9 (three standard deviations) let a still target drift by
/// 1 cm in an occlusion; a target moving across the line of sight at a few cm/s, where the
/// stereo noise is small, is far beyond m = 5 and keeps nearly all of its velocity.
const VELOCITY_SHRINK: f64 = 25.0;

/// Most blobs one object holds (the oldest go first): 8 s of frames at 12.5/s, far more than
/// `retain_s` keeps at that rate, so that only a client sending many blobs with the same
/// times meets it.
const MAX_BLOBS_PER_OBJECT: usize = 100;

/// Most objects the memory holds; a new one replaces the one seen longest ago.
const MAX_OBJECTS: usize = 64;

/// One proto-object: its blobs, oldest first.
#[derive(Debug, Clone)]
struct ProtoObject {
    id: u64,
    blobs: VecDeque<Blob>,
}

/// The short-term memory.
#[derive(Debug, Clone)]
pub struct ShortTermMemory {
    config: MemoryConfig,
    objects: Vec<ProtoObject>,
    next_id: u64,
}

/// Why a blob was refused.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MemoryError {
    /// A value of the blob is not finite or out of range; the message names it.
    #[error("the blob's {0}")]
    Blob(String),
}

/// The angle between two axes whose sign carries no meaning (0 to π/2).
fn axis_angle(a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    a.dot(b).abs().clamp(0.0, 1.0).acos()
}

impl ProtoObject {
    /// The low-pass prediction at `now_s`: weights exp(−age/τ), scaled down for inaccurate
    /// blobs; axes flipped onto the newest blob's before they are averaged.
    fn predict(&self, config: &MemoryConfig, now_s: f64) -> Option<Prediction> {
        let newest = self.blobs.back()?;
        let mut weight = 0.0;
        let (mut mean_t, mut mean_p, mut axis, mut spread) = (0.0, Vector3::zeros(), Vector3::zeros(), [0.0; 2]);
        let weights: Vec<f64> = self
            .blobs
            .iter()
            .map(|blob| {
                // Relative to the newest blob's time, so the weights neither overflow nor vanish.
                let age = newest.time_s - blob.time_s;
                (-age / config.time_constant_s).exp() * if blob.accurate { 1.0 } else { config.inaccurate_weight }
            })
            .collect();
        for (blob, &w) in self.blobs.iter().zip(&weights) {
            weight += w;
            mean_t += (blob.time_s - newest.time_s) * w;
            mean_p += blob.position.coords * w;
            axis += if blob.axis.dot(&newest.axis) < 0.0 { -blob.axis } else { blob.axis } * w;
            spread[0] += blob.spread[0] * w;
            spread[1] += blob.spread[1] * w;
        }
        let (mean_t, mean_p) = (mean_t / weight, mean_p / weight);
        let velocity = if config.max_extrapolation_s > 0.0 && self.blobs.len() >= MIN_BLOBS_FOR_VELOCITY {
            self.velocity(&weights, mean_t, &mean_p)
        } else {
            Vector3::zeros()
        };
        let ahead = (now_s - newest.time_s).clamp(0.0, config.max_extrapolation_s.max(0.0));
        let axis = axis.try_normalize(1e-12).unwrap_or(newest.axis);
        Some(Prediction {
            id: self.id,
            position: Point3::from(mean_p + velocity * (ahead - mean_t)),
            axis,
            spread: spread.map(|s| s / weight),
            last_seen_s: newest.time_s,
            memorised: now_s - newest.time_s > config.memorised_after_s,
            observations: self.blobs.len(),
        })
    }

    /// The first-order part of the prediction: the blobs' weighted least-squares velocity,
    /// so that the prediction at the present time does not lag a moving object by the
    /// latency and the filter's own delay. Shrunk towards zero by the factor 1 − k/m²
    /// (positive part, a James–Stein-like factor; m the Mahalanobis distance of the fitted
    /// velocity from zero under the covariance the fit's residuals give): a still object's
    /// velocity is mostly noise and is dropped, so that holding it through an occlusion does
    /// not carry it away; a moving one's is kept almost whole.
    ///
    /// `weights` are the blobs' and `mean_t`, `mean_p` their weighted mean time (relative to
    /// the newest blob) and position.
    fn velocity(&self, weights: &[f64], mean_t: f64, mean_p: &Vector3<f64>) -> Vector3<f64> {
        let Some(newest) = self.blobs.back() else { return Vector3::zeros() };
        let weight: f64 = weights.iter().sum();
        let (mut stt, mut stp, mut sww_tt) = (0.0, Vector3::zeros(), 0.0);
        for (blob, &w) in self.blobs.iter().zip(weights) {
            let dt = blob.time_s - newest.time_s - mean_t;
            stt += w * dt * dt;
            sww_tt += w * w * dt * dt;
            stp += (blob.position.coords - mean_p) * (w * dt);
        }
        if stt <= 1e-6 * weight {
            return Vector3::zeros();
        }
        let fitted = stp / stt;
        let mut residual = Matrix3::zeros();
        for (blob, &w) in self.blobs.iter().zip(weights) {
            let dt = blob.time_s - newest.time_s - mean_t;
            let r = blob.position.coords - mean_p - fitted * dt;
            residual += r * r.transpose() * w;
        }
        // The slope's covariance; the stereo noise is mostly in depth, so the test is by
        // Mahalanobis distance, not by the mean variance of the three axes.
        let covariance = residual / weight * (sww_tt / (stt * stt)) + Matrix3::identity() * 1e-12;
        let Some(information) = covariance.try_inverse() else { return Vector3::zeros() };
        let distance_squared = (fitted.transpose() * information * fitted)[0];
        fitted * (1.0 - VELOCITY_SHRINK / distance_squared.max(1e-18)).max(0.0)
    }
}

impl ShortTermMemory {
    /// An empty memory.
    pub fn new(config: MemoryConfig) -> ShortTermMemory {
        ShortTermMemory { config, objects: Vec::new(), next_id: 1 }
    }

    /// The memory's settings.
    pub fn config(&self) -> &MemoryConfig {
        &self.config
    }

    /// Adds `blob` to the object whose prediction is nearest by |Δp| + k·angle (axis flipped
    /// so the change stays within 90°), or to a new object when none is within the gate;
    /// returns the object's id. A blob with a value that is not finite is refused.
    pub fn observe(&mut self, blob: Blob) -> Result<u64, MemoryError> {
        if !blob.time_s.is_finite() {
            return Err(MemoryError::Blob("time_s is not finite".into()));
        }
        if !blob.position.coords.iter().all(|v| v.is_finite()) {
            return Err(MemoryError::Blob("position is not finite".into()));
        }
        let Some(axis) = blob.axis.try_normalize(1e-9).filter(|a| a.iter().all(|v| v.is_finite())) else {
            return Err(MemoryError::Blob("axis is zero or not finite".into()));
        };
        if !blob.spread.iter().all(|s| s.is_finite() && *s >= 0.0) {
            return Err(MemoryError::Blob("spread is negative or not finite".into()));
        }
        let spread = if blob.spread[0] >= blob.spread[1] { blob.spread } else { [blob.spread[1], blob.spread[0]] };
        let mut blob = Blob { axis, spread, ..blob };
        let nearest = self
            .objects
            .iter()
            .enumerate()
            .filter_map(|(k, object)| {
                let p = object.predict(&self.config, blob.time_s)?;
                let distance = (blob.position - p.position).norm()
                    + self.config.metres_per_radian * axis_angle(&blob.axis, &p.axis);
                Some((k, distance, p.axis))
            })
            .filter(|(_, distance, _)| *distance <= self.config.gate_m)
            .min_by(|a, b| a.1.total_cmp(&b.1));
        match nearest {
            Some((k, _, predicted_axis)) => {
                if blob.axis.dot(&predicted_axis) < 0.0 {
                    blob.axis = -blob.axis;
                }
                let blobs = &mut self.objects[k].blobs;
                // Blobs arrive in order of their images' time, except across a latency jump.
                let at = blobs.iter().rposition(|b| b.time_s <= blob.time_s).map_or(0, |i| i + 1);
                blobs.insert(at, blob);
                if blobs.len() > MAX_BLOBS_PER_OBJECT {
                    blobs.pop_front();
                }
                Ok(self.objects[k].id)
            }
            None => {
                if self.objects.len() >= MAX_OBJECTS {
                    let newest = |o: &ProtoObject| o.blobs.back().map_or(f64::NEG_INFINITY, |b| b.time_s);
                    let stalest = (0..self.objects.len())
                        .min_by(|&a, &b| newest(&self.objects[a]).total_cmp(&newest(&self.objects[b])));
                    if let Some(k) = stalest {
                        self.objects.remove(k);
                    }
                }
                let id = self.next_id;
                self.next_id += 1;
                self.objects.push(ProtoObject { id, blobs: VecDeque::from([blob]) });
                Ok(id)
            }
        }
    }

    /// Drops blobs older than `retain_s` at `now_s` and the objects left without any.
    pub fn prune(&mut self, now_s: f64) {
        let oldest = now_s - self.config.retain_s;
        for object in &mut self.objects {
            while object.blobs.front().is_some_and(|b| b.time_s < oldest) {
                object.blobs.pop_front();
            }
        }
        self.objects.retain(|o| !o.blobs.is_empty());
    }

    /// Every object's prediction at `now_s`, in the order the objects were first seen.
    pub fn predictions(&self, now_s: f64) -> Vec<Prediction> {
        self.objects.iter().filter_map(|o| o.predict(&self.config, now_s)).collect()
    }

    /// The prediction of the object `id` at `now_s`, if it is still in memory.
    pub fn prediction(&self, id: u64, now_s: f64) -> Option<Prediction> {
        self.objects.iter().find(|o| o.id == id).and_then(|o| o.predict(&self.config, now_s))
    }

    /// The object to act on at `now_s`: the one last acted on while it is in memory and
    /// meets `criteria`, else the most recently seen one that does.
    pub fn target(&self, previous: Option<u64>, criteria: &ObjectCriteria, now_s: f64) -> Option<Prediction> {
        let accepted: Vec<Prediction> = self.predictions(now_s).into_iter().filter(|p| criteria.accepts(p)).collect();
        accepted
            .iter()
            .find(|p| Some(p.id) == previous)
            .or_else(|| accepted.iter().max_by(|a, b| a.last_seen_s.total_cmp(&b.last_seen_s)))
            .copied()
    }
}

#[cfg(test)]
mod tests {
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::random::standard_normal;

    fn blob(t: f64, x: f64, axis: Vector3<f64>) -> Blob {
        Blob { time_s: t, position: Point3::new(x, 0.1, 0.2), axis, spread: [0.02, 0.015], accurate: true }
    }

    /// Blobs at 12.5 frames/s for 2 s of an object at `start` moving at `velocity`, with the
    /// stereo noise of the simulated vision: 7 mm in depth (x), 1 mm across.
    fn noisy_track(rng: &mut ChaCha8Rng, start: Point3<f64>, velocity: Vector3<f64>) -> Vec<Blob> {
        (0..25)
            .map(|k| {
                let t = k as f64 * 0.08;
                let noise =
                    Vector3::new(0.007, 0.001, 0.001).component_mul(&Vector3::from_fn(|_, _| standard_normal(rng)));
                Blob { position: start + velocity * t + noise, ..blob(t, 0.0, Vector3::x()) }
            })
            .collect()
    }

    #[test]
    fn a_moving_object_is_predicted_without_lag_and_a_still_one_is_held_through_an_occlusion() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let start = Point3::new(0.3, 0.0, 0.1);
        let (mut moving_error, mut plain_error, mut still_error) = (0.0_f64, 0.0_f64, 0.0_f64);
        for _ in 0..50 {
            // Across the line of sight at 3 cm/s, predicted 0.2 s after the newest blob (the
            // latency): the first-order prediction is on it, the plain mean lags.
            let velocity = Vector3::new(0.0, 0.03, 0.0);
            let truth = start + velocity * (1.92 + 0.2);
            let mut memory = ShortTermMemory::new(MemoryConfig::default());
            let mut plain = ShortTermMemory::new(MemoryConfig { max_extrapolation_s: 0.0, ..MemoryConfig::default() });
            for b in noisy_track(&mut rng, start, velocity) {
                memory.observe(b).expect("a valid blob");
                plain.observe(b).expect("a valid blob");
            }
            moving_error = moving_error.max((memory.predictions(2.12)[0].position - truth).norm());
            plain_error = plain_error.max((plain.predictions(2.12)[0].position - truth).norm());
            // Still, hidden for 0.5 s after the newest blob: the noise's velocity is dropped.
            let mut memory = ShortTermMemory::new(MemoryConfig::default());
            for b in noisy_track(&mut rng, start, Vector3::zeros()) {
                memory.observe(b).expect("a valid blob");
            }
            still_error = still_error.max((memory.predictions(2.42)[0].position - start).norm());
        }
        assert!(moving_error < 0.01, "the moving object's prediction is {moving_error} m off");
        assert!(plain_error > 0.02, "the plain mean lags by only {plain_error} m");
        assert!(still_error < 0.008, "the still object drifted {still_error} m in the occlusion");
    }

    #[test]
    fn nearby_blobs_join_one_object_and_a_far_one_starts_another() {
        let mut memory = ShortTermMemory::new(MemoryConfig::default());
        let a = memory.observe(blob(0.0, 0.30, Vector3::x())).expect("blob");
        // The axis flipped end for end is the same axis: the blob joins, its axis unflipped.
        let b = memory.observe(blob(0.08, 0.31, -Vector3::x())).expect("blob");
        let c = memory.observe(blob(0.16, 0.60, Vector3::x())).expect("blob");
        assert_eq!(a, b);
        assert_ne!(a, c);
        let p = memory.prediction(a, 0.1).expect("in memory");
        assert_eq!(p.observations, 2);
        assert!(p.axis.dot(&Vector3::x()) > 0.999, "{:?}", p.axis);
        // Newer blobs weigh more: the prediction lies nearer the second blob.
        assert!(p.position.x > 0.305 && p.position.x < 0.31, "{}", p.position.x);
    }

    #[test]
    fn stale_objects_are_memorised_then_pruned() {
        let config = MemoryConfig::default();
        let mut memory = ShortTermMemory::new(config);
        let id = memory.observe(blob(1.0, 0.3, Vector3::y())).expect("blob");
        assert!(!memory.prediction(id, 1.2).expect("held").memorised);
        assert!(memory.prediction(id, 1.0 + config.memorised_after_s + 0.01).expect("held").memorised);
        memory.prune(1.0 + config.retain_s - 0.01);
        assert!(memory.prediction(id, 2.5).is_some());
        memory.prune(1.0 + config.retain_s + 0.01);
        assert!(memory.predictions(3.1).is_empty(), "an object without blobs is deleted");
    }

    #[test]
    fn inaccurate_blobs_weigh_less_and_bad_blobs_are_refused() {
        let mut memory = ShortTermMemory::new(MemoryConfig::default());
        let id = memory.observe(blob(0.0, 0.30, Vector3::x())).expect("blob");
        memory.observe(Blob { accurate: false, ..blob(0.0, 0.34, Vector3::x()) }).expect("blob");
        let p = memory.prediction(id, 0.0).expect("held");
        assert!((p.position.x - (0.30 + 0.25 * 0.34) / 1.25).abs() < 1e-12, "{}", p.position.x);
        let bad = Blob { position: Point3::new(f64::NAN, 0.0, 0.0), ..blob(0.0, 0.3, Vector3::x()) };
        assert!(memory.observe(bad).is_err());
        assert!(memory.observe(Blob { axis: Vector3::zeros(), ..blob(0.0, 0.3, Vector3::x()) }).is_err());
    }

    #[test]
    fn a_flood_of_blobs_is_held_within_the_memory_s_bounds() {
        let mut memory = ShortTermMemory::new(MemoryConfig::default());
        // Blobs at one time never age out: the counts bound them.
        for k in 0..1000 {
            memory.observe(blob(0.0, 0.3 + 1e-6 * k as f64, Vector3::x())).expect("blob");
        }
        for k in 0..200 {
            memory.observe(blob(0.0, 1.0 + 0.5 * k as f64, Vector3::x())).expect("blob");
        }
        let predictions = memory.predictions(0.0);
        assert_eq!(predictions.len(), MAX_OBJECTS);
        assert!(predictions.iter().all(|p| p.observations <= MAX_BLOBS_PER_OBJECT));
    }

    #[test]
    fn the_criteria_keep_graspable_objects() {
        let p = Prediction {
            id: 1,
            position: Point3::new(0.3, 0.0, 0.0),
            axis: Vector3::x(),
            spread: [0.01, 0.008],
            last_seen_s: 0.0,
            memorised: false,
            observations: 1,
        };
        let criteria = ObjectCriteria::default();
        assert!(criteria.accepts(&p));
        assert!(!criteria.accepts(&Prediction { spread: [0.01, 0.001], ..p }), "a rod");
        assert!(!criteria.accepts(&Prediction { spread: [0.1, 0.09], ..p }), "too big");
        assert!(!criteria.accepts(&Prediction { position: Point3::new(2.0, 0.0, 0.0), ..p }), "too far");
    }
}
