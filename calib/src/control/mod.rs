//! Control on the calibrated kinematics, ViSP-style: each feature knows its error and its
//! interaction matrix, and a law combines them with the robot Jacobian and a gain.
//!
//! - [`servo`]: position-based visual servoing of the hand (the pose error [t, θu], L_θu,
//!   the law q̇ = −J_s⁺·Λ·e with joint-limit handling), Vicente et al. 2017.
//! - [`gaze`]: fixation geometry (the gaze code [neck yaw, neck pitch, vergence]) and the
//!   stereo gaze controller.
//! - [`limits`]: what both laws share: the Jacobian of a subset of a chain's joints and the
//!   resolve-again loop that holds joints a step would push past a limit.

pub mod gaze;
pub mod limits;
pub mod servo;
