//! Per-joint standard deviations of an estimate, from the kept frames.
//!
//! The estimate minimises the charged d̄ over the kept frames, D(θ) = Σ_f W_f(θ) / Σ_f P_f(θ)
//! (W: the distances summed and charged, P: the pixels they are over), with H its curvature
//! at the estimate. Two things make the estimate uncertain, and each offset's variance is
//! their sum:
//! - **the frames disagree**: the sandwich of M-estimation, H⁻¹ B H⁻¹, with B the spread of
//!   the frames' contributions to the gradient, g_f = (∇W_f − D ∇P_f) / Σ P;
//! - **the frames cannot tell offsets apart**: offsets whose D is within one standard error of
//!   the estimate's (SE = the standard deviation of the frames' own d̄ over √frames) fit the
//!   evidence as well; along the quadratic model, 2·SE·(H⁻¹)_ii. On pixels another renderer
//!   made, this term dominates: every frame is off in the same way, so the frames agree
//!   (small B) about a valley the data does not pin down (measured in docs/RESULTS.md).
//!
//! Derivatives are central differences of [`STEP_DEG`]; curvature is taken by its size (a
//! rough objective can curve down at that scale); a direction curved less than
//! [`FLAT_CURVATURE`] of the most curved one is not pinned down and gets the prior's
//! spread, which also bounds every result.

use nalgebra::{DMatrix, SymmetricEigen};

/// The finite-difference step (degrees): about two pixels of the hand's outline at arm's
/// length, the scale of the targets (0.5–2°) rather than of one pixel's jitter.
pub const STEP_DEG: f64 = 0.5;

/// A direction whose curvature is below this fraction of the largest is not determined.
pub const FLAT_CURVATURE: f64 = 1e-4;

/// The offsets at which the kept frames are scored, in order: the estimate, then
/// +h and −h along each joint, then +h along each pair of joints (i < j); joint i's h is
/// `scale[i]` times [`STEP_DEG`] (its prior's width relative to the arm's; 1 when missing).
pub fn design(estimate: &[f64], scale: &[f64]) -> Vec<Vec<f64>> {
    let h = STEP_DEG.to_radians();
    let n = estimate.len();
    let moved = |steps: &[(usize, f64)]| {
        let mut theta = estimate.to_vec();
        for &(i, s) in steps {
            theta[i] += s * h * scale.get(i).copied().unwrap_or(1.0);
        }
        theta
    };
    let mut points = vec![estimate.to_vec()];
    for i in 0..n {
        points.push(moved(&[(i, 1.0)]));
        points.push(moved(&[(i, -1.0)]));
    }
    for i in 0..n {
        for j in i + 1..n {
            points.push(moved(&[(i, 1.0), (j, 1.0)]));
        }
    }
    points
}

/// One frame's charged sums at one design point.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameTerms {
    /// Σ distances, the charges included.
    pub distance: f64,
    /// Pixels the distances are over, charged ones included.
    pub pixels: f64,
}

/// The standard deviation (radians) of each offset, from the frames' terms at the design
/// points (`terms[point][frame]`, points in [`design`]'s order with the same `scale`, one
/// per joint), bounded by the prior's spread: `prior_std` (radians) times the joint's scale.
/// `None` with fewer than two frames, terms of the wrong shape, or a point showing no pixel.
///
/// The algebra runs in scaled offsets (each divided by its scale), where every prior has
/// the same width: a direction is flat against the others, and gets the prior, in those.
pub fn offset_std(terms: &[Vec<FrameTerms>], scale: &[f64], prior_std: f64) -> Option<Vec<f64>> {
    let n = scale.len();
    let frames = terms.first()?.len();
    if frames < 2 || terms.len() != 1 + 2 * n + n * n.saturating_sub(1) / 2 || terms.iter().any(|t| t.len() != frames) {
        return None;
    }
    let h = STEP_DEG.to_radians();
    let total = |point: &[FrameTerms]| {
        let (w, p) = point.iter().fold((0.0, 0.0), |(w, p), t| (w + t.distance, p + t.pixels));
        if p > 0.0 { w / p } else { f64::NAN }
    };
    let d: Vec<f64> = terms.iter().map(|t| total(t)).collect();
    if d.iter().any(|v| !v.is_finite()) || terms[0].iter().any(|t| t.pixels <= 0.0) {
        return None;
    }
    let (plus, minus) = (|i: usize| 1 + 2 * i, |i: usize| 2 + 2 * i);
    let mut hessian = DMatrix::<f64>::zeros(n, n);
    let mut pair = 1 + 2 * n;
    for i in 0..n {
        hessian[(i, i)] = (d[plus(i)] - 2.0 * d[0] + d[minus(i)]) / (h * h);
        for j in i + 1..n {
            let v = (d[pair] - d[plus(i)] - d[plus(j)] + d[0]) / (h * h);
            (hessian[(i, j)], hessian[(j, i)]) = (v, v);
            pair += 1;
        }
    }
    // The frames' contributions to the gradient of D at the estimate, and their spread.
    let pixels: f64 = terms[0].iter().map(|t| t.pixels).sum();
    let gradients: Vec<Vec<f64>> = (0..frames)
        .map(|f| {
            (0..n)
                .map(|i| {
                    let (a, b) = (terms[plus(i)][f], terms[minus(i)][f]);
                    ((a.distance - b.distance) - d[0] * (a.pixels - b.pixels)) / (2.0 * h * pixels)
                })
                .collect()
        })
        .collect();
    let mean: Vec<f64> = (0..n).map(|i| gradients.iter().map(|g| g[i]).sum::<f64>() / frames as f64).collect();
    let mut spread = DMatrix::<f64>::zeros(n, n);
    for g in &gradients {
        for i in 0..n {
            for j in 0..n {
                spread[(i, j)] += (g[i] - mean[i]) * (g[j] - mean[j]);
            }
        }
    }
    spread *= frames as f64 / (frames - 1) as f64;
    // The standard error of the estimate's d̄ from its frames' own d̄.
    let own: Vec<f64> = terms[0].iter().map(|t| t.distance / t.pixels).collect();
    let own_mean = own.iter().sum::<f64>() / frames as f64;
    let own_sd = (own.iter().map(|v| (v - own_mean).powi(2)).sum::<f64>() / (frames - 1) as f64).sqrt();
    let standard_error = own_sd / (frames as f64).sqrt();

    let eigen = SymmetricEigen::new(hessian);
    let largest = eigen.eigenvalues.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let (mut inverse, mut flat) = (DMatrix::<f64>::zeros(n, n), DMatrix::<f64>::zeros(n, n));
    for (k, lambda) in eigen.eigenvalues.iter().map(|v| v.abs()).enumerate() {
        let q = eigen.eigenvectors.column(k);
        if largest > 0.0 && lambda > FLAT_CURVATURE * largest {
            inverse += q * q.transpose() / lambda;
        } else {
            flat += q * q.transpose() * (prior_std * prior_std);
        }
    }
    let covariance = &inverse * spread * &inverse + &inverse * (2.0 * standard_error) + flat;
    Some((0..n).map(|i| covariance[(i, i)].max(0.0).sqrt().min(prior_std) * scale[i]).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames with W_f = 1 + Σ_i a_i (θ_i − c_fi)² over one pixel each: D is their mean, its
    /// curvature 2a_i, and the estimate (θ = 0, the mean of the c_f) has the variance of a mean.
    fn terms_of(centres: &[[f64; 2]], weights: [f64; 2]) -> Vec<Vec<FrameTerms>> {
        design(&[0.0, 0.0], &[])
            .iter()
            .map(|theta| {
                centres
                    .iter()
                    .map(|c| FrameTerms {
                        distance: 1.0 + (0..2).map(|i| weights[i] * (theta[i] - c[i]).powi(2)).sum::<f64>(),
                        pixels: 1.0,
                    })
                    .collect()
            })
            .collect()
    }

    #[test]
    fn the_variance_is_the_frames_disagreement_plus_what_they_cannot_tell_apart() {
        // Joint 0's optima spread by ±1°, joint 1's by ±0.1°, over 8 frames.
        let centres: Vec<[f64; 2]> = (0..8)
            .map(|k| {
                let s = if k % 2 == 0 { 1.0 } else { -1.0 };
                [(s * 1.0f64).to_radians(), (s * 0.1f64).to_radians()]
            })
            .collect();
        for weights in [[1.0, 1.0], [50.0, 0.2]] {
            let std = offset_std(&terms_of(&centres, weights), &[1.0; 2], 0.5).unwrap();
            // Each frame's own d̄ at θ = 0: 1 + a_0 c_0² + a_1 c_1², the same for all: SE 0.
            let sampling = |spread_deg: f64| spread_deg.to_radians() * (8.0f64 / 7.0).sqrt() / 8f64.sqrt();
            let expected = [sampling(1.0), sampling(0.1)];
            for i in 0..2 {
                assert!((std[i] / expected[i] - 1.0).abs() < 1e-6, "{std:?} against {expected:?} at {weights:?}");
            }
        }
        // Frames that agree on the optimum but differ in how well anything fits them: the
        // spread of their d̄ widens the interval along the flat joint more than the curved.
        let levels: Vec<Vec<FrameTerms>> = terms_of(&[[0.0, 0.0]; 6], [100.0, 1.0])
            .into_iter()
            .map(|point| {
                point
                    .into_iter()
                    .enumerate()
                    .map(|(f, t)| FrameTerms { distance: t.distance + 0.2 * f as f64, pixels: 1.0 })
                    .collect()
            })
            .collect();
        let std = offset_std(&levels, &[1.0; 2], 0.5).unwrap();
        let own_sd = (0..6).map(|f| (0.2 * f as f64 - 0.5f64).powi(2)).sum::<f64>().sqrt() / 5f64.sqrt();
        let standard_error = own_sd / 6f64.sqrt();
        for (i, a) in [100.0f64, 1.0].iter().enumerate() {
            let expected = (2.0 * standard_error / (2.0 * a)).sqrt();
            assert!((std[i] / expected - 1.0).abs() < 1e-6, "{std:?}: joint {i} expected {expected}");
        }
    }

    #[test]
    fn a_direction_the_frames_do_not_curve_gets_the_prior_spread() {
        let centres = [[0.01, 0.0], [-0.01, 0.0], [0.02, 0.0]];
        let std = offset_std(&terms_of(&centres, [1.0, 0.0]), &[1.0; 2], 0.3).unwrap();
        assert!(std[0] < 0.02, "{std:?}");
        assert_eq!(std[1], 0.3);
        assert_eq!(offset_std(&terms_of(&centres[..1], [1.0, 1.0]), &[1.0; 2], 0.3), None);
    }
}
