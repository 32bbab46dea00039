//! The cross-build files agree with each other: cross.toml (untestable here, no Docker) links the
//! same OpenCV libraries as the tested tools/cross-build.sh, and the script is valid shell.

use std::path::Path;

fn read(rel: &str) -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The value after `OPENCV_LINK_LIBS=` in a text, up to the closing quote.
fn link_libs(text: &str) -> Vec<String> {
    text.match_indices("OPENCV_LINK_LIBS=")
        .map(|(i, m)| {
            let rest = &text[i + m.len()..];
            let rest = rest.trim_start_matches('"');
            rest[..rest.find(['"', '\n']).unwrap_or(rest.len())].to_string()
        })
        .collect()
}

#[test]
fn cross_toml_parses_and_names_both_targets() {
    let t: toml::Table = read("cross.toml").parse().expect("cross.toml is TOML");
    for target in ["aarch64-unknown-linux-gnu", "armv7-unknown-linux-gnueabihf"] {
        let pre = t["target"][target]["pre-build"].as_array().expect("pre-build");
        let all: Vec<&str> = pre.iter().filter_map(|v| v.as_str()).collect();
        assert!(all.iter().any(|c| c.contains("dpkg --add-architecture $CROSS_DEB_ARCH")), "{target}");
        assert!(all.iter().any(|c| c.contains("libopencv-dev:$CROSS_DEB_ARCH") && c.contains("libclang-dev")), "{target}");
    }
}

#[test]
fn cross_toml_links_what_the_tested_script_links() {
    let script = link_libs(&read("tools/cross-build.sh"));
    let cross = link_libs(&read("cross.toml"));
    assert_eq!(script.len(), 1, "{script:?}");
    assert_eq!(cross.len(), 2, "{cross:?}");
    assert!(cross.iter().all(|c| *c == script[0]), "cross.toml {cross:?} vs script {script:?}");
}

#[test]
fn scripts_are_valid_shell() {
    for s in ["tools/cross-build.sh", "tools/sysroot.sh"] {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(s);
        match std::process::Command::new("bash").arg("-n").arg(&path).status() {
            Ok(st) => assert!(st.success(), "bash -n {s}"),
            Err(e) => eprintln!("bash not available, {s} not checked: {e}"),
        }
    }
}
