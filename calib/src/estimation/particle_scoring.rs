//! Particles scored through a renderer: offsets added to each window frame's measured
//! joints, every rendered link posed in every camera, the sums of each frame added up.

use bodyschema_model::{JointOffsets, PartSet};
use bodyschema_renderer::{ChamferSum, Scorer};

use super::{FilterError, WindowFrame};

/// Scores particles through a renderer-backed [`Scorer`] whose
/// cameras are the window's frames × the robot's cameras (frame-major): each particle's
/// offsets are added to each frame's measured joints, every rendered link is posed in every
/// camera, and the per-camera sums of each frame are added up. Buffers are reused.
#[derive(Debug, Default)]
pub struct ParticleScoring {
    q: Vec<f64>,
    poses: Vec<nalgebra::Isometry3<f32>>,
    views: Vec<ChamferSum>,
}

impl ParticleScoring {
    /// `out` gets `frames.len()` sums per particle, particle-major.
    pub fn score(
        &mut self,
        scorer: &mut dyn Scorer,
        parts: &PartSet,
        offsets: &JointOffsets,
        frames: &[&WindowFrame],
        particles: &[f64],
        out: &mut [ChamferSum],
    ) -> Result<(), FilterError> {
        let joints = offsets.len();
        if joints == 0 || frames.is_empty() || particles.len() * frames.len() != out.len() * joints {
            return Err(FilterError::Input(format!(
                "{} particle values of {joints} joints for {} sums over {} frames",
                particles.len(),
                out.len(),
                frames.len()
            )));
        }
        self.score_with(scorer, parts, offsets, frames, out, |view| {
            let particle = view / frames.len();
            &particles[particle * joints..(particle + 1) * joints]
        })
    }

    /// Like [`ParticleScoring::score`], but each frame of each hypothesis has offsets of its
    /// own: `slot_offsets` holds one set per sum of `out` (hypothesis-major), so one
    /// hypothesis's frames can score several candidates, each on some of the frames.
    pub fn score_slots(
        &mut self,
        scorer: &mut dyn Scorer,
        parts: &PartSet,
        offsets: &JointOffsets,
        frames: &[&WindowFrame],
        slot_offsets: &[f64],
        out: &mut [ChamferSum],
    ) -> Result<(), FilterError> {
        let joints = offsets.len();
        if joints == 0 || frames.is_empty() || slot_offsets.len() != out.len() * joints {
            return Err(FilterError::Input(format!(
                "{} offset values of {joints} joints for {} sums",
                slot_offsets.len(),
                out.len()
            )));
        }
        self.score_with(scorer, parts, offsets, frames, out, |view| &slot_offsets[view * joints..(view + 1) * joints])
    }

    /// Scores `out.len()` frame views, view `v` being frame `v % frames.len()` posed with
    /// the offsets `beta(v)`.
    fn score_with<'b>(
        &mut self,
        scorer: &mut dyn Scorer,
        parts: &PartSet,
        offsets: &JointOffsets,
        frames: &[&WindowFrame],
        out: &mut [ChamferSum],
        beta: impl Fn(usize) -> &'b [f64],
    ) -> Result<(), FilterError> {
        let slots = frames.len();
        if !out.len().is_multiple_of(slots) {
            return Err(FilterError::Input(format!("{} sums are not whole hypotheses of {slots} frames", out.len())));
        }
        let cameras = parts.cameras();
        if scorer.cameras() != cameras * slots || scorer.parts() != parts.links.len() {
            return Err(FilterError::Input(format!(
                "the scorer has {} cameras and {} parts; {slots} frames of {cameras} cameras and {} parts need {}",
                scorer.cameras(),
                scorer.parts(),
                parts.links.len(),
                cameras * slots
            )));
        }
        self.poses.clear();
        for view in 0..out.len() {
            self.q.clear();
            self.q.extend_from_slice(&frames[view % slots].measured);
            offsets.apply(&mut self.q, beta(view))?;
            parts.push_hypothesis(&self.q, &mut self.poses)?;
        }
        self.views.resize(out.len() * cameras, ChamferSum::default());
        scorer.score(&self.poses, &mut self.views)?;
        for (slot, views) in out.iter_mut().zip(self.views.chunks_exact(cameras)) {
            *slot = ChamferSum::total(views);
        }
        Ok(())
    }
}
