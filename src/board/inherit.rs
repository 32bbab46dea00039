//! Loading a board with what it inherits: the chain of files, the recursive merge, and where in
//! which file a bad key stands.

use super::*;

/// Reads the board file and its inherit chain: `(path, table without "inherit")`, board first.
pub(super) fn load_chain(path: &Path, read: Reader<'_>) -> Result<Vec<(PathBuf, toml::Table)>, BoardError> {
    let mut chain: Vec<(PathBuf, toml::Table)> = Vec::new();
    let mut seen: Vec<PathBuf> = Vec::new();
    let mut next = Some(path.to_path_buf());
    while let Some(p) = next.take() {
        let id = identity(&p);
        if seen.contains(&id) {
            let mut names: Vec<String> = chain.iter().map(|(q, _)| q.display().to_string()).collect();
            names.push(p.display().to_string());
            let from = chain.last().map_or_else(|| p.clone(), |(q, _)| q.clone());
            return Err(BoardError::InheritCycle { path: from, chain: names.join(" -> ") });
        }
        if chain.len() == MAX_INHERIT_DEPTH {
            let from = chain.last().map_or_else(|| p.clone(), |(q, _)| q.clone());
            return Err(BoardError::InheritDepth { path: from, limit: MAX_INHERIT_DEPTH });
        }
        let text = read(&p)?;
        let mut table: toml::Table = text.parse().map_err(|e: toml::de::Error| BoardError::Syntax { path: p.clone(), message: e.to_string().trim().to_string() })?;
        resolve_paths(&mut table, &folder_of(&p));
        match table.remove("inherit") {
            None => {}
            Some(toml::Value::String(rel)) => {
                let dir = p.parent().unwrap_or(Path::new(""));
                next = Some(dir.join(rel));
            }
            Some(_) => return Err(BoardError::InheritNotString { path: p }),
        }
        seen.push(id);
        chain.push((p, table));
    }
    Ok(chain)
}

/// A path's identity for cycle detection: canonical when the file exists, lexical otherwise.
pub(super) fn identity(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| lexical(p))
}

/// `p` with `.` dropped and `dir/..` folded, without asking the file system.
fn lexical(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if out.file_name().is_some() => {
                out.pop();
            }
            other => out.push(other.as_os_str()),
        }
    }
    out
}

/// The folder a board file's relative paths resolve against: the file's own; for the built-in
/// board, `boards/` under the working directory (as if it were the repository's `boards/sim.toml`).
fn folder_of(file: &Path) -> PathBuf {
    let dir = file.parent().unwrap_or(Path::new(""));
    dir.strip_prefix(BUILT_IN).map(Path::to_path_buf).unwrap_or_else(|_| dir.to_path_buf())
}

/// The name the built-in board files go by (`<built-in>/boards/sim.toml`).
pub(super) const BUILT_IN: &str = "<built-in>";

/// Rewrites the relative paths a board file holds (`[paths]` and `[camera] devices`) against
/// `dir`, the folder of that file, so that a board means the same files from any working
/// directory, and a base file's paths stay its own when another file inherits them.
fn resolve_paths(table: &mut toml::Table, dir: &Path) {
    let fix = |v: &mut toml::Value| {
        if let toml::Value::String(s) = v {
            let p = Path::new(s.as_str());
            if p.is_relative() && !s.is_empty() {
                *s = lexical(&dir.join(p)).to_string_lossy().into_owned();
            }
        }
    };
    if let Some(toml::Value::Table(paths)) = table.get_mut("paths") {
        for key in ["calibration", "settings", "diagnostics_dir"] {
            if let Some(v) = paths.get_mut(key) {
                fix(v);
            }
        }
    }
    if let Some(toml::Value::Table(camera)) = table.get_mut("camera") {
        if let Some(toml::Value::Array(devices)) = camera.get_mut("devices") {
            devices.iter_mut().for_each(fix);
        }
    }
}

/// Merges `over` into `base`: tables recursively, anything else replaced.
pub(super) fn merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// The dotted key (or table) a deserialization error is about. A table carries no positions, so
/// the merged document is printed and deserialized once more from text, whose error has a span;
/// the key is read off the line the span starts on and the table header above it.
pub(super) fn key_at_error(merged: &toml::Table) -> Option<String> {
    let text = toml::to_string(merged).ok()?;
    let span = toml::from_str::<Board>(&text).err()?.span()?;
    let before = text.get(..span.start)?;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next()?.trim();
    let header = |l: &str| l.trim().trim_start_matches('[').trim_end_matches(']').trim().to_string();
    if line.starts_with('[') {
        return Some(header(line));
    }
    let key = line.split_once('=')?.0.trim();
    match before[..line_start].lines().rev().find(|l| l.starts_with('[')) {
        Some(h) => Some(format!("{}.{key}", header(h))),
        None => Some(key.to_string()),
    }
}

/// The field name of serde's "unknown field `x`, expected one of `a`, `b`" message, and the
/// expected names.
pub(super) fn unknown_field(message: &str) -> Option<(&str, Vec<&str>)> {
    let rest = message.split_once("unknown field `")?.1;
    let (name, tail) = rest.split_once('`')?;
    let expected = tail.split('`').skip(1).step_by(2).collect();
    Some((name, expected))
}

/// The file of the chain (board first) holding the unknown key `name`, with its dotted path. When
/// several tables hold a key of that name, the one whose other keys are all among `expected` (the
/// struct serde was filling) is preferred.
pub(super) fn locate_key(chain: &[(PathBuf, toml::Table)], name: &str, expected: &[&str]) -> Option<(PathBuf, String)> {
    fn find(prefix: &str, t: &toml::Table, name: &str, out: &mut Vec<(String, bool)>, expected: &[&str]) {
        if t.contains_key(name) {
            let fits = t.keys().all(|k| k == name || expected.contains(&k.as_str()));
            out.push((if prefix.is_empty() { name.to_string() } else { format!("{prefix}.{name}") }, fits));
        }
        for (k, v) in t {
            // The raw sections may hold any key; an unknown key is never inside them.
            if prefix.is_empty() && matches!(k.as_str(), "alarm" | "modbus" | "pipeline") {
                continue;
            }
            if let toml::Value::Table(sub) = v {
                let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                find(&key, sub, name, out, expected);
            }
        }
    }
    let mut found: Vec<(PathBuf, String, bool)> = Vec::new();
    for (p, t) in chain {
        let mut out = Vec::new();
        find("", t, name, &mut out, expected);
        found.extend(out.into_iter().map(|(k, fits)| (p.clone(), k, fits)));
    }
    let best = found.iter().position(|f| f.2).unwrap_or(0);
    found.into_iter().nth(best).map(|(p, k, _)| (p, k))
}
