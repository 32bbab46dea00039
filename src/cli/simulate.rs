//! `icesight simulate`: the device loop on stored pairs (host simulation mode), printing each
//! measurement and serving the registers over Modbus TCP; with `--once`, reading them back.

use super::run::{start, Overrides};
use super::CliError;
use crate::board::Board;
use crate::device::Report;
use crate::eval::event::{frame_truth, EventRow};
use crate::measure::Quality;
use crate::modbus::map::{self, Table};
use std::io::Write as _;
use std::net::SocketAddr;
use std::path::PathBuf;

/// Arguments of `icesight simulate`.
#[derive(Debug, clap::Args)]
pub struct SimulateArgs {
    /// Board file [default: the built-in boards/sim.toml: fixtures/, Modbus 127.0.0.1:1502, every 3 s].
    #[arg(long)]
    pub board: Option<PathBuf>,
    /// Folder of stored pairs (left.png + right.png, folders of them, or left_*/right_* files)
    /// [default: the board's camera.devices].
    #[arg(long)]
    pub frames: Option<PathBuf>,
    /// Calibration for every pair [default: each pair's own calib.yml, else the board's].
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// Replay the pairs once, read the registers back over Modbus TCP, and stop (default: loop
    /// until Ctrl-C).
    #[arg(long)]
    pub once: bool,
    /// Modbus TCP address to serve on, e.g. 127.0.0.1:1502 (port 0 picks a free one)
    /// [default: the board's modbus.tcp].
    #[arg(long)]
    pub modbus: Option<SocketAddr>,
    /// Seconds between measurements [default: the board's measure.interval_s; with the virtual
    /// clock, the event's interval_s from FRAMES/event.toml].
    #[arg(long)]
    pub interval: Option<f64>,
    /// `real`: measure every interval of wall time; `virtual`: simulated time advances one
    /// interval per frame and the loop runs as fast as the CPU allows (events).
    #[arg(long, value_enum, default_value = "real")]
    pub clock: Clock,
    /// Write `event.csv` (one row per frame: truth, raw answer, filtered value, levels,
    /// forecast) and `event.png` (thickness over time) into this folder.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Clock {
    /// Wall time.
    Real,
    /// Simulated time: one interval per frame.
    Virtual,
}

/// One line per cycle, only numbers the measurement produced.
pub fn report_line(r: &Report) -> String {
    let m = r.measurement;
    let name = r.pair.unwrap_or("pair");
    let alarm = format!("alarm {:?}{}", r.alarm.level, r.alarm.fault.map_or(String::new(), |f| format!(" ({f:?})")));
    if let Some(e) = r.error {
        return format!("#{} camera fault: {e} | {alarm}", r.count);
    }
    if m.quality == Quality::Invalid {
        return format!("#{} {name}: no measurement (reason {:?}) | {alarm}", r.count, m.reason);
    }
    format!(
        "#{} {name}: diameter {:.2} ± {:.2} mm, radial ice {:.2} ± {:.2} mm, load {:.3} kg/m, distance {:.3} m, quality {:?}{}, {} matches, {} stations | {alarm} | {:.0} ms",
        r.count,
        m.diameter_mm,
        m.diameter_sigma_mm,
        m.radial_thickness_mm,
        m.radial_thickness_sigma_mm,
        m.ice_load_kg_per_m,
        m.distance_m,
        m.quality,
        if m.reason == crate::measure::Reason::None { String::new() } else { format!(" ({:?})", m.reason) },
        m.matches_used,
        m.stations_used,
        r.timings.total_ms
    )
}

/// The input registers as a table: address, name, value with unit (or n/a).
pub fn registers_table(regs: &[u16]) -> String {
    let mut out = String::new();
    for p in map::points().iter().filter(|p| p.table == Table::Input) {
        let v = match p.decode(regs) {
            None => "n/a".to_string(),
            Some(v) if p.scale < 1.0 => format!("{v:.prec$} {}", p.unit, prec = (-p.scale.log10()).round() as usize),
            Some(v) if matches!(p.kind, map::Kind::F32) => format!("{v:.3} {}", p.unit),
            Some(v) => format!("{v} {}", p.unit),
        };
        out.push_str(&format!("  IR {:>2}  {:<30} {}\n", p.address, p.name, v.trim_end()));
    }
    out
}

/// Runs the simulation.
pub fn run(args: &SimulateArgs) -> Result<(), CliError> {
    let board = match &args.board {
        Some(p) => Board::load(p),
        None => Board::embedded_default(),
    }
    .map_err(|e| CliError::Input(e.to_string()))?;
    let virtual_clock = args.clock == Clock::Virtual;
    let event_interval = match (&args.frames, virtual_clock, args.interval) {
        (Some(f), true, None) if f.join("event.toml").is_file() => {
            Some(crate::synth::sequence::EventSpec::load(&f.join("event.toml")).map_err(|e| CliError::Input(e.to_string()))?.interval_s)
        }
        _ => None,
    };
    let interval_s = args.interval.or(event_interval);
    let o = Overrides { frames: args.frames.as_deref(), calib: args.calib.as_deref(), interval_s, modbus: args.modbus, once: args.once, virtual_clock };
    if let Some(d) = &args.out {
        std::fs::create_dir_all(d).map_err(|e| CliError::Input(format!("{}: {e}", d.display())))?;
    }
    let rows = std::sync::Arc::new(std::sync::Mutex::new(Vec::<EventRow>::new()));
    let sink = std::sync::Arc::clone(&rows);
    let frames = args.frames.clone();
    let bare_mm = board.measure.bare_diameter_mm;
    let keep = args.out.is_some();
    let printer = Box::new(move |r: &Report| {
        let mut out = std::io::stdout().lock();
        let _ = writeln!(out, "{}", report_line(r));
        if keep {
            let mut row = EventRow::new(r.count, r.pair.unwrap_or(""), r.time_s, r.measurement, r.alarm);
            row.loop_stale = r.loop_stale;
            if let (Some(f), Some(p)) = (&frames, r.pair) {
                if let Some((t, d, dropout)) = frame_truth(&f.join(p), bare_mm) {
                    (row.truth_t_mm, row.truth_d_mm, row.truth_dropout) = (t, d, dropout);
                }
            }
            if let Ok(mut v) = sink.lock() {
                v.push(row);
            }
        }
    });
    let mut device = start(&board, &o, printer)?;
    match device.tcp_addr() {
        Some(a) => println!("simulate: board {}, Modbus TCP serving on {a}{}", board.board.name, if args.once { "" } else { " (Ctrl-C to stop)" }),
        None => println!("simulate: board {}, Modbus TCP disabled", board.board.name),
    }
    device.wait().map_err(|e| CliError::Internal(e.to_string()))?;
    if args.once && device.tcp_addr().is_some() {
        let regs = device.read_input_registers().map_err(|e| CliError::Internal(e.to_string()))?;
        let addr = device.tcp_addr().map(|a| a.to_string()).unwrap_or_default();
        println!("modbus: input registers 0..{} read back over TCP from {addr} (FC 4, as SCADA reads them):", map::INPUT_LEN);
        print!("{}", registers_table(&regs));
    }
    let th = device.settings().current().thresholds();
    let used_interval_s = interval_s.unwrap_or(board.measure.interval_s);
    let s = device.shutdown().map_err(|e| CliError::Internal(e.to_string()))?;
    if let Some(d) = &args.out {
        let mut rows = rows.lock().map(|v| v.clone()).unwrap_or_default();
        for r in &mut rows {
            (r.warning_mm, r.alarm_mm, r.hysteresis_mm, r.interval_s) = (th.warning_mm, th.alarm_mm, th.hysteresis_mm, used_interval_s);
        }
        let csv = d.join("event.csv");
        crate::eval::event::write_csv(&csv, &rows).map_err(|e| CliError::Internal(e.to_string()))?;
        let title = args.frames.as_ref().and_then(|f| f.file_name()).map_or("event".to_string(), |n| n.to_string_lossy().into_owned());
        let png = d.join("event.png");
        crate::eval::event_plot::plot(&png, &title, &rows).map_err(|e| CliError::Internal(e.to_string()))?;
        let score = crate::eval::event_score::score(&title, &rows);
        println!("simulate: wrote {} ({} rows) and {}", csv.display(), rows.len(), png.display());
        print!("{}", crate::eval::event_score::table(std::slice::from_ref(&score)));
    }
    println!(
        "simulate: {} measurement(s), {} camera fault(s){}",
        s.measurements,
        s.camera_faults,
        s.peak_rss_bytes.map_or(String::new(), |b| format!(", peak resident memory {:.0} MB", b as f64 / 1e6))
    );
    Ok(())
}
