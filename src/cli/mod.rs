//! Command-line front end: one module per subcommand, each with `Args` and `run`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bias;
mod sim;

/// Fast-and-slow adaptive biasing for the DAVIS346 event camera, and place recognition.
#[derive(Debug, Parser)]
#[command(name = "fastslow", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Inspect bias sets and convert currents to bias words.
    Bias(bias::Args),
    /// Simulate the DAVIS346 driving down a corridor; print the event rate per 300 ms window.
    Sim(sim::Args),
}

/// Parses the command line, runs the subcommand, and turns an error into one line on stderr and
/// exit code 1.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        Command::Bias(args) => bias::run(args),
        Command::Sim(args) => sim::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fastslow: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
