//! Command-line front end: one module per subcommand, each with `Args` and `run`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod bias;
mod control;
mod decode;
mod devices;
mod eval;
mod record;
mod run;
mod selftest;
mod sim;
mod vpr;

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
    /// List DAVIS cameras on the USB bus.
    Devices(devices::Args),
    /// Record a camera's raw event stream and bias writes to a file.
    Record(record::Args),
    /// Decode raw DAVIS346 bulk-endpoint bytes into event / special / IMU CSV.
    Decode(decode::Args),
    /// Run a bias controller in closed loop with the simulator; CSV per 300 ms window.
    Control(control::Args),
    /// Place recognition: descriptors and distance matrices on NumPy arrays.
    Vpr(vpr::Args),
    /// The closed loop end to end: simulator → emulated camera → real-time pipeline; Recall@1.
    Run(run::Args),
    /// Check a camera (or the emulated one) end to end: versions, biases, streaming, a RefrBp
    /// response, losses; PASS/FAIL per step.
    Selftest(selftest::Args),
    /// Simulate the DAVIS346 driving down a corridor; print the event rate per 300 ms window.
    Sim(sim::Args),
    /// The paper's evaluation on the simulator: Tables I–II, PR curves, traces, ablations.
    Eval(eval::Args),
}

/// Parses the command line, runs the subcommand, and turns an error into one line on stderr and
/// exit code 1.
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    // A FASTSLOW_ISA value naming no instruction set is bad input here (the library only
    // warns); a valid one is resolved now, so a capped request warns before any output.
    let isa_value =
        std::env::var_os(fastslow::simd::ISA_ENV).map(|v| v.to_string_lossy().into_owned());
    if let Err(e) =
        fastslow::simd::IsaSelection::resolve(isa_value.as_deref(), fastslow::simd::Isa::Avx2)
    {
        eprintln!("fastslow: error: {e}");
        return ExitCode::FAILURE;
    }
    let _ = fastslow::simd::selection();
    let result: anyhow::Result<()> = match cli.command {
        Command::Bias(args) => bias::run(args),
        Command::Devices(args) => devices::run(args),
        Command::Record(args) => record::run(args),
        Command::Decode(args) => decode::run(args),
        Command::Control(args) => control::run(args),
        Command::Vpr(args) => vpr::run(args),
        Command::Run(args) => run::run(args),
        Command::Selftest(args) => selftest::run(args),
        Command::Sim(args) => sim::run(args),
        Command::Eval(args) => eval::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fastslow: error: {}", one_line(&e));
            ExitCode::FAILURE
        }
    }
}

/// The error and its causes on one line, `outer: cause: root`, each cause once: a library error
/// that already quotes its source in its own message (`simulator: {0}`) does not repeat it.
fn one_line(error: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in error.chain() {
        let text = cause.to_string();
        if line.ends_with(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

#[cfg(test)]
mod tests {
    use super::one_line;

    #[derive(Debug, thiserror::Error)]
    #[error("simulator configuration: step 0 µs")]
    struct Root;

    #[derive(Debug, thiserror::Error)]
    #[error("simulator: {0}")]
    struct Quoting(#[from] Root);

    #[test]
    fn a_cause_quoted_by_its_wrapper_is_printed_once() {
        let e = anyhow::Error::from(Quoting(Root)).context("evaluation");
        assert_eq!(
            one_line(&e),
            "evaluation: simulator: simulator configuration: step 0 µs"
        );
    }

    #[test]
    fn causes_not_quoted_are_all_printed() {
        let e = anyhow::anyhow!("reading x.npy").context("vpr descriptors");
        assert_eq!(one_line(&e), "vpr descriptors: reading x.npy");
        let io = std::io::Error::other("offset 12: truncated");
        let e = anyhow::Error::from(io).context("reading x.npy");
        assert_eq!(one_line(&e), "reading x.npy: offset 12: truncated");
    }
}
