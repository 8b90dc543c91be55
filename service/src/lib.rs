//! bodyschema's service side: the command line (and, as it lands, the gRPC server, dataset
//! readers and writers, plots). The maths lives in `bodyschema-calib`.

pub mod calibrator;
pub mod cli;
pub mod hand_geometry;
pub mod logging;
pub mod overlay;
pub mod plots;
pub mod png_out;
pub mod progress;
pub mod reach_setup;
pub mod recording;
pub mod robot_args;
pub mod server;
pub mod yarp_dump;
