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
        beta: impl Fn(usize) -> &'b [f64] + Sync,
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
        let per_view = cameras * parts.links.len();
        self.poses.resize(out.len() * per_view, nalgebra::Isometry3::identity());
        pose_views(parts, offsets, frames, &beta, &mut self.poses, per_view)?;
        self.views.resize(out.len() * cameras, ChamferSum::default());
        scorer.score(&self.poses, &mut self.views)?;
        for (slot, views) in out.iter_mut().zip(self.views.chunks_exact(cameras)) {
            *slot = ChamferSum::total(views);
        }
        Ok(())
    }
}

/// Views at least this many are posed on all the cores: below it a thread costs more than
/// it saves.
const VIEWS_PER_POSING_THREAD: usize = 64;

/// Poses every view into `poses` (`per_view` poses each, view-major): view `v` is frame
/// `v % frames.len()` with the offsets `beta(v)`. Why on all the cores: the forward
/// kinematics of a filter step's 1 600 views took a core for 40 ms a frame while the
/// renderer waited (AMD EPYC, 2 cores); each view's poses do not depend on the split.
fn pose_views<'b>(
    parts: &PartSet,
    offsets: &JointOffsets,
    frames: &[&WindowFrame],
    beta: &(impl Fn(usize) -> &'b [f64] + Sync),
    poses: &mut [nalgebra::Isometry3<f32>],
    per_view: usize,
) -> Result<(), FilterError> {
    if per_view == 0 {
        return Ok(()); // no camera or no part: nothing to pose
    }
    let views = poses.len() / per_view;
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let threads = cores.min(views / VIEWS_PER_POSING_THREAD).max(1);
    let chunk_views = views.div_ceil(threads).max(1);
    let pose_chunk = |first: usize, chunk: &mut [nalgebra::Isometry3<f32>]| -> Result<(), FilterError> {
        let (mut q, mut posed) = (Vec::new(), Vec::with_capacity(per_view));
        for (k, view_poses) in chunk.chunks_exact_mut(per_view).enumerate() {
            let view = first + k;
            q.clear();
            q.extend_from_slice(&frames[view % frames.len()].measured);
            offsets.apply(&mut q, beta(view))?;
            posed.clear();
            parts.push_hypothesis(&q, &mut posed)?;
            view_poses.copy_from_slice(&posed);
        }
        Ok(())
    };
    if threads == 1 {
        return pose_chunk(0, poses);
    }
    std::thread::scope(|scope| {
        let workers: Vec<_> = poses
            .chunks_mut(chunk_views * per_view)
            .enumerate()
            .map(|(i, chunk)| scope.spawn(move || pose_chunk(i * chunk_views, chunk)))
            .collect();
        workers
            .into_iter()
            .try_for_each(|worker| worker.join().map_err(|_| FilterError::Input("a posing thread failed".into()))?)
    })
}
