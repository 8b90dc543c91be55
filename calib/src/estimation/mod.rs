//! Estimation of the joint offsets from images (Vicente, Jamone, Bernardino, ICRA 2017):
//! the particle filter, the frame window it scores over, the charged Chamfer mean it
//! weighs by, refinement over many frames (CMA-ES and a pattern search), and the
//! [`Calibrator`] that runs them on a renderer frame by frame.

mod calibrator;
mod charge;
pub mod cmaes;
mod filter;
pub mod intervals;
mod online;
mod options;
mod particle_scoring;
mod published;
mod refine;
#[cfg(test)]
mod test_scenes;
mod validation;
mod window;

pub use bodyschema_renderer::{ChamferSum, DistanceImage};
pub use calibrator::{
    Calibrator, CalibratorError, CalibratorRenderers, CalibratorSettings, CalibratorSnapshot, FrameEdges,
    OnlineRenderers, SavedFrame, SharedRenderer, WideSearch,
};
pub use charge::charged_mean;
pub use filter::{
    DEFAULT_MISSING_EDGE_FRACTION, Estimate, FilterConfig, FilterError, FilterSnapshot, FrameOutcome, ParticleFilter,
};
pub use online::{OnlineConfig, OnlineEstimate, OnlineRefiner, OnlineSnapshot};
pub use options::{CalibrationOptions, OptionError};
pub use particle_scoring::ParticleScoring;
pub use published::{PublishedEstimate, PublishedKind, StdSource};
pub use refine::{RefineConfig, Refined, refine};
pub use validation::{CalibrationState, ValidatedFrame, Validation, ValidationConfig, Verdict};
pub use window::{FrameWindow, WindowFrame};
