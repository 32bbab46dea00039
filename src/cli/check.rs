//! `icesight check`: validates a board file and its calibration and prints what would run.

use crate::board::Board;
use std::path::PathBuf;

/// Arguments of `icesight check`.
#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// The board file [default: the built-in simulation board].
    #[arg(long)]
    pub board: Option<PathBuf>,
}

/// Prints the board summary, or the first problem (exit status 2).
pub fn run(args: &CheckArgs) -> Result<(), super::CliError> {
    let input = |e: String| super::CliError::Input(e);
    let board = match &args.board {
        Some(p) => Board::load(p),
        None => Board::embedded_default(),
    }
    .map_err(|e| input(e.to_string()))?;
    let report = board.check().map_err(|e| input(e.to_string()))?;
    crate::device::DeviceConfig::from_board(&board).map_err(|e| input(format!("{}: {e}", board.path().display())))?;
    print!("{report}");
    Ok(())
}
