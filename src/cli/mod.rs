//! The command line: one file per subcommand; `main.rs` only parses and reports.

pub mod bench;
pub mod calibrate;
pub mod check;
pub mod eval_cmd;
pub mod locate;
pub mod match_cmd;
pub mod measure;
pub mod registers;
pub mod run;
pub mod simulate;
pub mod soak;
pub mod synth;

use clap::{Parser, Subcommand};

/// A failed command: bad input (exit 2) or a fault of the program's own (exit 1).
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// The user's input (a file, an argument) is unusable: exit status 2.
    #[error("{0}")]
    Input(String),
    /// Something failed that is not the input's fault: exit status 1.
    #[error("{0}")]
    Internal(String),
}

impl CliError {
    /// The process exit status for this error.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Input(_) => 2,
            CliError::Internal(_) => 1,
        }
    }
}

/// icesight: stereo ice-thickness monitor for overhead lines, served over Modbus.
#[derive(Debug, Parser)]
#[command(name = "icesight", version, about)]
pub struct Cli {
    /// Log as JSON lines instead of human-readable text.
    #[arg(long, global = true)]
    pub log_json: bool,
    /// The subcommand.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a calibrated stereo scene of an iced conductor with exact ground truth.
    Synth(synth::SynthArgs),
    /// Run the key-point pipeline alone on one pair and print its matches.
    Match(match_cmd::MatchArgs),
    /// Evaluate the pipeline against ground truth on scene folders.
    Eval(eval_cmd::EvalArgs),
    /// Calibrate a stereo rig from chessboard pairs.
    Calibrate(calibrate::CalibrateArgs),
    /// Measure the iced conductor on one stereo pair.
    Measure(measure::MeasureArgs),
    /// Locate the conductor in one image (no calibration): its axis and silhouettes.
    Locate(locate::LocateArgs),
    /// Run the device loop on stored pairs (host simulation mode).
    Simulate(simulate::SimulateArgs),
    /// Run the device loop on a board's camera until SIGINT/SIGTERM.
    Run(run::RunArgs),
    /// Print the Modbus register map (Markdown, or JSON with --json).
    Registers(registers::RegistersArgs),
    /// Validate a board file and its calibration and print what would run.
    Check(check::CheckArgs),
    /// Soak the measurement loop on replayed pairs and report memory growth.
    Soak(soak::SoakArgs),
    /// Time every method and stage on generated pairs, against the floor and the Python chain.
    Bench(bench::BenchArgs),
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<(), CliError> {
    match cli.command {
        Command::Synth(a) => synth::run(&a),
        Command::Simulate(a) => simulate::run(&a),
        Command::Run(a) => run::run(&a),
        Command::Registers(a) => registers::run(&a),
        Command::Check(a) => check::run(&a),
        Command::Soak(a) => soak::run(&a),
        Command::Bench(a) => bench::run(&a),
        Command::Measure(a) => measure::run(&a),
        Command::Locate(a) => locate::run(&a),
        Command::Calibrate(a) => calibrate::run(&a),
        Command::Match(a) => match_cmd::run(&a),
        Command::Eval(a) => eval_cmd::run(&a),
    }
}
