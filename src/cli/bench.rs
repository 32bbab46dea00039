//! `icesight bench`: time per measurement of every method and stage on generated lab and field
//! pairs, against the floor timed in the same run and, with `--anchor`, against the Python +
//! OpenCV paper chain (`benches/paper_chain.py`, run by `tools/bench.sh`).

use super::CliError;
use crate::eval::bench::{self, spread, BenchPair, Sample, COLUMNS};
use crate::measure::MeasureConfig;
use crate::pipeline::{Match, MatchResult, Method};
use crate::synth::{render, Preset, SceneConfig};
use serde::Deserialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Arguments of `icesight bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// Scene folders are read from (and generated into, when missing) this folder.
    #[arg(long, default_value = "target/bench/scenes")]
    pub scenes: PathBuf,
    /// Lab pairs (1280×960; the issue-3 mix of clean, dim, blur, snow, pose, raw).
    #[arg(long, default_value_t = 6)]
    pub lab: usize,
    /// Field pairs (1920×1080).
    #[arg(long, default_value_t = 2)]
    pub field: usize,
    /// Methods, comma-separated [default: all].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub methods: Vec<Method>,
    /// Timed runs per (pair, method), after one warm-up.
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// OpenCV threads (`cv::setNumThreads`; the base board's 2 by default, -1 all cores).
    #[arg(long, default_value_t = 2)]
    pub threads: i32,
    /// Write everything (samples, medians, ratios, machine) as JSON here.
    #[arg(long, value_name = "FILE.json")]
    pub json: Option<PathBuf>,
    /// Results of `benches/paper_chain.py` on the same scenes: prints the ratio per stage.
    #[arg(long, value_name = "PY.json")]
    pub anchor: Option<PathBuf>,
    /// Only render the scenes that are missing (for the Python anchor) and stop.
    #[arg(long)]
    pub scenes_only: bool,
    /// Skip the peak-memory run of `icesight simulate --once` (made when `fixtures/` exists).
    #[arg(long)]
    pub no_simulate: bool,
}

/// The scenes of the benchmark: (folder name, configuration).
pub fn scene_set(lab: usize, field: usize) -> Vec<(String, SceneConfig)> {
    let mut v = crate::eval::lab_suite(lab);
    v.extend((1..=field as u64).map(|seed| (format!("field-{seed:02}"), SceneConfig::preset(Preset::Field, seed))));
    v
}

fn generate(dir: &Path, set: &[(String, SceneConfig)]) -> Result<Vec<PathBuf>, CliError> {
    let mut dirs = Vec::new();
    for (name, cfg) in set {
        let d = dir.join(name);
        if !d.join("truth.json").is_file() {
            eprintln!("bench: rendering {}", d.display());
            let scene = render(cfg).map_err(|e| CliError::Internal(e.to_string()))?;
            scene.write(&d).map_err(|e| CliError::Input(format!("{}: {e}", d.display())))?;
        }
        dirs.push(d);
    }
    Ok(dirs)
}

/// One run of the Python chain on one pair, as `paper_chain.py` writes it.
#[derive(Debug, Deserialize)]
struct AnchorRun {
    pair: String,
    stages_ms: BTreeMap<String, f64>,
    total_ms: f64,
    #[serde(default)]
    kept: Vec<[f64; 4]>,
}

#[derive(Debug, Deserialize)]
struct Anchor {
    runs: Vec<AnchorRun>,
    #[serde(default)]
    python: String,
    #[serde(default)]
    opencv: String,
}

fn median_of(samples: &[&Sample], col: &str) -> f64 {
    let i = bench::column(col).unwrap_or(0);
    spread(samples.iter().map(|s| s.ms[i]))[0]
}

fn machine() -> serde_json::Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|t| t.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|s| s.trim().to_string()));
    serde_json::json!({
        "cpu": cpu.unwrap_or_else(|| std::env::consts::ARCH.to_string()),
        "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "opencv": opencv::core::get_version_string().unwrap_or_default(),
        "opencv_threads": opencv::core::get_num_threads().unwrap_or(-1),
        "lanes": crate::device::Lanes::for_threads(opencv::core::get_num_threads().unwrap_or(-1)),
    })
}

/// Peak resident memory (MB) of `icesight simulate --once` on the bundled pairs, from its own
/// report (VmHWM), or `None` when it cannot run here.
fn simulate_peak_mb() -> Option<f64> {
    if !Path::new("fixtures").is_dir() {
        return None;
    }
    let exe = std::env::current_exe().ok()?;
    let out = std::process::Command::new(exe).args(["simulate", "--once", "--modbus", "127.0.0.1:0"]).stderr(std::process::Stdio::null()).output().ok()?;
    let text = String::from_utf8_lossy(&out.stdout);
    let line = text.lines().rev().find(|l| l.contains("peak resident memory"))?;
    line.rsplit("peak resident memory").next()?.split_whitespace().next()?.parse().ok()
}

fn fmt(v: f64) -> String {
    if !v.is_finite() {
        "-".into()
    } else if v >= 100.0 {
        format!("{v:.0}")
    } else if v >= 10.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

/// The timing table of one preset: a row per method and the floor.
fn table(samples: &[Sample], preset: &str, methods: &[Method]) -> String {
    let mut s = String::new();
    let cols = ["decode", "rectify", "preprocess", "enhance", "crop", "detect", "match", "refine", "pipeline", "measure", "chain", "chain+decode"];
    let _ = write!(s, "{:<9}", "method");
    for c in cols {
        let _ = write!(s, " {c:>9}");
    }
    let _ = writeln!(s, " {:>7} {:>6} {:>6} {:>6} {:>8}", "×floor", "kp", "kept", "prec", "|err|mm");
    let of = |m: Option<Method>| samples.iter().filter(|x| x.preset == preset && x.method == m).collect::<Vec<_>>();
    let floor = median_of(&of(None), "chain");
    for m in methods.iter().map(|m| Some(*m)).chain([None]) {
        let v = of(m);
        if v.is_empty() {
            continue;
        }
        let _ = write!(s, "{:<9}", m.map_or("floor", Method::name));
        for c in cols {
            let _ = write!(s, " {:>9}", fmt(median_of(&v, c)));
        }
        let chain = median_of(&v, "chain");
        let med = |f: &dyn Fn(&Sample) -> f64| spread(v.iter().map(|x| f(x)))[0];
        let _ = writeln!(
            s,
            " {:>7} {:>6} {:>6} {:>6} {:>8}",
            fmt(chain / floor),
            fmt(med(&|x| x.keypoints as f64)),
            fmt(med(&|x| x.kept as f64)),
            if m.is_some() { format!("{:.3}", med(&|x| x.precision)) } else { "-".into() },
            fmt(med(&|x| x.error_mm.abs())),
        );
    }
    s
}

fn enhance_table(samples: &[Sample], preset: &str, methods: &[Method]) -> String {
    let mut s = String::new();
    let subs = crate::pipeline::enhance::STAGES;
    for &m in methods {
        let v: Vec<&Sample> = samples.iter().filter(|x| x.preset == preset && x.method == Some(m)).collect();
        if v.is_empty() || median_of(&v, "enhance") <= 0.0 {
            continue;
        }
        let _ = write!(s, "  {:<9} enhance by filter (ms):", m.name());
        for c in subs {
            let _ = write!(s, " {c} {}", fmt(median_of(&v, c)));
        }
        s.push('\n');
    }
    s
}

/// The Python anchor against the same pairs: per-stage ratio (Python / icesight `paper`), and
/// the overall ratios the issue sets targets for.
fn anchor_report(anchor: &Anchor, samples: &[Sample], pairs: &[BenchPair], out: &mut serde_json::Map<String, serde_json::Value>) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "\nPython + OpenCV paper chain ({} {}) vs icesight, medians over the same pairs (ms):", anchor.python, anchor.opencv);
    let stages = ["decode", "preprocess", "msr", "clahe", "unsharp", "wavelet", "bilateral", "guided", "crop", "detect", "match", "refine"];
    let mut ratios = serde_json::Map::new();
    for preset in ["lab", "field"] {
        let names: Vec<&str> = pairs.iter().filter(|p| p.preset == preset).map(|p| p.name.as_str()).collect();
        let runs: Vec<&AnchorRun> = anchor.runs.iter().filter(|r| names.contains(&r.pair.as_str())).collect();
        if runs.is_empty() {
            continue;
        }
        let py = |k: &str| spread(runs.iter().filter_map(|r| r.stages_ms.get(k).copied()))[0];
        let py_total = spread(runs.iter().map(|r| r.total_ms))[0];
        let of = |m: Option<Method>| samples.iter().filter(|x| x.preset == preset && x.method == m).collect::<Vec<_>>();
        let paper = of(Some(Method::Paper));
        let ice = of(Some(Method::Icesight));
        let floor = median_of(&of(None), "chain");
        let _ = writeln!(s, "  {preset}: {:<10} {:>10} {:>10} {:>8}", "stage", "python", "paper", "ratio");
        for st in stages {
            let (a, b) = (py(if st == "decode" { "load" } else { st }), median_of(&paper, st));
            let _ = writeln!(s, "  {preset}: {st:<10} {:>10} {:>10} {:>8}", fmt(a), fmt(b), if b > 0.0 { format!("{:.1}×", a / b) } else { "-".into() });
        }
        let paper_total = median_of(&paper, "pipeline");
        let ice_chain = median_of(&ice, "chain");
        let ice_pipe = median_of(&ice, "pipeline");
        let prec = |v: &[&Sample]| spread(v.iter().map(|x| x.precision))[0];
        let py_prec = spread(runs.iter().filter_map(|r| pairs.iter().find(|p| p.name == r.pair).map(|p| precision_of(&r.kept, p))))[0];
        let _ = writeln!(s, "  {preset}: whole chain (decode excluded): python {} ms, icesight paper {} ms ({:.1}× faster; target ≥ 3×)", fmt(py_total), fmt(paper_total), py_total / paper_total);
        let _ = writeln!(
            s,
            "  {preset}: icesight method: chain {} ms = {:.0}× faster than python (target ≥ 100×), pipeline alone {} ms ({:.0}×); chain {:.1}× the floor ({} ms; target ≤ 8×)",
            fmt(ice_chain),
            py_total / ice_chain,
            fmt(ice_pipe),
            py_total / ice_pipe,
            ice_chain / floor,
            fmt(floor)
        );
        let _ = writeln!(s, "  {preset}: precision: python {:.3}, icesight paper {:.3}, icesight {:.3}", py_prec, prec(&paper), prec(&ice));
        ratios.insert(
            preset.into(),
            serde_json::json!({
                "python_total_ms": py_total, "paper_pipeline_ms": paper_total, "icesight_chain_ms": ice_chain, "icesight_pipeline_ms": ice_pipe, "floor_ms": floor,
                "python_over_paper": py_total / paper_total, "python_over_icesight_chain": py_total / ice_chain, "icesight_chain_over_floor": ice_chain / floor,
                "precision_python": py_prec, "precision_paper": prec(&paper), "precision_icesight": prec(&ice),
                "python_stages_ms": stages.iter().map(|st| (st.to_string(), serde_json::json!(py(if *st == "decode" { "load" } else { st })))).collect::<serde_json::Map<_, _>>(),
            }),
        );
    }
    out.insert("anchor".into(), serde_json::Value::Object(ratios));
    s
}

/// Precision of a list of kept matches (input pixels) against a pair's truth.
fn precision_of(kept: &[[f64; 4]], p: &BenchPair) -> f64 {
    let mut r = MatchResult::default();
    for (i, m) in kept.iter().enumerate() {
        r.keypoints_left.push([m[0], m[1]]);
        r.matches.push(Match { left: [m[0], m[1]], right: [m[2], m[3]], left_index: i as u32, right_index: u32::MAX, distance: 0.0, inlier: true });
    }
    p.score(&r).precision
}

/// Runs the benchmark and prints the tables.
pub fn run(args: &BenchArgs) -> Result<(), CliError> {
    opencv::core::set_num_threads(args.threads).map_err(|e| CliError::Internal(e.to_string()))?;
    let methods = if args.methods.is_empty() { Method::ALL.to_vec() } else { args.methods.clone() };
    let dirs = generate(&args.scenes, &scene_set(args.lab, args.field))?;
    if args.scenes_only {
        for d in &dirs {
            println!("{}", d.display());
        }
        return Ok(());
    }
    let pairs: Vec<BenchPair> = dirs.iter().map(|d| BenchPair::load(d)).collect::<Result<_, _>>().map_err(|e| CliError::Input(e.to_string()))?;
    let cfg = MeasureConfig::default();
    let samples = bench::run(&pairs, &methods, args.repeat.max(1), crate::device::Lanes::for_threads(args.threads), &cfg).map_err(|e| CliError::Internal(e.to_string()))?;
    let peak = crate::device::system::peak_rss_bytes().map(|b| b as f64 / 1e6);
    let sim = if args.no_simulate { None } else { simulate_peak_mb() };
    let m = machine();
    println!("icesight bench: {} pair(s), {} timed run(s) each after a warm-up, {} ({} cores), OpenCV {} with {} thread(s), {} lane(s); medians in ms", pairs.len(), args.repeat.max(1), m["cpu"].as_str().unwrap_or("?"), m["cores"], m["opencv"].as_str().unwrap_or("?"), m["opencv_threads"], m["lanes"]);
    for preset in ["lab", "field", "other"] {
        let Some(p) = pairs.iter().find(|p| p.preset == preset) else { continue };
        let (w, h) = p.size();
        println!("\n{preset} pairs ({w}×{h}):");
        print!("{}", table(&samples, preset, &methods));
        print!("{}", enhance_table(&samples, preset, &methods));
    }
    println!("\npeak resident memory: bench {} MB, simulate {}", peak.map_or("-".into(), fmt), sim.map_or("not run (no fixtures/ here)".into(), |v| format!("{} MB (target ≤ 96 MB)", fmt(v))));
    let mut json = serde_json::Map::new();
    if let Some(a) = &args.anchor {
        let text = std::fs::read_to_string(a).map_err(|e| CliError::Input(format!("{}: {e}", a.display())))?;
        let anchor: Anchor = serde_json::from_str(&text).map_err(|e| CliError::Input(format!("{}: {e}", a.display())))?;
        print!("{}", anchor_report(&anchor, &samples, &pairs, &mut json));
    }
    if let Some(path) = &args.json {
        let mut summary = Vec::new();
        for preset in ["lab", "field", "other"] {
            for m in methods.iter().map(|m| Some(*m)).chain([None]) {
                let v: Vec<&Sample> = samples.iter().filter(|x| x.preset == preset && x.method == m).collect();
                if v.is_empty() {
                    continue;
                }
                let stats: serde_json::Map<_, _> = COLUMNS.iter().enumerate().map(|(i, c)| (c.to_string(), serde_json::json!(spread(v.iter().map(|x| x.ms[i]))))).collect();
                summary.push(serde_json::json!({ "preset": preset, "method": m.map_or("floor", Method::name), "ms_median_p10_p90": stats }));
            }
        }
        json.insert("machine".into(), m);
        json.insert("repeat".into(), args.repeat.max(1).into());
        json.insert("columns".into(), serde_json::json!(COLUMNS));
        json.insert("summary".into(), summary.into());
        json.insert("samples".into(), serde_json::to_value(&samples).map_err(|e| CliError::Internal(e.to_string()))?);
        json.insert("peak_rss_mb".into(), serde_json::json!(peak));
        json.insert("simulate_peak_rss_mb".into(), serde_json::json!(sim));
        let text = serde_json::to_string_pretty(&serde_json::Value::Object(json)).map_err(|e| CliError::Internal(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| CliError::Input(format!("{}: {e}", path.display())))?;
    }
    Ok(())
}
