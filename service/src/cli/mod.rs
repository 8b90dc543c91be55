//! Subcommands of `bodyschema`. Each writes its human-readable report to stdout and, with
//! `--json FILE`, the same facts as JSON.

mod arm_args;
mod bench;
mod bench_render;
mod calibrate;
mod evaluate;
mod machine;
mod model;
mod profile;
mod profile_check;
mod profile_init;
mod reach;
mod reach_learn_arm;
mod reach_strategy;
mod recorded_set;
mod render;
mod servo_sim;
mod simulate;

use anyhow::Result;

#[derive(Debug, clap::Parser)]
#[command(name = "bodyschema", version, about = "Keeps a humanoid robot's model of its own body true")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Inspect robot descriptions
    #[command(subcommand)]
    Model(model::ModelCommand),
    /// Draft and check robot profiles
    #[command(subcommand)]
    Profile(profile::ProfileCommand),
    /// Render the robot from its cameras to PNG files (shaded, silhouette, edges, depth, part ids)
    Render(render::RenderArgs),
    /// Find the joint offsets of a recorded set (the main job)
    Calibrate(calibrate::CalibrateArgs),
    /// Compare a calibration result with the set's ground truth
    Evaluate(evaluate::EvaluateArgs),
    /// Make a recorded set of the bundled robot with known true joint offsets
    Simulate(simulate::SimulateArgs),
    /// The reach-to-grasp experiment in simulation: open loop against servoing with online calibration
    ServoSim(servo_sim::ServoSimArgs),
    /// The gaze-coded reachability map
    #[command(subcommand)]
    Reach(reach::ReachCommand),
    /// Benchmarks that print JSON
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Serve calibration, hand pose, reachability and the robot over gRPC
    Serve(crate::server::ServeArgs),
}

pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Model(command) => model::run(command),
        Command::Profile(command) => profile::run(command),
        Command::Render(args) => render::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Calibrate(args) => calibrate::calibrate(args),
        Command::Evaluate(args) => evaluate::evaluate(args),
        Command::ServoSim(args) => servo_sim::run(args),
        Command::Reach(command) => reach::run(command),
        Command::Bench(command) => bench::run(command),
        Command::Serve(args) => crate::server::run(args),
    }
}
