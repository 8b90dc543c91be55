//! Refinement of an estimate over many frames at once: a CMA-ES stage, then a pattern
//! search (and the wide search, which is the CMA-ES stage alone from the prior's centre).

use bodyschema_renderer::ChamferSum;
use serde::{Deserialize, Serialize};

use super::FilterError;
use super::charge::{charged_mean, typical_counts};
use crate::settings::first_not_positive;

/// Settings of [`refine`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RefineConfig {
    /// Pattern-search steps at most (0: none).
    pub iterations: usize,
    /// The CMA-ES spread and the probe spacing start here; the spacing halves after each
    /// step that finds nothing better, down to the smallest (degrees).
    pub initial_step_deg: f64,
    /// The smallest probe spacing and CMA-ES spread (degrees): both stop below it.
    pub min_step_deg: f64,
    /// The missing-edge charge, as in [`FilterConfig::missing_edge_px`](super::FilterConfig::missing_edge_px)
    /// and [`FilterConfig::missing_edge_fraction`](super::FilterConfig::missing_edge_fraction)
    /// (the start's edge pixels are the reference). Refinement charges every edge its start
    /// shows and a candidate hides (fraction 1): its start is one hypothesis near the answer,
    /// and any edge it may hide for free is an edge whose misfit it may hide.
    pub missing_edge_px: f64,
    /// The fraction of the reference's edge pixels below which missing ones are charged.
    pub missing_edge_fraction: f64,
    /// Offsets are kept within ± this (degrees).
    pub max_offset_deg: f64,
    /// Before the pattern search: CMA-ES generations of this many candidates, from a
    /// spread of `initial_step_deg` until it falls below `min_step_deg` (0: none).
    pub population: usize,
    /// CMA-ES generations at most.
    pub generations: usize,
    /// The CMA-ES stage charges missing and moved-out edges against each generation's
    /// median candidate (as the filter does against its cloud's) instead of the start:
    /// for a search whose start is far off, whose hand may be out of view.
    pub charge_against_population: bool,
    /// Seed of the CMA-ES stage's random draws.
    pub seed: u64,
}

impl Default for RefineConfig {
    fn default() -> Self {
        RefineConfig {
            iterations: 60,
            initial_step_deg: 2.0,
            min_step_deg: 0.05,
            missing_edge_px: 10.0,
            missing_edge_fraction: 1.0,
            max_offset_deg: 30.0,
            population: 16,
            generations: 80,
            charge_against_population: false,
            seed: 1,
        }
    }
}

/// What [`refine`] reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refined {
    /// The refined offsets (radians), one per joint.
    pub offsets: Vec<f64>,
    /// d̄ over all the frames scored, at the start and at the end (pixels).
    pub start_chamfer_px: f64,
    /// The charged d̄ at the end (pixels).
    pub chamfer_px: f64,
    /// CMA-ES generations, then pattern-search steps.
    pub generations: usize,
    /// Pattern-search steps run.
    pub iterations: usize,
}

/// Multiples of the probe spacing tried along the estimated descent direction.
const LINE_STEPS: [f64; 6] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0];

/// Fills one sum per candidate (candidate-major offsets), added over all the frames scored.
type Score<'a> = dyn FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError> + 'a;

/// Minimises d̄ over many frames at once from `start`, offset i's bound and steps `scale[i]`
/// times the config's (empty: 1 for every offset): a CMA-ES stage (when
/// `config.population` and `config.generations` are not 0), then a pattern search along
/// the joints' axes and `extra_directions` (when `config.iterations` is not 0). `score`
/// fills one sum per candidate (candidate-major offsets), added over all the frames it scores.
///
/// Why two stages: summed over many arm poses, d̄ has one broad valley around the true
/// offsets whose floor slants across several joints and is rough at the scale of a pixel.
/// A population follows the slant and crosses ridges of the size of its spread; probes at a
/// shrinking scale then follow the floor down without being fooled by the roughness the way
/// a fine finite difference is.
pub fn refine(
    start: &[f64],
    extra_directions: &[Vec<f64>],
    config: &RefineConfig,
    scale: &[f64],
    mut score: impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError>,
) -> Result<Refined, FilterError> {
    let j = start.len();
    if j == 0 {
        return Err(FilterError::Config("refinement needs at least one joint".into()));
    }
    let positive = [
        ("initial_step_deg", config.initial_step_deg),
        ("min_step_deg", config.min_step_deg),
        ("max_offset_deg", config.max_offset_deg),
    ];
    if let Some(problem) = first_not_positive(&positive) {
        return Err(FilterError::Config(problem));
    }
    if extra_directions.iter().any(|d| d.len() != j || d.iter().any(|v| !v.is_finite())) {
        return Err(FilterError::Input(format!("refinement directions need {j} finite values each")));
    }
    let scale: Vec<f64> = (0..j).map(|k| scale.get(k).copied().unwrap_or(1.0)).collect();
    if scale.iter().any(|s| !(*s > 0.0 && s.is_finite())) {
        return Err(FilterError::Input(format!("refinement scales must be positive and finite, got {scale:?}")));
    }
    let mut first = vec![ChamferSum::default(); 1];
    score(start, &mut first)?;
    let typical = typical_counts(&first);
    let start_chamfer_px = charged_mean(&first[0], typical, config.missing_edge_px, config.missing_edge_fraction);
    let (x, fx, generations) = if config.population > 0 && config.generations > 0 {
        cma_stage(start, typical, config, &scale, &mut score)?
    } else {
        (start.to_vec(), start_chamfer_px, 0)
    };
    let (offsets, chamfer_px, iterations) =
        pattern_search(x, fx, extra_directions, typical, config, &scale, &mut score)?;
    Ok(Refined { offsets, start_chamfer_px, chamfer_px, generations, iterations })
}

/// CMA-ES from `start` with the spread `initial_step_deg`; returns the best offsets, their
/// d̄ and the generations run.
fn cma_stage(
    start: &[f64],
    typical: (f64, f64),
    config: &RefineConfig,
    scale: &[f64],
    score: &mut Score<'_>,
) -> Result<(Vec<f64>, f64, usize), FilterError> {
    let cma = super::cmaes::CmaConfig {
        population: config.population,
        initial_sigma: config.initial_step_deg.to_radians(),
        min_sigma: config.min_step_deg.to_radians(),
        generations: config.generations,
        bound: config.max_offset_deg.to_radians(),
        seed: config.seed,
    };
    let mut sums = Vec::new();
    let found = super::cmaes::minimise(start, &cma, scale, |candidates, values: &mut [f64]| {
        sums.resize(values.len(), ChamferSum::default());
        score(candidates, &mut sums)?;
        let reference = if config.charge_against_population { typical_counts(&sums) } else { typical };
        let charge = |s| charged_mean(s, reference, config.missing_edge_px, config.missing_edge_fraction);
        values.iter_mut().zip(&sums).for_each(|(v, s)| *v = charge(s));
        Ok::<(), FilterError>(())
    })?;
    Ok((found.best, found.value, found.generations))
}

/// The pattern search from `x` (d̄ `fx`): each step scores, in one batch, the offsets ± the
/// probe spacing along every joint's axis and every extra direction (a filter cloud's
/// principal axes: the valley's slant), then points along the descent direction the
/// joints' probes give; it moves to the best if that improves d̄ and halves the spacing if
/// not. Returns the offsets, their d̄ and the steps taken.
fn pattern_search(
    mut x: Vec<f64>,
    mut fx: f64,
    extra_directions: &[Vec<f64>],
    typical: (f64, f64),
    config: &RefineConfig,
    scale: &[f64],
    score: &mut Score<'_>,
) -> Result<(Vec<f64>, f64, usize), FilterError> {
    let j = x.len();
    // The joints' axes (each as long as its scale), then the extra directions (unit length).
    let mut directions: Vec<Vec<f64>> =
        (0..j).map(|k| (0..j).map(|i| if i == k { scale[k] } else { 0.0 }).collect()).collect();
    for d in extra_directions {
        let norm = d.iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm > 0.0 {
            directions.push(d.iter().map(|v| v / norm).collect());
        }
    }
    let charged = |s: &ChamferSum| charged_mean(s, typical, config.missing_edge_px, config.missing_edge_fraction);
    let bounds: Vec<f64> = scale.iter().map(|s| config.max_offset_deg.to_radians() * s).collect();
    let within = |k: usize, v: f64| v.clamp(-bounds[k], bounds[k]);
    let mut step = config.initial_step_deg.to_radians();
    let mut iterations = 0;
    let mut sums = Vec::new();
    while iterations < config.iterations && step >= config.min_step_deg.to_radians() {
        iterations += 1;
        let probes = 2 * directions.len();
        let mut candidates = Vec::with_capacity((probes + LINE_STEPS.len()) * j);
        for d in &directions {
            for sign in [1.0, -1.0] {
                candidates.extend(x.iter().zip(d).enumerate().map(|(k, (v, di))| within(k, v + sign * step * di)));
            }
        }
        sums.resize(probes, ChamferSum::default());
        score(&candidates, &mut sums)?;
        let mut values: Vec<f64> = sums.iter().map(charged).collect();
        // The descent direction from the joints' own axes (central differences over the
        // scaled axes, so the direction is the scaled gradient).
        let gradient: Vec<f64> = (0..j).map(|k| (values[2 * k] - values[2 * k + 1]) / (2.0 * step)).collect();
        let norm = gradient.iter().map(|g| g * g).sum::<f64>().sqrt();
        if norm > 0.0 {
            let line_start = candidates.len();
            for t in LINE_STEPS {
                candidates.extend(
                    x.iter()
                        .zip(&gradient)
                        .enumerate()
                        .map(|(k, (v, g))| within(k, v - t * step * scale[k] * g / norm)),
                );
            }
            sums.resize(LINE_STEPS.len(), ChamferSum::default());
            score(&candidates[line_start..], &mut sums)?;
            values.extend(sums.iter().map(charged));
        }
        let (best, f_best) =
            values.iter().copied().enumerate().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap_or((0, f64::INFINITY));
        if f_best < fx {
            x.iter_mut()
                .zip(&candidates[best * j..(best + 1) * j])
                .enumerate()
                .for_each(|(k, (v, c))| *v = within(k, *c));
            fx = f_best;
        } else {
            step *= 0.5;
        }
    }
    Ok((x, fx, iterations))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimation::FilterConfig;
    use crate::estimation::test_scenes::{TRUTH_DEG, run, synthetic};

    #[test]
    fn converges_to_the_known_optimum_of_a_synthetic_scorer() {
        // Offsets of up to 20° from an initial cloud around zero, in 60 frames, three seeds:
        // the filter finds the optimum's neighbourhood, the refinement pins it down.
        for seed in 1..4 {
            let filter = run(FilterConfig { seed, ..Default::default() }, 60);
            let estimate = filter.estimate().expect("estimate");
            for (joint, (b, t)) in estimate.offsets.iter().zip(TRUTH_DEG).enumerate() {
                assert!((b.to_degrees() - t).abs() < 3.0, "seed {seed} joint {joint}: {:.2}° vs {t}°", b.to_degrees());
            }
            assert!(estimate.std.iter().all(|s| s.to_degrees() < 1.0), "the cloud has converged: {:?}", estimate.std);
            assert!(estimate.confidence > 0.3, "confidence {}", estimate.confidence);
            assert_eq!(filter.frames_used(), 60);
            let refined =
                refine(&estimate.offsets, &filter.principal_axes(), &RefineConfig::default(), &[], synthetic(true))
                    .expect("refine");
            for (joint, (b, t)) in refined.offsets.iter().zip(TRUTH_DEG).enumerate() {
                assert!(
                    (b.to_degrees() - t).abs() < 0.1,
                    "seed {seed} joint {joint} refined: {:.3}° vs {t}°",
                    b.to_degrees()
                );
            }
            assert!(refined.chamfer_px < refined.start_chamfer_px);
        }
    }

    #[test]
    fn refinement_follows_a_slanted_valley_given_its_axis() {
        // d̄ = 1 + 20·|across| + 0.2·|along| (px, degrees): a valley along (1, 1, 0) of a
        // shoulder offset undone by a wrist one, steep across and nearly flat along it.
        let valley = |particles: &[f64], out: &mut [ChamferSum]| {
            for (b, slot) in particles.chunks_exact(3).zip(out.iter_mut()) {
                let d: Vec<f64> = b.iter().zip([4.0, -4.0, 1.0]).map(|(v, t)| v.to_degrees() - t).collect();
                let along = (d[0] + d[1]) / 2f64.sqrt();
                let across = ((d[0] - d[1]) / 2f64.sqrt()).hypot(d[2]);
                *slot = ChamferSum {
                    weighted: 100.0 * (1.0 + 20.0 * across + 0.2 * along.abs()),
                    edge_pixels: 100.0,
                    visible_pixels: 100.0,
                };
            }
            Ok(())
        };
        let start = [-4.0f64.to_radians(), -12.0f64.to_radians(), 0.0];
        let axis = vec![1.0, 1.0, 0.0];
        let refined = refine(&start, &[axis], &RefineConfig::default(), &[], valley).expect("refine");
        for (b, t) in refined.offsets.iter().zip([4.0, -4.0, 1.0]) {
            assert!((b.to_degrees() - t).abs() < 0.1, "{:.3}° vs {t}°", b.to_degrees());
        }
        assert!(refine(&start, &[vec![1.0]], &RefineConfig::default(), &[], valley).is_err(), "a short direction");
    }

    #[test]
    fn refinement_does_not_hide_edges_that_fit_badly() {
        // A hand of 100 edge pixels at the true offsets (0°): 60 whose image edges are found,
        // 1 px off plus 0.2 px per degree of the first offset, and 40 whose image edges are
        // missing (6 px off), which turn out of view as the first offset grows to 5°. Hiding
        // them lowers the plain mean (2.0 px at 5° against 3.0 px at the truth).
        let turning = |particles: &[f64], out: &mut [ChamferSum]| {
            for (b, slot) in particles.chunks_exact(2).zip(out.iter_mut()) {
                let (turn, other) = (b[0].to_degrees(), b[1].to_degrees());
                let faint = 40.0 * (1.0 - turn / 5.0).clamp(0.0, 1.0);
                let fitting = 60.0 * (1.0 + 0.2 * turn.abs() + 0.5 * other.abs());
                *slot = ChamferSum {
                    weighted: fitting + 6.0 * faint,
                    edge_pixels: 60.0 + faint,
                    visible_pixels: 60.0 + faint,
                };
            }
            Ok(())
        };
        // The start shows every edge (refinement charges against its start's).
        let start = [-1.0f64.to_radians(), 0.5f64.to_radians()];
        let refined = refine(&start, &[], &RefineConfig::default(), &[], turning).expect("refine");
        for b in &refined.offsets {
            assert!(b.to_degrees().abs() < 0.1, "every edge the start shows is charged: {:.3}°", b.to_degrees());
        }
        // Charged only below half the start's edges, the hand turns its faint edges away.
        let lenient = RefineConfig { missing_edge_fraction: 0.5, ..RefineConfig::default() };
        let hidden = refine(&start, &[], &lenient, &[], turning).expect("refine");
        assert!(hidden.offsets[0].to_degrees() > 4.0, "{:.3}°", hidden.offsets[0].to_degrees());
    }

    #[test]
    fn a_search_from_a_hidden_start_charges_against_its_population_and_finds_the_hand() {
        // The hand leaves the view when the first three offsets all exceed 15°: 300 of its
        // 400 edge pixels go beyond the image, and the 100 left (the arm) fit at 1 px, better
        // than anything in view but the truth's neighbourhood (0.8 px + 0.1 px per degree).
        let scene = |particles: &[f64], out: &mut [ChamferSum]| {
            for (beta, slot) in particles.chunks_exact(7).zip(out.iter_mut()) {
                let deg: Vec<f64> = beta.iter().map(|b| b.to_degrees()).collect();
                *slot = if deg[..3].iter().all(|&v| v > 15.0) {
                    ChamferSum { weighted: 100.0, edge_pixels: 400.0, visible_pixels: 100.0 }
                } else {
                    let error: f64 = deg.iter().zip(TRUTH_DEG).map(|(b, t)| (b - t).powi(2)).sum::<f64>().sqrt();
                    ChamferSum { weighted: 400.0 * (0.8 + 0.1 * error), edge_pixels: 400.0, visible_pixels: 400.0 }
                };
            }
            Ok(())
        };
        let start = [20f64, 20.0, 20.0, 0.0, 0.0, 0.0, 0.0].map(f64::to_radians);
        let search = |charge_against_population| {
            let config = RefineConfig {
                iterations: 0,
                initial_step_deg: 10.0,
                min_step_deg: 0.5,
                population: 48,
                generations: 300,
                charge_against_population,
                ..RefineConfig::default()
            };
            let found = refine(&start, &[], &config, &[], scene).expect("search");
            found.offsets.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).abs()).fold(0.0, f64::max)
        };
        // Charged against the start, which hides the hand itself, hiding costs nothing.
        assert!(search(false) > 10.0, "the start-charged search left the hidden pocket: {}", search(false));
        assert!(search(true) < 1.0, "the population-charged search is {}° off", search(true));
    }
}
