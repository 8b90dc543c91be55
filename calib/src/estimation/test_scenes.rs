//! Synthetic scorers with a known optimum, for the estimation tests.

use bodyschema_renderer::ChamferSum;

use super::{FilterConfig, FilterError, ParticleFilter};

pub(crate) const TRUTH_DEG: [f64; 7] = [-10.0, -10.0, 6.0, -7.0, -1.0, -20.0, 7.0];

/// A stand-in for the renderer with a known optimum: d̄ grows by 2 px per degree of
/// distance from the true offsets (about what a shoulder error does to the hand at
/// 0.35 m with f = 257 px); `visible` false shows no edges at all.
pub(crate) fn synthetic(visible: bool) -> impl FnMut(&[f64], &mut [ChamferSum]) -> Result<(), FilterError> {
    move |particles, out| {
        for (beta, slot) in particles.chunks_exact(7).zip(out.iter_mut()) {
            let error: f64 = beta.iter().zip(TRUTH_DEG).map(|(b, t)| (b.to_degrees() - t).powi(2)).sum::<f64>().sqrt();
            let edges = if visible { 400.0 } else { 0.0 };
            *slot = ChamferSum { weighted: edges * (0.8 + 2.0 * error), edge_pixels: edges, visible_pixels: edges };
        }
        Ok(())
    }
}

pub(crate) fn run(config: FilterConfig, frames: usize) -> ParticleFilter {
    let mut filter = ParticleFilter::new(config, 7).expect("filter");
    for _ in 0..frames {
        filter.step(1, synthetic(true)).expect("step");
    }
    filter
}
