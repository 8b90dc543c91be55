//! Eye-to-hand position-based visual servoing on the calibrated kinematics (Vicente,
//! Jamone, Bernardino, "Towards markerless visual servoing of grasping tasks for humanoid
//! robots", ICRA 2017; Chaumette & Hutchinson's PBVS). The hand pose T_h = K(q + β̂) and the
//! desired pose T_d are both in the left-eye frame; the error is e = [t, θu] of
//! ᵈT_h = T_d⁻¹·T_h and the law is q̇ = −J_s⁺·Λ·e.
//!
//! The interaction matrix is derived in one frame, the desired one: ᵈt_h = ᵈR_l·(ˡt_h − ˡt_d)
//! moves with ᵈR_l·ˡv, and ᵈR_h = ᵈR_l·ˡR_h turns with ᵈω = ᵈR_l·ˡω acting from the left, for
//! which d(θu)/dt = L_θu·ᵈω with L_θu = I − (θ/2)\[u\]ₓ + (1 − sinc θ / sinc²(θ/2))\[u\]ₓ². So
//! J_s = diag(ᵈR_l, L_θu·ᵈR_l)·ˡJ_h, ˡJ_h the geometric Jacobian of the hand in the eye
//! frame; a test holds it against central differences of e(q).
//!
//! Everything here is a pure function of the model, the joint positions and the goal, so a
//! server can run one step per request.

mod config;
mod error;
mod features;
mod law;
mod model;
mod run;

pub use config::{Gain, ServoConfig};
pub use error::ServoError;
pub use features::{l_theta_u, pose_error};
pub use law::{ServoCommand, servo_step};
pub use model::{ServoModel, joint_limit_cost};
pub use run::{Progress, Run, RunSample, RunStatus, run_on_model};

#[cfg(test)]
mod tests;
