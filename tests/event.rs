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

/// Levels per frame from `event.csv`: frame → (alarm_level, ice_level).
fn csv_levels(path: &Path) -> Vec<(u64, u64, u64)> {
    let text = std::fs::read_to_string(path).expect("event.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let (f, a, i) = (col("frame"), col("alarm_level"), col("ice_level"));
    lines.map(|l| l.split(',').collect::<Vec<_>>()).map(|c| (c[f].parse().expect("frame"), c[a].parse().expect("alarm"), c[i].parse().expect("ice"))).collect()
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
    let levels = csv_levels(&out.join("event.csv"));
    assert_eq!(levels.len(), 29, "one row per frame");
    assert!(out.join("event.png").is_file());
    // The alarm after the true crossing at frame 16 (10.5 mm), within three intervals; warning first.
    let first = |lvl: u64| levels.iter().find(|r| r.2 >= lvl).map(|r| r.0);
    let (warn, alarm) = (first(1).expect("a warning"), first(2).expect("an alarm"));
    assert!(warn < alarm && (16..=19).contains(&alarm), "warning at {warn}, alarm at {alarm}");
    assert!(levels.iter().filter(|r| r.0 < 13).all(|r| r.1 == 0), "no level on the bare line and early growth");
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
        let row = levels.iter().find(|r| r.0 == n).unwrap_or_else(|| panic!("frame {n} not in the CSV"));
        assert_eq!((s["alarm_level"].as_u64(), s["ice_level"].as_u64()), (Some(row.1), Some(row.2)), "frame {n}: Modbus {s} vs CSV {row:?}");
    }
    let shown: Vec<String> = seen.iter().map(|s| format!("{}:{}", s["count"], s["alarm_level"])).collect();
    println!("pymodbus saw {} of 29 frames (frame:alarm_level): {}", seen.len(), shown.join(" "));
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
