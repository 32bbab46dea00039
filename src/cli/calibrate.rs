//! `icesight calibrate`: stereo calibration from chessboard pairs, written with its pedigree.

use crate::calib::calibrate::{calibrate, BoardSpec};
use opencv::core::Mat;
use std::path::{Path, PathBuf};

/// Arguments of `icesight calibrate`.
#[derive(Debug, clap::Args)]
pub struct CalibrateArgs {
    /// Inner corners of the chessboard, columns x rows (e.g. 9x6).
    #[arg(long, default_value = "9x6")]
    pub board_size: String,
    /// Side of one chessboard square in mm.
    #[arg(long)]
    pub square_mm: f64,
    /// Left images, in the same order as --right.
    #[arg(long, num_args = 1..)]
    pub left: Vec<PathBuf>,
    /// Right images, in the same order as --left.
    #[arg(long, num_args = 1..)]
    pub right: Vec<PathBuf>,
    /// A folder of left*/right* image pairs (paired by the rest of the name), instead of lists.
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Output FileStorage file (a NOTE.md with the pedigree is written beside it).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Rig name for the note [default: the output folder's name].
    #[arg(long)]
    pub rig: Option<String>,
}

fn parse_size(s: &str) -> Result<(u32, u32), super::CliError> {
    let bad = || super::CliError::Input(format!("--board-size {s:?}: expected COLSxROWS, e.g. 9x6"));
    let (c, r) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let (c, r) = (c.trim().parse::<u32>().map_err(|_| bad())?, r.trim().parse::<u32>().map_err(|_| bad())?);
    if c < 2 || r < 2 || c > 50 || r > 50 {
        return Err(bad());
    }
    Ok((c, r))
}

/// Pairs `left*` with `right*` files of a folder by the rest of their names.
fn pairs_in(dir: &Path) -> Result<Vec<(PathBuf, PathBuf)>, super::CliError> {
    let rd = std::fs::read_dir(dir).map_err(|e| super::CliError::Input(format!("{}: {e}", dir.display())))?;
    let mut names: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    names.sort();
    let mut out = Vec::new();
    for l in &names {
        let Some(n) = l.file_name().and_then(|n| n.to_str()) else { continue };
        if let Some(rest) = n.strip_prefix("left") {
            let r = dir.join(format!("right{rest}"));
            if r.is_file() {
                out.push((l.clone(), r));
            }
        }
    }
    Ok(out)
}

fn read(p: &Path) -> Result<Mat, super::CliError> {
    crate::image::read(p, crate::image::Mode::Colour).map_err(|e| super::CliError::Input(e.to_string()))
}

/// Calibrates, prints the checks, writes the file and its note.
pub fn run(args: &CalibrateArgs) -> Result<(), super::CliError> {
    let (cols, rows) = parse_size(&args.board_size)?;
    if !(args.square_mm > 0.0 && args.square_mm < 1000.0) {
        return Err(super::CliError::Input(format!("--square-mm {} must be a positive size in mm", args.square_mm)));
    }
    let files = match &args.dir {
        Some(d) => pairs_in(d)?,
        None if args.left.len() == args.right.len() => args.left.iter().cloned().zip(args.right.iter().cloned()).collect(),
        None => return Err(super::CliError::Input(format!("{} left images but {} right images", args.left.len(), args.right.len()))),
    };
    if files.is_empty() {
        return Err(super::CliError::Input("no image pairs given (use --left/--right or --dir)".into()));
    }
    let mut pairs = Vec::with_capacity(files.len());
    for (l, r) in &files {
        let name = l.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        pairs.push((name, read(l)?, read(r)?));
    }
    let spec = BoardSpec { cols, rows, square_m: args.square_mm / 1000.0 };
    let rep = calibrate(&pairs, &spec).map_err(|e| super::CliError::Input(e.to_string()))?;
    let c = &rep.calib;
    println!("pairs used: {} of {}", rep.used.len(), pairs.len());
    if rep.rectified_rows_px.1 > 1.0 || rep.rms_px > 1.0 {
        println!("WARNING: RMS or rectified row error above 1 px: check the board size, the square size and the pairs");
    }
    for (n, why) in &rep.rejected {
        println!("  rejected {n}: {why}");
    }
    println!("RMS reprojection error: {:.3} px", rep.rms_px);
    println!("mean epipolar error: {:.3} px", rep.epipolar_px);
    println!("rectified corners off their common row: mean {:.3} px, max {:.3} px", rep.rectified_rows_px.0, rep.rectified_rows_px.1);
    println!("left f = {:.1} / {:.1} px, right f = {:.1} / {:.1} px, baseline {:.4} m", c.left.fx, c.left.fy, c.right.fx, c.right.fy, c.baseline_m());
    if let Some(dir) = args.output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| super::CliError::Input(format!("{}: {e}", dir.display())))?;
    }
    c.save(&args.output).map_err(|e| super::CliError::Input(e.to_string()))?;
    let rig = args.rig.clone().or_else(|| args.output.parent().and_then(|p| p.file_name()).map(|n| n.to_string_lossy().into_owned())).unwrap_or_else(|| "rig".into());
    let note = format!(
        "# Calibration of {rig}\n\n- tool: icesight {} `calibrate` (OpenCV findChessboardCorners + cornerSubPix, calibrateCamera, stereoCalibrate; k1 k2 p1 p2 k3; outlier pairs dropped)\n- images: {}\n- date: {}\n- chessboard: {cols}x{rows} inner corners, {} mm squares\n- pairs used: {} of {} ({})\n- RMS reprojection error: {:.3} px; mean epipolar error: {:.3} px; rectified row error mean {:.3} px, max {:.3} px\n- image size {}x{}, baseline {:.4} m (T in metres, X_right = R X_left + T)\n",
        env!("CARGO_PKG_VERSION"),
        files.first().and_then(|f| f.0.parent()).map(|p| p.display().to_string()).unwrap_or_default(),
        humantime_now(),
        args.square_mm,
        rep.used.len(),
        pairs.len(),
        rep.used.join(", "),
        rep.rms_px,
        rep.epipolar_px,
        rep.rectified_rows_px.0,
        rep.rectified_rows_px.1,
        c.width,
        c.height,
        c.baseline_m()
    );
    let note_path = args.output.with_file_name("NOTE.md");
    std::fs::write(&note_path, note).map_err(|e| super::CliError::Input(format!("{}: {e}", note_path.display())))?;
    println!("wrote {} and {}", args.output.display(), note_path.display());
    Ok(())
}

/// UTC date and time from the system clock, ISO 8601 to the second.
fn humantime_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0) as i64;
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z", rem / 3600, rem % 3600 / 60, rem % 60)
}
