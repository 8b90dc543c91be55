//! bodyschema's service side: the command line, the gRPC server, recorded sets (the
//! project's format and yarpdatadumper dumps), result files, plots and overlay pictures.
//! The maths lives in `bodyschema-calib`, the robot model in `bodyschema-model`.

pub mod cli;
pub mod frame_record;
pub mod image_decode;
pub mod live_view;
pub mod loaded_robot;
pub mod logging;
pub mod map_slice;
pub mod overlay;
pub mod plots;
pub mod png_out;
pub mod progress;
pub mod recording;
pub mod results;
pub mod robot_args;
pub mod server;
pub mod set_files;
pub mod yarp_dump;
