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
        let slots = frames.len();
        if joints == 0 || slots == 0 || particles.len() * slots != out.len() * joints {
            return Err(FilterError::Input(format!(
                "{} particle values of {joints} joints for {} sums over {slots} frames",
                particles.len(),
                out.len()
            )));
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
        for beta in particles.chunks_exact(joints) {
            for frame in frames {
                self.q.clear();
                self.q.extend_from_slice(&frame.measured);
                offsets.apply(&mut self.q, beta)?;
                parts.push_hypothesis(&self.q, &mut self.poses)?;
            }
        }
        self.views.resize(out.len() * cameras, ChamferSum::default());
        scorer.score(&self.poses, &mut self.views)?;
        for (slot, views) in out.iter_mut().zip(self.views.chunks_exact(cameras)) {
            *slot = ChamferSum::total(views);
        }
        Ok(())
    }
}
