//! The downhill simplex of Nelder and Mead (the standard coefficients: reflection 1,
//! expansion 2, contraction ½, shrink ½), for the inversion of learnt maps, which have no
//! reliable gradient where few receptive fields overlap.

/// Where the simplex stopped.
#[derive(Debug, Clone, PartialEq)]
pub struct Minimum {
    /// The best vertex.
    pub x: Vec<f64>,
    /// The function's value there.
    pub value: f64,
    /// Function evaluations spent.
    pub evaluations: usize,
}

/// Minimises `f` from `start`, the first simplex spanned by `step` along each axis; stops when
/// the vertices' values differ by less than `tolerance` or after `max_evaluations`. A value
/// that is not finite counts as infinitely bad.
pub fn minimise(
    mut f: impl FnMut(&[f64]) -> f64,
    start: &[f64],
    step: &[f64],
    tolerance: f64,
    max_evaluations: usize,
) -> Minimum {
    let n = start.len();
    let mut evaluations = 0;
    let mut value = |x: &[f64], evaluations: &mut usize| {
        *evaluations += 1;
        let v = f(x);
        if v.is_finite() { v } else { f64::INFINITY }
    };
    let mut simplex: Vec<(Vec<f64>, f64)> = (0..=n)
        .map(|k| {
            let mut x = start.to_vec();
            if k > 0 {
                x[k - 1] += step[k - 1];
            }
            let v = value(&x, &mut evaluations);
            (x, v)
        })
        .collect();
    let point = |centre: &[f64], towards: &[f64], t: f64| -> Vec<f64> {
        centre.iter().zip(towards).map(|(c, w)| c + t * (w - c)).collect()
    };
    while evaluations < max_evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        if simplex[n].1 - simplex[0].1 <= tolerance {
            break;
        }
        let centroid: Vec<f64> =
            (0..n).map(|i| simplex[..n].iter().map(|(x, _)| x[i]).sum::<f64>() / n as f64).collect();
        let worst = simplex[n].clone();
        let reflected = point(&centroid, &worst.0, -1.0);
        let fr = value(&reflected, &mut evaluations);
        if fr < simplex[0].1 {
            let expanded = point(&centroid, &worst.0, -2.0);
            let fe = value(&expanded, &mut evaluations);
            simplex[n] = if fe < fr { (expanded, fe) } else { (reflected, fr) };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (reflected, fr);
        } else {
            // Contract towards the better of the worst vertex and its reflection.
            let (toward, f_toward) = if fr < worst.1 { (&reflected, fr) } else { (&worst.0, worst.1) };
            let contracted = point(&centroid, toward, 0.5);
            let fc = value(&contracted, &mut evaluations);
            if fc < f_toward {
                simplex[n] = (contracted, fc);
            } else {
                let best = simplex[0].0.clone();
                for vertex in simplex.iter_mut().skip(1) {
                    vertex.0 = point(&best, &vertex.0, 0.5);
                    vertex.1 = value(&vertex.0, &mut evaluations);
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    let (x, value) = simplex.swap_remove(0);
    Minimum { x, value, evaluations }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_minimum_of_the_rosenbrock_valley_and_a_bowl() {
        let rosenbrock = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let m = minimise(rosenbrock, &[-1.2, 1.0], &[0.5, 0.5], 1e-14, 5000);
        assert!((m.x[0] - 1.0).abs() < 1e-4 && (m.x[1] - 1.0).abs() < 1e-4, "{m:?}");
        let bowl = |x: &[f64]| x.iter().enumerate().map(|(i, v)| (v - i as f64).powi(2)).sum::<f64>();
        let m = minimise(bowl, &[0.0; 4], &[1.0; 4], 1e-16, 5000);
        assert!(m.x.iter().enumerate().all(|(i, v)| (v - i as f64).abs() < 1e-5), "{m:?}");
        // A value that is not finite is refused like a wall.
        let walled = |x: &[f64]| if x[0] < 0.5 { f64::NAN } else { (x[0] - 1.0).powi(2) };
        let m = minimise(walled, &[2.0], &[0.5], 1e-14, 500);
        assert!((m.x[0] - 1.0).abs() < 1e-4, "{m:?}");
    }
}
