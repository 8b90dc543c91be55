//! Batched headless wgpu rendering of many arm+hand pose hypotheses from many cameras, with
//! the model's edges and their Chamfer sums against distance-transform images computed on
//! the GPU — the hot path of markerless calibration. It knows meshes, cameras and poses,
//! nothing of URDF, joints or particles.
//!
//! - [`Gpu`]: the adapter (hardware first, software fallback, `BODYSCHEMA_ADAPTER`) and device.
//! - [`Scorer`]: what the particle filter asks of a renderer — the Chamfer sums
//!   ([`ChamferSum`]) of every hypothesis's edges against distance images ([`DistanceImage`]).
//! - [`BatchRenderer`]: the scene on the GPU, batched scoring ([`Scorer`])
//!   and image readback ([`ViewImages`]).
//! - [`ReferenceScorer`]: the same renders scored on the CPU, to check the GPU.

#![warn(missing_docs)]

mod atlas;
mod batch;
mod device;
mod edges;
mod error;
mod gpu_types;
mod host_scoring;
mod images;
mod options;
mod pipelines;
mod projection;
mod readback;
mod reference;
mod scene;
mod scoring;

pub use batch::BatchRenderer;
pub use device::{AdapterChoice, AdapterReport, Gpu};
pub use error::RenderError;
pub use images::ViewImages;
pub use options::{RendererOptions, ScoringPlace};
pub use reference::ReferenceScorer;
pub use scene::MAX_PARTS;
pub use scoring::{ChamferSum, DistanceImage, ScoreError, Scorer};
