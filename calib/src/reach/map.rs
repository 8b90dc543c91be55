//! The gaze-coded reachability map of Jamone et al. (RAS 2014): R = f_RS(q_gaze), learnt
//! online with LWPR from the robot's own reaching attempts, for one arm. It answers "how well
//! can I reach what I am fixating?" and, through its gradient J_RS, which way to move the
//! gaze (and so the body) to reach better.
//!
//! The map keeps the attempts it learnt from, so that a slice of it can show them, and
//! rehearses them: each new attempt is followed by updates on earlier ones. A robot makes a
//! few hundred attempts, seconds each, where LWPR is built for long streams; the reference
//! library's examples likewise pass over a finite training set many times.
//!
//! The fields start wide, so that a few attempts cover the box, and narrow as attempts
//! accumulate: whenever the count doubles (25, 50, 100, …) the map refits a fresh LWPR with
//! a narrower init_D on all its attempts. A field's D barely adapts in a few thousand
//! updates, and fields narrow enough for 500 attempts leave most of the box uncovered
//! after 25.
//!
//! Each refit also stretches LWPR's inputs across the edge of the reachable space, where R
//! jumps ([`BOUNDARY_STRETCH`]).
//!
//! Tuning: docs/RESULTS.md#reachability-map.

use serde::{Deserialize, Serialize};

use crate::reach::lwpr::{Lwpr, LwprConfig, LwprError, Prediction};

/// The map file format's version (2: with the stretch across the reach boundary).
const VERSION: u32 = 2;

/// One reaching attempt: where the eyes fixated, its label R and whether the hand got there.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Attempt {
    /// q_gaze = [neck yaw, neck pitch, vergence] (radians).
    pub gaze: [f64; 3],
    /// The attempt's label R in [0, 1].
    pub r: f64,
    /// Whether the hand reached the target.
    pub reached: bool,
}

/// The map of one arm over a box of gaze configurations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReachabilityMap {
    version: u32,
    /// The arm the map is for ("right", "left").
    pub arm: String,
    /// The q_gaze box attempts were drawn from (radians): LWPR's input scales, and where the
    /// map is trusted.
    pub lower: [f64; 3],
    /// The box's upper corner (radians).
    pub upper: [f64; 3],
    lwpr: Lwpr,
    attempts: Vec<Attempt>,
    /// Earlier attempts LWPR is updated on after each new one.
    rehearsals: usize,
    /// Whether the map refits with narrower fields as attempts accumulate.
    refits: bool,
    /// The unit normal of the reach boundary in LWPR's normalised inputs (gaze / norm_in), as
    /// the last refit estimated it; LWPR sees its inputs stretched along it by
    /// `boundary_stretch` (see [`BOUNDARY_STRETCH`]). None before the first refit and when
    /// no plane separates the reached attempts from the others.
    boundary_normal: Option<[f64; 3]>,
    /// The stretch refits apply across the boundary (1: none).
    boundary_stretch: f64,
}

/// Earlier attempts rehearsed after each new one: without rehearsal a few dozen attempts
/// leave most of the box without a trustworthy field, and 10 to 40 rehearsals learn about
/// equally well. LWPR's statistics count a rehearsed attempt several times, so its
/// confidence is narrower than a single pass would give. Tuning: docs/RESULTS.md#rehearsal.
const REHEARSALS: usize = 20;

/// The map refits when its attempt count is `REFIT_FIRST`·2^k, up to `REFIT_LAST` (a refit
/// costs (1 + [`REHEARSALS`]) LWPR updates per stored attempt, so its cost grows with the
/// map). Tuning: docs/RESULTS.md#refits-and-init-d.
const REFIT_FIRST: usize = 25;
const REFIT_LAST: usize = 6400;

/// init_D of a map learnt from n attempts: `INIT_D`·(n/`REFIT_FIRST`)^`REFIT_WIDTH_EXPONENT`
/// (at least `INIT_D`), init_alpha 5·init_D up to [`MAX_INIT_ALPHA`]. Fields that narrow as
/// attempts accumulate follow R more closely once there are hundreds of attempts, and still
/// cover the box after the first 25. Tuning: docs/RESULTS.md#refits-and-init-d.
const INIT_D: f64 = 50.0;
const REFIT_WIDTH_EXPONENT: f64 = 0.5;

/// init_alpha grows with init_D up to this (reached at the refit on 100 attempts). Larger
/// steps let D's adaptation widen the refitted fields again, and the map gets worse with
/// more attempts; a smaller cap costs targets in the whole-body experiment.
/// Tuning: docs/RESULTS.md#init-alpha.
const MAX_INIT_ALPHA: f64 = 500.0;

/// Past this many attempts a refit's init_alpha falls as 1/n (the Robbins–Monro rate): the
/// rehearsals pass over each stored attempt again and again, and a constant rate keeps
/// moving D as far on the hundredth pass as on the first, so the map gets worse between
/// refits that are hundreds of attempts apart. Maps learnt from up to this many attempts,
/// as in the experiments, are unaffected. Tuning: docs/RESULTS.md#init-alpha.
const ALPHA_FALLS_AFTER: usize = 400;

/// The most rehearsals a map file may ask for: each costs an LWPR update per attempt, so a
/// file cannot make learning from one attempt take long.
const MAX_REHEARSALS: usize = 1000;

/// LWPR's input scales per gaze axis [yaw, pitch, vergence], as fractions of the box's
/// extent: R changes fastest with vergence (the target's distance decides whether the arm
/// reaches it) and slowest with pitch, so fields shaped so learn R better than fields
/// scaled by the box's extent alone. Tuning: docs/RESULTS.md#input-scales.
const INPUT_SCALES: [f64; 3] = [1.0, 1.5, 0.7];

/// How much narrower a new field is across the reach boundary than along it, k. R jumps
/// there, on the bundled robot the boundary is close to a plane oblique to all three gaze
/// axes, and fields with a diagonal D blur the jump along all three axes. So at each refit
/// the map estimates the normal n from its attempts ([`boundary_normal`]) and LWPR sees
/// x' = k^(−1/3)·(x + (k − 1)(n·x)n): in the gaze's normalised coordinates a new field's D is init_D·k^(4/3) across the boundary
/// and init_D·k^(−2/3) along it, the volume it covers unchanged (the reference's full D
/// learns such a shape, slowly; ours is diagonal). A larger k learns R better, but a sharper
/// map is a flatter one beside the cliff, where the whole-body climb has to find its way up.
/// Tuning: docs/RESULTS.md#boundary-stretch.
const BOUNDARY_STRETCH: f64 = 1.5;

/// The largest stretch a map file may ask for (LWPR's fields would be needles).
const MAX_BOUNDARY_STRETCH: f64 = 10.0;

/// The fewest attempts of each outcome the boundary's normal is estimated from (Fisher's
/// discriminant needs a within-outcome scatter of full rank).
const MIN_ATTEMPTS_PER_OUTCOME: usize = 4;

/// The balanced accuracy (the mean of the two outcomes' hit rates) a linear discriminant
/// must reach before the map treats the boundary as a plane and stretches across it: a
/// ball-shaped reachable region scores well below it, the bundled robot's arms above it.
/// Tuning: docs/RESULTS.md#boundary-stretch.
const PLANAR_BOUNDARY_ACCURACY: f64 = 0.9;

/// The map's LWPR settings for a map learnt from `attempts` attempts.
fn lwpr_config(attempts: usize, norm_in: Vec<f64>) -> LwprConfig {
    let narrowing = (attempts as f64 / REFIT_FIRST as f64).max(1.0).powf(REFIT_WIDTH_EXPONENT);
    let init_d = INIT_D * narrowing;
    let falling = (ALPHA_FALLS_AFTER as f64 / attempts as f64).min(1.0);
    LwprConfig { init_d, init_alpha: (5.0 * init_d).min(MAX_INIT_ALPHA) * falling, norm_in, ..LwprConfig::new(3) }
}

/// An estimate of R with its gradient ∂R/∂q_gaze (J_RS, per radian).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// R, clamped to [0, 1] (the range of the labels).
    pub r: f64,
    /// ∂R/∂q_gaze, J_RS (per radian).
    pub gradient: [f64; 3],
    /// LWPR's predictive standard deviation σ of R (infinite where no field is active).
    pub std: f64,
    /// ∂σ/∂q_gaze (per radian).
    pub std_gradient: [f64; 3],
    /// Whether q_gaze is inside the box the map was learnt on.
    pub inside: bool,
}

/// A gaze box must be finite and non-empty on every axis (its extents scale LWPR's inputs).
fn check_box(lower: &[f64; 3], upper: &[f64; 3]) -> Result<(), LwprError> {
    if (0..3).any(|k| !(lower[k].is_finite() && upper[k].is_finite() && upper[k] > lower[k])) {
        return Err(LwprError::Config(format!("the gaze box {lower:?}..{upper:?} is empty or not finite")));
    }
    Ok(())
}

/// The unit normal of the boundary between reached and unreached attempts, in LWPR's
/// normalised inputs (gaze / `norm_in`): Fisher's discriminant direction S_w⁻¹(μ_reached −
/// μ_unreached), S_w the pooled within-outcome scatter. None with fewer than
/// [`MIN_ATTEMPTS_PER_OUTCOME`] attempts of either outcome, a singular scatter, or a boundary
/// that no plane follows (a threshold on the direction separates the outcomes with a balanced
/// accuracy below [`PLANAR_BOUNDARY_ACCURACY`]).
fn boundary_normal(attempts: &[Attempt], norm_in: &[f64]) -> Option<[f64; 3]> {
    use nalgebra::{Matrix3, Vector3};
    let normalised = |a: &Attempt| Vector3::from_fn(|k, _| a.gaze[k] / norm_in[k]);
    let outcome = |reached: bool| -> (Vector3<f64>, Matrix3<f64>, usize) {
        let points: Vec<Vector3<f64>> = attempts.iter().filter(|a| a.reached == reached).map(normalised).collect();
        let mean = points.iter().sum::<Vector3<f64>>() / points.len().max(1) as f64;
        let scatter = points.iter().map(|p| (p - mean) * (p - mean).transpose()).sum::<Matrix3<f64>>();
        (mean, scatter, points.len())
    };
    let (reached_mean, reached_scatter, reached) = outcome(true);
    let (unreached_mean, unreached_scatter, unreached) = outcome(false);
    if reached.min(unreached) < MIN_ATTEMPTS_PER_OUTCOME {
        return None;
    }
    let direction = (reached_scatter + unreached_scatter).cholesky()?.solve(&(reached_mean - unreached_mean));
    let length = direction.norm();
    if !(length.is_finite() && length > 0.0) {
        return None;
    }
    let normal = direction / length;
    // The best threshold on n·x, reached above it: scanning the attempts in order of n·x,
    // the hits are the unreached ones below and the reached ones from there on.
    let mut along: Vec<(f64, bool)> = attempts.iter().map(|a| (normal.dot(&normalised(a)), a.reached)).collect();
    along.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (mut unreached_below, mut reached_below, mut best) = (0usize, 0usize, 0.0f64);
    for split in 0..=along.len() {
        let hits = unreached_below as f64 / unreached as f64 + (reached - reached_below) as f64 / reached as f64;
        best = best.max(hits / 2.0);
        if let Some(&(_, was_reached)) = along.get(split) {
            if was_reached { reached_below += 1 } else { unreached_below += 1 }
        }
    }
    (best >= PLANAR_BOUNDARY_ACCURACY).then(|| [normal[0], normal[1], normal[2]])
}

impl ReachabilityMap {
    /// An empty map for `arm` over the gaze box [`lower`, `upper`] (radians).
    ///
    /// LWPR runs on inputs scaled by the box's extent times [`INPUT_SCALES`], so that its
    /// settings see about a unit cube; [`INIT_D`] on that cube is narrow enough to learn
    /// from hundreds of attempts and wide enough to cover it after 25.
    /// Tuning: docs/RESULTS.md#refits-and-init-d.
    pub fn new(arm: &str, lower: [f64; 3], upper: [f64; 3]) -> Result<ReachabilityMap, LwprError> {
        check_box(&lower, &upper)?;
        let norm_in = (0..3).map(|k| (upper[k] - lower[k]) * INPUT_SCALES[k]).collect();
        let lwpr = Lwpr::new(lwpr_config(0, norm_in))?;
        Ok(ReachabilityMap {
            version: VERSION,
            arm: arm.into(),
            lower,
            upper,
            lwpr,
            attempts: Vec::new(),
            rehearsals: REHEARSALS,
            refits: true,
            boundary_normal: None,
            boundary_stretch: BOUNDARY_STRETCH,
        })
    }

    /// Learns from one attempt, then rehearses up to [`REHEARSALS`] earlier ones drawn
    /// uniformly, with a generator seeded by the attempt count so that the same attempts give
    /// the same map (rejects a non-finite gaze or an R outside [0, 1]; a rejected attempt
    /// changes nothing).
    pub fn update(&mut self, attempt: Attempt) -> Result<(), LwprError> {
        use rand::{Rng, SeedableRng};
        if !(0.0..=1.0).contains(&attempt.r) {
            return Err(LwprError::Input(format!("R = {} is outside [0, 1]", attempt.r)));
        }
        self.lwpr.update(&self.lwpr_input(&attempt.gaze), attempt.r)?;
        let earlier = self.attempts.len();
        let mut draw = rand_chacha::ChaCha8Rng::seed_from_u64(earlier as u64);
        for _ in 0..self.rehearsals.min(earlier) {
            let old = self.attempts[draw.random_range(0..earlier)];
            self.lwpr.update(&self.lwpr_input(&old.gaze), old.r)?;
        }
        self.attempts.push(attempt);
        let n = self.attempts.len();
        if self.refits
            && (REFIT_FIRST..=REFIT_LAST).contains(&n)
            && n.is_multiple_of(REFIT_FIRST)
            && (n / REFIT_FIRST).is_power_of_two()
        {
            self.refit()?;
        }
        Ok(())
    }

    /// Replaces LWPR with one of fields as narrow as the attempts now allow, learnt from
    /// (1 + [`REHEARSALS`]) passes over them in an order seeded by their count.
    fn refit(&mut self) -> Result<(), LwprError> {
        use rand::SeedableRng;
        use rand::seq::SliceRandom;
        let n = self.attempts.len();
        let norm_in = self.lwpr.config().norm_in.clone();
        self.boundary_normal =
            if self.boundary_stretch > 1.0 { boundary_normal(&self.attempts, &norm_in) } else { None };
        let mut fresh = Lwpr::new(lwpr_config(n, norm_in))?;
        let mut order: Vec<usize> = (0..n).collect();
        let mut draw = rand_chacha::ChaCha8Rng::seed_from_u64(n as u64);
        for _ in 0..=REHEARSALS {
            order.shuffle(&mut draw);
            for &i in &order {
                fresh.update(&self.lwpr_input(&self.attempts[i].gaze), self.attempts[i].r)?;
            }
        }
        self.lwpr = fresh;
        Ok(())
    }

    /// The input LWPR sees for `gaze`: the gaze stretched across the reach boundary (see
    /// [`BOUNDARY_STRETCH`]), in gaze units so that LWPR's norm_in still applies.
    fn lwpr_input(&self, gaze: &[f64; 3]) -> [f64; 3] {
        let Some(normal) = self.boundary_normal else { return *gaze };
        let stretch = self.boundary_stretch;
        let norm_in = &self.lwpr.config().norm_in;
        let x: [f64; 3] = [0, 1, 2].map(|k| gaze[k] / norm_in[k]);
        let along = (0..3).map(|k| normal[k] * x[k]).sum::<f64>();
        let volume = stretch.powf(-1.0 / 3.0);
        [0, 1, 2].map(|k| volume * (x[k] + (stretch - 1.0) * along * normal[k]) * norm_in[k])
    }

    /// LWPR's prediction at `gaze` (unclamped) with its confidence. Where no field is active
    /// LWPR says 0, which is no estimate of R; the map answers there with the R of the
    /// attempt nearest in LWPR's inputs, and an infinite confidence. Fields narrowed across
    /// the boundary leave such gaps between sparse attempts.
    /// Tuning: docs/RESULTS.md#boundary-stretch.
    fn predict(&self, gaze: &[f64; 3]) -> Result<Prediction, LwprError> {
        let input = self.lwpr_input(gaze);
        let prediction = self.lwpr.predict(&input)?;
        if prediction.std.is_finite() {
            return Ok(prediction);
        }
        let norm_in = &self.lwpr.config().norm_in;
        let distance = |a: &Attempt| {
            let other = self.lwpr_input(&a.gaze);
            (0..3).map(|k| ((input[k] - other[k]) / norm_in[k]).powi(2)).sum::<f64>()
        };
        let nearest = self.attempts.iter().min_by(|a, b| distance(a).total_cmp(&distance(b)));
        Ok(Prediction { value: nearest.map_or(0.0, |a| a.r), ..prediction })
    }

    /// R at `gaze`, clamped to [0, 1].
    pub fn r(&self, gaze: &[f64; 3]) -> Result<f64, LwprError> {
        Ok(self.predict(gaze)?.value.clamp(0.0, 1.0))
    }

    /// R at `gaze` with J_RS by central differences on the map's unclamped prediction (smooth
    /// where fields are active: Gaussian weights on local linear models; flat where the
    /// nearest attempt answers).
    pub fn estimate(&self, gaze: &[f64; 3]) -> Result<Estimate, LwprError> {
        let centre = self.predict(gaze)?;
        let (mut gradient, mut std_gradient) = ([0.0; 3], [0.0; 3]);
        for k in 0..3 {
            let h = 1e-4 * (self.upper[k] - self.lower[k]);
            let (mut plus, mut minus) = (*gaze, *gaze);
            plus[k] += h;
            minus[k] -= h;
            let (plus, minus) = (self.predict(&plus)?, self.predict(&minus)?);
            gradient[k] = (plus.value - minus.value) / (2.0 * h);
            // No field active on one side (an infinite confidence): no slope to follow.
            let slope = (plus.std - minus.std) / (2.0 * h);
            std_gradient[k] = if slope.is_finite() { slope } else { 0.0 };
        }
        Ok(Estimate {
            r: centre.value.clamp(0.0, 1.0),
            gradient,
            std: centre.std,
            std_gradient,
            inside: (0..3).all(|k| gaze[k] >= self.lower[k] && gaze[k] <= self.upper[k]),
        })
    }

    /// The gaze box it covers: (lower, upper), radians.
    pub fn gaze_box(&self) -> ([f64; 3], [f64; 3]) {
        (self.lower, self.upper)
    }

    /// The attempts learnt from, in the order they came.
    pub fn attempts(&self) -> &[Attempt] {
        &self.attempts
    }

    /// Number of LWPR receptive fields.
    pub fn receptive_fields(&self) -> usize {
        self.lwpr.receptive_fields()
    }

    /// The map as JSON (versioned; LWPR's state is restored exactly).
    pub fn to_json(&self) -> Result<String, LwprError> {
        serde_json::to_string(self).map_err(|e| LwprError::Format(format!("reachability map: {e}")))
    }

    /// Restores a map written by [`ReachabilityMap::to_json`].
    pub fn from_json(text: &str) -> Result<ReachabilityMap, LwprError> {
        let map: ReachabilityMap =
            serde_json::from_str(text).map_err(|e| LwprError::Format(format!("reachability map: {e}")))?;
        if map.version != VERSION {
            return Err(LwprError::Format(format!(
                "reachability map version {}; this build reads version {VERSION}",
                map.version
            )));
        }
        check_box(&map.lower, &map.upper)?;
        if map.rehearsals > MAX_REHEARSALS {
            return Err(LwprError::Format(format!(
                "the map asks for {} rehearsals per attempt; at most {MAX_REHEARSALS}",
                map.rehearsals
            )));
        }
        // Rehearsal feeds the stored attempts back to LWPR: they must be attempts it accepts.
        if let Some(bad) =
            map.attempts.iter().position(|a| !(0.0..=1.0).contains(&a.r) || !a.gaze.iter().all(|g| g.is_finite()))
        {
            return Err(LwprError::Format(format!(
                "the map's attempt {bad} has a non-finite gaze or R outside [0, 1]"
            )));
        }
        if !(1.0..=MAX_BOUNDARY_STRETCH).contains(&map.boundary_stretch) {
            return Err(LwprError::Format(format!(
                "the map's boundary stretch {} is outside [1, {MAX_BOUNDARY_STRETCH}]",
                map.boundary_stretch
            )));
        }
        if let Some(normal) = map.boundary_normal {
            let length = normal.iter().map(|v| v * v).sum::<f64>().sqrt();
            if !(normal.iter().all(|v| v.is_finite()) && (length - 1.0).abs() < 1e-6) {
                return Err(LwprError::Format(format!("the map's boundary normal {normal:?} is not a unit vector")));
            }
        }
        if map.lwpr.inputs() != 3 {
            return Err(LwprError::Format(format!("the map's LWPR has {} inputs, not 3", map.lwpr.inputs())));
        }
        Ok(ReachabilityMap { lwpr: map.lwpr.checked()?, ..map })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A smooth stand-in for R: high near the box's centre, falling off to its sides, over
    /// the box fastest in vergence and slowest in pitch, as R does.
    fn bump(g: &[f64; 3]) -> f64 {
        0.9 * (-(g[0] * g[0] + 0.5 * g[1] * g[1] + 50.0 * (g[2] - 0.2).powi(2))).exp()
    }

    #[test]
    fn the_map_learns_a_smooth_r_its_gradient_points_uphill_and_it_restores_exactly() {
        let (lower, upper) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]);
        let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
        for g in draws(lower, upper, 3000, 3) {
            map.update(Attempt { gaze: g, r: bump(&g), reached: bump(&g) > 0.5 }).expect("update");
        }
        assert_eq!(map.attempts().len(), 3000);
        // Over a grid inside the box (the edges have data on one side only).
        let grid: Vec<[f64; 3]> = (0..405)
            .map(|i| [-0.8 + 0.2 * (i % 9) as f64, -0.8 + 0.2 * (i / 9 % 9) as f64, 0.04 + 0.08 * (i / 81) as f64])
            .collect();
        let rms =
            (grid.iter().map(|g| (map.r(g).expect("r") - bump(g)).powi(2)).sum::<f64>() / grid.len() as f64).sqrt();
        assert!(rms < 0.04, "RMS error {rms} over the grid");
        let probe = [0.4, -0.3, 0.2];
        let estimate = map.estimate(&probe).expect("estimate");
        // Uphill is towards the centre in yaw and pitch.
        assert!(estimate.gradient[0] < 0.0 && estimate.gradient[1] > 0.0, "{:?}", estimate.gradient);
        assert!(estimate.inside && !map.estimate(&[1.5, 0.0, 0.2]).expect("outside").inside);
        // Where no field is active σ is infinite, and its gradient is no number to climb.
        let nowhere = map.estimate(&[50.0, 50.0, 50.0]).expect("far away");
        assert!(nowhere.std.is_infinite() && nowhere.std_gradient.iter().all(|g| *g == 0.0));
        let restored = ReachabilityMap::from_json(&map.to_json().expect("json")).expect("restore");
        assert_eq!(restored, map);
        assert_eq!(restored.r(&probe).expect("r").to_bits(), map.r(&probe).expect("r").to_bits());
    }

    /// `count` gazes drawn uniformly in the box [`lower`, `upper`] with generator `seed`.
    fn draws(lower: [f64; 3], upper: [f64; 3], count: usize, seed: u64) -> Vec<[f64; 3]> {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..count).map(|_| [0, 1, 2].map(|k| rng.random_range(lower[k]..upper[k]))).collect()
    }

    #[test]
    fn each_attempt_is_followed_by_rehearsals_and_a_map_from_before_rehearsal_learns_without() {
        let (lower, upper) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]);
        let draws = draws(lower, upper, 60, 5);
        // Without refits, which replace the model (tested below).
        let learn = |rehearsals: usize| {
            let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
            map.rehearsals = rehearsals;
            map.refits = false;
            for g in &draws {
                map.update(Attempt { gaze: *g, r: bump(g), reached: bump(g) > 0.5 }).expect("update");
            }
            map
        };
        let map = learn(REHEARSALS);
        let expected: usize = (0..draws.len()).map(|k| 1 + k.min(REHEARSALS)).sum();
        assert_eq!(map.lwpr.updates(), expected as u64);
        assert_eq!(learn(REHEARSALS), map, "the same attempts give the same map");
        // Rehearsal is what lets 60 attempts cover the box: without it the error is larger.
        let error = |m: &ReachabilityMap| {
            let grid: Vec<[f64; 3]> =
                (0..125).map(|i| [i % 5, i / 5 % 5, i / 25].map(|k| -0.8 + 0.4 * k as f64)).collect();
            grid.iter()
                .map(|g| {
                    (m.r(&[g[0], g[1], 0.2 + 0.25 * g[2]]).expect("r") - bump(&[g[0], g[1], 0.2 + 0.25 * g[2]])).powi(2)
                })
                .sum::<f64>()
        };
        let (with, without) = (error(&map), error(&learn(0)));
        assert!(with < 0.8 * without, "squared error {with} with rehearsal, {without} without");
    }

    /// A cliff in R, as at the edge of the reachable space: high inside a ball, low outside.
    fn cliff(g: &[f64; 3]) -> f64 {
        let distance = (g[0] * g[0] + g[1] * g[1] + (4.0 * (g[2] - 0.2)).powi(2)).sqrt();
        0.5 + 0.4 * ((0.6 - distance) / 0.08).tanh()
    }

    #[test]
    fn the_map_refits_with_narrower_fields_as_attempts_double() {
        let (lower, upper) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]);
        let draws = draws(lower, upper, 400, 9);
        let attempt = |g: &[f64; 3]| Attempt { gaze: *g, r: cliff(g), reached: cliff(g) > 0.5 };
        let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
        let passes = (1 + REHEARSALS) as u64;
        for (k, g) in draws[..49].iter().enumerate() {
            map.update(attempt(g)).expect("update");
            if k + 1 == REFIT_FIRST {
                assert_eq!(map.lwpr.updates(), REFIT_FIRST as u64 * passes, "refit on the 25 attempts");
                assert_eq!(map.lwpr.config().init_d, INIT_D);
            }
        }
        map.update(attempt(&draws[49])).expect("update");
        assert_eq!(map.lwpr.updates(), 50 * passes, "refit on the 50 attempts");
        assert!((map.lwpr.config().init_d - INIT_D * 2f64.powf(REFIT_WIDTH_EXPONENT)).abs() < 1e-9);
        for g in &draws[50..] {
            map.update(attempt(g)).expect("update");
        }
        // Narrower fields follow the cliff better than the fields that covered the first 25.
        let mut unrefined = ReachabilityMap::new("right", lower, upper).expect("map");
        unrefined.refits = false;
        for g in &draws {
            unrefined.update(attempt(g)).expect("update");
        }
        let grid: Vec<[f64; 3]> = (0..729).map(|i| [i % 9, i / 9 % 9, i / 81].map(|k| -0.8 + 0.2 * k as f64)).collect();
        let error = |m: &ReachabilityMap| {
            grid.iter()
                .map(|g| [g[0], g[1], 0.2 + 0.2 * g[2]])
                .map(|g| (m.r(&g).expect("r") - cliff(&g)).powi(2))
                .sum::<f64>()
        };
        let (refined, wide) = (error(&map), error(&unrefined));
        assert!(refined < 0.8 * wide, "squared error {refined} with refits, {wide} without");
        assert_eq!(ReachabilityMap::from_json(&map.to_json().expect("json")).expect("restore"), map);
    }

    #[test]
    fn the_map_gets_better_with_thousands_of_attempts() {
        use rand::{Rng, SeedableRng};
        let (lower, upper) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]);
        let mut noise = rand_chacha::ChaCha8Rng::seed_from_u64(17);
        let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
        let grid: Vec<[f64; 3]> = (0..729)
            .map(|i| [i % 9, i / 9 % 9, i / 81].map(|k| -0.8 + 0.2 * k as f64))
            .map(|g| [g[0], g[1], 0.2 + 0.2 * g[2]])
            .collect();
        let error = |m: &ReachabilityMap| grid.iter().map(|g| (m.r(g).expect("r") - cliff(g)).powi(2)).sum::<f64>();
        let mut errors = Vec::new();
        for (k, g) in draws(lower, upper, 3200, 13).iter().enumerate() {
            // Labels scatter about R, as the closest approach to an unreached target does.
            let r = (cliff(g) + noise.random_range(-0.05..0.05)).clamp(0.0, 1.0);
            map.update(Attempt { gaze: *g, r, reached: r > 0.5 }).expect("update");
            if k + 1 == 1600 || k + 1 == 3199 || k + 1 == 3200 {
                errors.push(error(&map));
            }
        }
        // The refit on 3 200 attempts took steps on D eight times smaller than those up to 400.
        assert_eq!(map.lwpr.config().init_alpha, MAX_INIT_ALPHA * ALPHA_FALLS_AFTER as f64 / 3200.0);
        // With a constant rate: 4.2 after 1 600 attempts, 6.0 after 3 199 and 5.0 after 3 200.
        let [after_1600, before_refit, after_3200] = errors[..] else { unreachable!() };
        assert!(
            after_3200 < 0.8 * after_1600,
            "squared error {after_1600} after 1 600 attempts, {after_3200} after 3 200"
        );
        assert!(
            before_refit < 1.2 * after_1600,
            "squared error {after_1600} after 1 600 attempts, {before_refit} after 3 199"
        );
    }

    /// An oblique unit normal, in the normalised inputs of a map over [`OBLIQUE_BOX`].
    const OBLIQUE_NORMAL: [f64; 3] = [-0.48, -0.6, 0.64];
    const OBLIQUE_BOX: ([f64; 3], [f64; 3]) = ([-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]);

    /// A cliff in R across a plane oblique to all three axes, as at the edge of the bundled
    /// robot's reachable space.
    fn oblique_cliff(map: &ReachabilityMap, g: &[f64; 3]) -> f64 {
        let norm_in = &map.lwpr.config().norm_in;
        let along: f64 = (0..3).map(|k| OBLIQUE_NORMAL[k] * g[k] / norm_in[k]).sum();
        0.7 + 0.2 * ((along - 0.05) / 0.02).tanh()
    }

    #[test]
    fn the_boundary_normal_is_found_for_a_plane_and_not_for_a_ball() {
        let (lower, upper) = OBLIQUE_BOX;
        let map = ReachabilityMap::new("right", lower, upper).expect("map");
        let norm_in = map.lwpr.config().norm_in.clone();
        let attempts = |outcome: &dyn Fn(&[f64; 3]) -> f64| -> Vec<Attempt> {
            draws(lower, upper, 200, 21)
                .iter()
                .map(|g| Attempt { gaze: *g, r: outcome(g), reached: outcome(g) > 0.7 })
                .collect()
        };
        let plane = attempts(&|g| oblique_cliff(&map, g));
        let normal = boundary_normal(&plane, &norm_in).expect("a planar boundary");
        let cosine: f64 = (0..3).map(|k| normal[k] * OBLIQUE_NORMAL[k]).sum();
        // Fisher's direction is biased a little where the box cuts the outcomes' spreads.
        assert!(cosine > 0.95, "normal {normal:?}");
        assert!(boundary_normal(&attempts(&cliff), &norm_in).is_none(), "a ball has no normal");
        assert!(boundary_normal(&plane[..3], &norm_in).is_none(), "too few attempts of an outcome");
    }

    #[test]
    fn stretching_across_an_oblique_cliff_learns_it_better() {
        let (lower, upper) = OBLIQUE_BOX;
        let learn = |stretch: f64| {
            let mut map = ReachabilityMap::new("right", lower, upper).expect("map");
            map.boundary_stretch = stretch;
            for g in draws(lower, upper, 400, 23) {
                let r = oblique_cliff(&map, &g);
                map.update(Attempt { gaze: g, r, reached: r > 0.7 }).expect("update");
            }
            map
        };
        let (stretched, plain) = (learn(BOUNDARY_STRETCH), learn(1.0));
        assert!(stretched.boundary_normal.is_some() && plain.boundary_normal.is_none());
        let grid: Vec<[f64; 3]> = (0..729)
            .map(|i| [i % 9, i / 9 % 9, i / 81].map(|k| -0.8 + 0.2 * k as f64))
            .map(|g| [g[0], g[1], 0.2 + 0.2 * g[2]])
            .collect();
        let error =
            |m: &ReachabilityMap| grid.iter().map(|g| (m.r(g).expect("r") - oblique_cliff(m, g)).powi(2)).sum::<f64>();
        let (with, without) = (error(&stretched), error(&plain));
        eprintln!("squared error {with} stretched, {without} not");
        assert!(with < 0.85 * without, "squared error {with} stretched, {without} not");
        let restored = ReachabilityMap::from_json(&stretched.to_json().expect("json")).expect("restore");
        assert_eq!(restored, stretched);
        assert_eq!(restored.r(&grid[100]).expect("r").to_bits(), stretched.r(&grid[100]).expect("r").to_bits());
        // A file's stretch, normal and version are checked.
        let edited = |key: &str, value: serde_json::Value| {
            let mut json: serde_json::Value = serde_json::from_str(&stretched.to_json().expect("json")).expect("json");
            json[key] = value;
            ReachabilityMap::from_json(&json.to_string())
        };
        assert!(edited("boundary_stretch", serde_json::json!(0.5)).is_err());
        assert!(edited("boundary_stretch", serde_json::json!(1e9)).is_err());
        assert!(edited("boundary_normal", serde_json::json!([1.0, 1.0, 0.0])).is_err());
        let mut json: serde_json::Value = serde_json::from_str(&stretched.to_json().expect("json")).expect("json");
        json["version"] = serde_json::json!(1);
        let error = ReachabilityMap::from_json(&json.to_string()).expect_err("another version").to_string();
        assert!(error.contains("version 1"), "{error}");
    }

    #[test]
    fn where_no_field_is_active_the_map_answers_with_the_nearest_attempt() {
        let mut map = ReachabilityMap::new("right", [-1.0, -1.0, 0.0], [1.0, 1.0, 0.4]).expect("map");
        // Enough attempts in one corner for a trustworthy field there, one more elsewhere.
        for k in 0..8 {
            map.update(Attempt { gaze: [-0.9 + 0.01 * k as f64, -0.9, 0.02], r: 0.3, reached: false }).expect("update");
        }
        map.update(Attempt { gaze: [0.9, -0.9, 0.02], r: 0.8, reached: true }).expect("update");
        let far = map.estimate(&[0.8, 0.9, 0.38]).expect("estimate");
        assert!(far.std.is_infinite(), "no field is active there");
        assert_eq!(far.r, 0.8, "the nearer attempt's R");
        assert_eq!(far.gradient, [0.0; 3]);
        let near = map.estimate(&[-0.9, -0.9, 0.03]).expect("estimate");
        assert!(near.std.is_finite() && (near.r - 0.3).abs() < 0.05, "{near:?}");
    }

    #[test]
    fn bad_attempts_and_bad_files_are_rejected() {
        let mut map = ReachabilityMap::new("left", [-1.0; 3], [1.0; 3]).expect("map");
        assert!(map.update(Attempt { gaze: [0.0, f64::NAN, 0.0], r: 0.5, reached: false }).is_err());
        assert!(map.update(Attempt { gaze: [0.0; 3], r: 1.5, reached: true }).is_err());
        assert!(map.attempts().is_empty(), "a rejected attempt is not kept");
        assert!(ReachabilityMap::new("left", [0.0; 3], [0.0; 3]).is_err(), "empty box");
        let mut text = map.to_json().expect("json");
        let current = format!("{{\"version\":{VERSION},");
        assert!(text.starts_with(&current), "the test edits the map's version");
        text = text.replacen(&current, "{\"version\":9,", 1);
        assert!(ReachabilityMap::from_json(&text).is_err());
        assert!(ReachabilityMap::from_json("{}").is_err());
        let empty_box = map.to_json().expect("json").replacen("\"upper\":[1.0,1.0,1.0]", "\"upper\":[-1.0,1.0,1.0]", 1);
        assert_ne!(empty_box, map.to_json().expect("json"), "the test edits the box");
        assert!(ReachabilityMap::from_json(&empty_box).is_err(), "a file's empty gaze box is refused");
        let greedy = map.to_json().expect("json").replacen(
            &format!("\"rehearsals\":{REHEARSALS}"),
            "\"rehearsals\":1000000000",
            1,
        );
        assert_ne!(greedy, map.to_json().expect("json"), "the test edits the rehearsal count");
        assert!(ReachabilityMap::from_json(&greedy).is_err(), "a file cannot make each update take long");
        map.update(Attempt { gaze: [0.1, 0.2, 0.3], r: 0.4, reached: false }).expect("update");
        let bad_attempt = map.to_json().expect("json").replacen("\"r\":0.4", "\"r\":7.0", 1);
        assert_ne!(bad_attempt, map.to_json().expect("json"), "the test edits the attempt");
        let error = ReachabilityMap::from_json(&bad_attempt).expect_err("a stored attempt LWPR would refuse");
        assert!(error.to_string().contains("attempt 0"), "{error}");
    }
}
