//! Reaching learnt without a kinematic model: the eye–arm forward map and its inversion and
//! the learned image Jacobian (the James paper), and the online SOM motor map with the
//! visibility-weighted blend of open and closed loop (Gaskett and Cheng).

pub mod forward;
pub mod jacobian;
pub mod maps;
pub mod simplex;
pub mod som;
