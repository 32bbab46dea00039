//! `icesight eval`: precision, recall, F1 and time of the methods on scene folders with
//! `truth.json`; a per-pair table, the paper's Table 1 summary, `--json`, and `--plots`.

use super::match_cmd::{load_pipeline_config, parse_stage};
use super::CliError;
use crate::eval::{evaluate_dirs, EvalOptions};
use crate::pipeline::Method;
use std::path::PathBuf;

/// A method, or all of them.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MethodSet(pub Vec<Method>);

/// Parses `orb|sift|orb2|paper|icesight|general|all`, or a comma-separated list.
pub fn parse_method_set(s: &str) -> Result<MethodSet, String> {
    if s == "all" {
        return Ok(MethodSet(Method::ALL.to_vec()));
    }
    let mut v = Vec::new();
    for name in s.split(',') {
        let m = Method::ALL.into_iter().find(|m| m.name() == name.trim()).ok_or_else(|| format!("unknown method {name:?} (orb, sift, orb2, paper, icesight, general or all)"))?;
        if !v.contains(&m) {
            v.push(m);
        }
    }
    Ok(MethodSet(v))
}

/// Arguments of `icesight eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Scene folders, each with left.png, right.png, truth.json and (for rectification) calib.yml.
    #[arg(required_unless_present_any = ["events", "random"])]
    pub dirs: Vec<PathBuf>,
    /// Score icing events instead: folders written by `icesight simulate --out` (each with its
    /// event.csv): false and missed alarms, alarm delay, forecast error, camera dropouts.
    #[arg(long, num_args = 1.., value_name = "DIR", conflicts_with = "dirs")]
    pub events: Vec<PathBuf>,
    /// Evaluate the measurement (diameter against truth) instead of the key-point matches;
    /// with `--random N` on N randomized scenes rendered in memory.
    #[arg(long, requires = "random")]
    pub measure: bool,
    /// Render N randomized scenes in memory (seeds S, S+1, …) and run every key-point method on
    /// each (or `--method`), a match true within 2 px of the scene's exact correspondence: the
    /// paper's table per rig; with `--measure`, measure each instead.
    #[arg(long, value_name = "N", conflicts_with = "dirs")]
    pub random: Option<usize>,
    /// First seed of `--random`.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Only lab or only field scenes with `--random` [default: drawn per seed].
    #[arg(long, value_enum)]
    pub preset: Option<crate::synth::Preset>,
    /// With `--random`: write every wrong or invalid scene as a folder `DIR/seed-N` that
    /// `icesight measure` reads (left.png, right.png, calib.yml, truth.json, answer.json).
    #[arg(long, value_name = "DIR")]
    pub dump: Option<PathBuf>,
    /// Method, a comma-separated list, or `all` (the paper's Table 1 over every method)
    /// [default: icesight; with `--random` and no `--measure`: all].
    #[arg(long, value_parser = parse_method_set)]
    pub method: Option<MethodSet>,
    /// Folder for PNG figures: precision/recall/f1/time per pair and per method, and annotated
    /// key point / inlier images for every pair and method.
    #[arg(long, value_name = "OUT")]
    pub plots: Option<PathBuf>,
    /// Pipeline settings for the `icesight` method (TOML, a board file's `[pipeline]` section).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Switch a stage on or off for every method, e.g. `--stage msr=off` (repeatable).
    #[arg(long = "stage", value_name = "NAME=on|off")]
    pub stages: Vec<String>,
    /// Print the whole report as JSON instead of tables.
    #[arg(long)]
    pub json: bool,
}

/// Runs `icesight eval`. Pairs that fail are reported and skipped; the command fails only when
/// every pair failed.
pub fn run(args: &EvalArgs) -> Result<(), CliError> {
    if !args.events.is_empty() {
        return run_events(args);
    }
    match (args.random, args.measure) {
        (Some(count), true) => return run_random(args, count),
        (Some(count), false) => return run_random_matches(args, count),
        _ => {}
    }
    let stages = args.stages.iter().map(|s| parse_stage(s)).collect::<Result<Vec<_>, _>>()?;
    let icesight_config = args.config.as_deref().map(load_pipeline_config).transpose()?;
    let methods = args.method.as_ref().map_or_else(|| vec![Method::Icesight], |m| m.0.clone());
    let opts = EvalOptions { methods, stages, plots: args.plots.clone(), icesight_config };
    let report = evaluate_dirs(&args.dirs, &opts).map_err(|e| CliError::Input(e.to_string()))?;
    if args.json {
        let text = serde_json::to_string_pretty(&report).map_err(|e| CliError::Internal(e.to_string()))?;
        println!("{text}");
    } else {
        println!("{}", report.pair_table());
        println!("{}", report.summary_table());
        if let Some(p) = &args.plots {
            println!("figures written to {}", p.display());
        }
    }
    let failures: Vec<_> = report.failures().collect();
    for (pair, method, e) in &failures {
        eprintln!("icesight eval: {pair} ({method}): {e}");
    }
    if !report.pairs.is_empty() && failures.len() == report.pairs.len() {
        return Err(CliError::Input(format!("all {} pair runs failed", failures.len())));
    }
    Ok(())
}

/// `icesight eval --events DIR...`: one line of scores per event and the totals.
fn run_events(args: &EvalArgs) -> Result<(), CliError> {
    use crate::eval::{event, event_score};
    let mut scores = Vec::new();
    for d in &args.events {
        let rows = event::read_csv(d).map_err(|e| CliError::Input(e.to_string()))?;
        let name = d.file_name().map_or_else(|| d.display().to_string(), |n| n.to_string_lossy().into_owned());
        scores.push(event_score::score(&name, &rows));
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&scores).map_err(|e| CliError::Internal(e.to_string()))?);
    } else {
        print!("{}", event_score::table(&scores));
    }
    Ok(())
}

/// `icesight eval --measure --random N`: the table per class, the failures, or every record as
/// JSON; progress on stderr.
fn run_random(args: &EvalArgs, count: usize) -> Result<(), CliError> {
    use crate::eval::{random, random_report};
    if count == 0 {
        return Err(CliError::Input("--random needs at least one scene".into()));
    }
    let opts = random::RandomOptions { count, first_seed: args.seed, preset: args.preset, dump: args.dump.clone() };
    let t0 = std::time::Instant::now();
    let mut done = 0;
    let records = random::run_random(&opts, |r| {
        done += 1;
        let answer = if r.verdict == random::Verdict::Invalid { format!("{:?}", r.answer.reason) } else { format!("{:+.2} mm (σ {:.2})", r.error_mm, r.answer.diameter_sigma_mm) };
        eprintln!("[{done}/{count}] seed {} {}: {:?} {answer} {:?} ({:.1} s render, {:.2} s measure)", r.seed, r.class.label(), r.answer.quality, r.verdict, r.render_s, r.measure_s);
    })
    .map_err(|e| CliError::Internal(e.to_string()))?;
    let elapsed = t0.elapsed().as_secs_f64();
    if args.json {
        let doc = serde_json::json!({
            "first_seed": args.seed,
            "count": count,
            "elapsed_s": elapsed,
            "classes": crate::eval::random::Class::ALL.iter().map(|c| (c.label(), random_report::summarise(records.iter().filter(|r| r.class == *c)))).collect::<std::collections::BTreeMap<_, _>>(),
            "all": random_report::summarise(&records),
            "scenes": records,
        });
        let text = serde_json::to_string_pretty(&doc).map_err(|e| CliError::Internal(e.to_string()))?;
        println!("{text}");
    } else {
        println!("{}", random_report::table(&records));
        println!("{count} scenes from seed {} in {elapsed:.0} s ({:.1} s per scene)", args.seed, elapsed / count as f64);
        let f = random_report::failures(&records, true);
        if !f.is_empty() {
            println!("\nwrong and invalid answers (replay: icesight synth --randomize DIR --seed N):\n{f}");
        }
    }
    Ok(())
}

/// `icesight eval --random N`: every method's key-point matches on N randomized scenes, the
/// table per rig (lab, field, all), or every scene's scores as JSON; progress on stderr.
fn run_random_matches(args: &EvalArgs, count: usize) -> Result<(), CliError> {
    use crate::eval::random_match;
    if count == 0 {
        return Err(CliError::Input("--random needs at least one scene".into()));
    }
    let stages = args.stages.iter().map(|s| parse_stage(s)).collect::<Result<Vec<_>, _>>()?;
    let methods = args.method.as_ref().map_or_else(|| Method::ALL.to_vec(), |m| m.0.clone());
    let opts = random_match::MatchOptions { count, first_seed: args.seed, preset: args.preset, methods: methods.clone(), stages };
    let t0 = std::time::Instant::now();
    let mut done = 0;
    let records = random_match::run_random_matches(&opts, |r| {
        done += 1;
        let scores = r.outcomes.iter().map(|o| format!("{} {}/{} ({})", o.method.name(), o.score.tp, o.score.tp + o.score.fp, o.score.conductor_tp)).collect::<Vec<_>>().join(", ");
        eprintln!("[{done}/{count}] seed {} {}: true/judged (conductor) {scores}; {:.1} s render", r.seed, r.class.label(), r.render_s);
    })
    .map_err(|e| CliError::Internal(e.to_string()))?;
    let elapsed = t0.elapsed().as_secs_f64();
    if args.json {
        let rigs: std::collections::BTreeMap<_, _> = random_match::rigs(&records, &methods).into_iter().collect();
        let doc = serde_json::json!({
            "first_seed": args.seed,
            "count": count,
            "tolerance_px": crate::eval::TOLERANCE_PX,
            "elapsed_s": elapsed,
            "rigs": rigs,
            "scenes": records,
        });
        println!("{}", serde_json::to_string_pretty(&doc).map_err(|e| CliError::Internal(e.to_string()))?);
    } else {
        println!("{}", random_match::table(&records, &methods));
        println!("{count} scenes from seed {} in {elapsed:.0} s", args.seed);
    }
    Ok(())
}
