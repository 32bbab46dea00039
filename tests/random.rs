//! The randomized evaluation (issue 14): the verdicts, a dumped scene that `measure` reads back
//! with its exact truth, the command line's bad usage, and the hard targets on a subset.

use icesight::eval::random::{run_random, verdict, RandomOptions, Verdict};
use icesight::eval::random_report::{failures, summarise, table};
use icesight::measure::{Measurement, Quality, Reason};
use icesight::synth::{geometry, Preset, SceneConfig, Truth};
use std::process::Command;

fn answer(quality: Quality, sigma_mm: f64) -> Measurement {
    let mut m = Measurement::invalid(Reason::None);
    m.quality = quality;
    m.diameter_sigma_mm = sigma_mm;
    m
}

#[test]
fn verdicts_follow_the_issue_bounds() {
    // ok: wrong beyond max(3 mm, 3σ); degraded: wrong beyond 3σ; invalid is no number.
    assert_eq!(verdict(&answer(Quality::Ok, 0.2), 2.9), Verdict::Right);
    assert_eq!(verdict(&answer(Quality::Ok, 0.2), -3.1), Verdict::WrongOk);
    assert_eq!(verdict(&answer(Quality::Ok, 1.5), 4.4), Verdict::Right);
    assert_eq!(verdict(&answer(Quality::Ok, 1.5), 4.6), Verdict::WrongOk);
    assert_eq!(verdict(&answer(Quality::Degraded, 0.5), 1.4), Verdict::Right);
    assert_eq!(verdict(&answer(Quality::Degraded, 0.5), 1.6), Verdict::WrongDegraded);
    assert_eq!(verdict(&answer(Quality::Ok, 0.5), f64::NAN), Verdict::WrongOk);
    assert_eq!(verdict(&answer(Quality::Invalid, 0.0), f64::NAN), Verdict::Invalid);
}

#[test]
fn a_dumped_scene_carries_its_exact_truth_and_the_record_replays() {
    let dir = crate::common::scratch("random-dump");
    let seed = 7;
    let opts = RandomOptions { count: 1, first_seed: seed, preset: Some(Preset::Lab), dump: Some(dir.clone()) };
    let records = run_random(&opts, |_| {}).expect("renders and measures");
    let r = &records[0];
    let truth = geometry(&SceneConfig::random(seed, Some(Preset::Lab))).expect("geometry");
    assert_eq!(r.config, SceneConfig::random(seed, Some(Preset::Lab)), "the record's parameters replay the scene");
    assert_eq!(r.true_diameter_mm, truth.extent_m() * 1000.0);
    let s = summarise(&records);
    assert_eq!(s.scenes, 1);
    assert_eq!(s.ok + s.degraded + s.invalid, 1);
    assert!(table(&records).contains("| lab "), "{}", table(&records));
    let folder = dir.join(format!("seed-{seed}"));
    if r.verdict == Verdict::Right {
        assert!(!folder.exists(), "a right answer is not dumped");
        assert!(failures(&records, true).is_empty());
    } else {
        let back = Truth::load(&folder).expect("truth.json reads back");
        assert!((back.extent_m() - truth.extent_m()).abs() < 1e-12);
        for f in ["left.png", "right.png", "calib.yml", "answer.json"] {
            assert!(folder.join(f).is_file(), "{f} missing");
        }
    }
}

#[test]
fn bad_random_usage_exits_2() {
    let run = |args: &[&str]| Command::new(env!("CARGO_BIN_EXE_icesight")).args(args).output().expect("runs");
    // (`eval --random N` without `--measure` is the key-point table: tests/random_match.rs.)
    for args in [&["eval", "--measure"][..], &["eval", "--measure", "--random", "0"], &["eval", "--random", "0"], &["eval", "--measure", "--random", "x"]] {
        let o = run(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    }
}

/// The hard targets of issue 14 on 12 randomized scenes (six lab, six field; about two minutes
/// in release on this machine): no `ok` answer off by more than max(3 mm, 3σ), no `degraded`
/// one off by more than 3σ.
///
/// Was ignored until the verification checks landed (`src/measure/verify.rs`); with them the
/// twelve scenes give 7 ok, 2 degraded, 3 invalid and no wrong answer (32 s here).
#[test]
fn randomized_subset_has_no_wrong_answers() {
    let mut records = Vec::new();
    for preset in [Preset::Lab, Preset::Field] {
        let opts = RandomOptions { count: 6, first_seed: 1, preset: Some(preset), dump: None };
        records.extend(run_random(&opts, |r| eprintln!("{:?} seed {}: {:?} err {:+.2} mm σ {:.2} {:?} [{}] {}", r.class, r.seed, r.answer.quality, r.error_mm, r.answer.diameter_sigma_mm, r.verdict, r.stage, r.summary)).expect("renders and measures"));
    }
    eprintln!("{}", table(&records));
    let s = summarise(&records);
    assert!(s.wrong_ok == 0 && s.wrong_degraded == 0, "{} wrong ok, {} wrong degraded:\n{}", s.wrong_ok, s.wrong_degraded, failures(&records, false));
}

fn one(seed: u64) -> icesight::eval::random::SceneRecord {
    let opts = RandomOptions { count: 1, first_seed: seed, preset: None, dump: None };
    let r = run_random(&opts, |_| {}).expect("renders and measures").remove(0);
    eprintln!("seed {seed} ({}): {:?} {:?} err {:+.2} mm σ {:.2} {:?}", r.summary, r.answer.quality, r.answer.reason, r.error_mm, r.answer.diameter_sigma_mm, r.verdict);
    r
}

/// A bare stranded conductor in fog: a band between two strands fits a consistent "cylinder" in
/// both images (strands are lines on the surface), 7.4 mm of a 26.3 mm conductor. Beyond one of
/// its edges most textured windows still match at the conductor's range (more conductor), so it
/// is no outline: no number (before the majority rule: ok, −19 mm, σ 0.34). Since the outer-step
/// search reaches 31 px (it reached 13) the band's edges move out to the conductor's own
/// silhouettes and the answer is the whole conductor's: −0.66 mm `degraded`, σ 1.55 when written.
/// Either is acceptable; a number for the band between the strands is not.
#[test]
fn a_band_between_strands_is_not_the_conductor() {
    let r = one(21);
    assert!(matches!(r.verdict, Verdict::Right | Verdict::Invalid), "{:?}", r.verdict);
    assert!(r.answer.quality == Quality::Invalid || r.error_mm.abs() < 3.0, "{:+.2} mm", r.error_mm);
}
