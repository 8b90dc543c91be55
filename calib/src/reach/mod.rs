//! Reaching in gaze coordinates (Jamone et al., RAS 2014): LWPR, the reaching attempts and
//! their labels R, the gaze-coded reachability map R = f(q_gaze), the whole-body
//! preparation that climbs it, and the setup of a robot's head and arms for all of them.

pub mod attempt;
pub mod lwpr;
pub mod lwpr_cross;
pub mod map;
pub mod setup;
pub mod wholebody;

pub use setup::{ReachSetup, ReachSetupError};
