//! The calibrator's searches over its kept frames, after or beside the frame-by-frame work:
//! the wide search, the refinement, and scoring any offsets against frames.

use bodyschema_renderer::{BatchRenderer, ChamferSum, DistanceImage};

use super::renderers::scoring_options;
use super::{Calibrator, Result};
use crate::estimation::{RefineConfig, Refined, WindowFrame, charged_mean, refine};

/// What [`Calibrator::wide_search`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct WideSearch {
    /// The offsets the search found (radians), one per calibrated joint.
    pub offsets: Vec<f64>,
    /// CMA-ES generations run.
    pub generations: usize,
    /// d̄ over the kept frames at the fine cap, of the search's offsets and of the published
    /// estimate ([`Calibrator::published_offsets`]), both charged against the better of the two.
    pub chamfer_px: f64,
    /// The same for the published estimate (pixels).
    pub estimate_chamfer_px: f64,
    /// The search's offsets fit better and replace the published estimate as the refinement's start.
    pub adopted: bool,
}

impl Calibrator {
    /// A wide search over all the kept frames, for when the filter settled in a wrong basin
    /// (large offsets put every early particle's hand far from the image's, and a basin
    /// that fits the first frames can hide the hand in the later ones): CMA-ES from the
    /// prior's centre with the prior's spread, on distances capped at the coarse cap, so
    /// outlines tens of pixels off still pull, each candidate charged against its
    /// generation's median. `None` with nothing kept or estimated yet, or `generations` 0.
    pub fn wide_search(&mut self, generations: usize, population: usize) -> Result<Option<WideSearch>> {
        let Some(estimate) = self.published_offsets().map(<[f64]>::to_vec) else { return Ok(None) };
        if self.kept.is_empty() || generations == 0 {
            return Ok(None);
        }
        let config = RefineConfig {
            iterations: 0,
            initial_step_deg: self.settings.filter.initial_spread_deg,
            // The refinement takes over from the scale it starts at.
            min_step_deg: RefineConfig::default().initial_step_deg,
            population,
            generations,
            charge_against_population: true,
            // Against a population of far-apart candidates, as the filter charges its cloud.
            missing_edge_fraction: self.settings.filter.missing_edge_fraction,
            ..RefineConfig::default()
        };
        let centre = vec![0.0; estimate.len()];
        let searched = self.descend(&centre, &[], &config, self.widest_cap())?;
        // Judged as the refinement will judge them, at the fine cap, each charged against the
        // better of the two: the more edges shown, the fewer beyond the image.
        let fine = self.settings.truncate_px;
        let sums = self.kept_sums(&[searched.offsets.clone(), estimate], fine)?;
        let outside = |s: &ChamferSum| s.edge_pixels - s.visible_pixels;
        let reference = (sums[0].edge_pixels.max(sums[1].edge_pixels), outside(&sums[0]).min(outside(&sums[1])));
        let [chamfer_px, estimate_chamfer_px] =
            [0, 1].map(|k| charged_mean(&sums[k], reference, fine, self.settings.filter.missing_edge_fraction));
        Ok(Some(WideSearch {
            offsets: searched.offsets,
            generations: searched.generations,
            chamfer_px,
            estimate_chamfer_px,
            adopted: chamfer_px < estimate_chamfer_px,
        }))
    }

    /// [`refine`] over all the kept frames from `start` (the published estimate when `None`),
    /// along the joints and the cloud's principal axes. `None` when no frame is kept or
    /// nothing was estimated yet.
    pub fn refine(&mut self, start: Option<&[f64]>, config: &RefineConfig) -> Result<Option<Refined>> {
        let Some(estimate) = self.filter.estimate() else { return Ok(None) };
        if self.kept.is_empty() {
            return Ok(None);
        }
        let start = start.or(self.published_offsets()).unwrap_or(&estimate.offsets).to_vec();
        let axes = self.filter.principal_axes();
        Ok(Some(self.descend(&start, &axes, config, self.settings.truncate_px)?))
    }

    /// The charged d̄ (full resolution, the fine cap) of each of `candidates` over `frames`
    /// (the frames' distances as [`Calibrator::frame_edges`] makes them), each charged
    /// against the candidate that shows the most edges: how well offsets explain images
    /// they may not have been fitted to, e.g. the truth's against an estimate's.
    pub fn score_frames(&mut self, frames: &[WindowFrame], candidates: &[Vec<f64>]) -> Result<Vec<f64>> {
        if frames.is_empty() || candidates.is_empty() {
            return Ok(Vec::new());
        }
        let cap = self.settings.truncate_px;
        let frames: Vec<&WindowFrame> = frames.iter().collect();
        let mut renderer = self.frames_renderer(&frames, cap)?;
        let flat: Vec<f64> = candidates.concat();
        let mut per_frame = vec![ChamferSum::default(); candidates.len() * frames.len()];
        self.scoring.score(&mut renderer, &self.parts, &self.offsets, &frames, &flat, &mut per_frame)?;
        let sums: Vec<ChamferSum> = per_frame.chunks_exact(frames.len()).map(ChamferSum::total).collect();
        let outside = |s: &ChamferSum| s.edge_pixels - s.visible_pixels;
        let shown = sums.iter().map(|s| s.edge_pixels).fold(0.0, f64::max);
        let beyond = sums.iter().map(outside).fold(f64::INFINITY, f64::min);
        let fraction = self.settings.filter.missing_edge_fraction;
        Ok(sums.iter().map(|s| charged_mean(s, (shown, beyond), cap, fraction)).collect())
    }

    /// A renderer of the kept frames with their distances capped at `cap` pixels.
    fn kept_renderer(&self, cap: f64) -> Result<BatchRenderer> {
        self.frames_renderer(&self.kept.iter().collect::<Vec<_>>(), cap)
    }

    /// A renderer of `frames` with their distances capped at `cap` pixels.
    pub(super) fn frames_renderer(&self, frames: &[&WindowFrame], cap: f64) -> Result<BatchRenderer> {
        let intrinsics: Vec<_> = frames.iter().flat_map(|_| self.cameras.iter().map(|c| c.intrinsics)).collect();
        let mut renderer = BatchRenderer::new(self.gpu.clone(), &self.parts.meshes, &intrinsics, scoring_options(1))?;
        let distances: Vec<DistanceImage> =
            frames.iter().flat_map(|f| f.distances.iter().map(|d| d.clone().truncated(cap as f32))).collect();
        renderer.set_distances(&distances)?;
        Ok(renderer)
    }

    /// Each of `candidates`' sums over all the kept frames at the cap `cap`.
    fn kept_sums(&mut self, candidates: &[Vec<f64>], cap: f64) -> Result<Vec<ChamferSum>> {
        let mut renderer = self.kept_renderer(cap)?;
        let frames: Vec<&WindowFrame> = self.kept.iter().collect();
        let flat: Vec<f64> = candidates.concat();
        let mut per_frame = vec![ChamferSum::default(); candidates.len() * frames.len()];
        self.scoring.score(&mut renderer, &self.parts, &self.offsets, &frames, &flat, &mut per_frame)?;
        Ok(per_frame.chunks_exact(frames.len()).map(ChamferSum::total).collect())
    }

    /// [`refine`] over all the kept frames with their distances capped at `cap` pixels.
    fn descend(&mut self, start: &[f64], axes: &[Vec<f64>], config: &RefineConfig, cap: f64) -> Result<Refined> {
        let mut renderer = self.kept_renderer(cap)?;
        let frames: Vec<&WindowFrame> = self.kept.iter().collect();
        let config = RefineConfig { missing_edge_px: cap, seed: self.settings.filter.seed, ..*config };
        let (scoring, parts, offsets) = (&mut self.scoring, &self.parts, &self.offsets);
        let mut per_frame = Vec::new();
        let refined = refine(start, axes, &config, &self.prior_scale, |candidates, out: &mut [ChamferSum]| {
            per_frame.resize(out.len() * frames.len(), ChamferSum::default());
            scoring.score(&mut renderer, parts, offsets, &frames, candidates, &mut per_frame)?;
            for (sum, views) in out.iter_mut().zip(per_frame.chunks_exact(frames.len())) {
                *sum = ChamferSum::total(views);
            }
            Ok(())
        })?;
        Ok(refined)
    }
}
