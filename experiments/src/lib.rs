//! bodyschema's experiments in simulation, kept out of the maths crate (`bodyschema-calib`)
//! they exercise: recorded sets and the reach-to-grasp experiment with known true joint
//! offsets, the strategy, learned-reaching and occlusion experiments. The cameras render the robot as shaded colour images over a cluttered wall
//! ([`CameraSimulator`]), not the edge maps the scorer renders; the head tracks the hand
//! as iCub's gaze controller does ([`HandTracking`]).

mod cameras;
pub mod detections;
mod images;
pub mod learn_arm;
pub mod occlusion_experiment;
mod reach_pose;
mod recorded_set;
pub mod servo_experiment;
pub mod strategy_experiment;
mod strategy_report;
mod tracking;

pub use cameras::{CameraSimulator, SimError};
pub use images::{Babbling, camera_image, cluttered_background};
pub use reach_pose::ReachPose;
pub use recorded_set::{HeadMotion, SetSettings, SetSimulator, SimulatedFrame};
pub use tracking::HandTracking;
