//! `icesight simulate`: the device loop on stored pairs (host simulation mode).

use crate::calib::StereoCalib;
use crate::capture::replay::Replay;
use crate::capture::{CaptureError, FrameSource, StereoPair};
use crate::stereo::Rectifier;
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `icesight simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Folder of stored pairs (left.png + right.png, folders of them, or left_*/right_* files).
    #[arg(long, default_value = "fixtures")]
    pub frames: PathBuf,
    /// Calibration for every pair [default: each pair's own calib.yml].
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Replay the pairs once and stop (default: loop forever).
    #[arg(long)]
    pub once: bool,
}

/// Replays the pairs through the stages that exist and prints what each reports.
pub fn run(args: &SimulateArgs) -> Result<(), super::CliError> {
    let input = |e: String| super::CliError::Input(e);
    let mut source = Replay::open(&args.frames, args.once).map_err(|e| input(e.to_string()))?;
    let fixed = args.calib.as_ref().map(|p| StereoCalib::load(p).map_err(|e| input(format!("{}: {e}", p.display())))).transpose()?;
    println!("simulate: {}", source.describe());
    let mut pair = StereoPair::default();
    let (mut rl, mut rr) = (Mat::default(), Mat::default());
    loop {
        match source.next_into(&mut pair) {
            Ok(()) => {}
            Err(CaptureError::EndOfStream) => break,
            Err(e) => {
                println!("pair {}: capture error: {e}", pair.sequence + 1);
                continue;
            }
        }
        let name = source.current().map(|p| p.name.clone()).unwrap_or_default();
        let calib = match (&fixed, source.current().and_then(|p| p.calib.clone())) {
            (Some(c), _) => c.clone(),
            (None, Some(p)) => match StereoCalib::load(&p) {
                Ok(c) => c,
                Err(e) => {
                    println!("{name}: calibration invalid: {e}");
                    continue;
                }
            },
            (None, None) => {
                println!("{name}: no calibration (give --calib)");
                continue;
            }
        };
        let (w, h) = (pair.left.cols() as u32, pair.left.rows() as u32);
        let t0 = Instant::now();
        let rect = match Rectifier::new(&calib, w, h).and_then(|r| r.remap_pair(&pair.left, &pair.right, &mut rl, &mut rr).map(|_| r)) {
            Ok(r) => r,
            Err(e) => {
                println!("{name}: rectification failed: {e}");
                continue;
            }
        };
        println!(
            "{name}: {w}x{h}, rectified f {:.1} px baseline {:.4} m ({}) in {:.1} ms",
            rect.focal_px(),
            rect.baseline_m(),
            if rect.is_vertical() { "vertical" } else { "horizontal" },
            t0.elapsed().as_secs_f64() * 1e3
        );
    }
    Ok(())
}
