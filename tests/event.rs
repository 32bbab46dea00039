//! Issue 15 end to end: an icing event rendered by `icesight synth --sequence`, replayed by
//! `icesight simulate --clock virtual` through the real device loop and Modbus server, watched
//! by a real client (pymodbus) as it unfolds, and scored against its truth; bad event files.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn icesight() -> Command {
    Command::new(env!("CARGO_BIN_EXE_icesight"))
}

fn python() -> String {
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python");
    std::env::var("ICESIGHT_PYTHON").unwrap_or_else(|_| if venv.exists() { venv.display().to_string() } else { "python3".into() })
}

/// One row of `event.csv` as the test reads it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Row {
    frame: u64,
    alarm_level: u64,
    ice_level: u64,
    fault_code: u64,
    loop_stale: bool,
    dropout: bool,
    time_s: f64,
}

/// The rows of `event.csv`.
fn csv_rows(path: &Path) -> Vec<Row> {
    let text = std::fs::read_to_string(path).expect("event.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let (f, a, i, c, s, d, t) = (col("frame"), col("alarm_level"), col("ice_level"), col("fault_code"), col("loop_stale"), col("truth_dropout"), col("time_s"));
    let int = |v: &str| v.parse::<u64>().expect("an integer");
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .map(|v| Row { frame: int(v[f]), alarm_level: int(v[a]), ice_level: int(v[i]), fault_code: int(v[c]), loop_stale: v[s] == "1", dropout: v[d] == "1", time_s: v[t].parse().expect("time") })
        .collect()
}

#[test]
fn a_short_event_unfolds_over_modbus_as_the_csv_says() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let dir = crate::common::scratch("event-ci");
    let frames = dir.join("frames");
    let o = icesight().arg("synth").arg("--sequence").arg(root.join("fixtures/events/ci-short.toml")).arg(&frames).output().expect("synth runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = dir.join("run");
    let mut sim = icesight()
        .args(["simulate", "--clock", "virtual", "--once", "--modbus", "127.0.0.1:0", "--frames"])
        .arg(&frames)
        .arg("--calib")
        .arg(frames.join("calib.yml"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("simulate starts");
    let mut lines = BufReader::new(sim.stdout.take().expect("stdout")).lines();
    let addr = lines
        .by_ref()
        .map_while(Result::ok)
        .find_map(|l| l.split("Modbus TCP serving on ").nth(1).map(|a| a.split_whitespace().next().unwrap_or("").to_string()))
        .expect("the serving line");
    let (host, port) = addr.rsplit_once(':').expect("host:port");
    let watcher = Command::new(python()).arg(root.join("tests/clients/event_watch.py")).args([host, port, "90"]).output();
    let rest: Vec<String> = lines.map_while(Result::ok).collect();
    let status = sim.wait().expect("simulate ends");
    assert!(status.success(), "simulate failed: {}", rest.join("\n"));
    let summary = rest.iter().find(|l| l.starts_with("total:")).cloned().unwrap_or_default();
    println!("{summary}");
    assert!(summary.contains("0 false-alarm frames") && summary.contains("0 of 1 alarm crossings missed"), "{summary}");
    assert!(summary.contains("dropouts 1/1 shown as fault and loop_stale with the level kept"), "{summary}");
    let rows = csv_rows(&out.join("event.csv"));
    assert_eq!(rows.len(), 29, "one row per frame");
    assert!(out.join("event.png").is_file());
    // The alarm after the true crossing at frame 16 (10.5 mm), within three intervals; warning first.
    let first = |lvl: u64| rows.iter().find(|r| r.ice_level >= lvl).map(|r| r.frame);
    let (warn, alarm) = (first(1).expect("a warning"), first(2).expect("an alarm"));
    assert!(warn < alarm && (16..=19).contains(&alarm), "warning at {warn}, alarm at {alarm}");
    // No warning or alarm on the bare line and early growth. Since the blur-and-shading term of
    // each silhouette (2026-12-19) the bare and early-growth answers are right (−1.3 to −0.5 mm) but
    // `degraded` with σ 1.5–2.4 mm (f4606d3; 1.6–4.9 mm before it), those above the gate refused:
    // after two such frames the box says "stale" (fault 3, frames 8–9 here) rather than a level,
    // which is allowed here; a warning is not.
    assert!(rows.iter().filter(|r| r.frame < 13).all(|r| r.ice_level == 0 && (r.alarm_level == 0 || (r.alarm_level == 3 && r.fault_code == 3))), "no level on the bare line and early growth");
    // The camera lost for an hour on the plateau (frames 22-27, 1-based): fault (camera) on each,
    // loop_stale once 2 x 600 + 30 s passed without a frame, the alarm neither cleared nor rose.
    let lost: Vec<&Row> = rows.iter().filter(|r| r.dropout).collect();
    assert_eq!(lost.iter().map(|r| r.frame).collect::<Vec<_>>(), (22..=27).collect::<Vec<_>>());
    let before = rows.iter().rev().find(|r| r.frame < 22).copied().expect("a frame before");
    for r in &lost {
        assert_eq!((r.alarm_level, r.fault_code, r.ice_level), (3, 1, before.ice_level), "frame {}: fault, camera, level kept", r.frame);
        assert_eq!(r.loop_stale, r.time_s - before.time_s > 1230.0, "frame {}: loop_stale after 2 x 600 + 30 s", r.frame);
    }
    assert!(lost.iter().filter(|r| r.loop_stale).count() == 4, "loop_stale on the last four lost intervals");
    assert!(rows.iter().filter(|r| r.frame > 27).all(|r| r.ice_level == 2 && !r.loop_stale && r.fault_code == 0), "after: alarm kept, fresh data");
    // What the client saw, frame by frame, is what the loop recorded.
    let w = match watcher {
        Ok(w) if w.status.code() == Some(77) => {
            println!("SKIP (client part): {}", String::from_utf8_lossy(&w.stdout).trim());
            return;
        }
        Ok(w) => w,
        Err(e) => {
            println!("SKIP (client part): {} not runnable: {e}", python());
            return;
        }
    };
    let seen: Vec<serde_json::Value> = String::from_utf8_lossy(&w.stdout).lines().filter_map(|l| serde_json::from_str(l).ok()).collect();
    assert!(w.status.success() && !seen.is_empty(), "watcher: {} {}", String::from_utf8_lossy(&w.stdout), String::from_utf8_lossy(&w.stderr));
    for s in &seen {
        let n = s["count"].as_u64().expect("count");
        let row = rows.iter().find(|r| r.frame == n).unwrap_or_else(|| panic!("frame {n} not in the CSV"));
        let got = (s["alarm_level"].as_u64(), s["ice_level"].as_u64(), s["fault_code"].as_u64(), s["loop_stale"].as_bool());
        assert_eq!(got, (Some(row.alarm_level), Some(row.ice_level), Some(row.fault_code), Some(row.loop_stale)), "frame {n}: Modbus {s} vs CSV {row:?}");
    }
    let shown: Vec<String> = seen.iter().map(|s| format!("{}:{}{}", s["count"], s["alarm_level"], if s["loop_stale"].as_bool() == Some(true) { "s" } else { "" })).collect();
    println!("pymodbus saw {} of 29 frames (frame:alarm_level, s = loop_stale): {}", seen.len(), shown.join(" "));
}

#[test]
fn bad_event_files_exit_2_naming_the_problem() {
    let dir = crate::common::scratch("event-bad");
    for (name, text, needle) in [
        ("unknown.toml", "name = \"x\"\npreset = \"lab\"\ninterval_s = 300\nwind_speed = 3\n[[profile]]\nkind = \"bare\"\nhours = 1\n", "wind_speed"),
        ("rate.toml", "name = \"x\"\npreset = \"lab\"\ninterval_s = 300\n[[profile]]\nkind = \"growth\"\nhours = 1\nrate_mm_per_h = 99\n", "rate_mm_per_h"),
        ("empty.toml", "name = \"x\"\npreset = \"lab\"\ninterval_s = 300\nprofile = []\n", "profile"),
        ("syntax.toml", "name = \n", "syntax.toml"),
    ] {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write");
        let o = icesight().arg("synth").arg("--sequence").arg(&p).arg(dir.join("out")).output().expect("runs");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{name}: {err}");
        assert!(err.contains(needle), "{name}: {err}");
    }
    let o = icesight().args(["eval", "--events"]).arg(dir.join("nowhere")).output().expect("runs");
    assert_eq!(o.status.code(), Some(2));
}
