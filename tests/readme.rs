//! The README shows what the code does: the register map is generated, and this test fails when
//! the two drift apart (run with ICESIGHT_WRITE_README=1 to regenerate the section).

const START: &str = "<!-- register-map:start (generated from src/modbus/points.rs; see tests/readme.rs) -->";
const END: &str = "<!-- register-map:end -->";

#[test]
fn readme_register_map_matches_the_code() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md");
    let readme = std::fs::read_to_string(&path).expect("README.md");
    let map = icesight::modbus::markdown();
    let (Some(a), Some(b)) = (readme.find(START), readme.find(END)) else { panic!("README.md lacks the register-map markers") };
    let current = readme[a + START.len()..b].trim();
    if std::env::var_os("ICESIGHT_WRITE_README").is_some() {
        let new = format!("{}{START}\n\n{}\n\n{}", &readme[..a], map.trim(), &readme[b..]);
        std::fs::write(&path, new).expect("write README.md");
        return;
    }
    assert_eq!(current, map.trim(), "README.md register map differs from the code: run ICESIGHT_WRITE_README=1 cargo test --release --test tests readme");
}
