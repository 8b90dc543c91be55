//! The `bodyschema` command line: it only parses arguments and wires them to the library.

use clap::Parser;

fn main() -> std::process::ExitCode {
    bodyschema::logging::init();
    let cli = bodyschema::cli::Cli::parse();
    match bodyschema::cli::run(cli) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(error) => {
            eprintln!("error: {error:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
