//! OpenCV FileStorage YAML: the subset calibration files use (scalars and `!!opencv-matrix`).
//!
//! Written by hand rather than through OpenCV so that it can be fuzzed and never aborts.

use super::{CalibError, Rectification, StereoCalib};
use crate::stereo::camera::Camera;
use std::collections::BTreeMap;
use std::fmt::Write;

/// Largest matrix accepted, in elements: calibration matrices are at most 4×4 (distortion up to 1×14).
const MAX_ELEMENTS: usize = 64;

/// One top-level entry of a FileStorage file.
#[derive(Debug, Clone, PartialEq)]
pub enum Node {
    /// A number.
    Number(f64),
    /// Any other scalar, as text.
    Text(String),
    /// A dense matrix, row-major.
    Matrix {
        /// Rows.
        rows: usize,
        /// Columns.
        cols: usize,
        /// Row-major values.
        data: Vec<f64>,
    },
}

fn syntax(line: usize, message: impl Into<String>) -> CalibError {
    CalibError::Syntax { line, message: message.into() }
}

/// Parses the top level of a FileStorage YAML text into named nodes.
pub fn parse_filestorage(text: &str) -> Result<BTreeMap<String, Node>, CalibError> {
    let lines: Vec<&str> = text.lines().collect();
    if !lines.first().is_some_and(|l| l.trim_start().starts_with("%YAML")) {
        return Err(syntax(1, "not an OpenCV FileStorage file (no %YAML header)"));
    }
    let mut out = BTreeMap::new();
    let mut i = 1;
    while i < lines.len() {
        let raw = strip_comment(lines[i]);
        let lineno = i + 1;
        i += 1;
        if raw.trim().is_empty() || raw.trim() == "---" || raw.trim() == "..." {
            continue;
        }
        if raw.starts_with(' ') || raw.starts_with('\t') {
            return Err(syntax(lineno, "unexpected indented line"));
        }
        let (key, value) = raw.split_once(':').ok_or_else(|| syntax(lineno, "expected `key: value`"))?;
        let key = key.trim().to_string();
        let value = value.trim();
        if value.starts_with("!!opencv-matrix") {
            let mut fields: BTreeMap<&str, String> = BTreeMap::new();
            while i < lines.len() && (lines[i].starts_with(' ') || lines[i].starts_with('\t')) {
                let l = strip_comment(lines[i]);
                let lno = i + 1;
                i += 1;
                if l.trim().is_empty() {
                    continue;
                }
                let (k, v) = l.split_once(':').ok_or_else(|| syntax(lno, "expected `field: value` in matrix"))?;
                let k = k.trim();
                let mut v = v.trim().to_string();
                if k == "data" {
                    while !v.contains(']') {
                        let more = lines.get(i).ok_or_else(|| syntax(lno, "matrix data not closed with ]"))?;
                        i += 1;
                        v.push(' ');
                        v.push_str(strip_comment(more).trim());
                    }
                }
                match k {
                    "rows" | "cols" | "dt" | "data" => {
                        fields.insert(if k == "rows" { "rows" } else if k == "cols" { "cols" } else if k == "dt" { "dt" } else { "data" }, v);
                    }
                    other => return Err(syntax(lno, format!("unknown matrix field {other}"))),
                }
            }
            out.insert(key.clone(), parse_matrix(&key, lineno, &fields)?);
        } else if value.is_empty() {
            return Err(syntax(lineno, format!("{key} has no value (nested maps are not supported)")));
        } else {
            let unquoted = value.trim_matches('"');
            match unquoted.parse::<f64>() {
                Ok(n) => out.insert(key, Node::Number(n)),
                Err(_) => out.insert(key, Node::Text(unquoted.to_string())),
            };
        }
    }
    Ok(out)
}

fn strip_comment(line: &str) -> &str {
    match line.find('#') {
        Some(pos) => &line[..pos],
        None => line,
    }
}

fn parse_matrix(key: &str, line: usize, f: &BTreeMap<&str, String>) -> Result<Node, CalibError> {
    let dim = |name: &str| -> Result<usize, CalibError> {
        f.get(name)
            .ok_or_else(|| syntax(line, format!("{key}: matrix without {name}")))?
            .parse::<usize>()
            .map_err(|_| syntax(line, format!("{key}: {name} is not a count")))
    };
    let rows = dim("rows")?;
    let cols = dim("cols")?;
    if rows == 0 || cols == 0 || rows.saturating_mul(cols) > MAX_ELEMENTS {
        return Err(syntax(line, format!("{key}: {rows}x{cols} is not a calibration matrix")));
    }
    let dt = f.get("dt").map(String::as_str).unwrap_or("d");
    if !matches!(dt, "d" | "f" | "i" | "u" | "s" | "w" | "c") {
        return Err(syntax(line, format!("{key}: element type {dt} not supported")));
    }
    let data = f.get("data").ok_or_else(|| syntax(line, format!("{key}: matrix without data")))?;
    let inner = data.trim().strip_prefix('[').and_then(|d| d.trim_end().strip_suffix(']'));
    let inner = inner.ok_or_else(|| syntax(line, format!("{key}: data must be [ ... ]")))?;
    let mut values = Vec::with_capacity(rows * cols);
    for tok in inner.split(',').map(str::trim).filter(|t| !t.is_empty()) {
        if values.len() == MAX_ELEMENTS {
            return Err(syntax(line, format!("{key}: too many values")));
        }
        let v = match tok {
            ".nan" | ".NaN" | ".Nan" => f64::NAN,
            ".inf" | ".Inf" => f64::INFINITY,
            "-.inf" | "-.Inf" => f64::NEG_INFINITY,
            t => t.parse::<f64>().map_err(|_| syntax(line, format!("{key}: {t:?} is not a number")))?,
        };
        values.push(v);
    }
    if values.len() != rows * cols {
        return Err(syntax(line, format!("{key}: {} values for a {rows}x{cols} matrix", values.len())));
    }
    Ok(Node::Matrix { rows, cols, data: values })
}

/// A matrix node's rows, columns and values (row-major).
type MatrixRef<'a> = (usize, usize, &'a [f64]);

fn matrix<'a>(n: &'a BTreeMap<String, Node>, name: &'static str) -> Result<Option<MatrixRef<'a>>, CalibError> {
    match n.get(name) {
        None => Ok(None),
        Some(Node::Matrix { rows, cols, data }) => Ok(Some((*rows, *cols, data))),
        Some(_) => Err(CalibError::Invalid { name, message: "is not a matrix".into() }),
    }
}

fn fixed<const R: usize, const C: usize>(n: &BTreeMap<String, Node>, name: &'static str, expected: &'static str) -> Result<Option<[[f64; C]; R]>, CalibError> {
    let Some((rows, cols, data)) = matrix(n, name)? else { return Ok(None) };
    if rows != R || cols != C {
        return Err(CalibError::Shape { name, rows, cols, expected });
    }
    let mut m = [[0.0; C]; R];
    for (i, row) in m.iter_mut().enumerate() {
        row.copy_from_slice(&data[i * C..(i + 1) * C]);
    }
    Ok(Some(m))
}

fn camera(n: &BTreeMap<String, Node>, m: &'static str, d: &'static str) -> Result<Camera, CalibError> {
    let k = fixed::<3, 3>(n, m, "3x3")?.ok_or(CalibError::Missing { name: m })?;
    if k[0][1].abs() > 1e-9 || k[1][0] != 0.0 || k[2] != [0.0, 0.0, 1.0] {
        return Err(CalibError::Invalid { name: m, message: "not a camera matrix [fx 0 cx; 0 fy cy; 0 0 1]".into() });
    }
    let (rows, cols, data) = matrix(n, d)?.ok_or(CalibError::Missing { name: d })?;
    if rows.min(cols) != 1 || !matches!(rows * cols, 4 | 5 | 8 | 12 | 14) {
        return Err(CalibError::Shape { name: d, rows, cols, expected: "1x4, 1x5 (or 8, 12, 14)" });
    }
    if data.len() > 5 && data[5..].iter().any(|&v| v != 0.0) {
        return Err(CalibError::Invalid { name: d, message: "rational/thin-prism distortion terms are not supported".into() });
    }
    let mut dist = [0.0; 5];
    for (o, v) in dist.iter_mut().zip(data) {
        *o = *v;
    }
    Ok(Camera { fx: k[0][0], fy: k[1][1], cx: k[0][2], cy: k[1][2], dist })
}

impl StereoCalib {
    /// Builds and validates a calibration from parsed FileStorage nodes.
    pub fn from_nodes(n: &BTreeMap<String, Node>) -> Result<StereoCalib, CalibError> {
        let size = |name: &'static str| -> Result<u32, CalibError> {
            match n.get(name) {
                None => Ok(0),
                Some(Node::Number(v)) if *v >= 0.0 && *v <= 16384.0 && v.fract() == 0.0 => Ok(*v as u32),
                Some(_) => Err(CalibError::Invalid { name, message: "must be a whole number of pixels".into() }),
            }
        };
        let r = fixed::<3, 3>(n, "R", "3x3")?.ok_or(CalibError::Missing { name: "R" })?;
        let t = match matrix(n, "T")?.ok_or(CalibError::Missing { name: "T" })? {
            (rows, cols, data) if rows * cols == 3 && rows.min(cols) == 1 => [data[0], data[1], data[2]],
            (rows, cols, _) => return Err(CalibError::Shape { name: "T", rows, cols, expected: "3x1" }),
        };
        let rect = match (fixed::<3, 3>(n, "R1", "3x3")?, fixed::<3, 3>(n, "R2", "3x3")?, fixed::<3, 4>(n, "P1", "3x4")?, fixed::<3, 4>(n, "P2", "3x4")?, fixed::<4, 4>(n, "Q", "4x4")?) {
            (Some(r1), Some(r2), Some(p1), Some(p2), Some(q)) => Some(Rectification { r1, r2, p1, p2, q }),
            _ => None,
        };
        let calib = StereoCalib {
            width: size("image_width")?,
            height: size("image_height")?,
            left: camera(n, "M1", "D1")?,
            right: camera(n, "M2", "D2")?,
            r,
            t,
            rect,
        };
        calib.validate()?;
        Ok(calib)
    }
}

fn write_matrix(out: &mut String, name: &str, rows: usize, cols: usize, data: &[f64]) {
    let _ = writeln!(out, "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d");
    let vals: Vec<String> = data.iter().map(|v| format!("{v:?}")).collect();
    let _ = writeln!(out, "   data: [ {} ]", vals.join(", "));
}

/// Renders the single-file FileStorage form (readable by OpenCV's `FileStorage`).
pub fn to_filestorage(c: &StereoCalib) -> String {
    let mut out = String::from("%YAML:1.0\n---\n");
    if c.width > 0 {
        let _ = writeln!(out, "image_width: {}\nimage_height: {}", c.width, c.height);
    }
    for (m, d, cam) in [("M1", "D1", &c.left), ("M2", "D2", &c.right)] {
        let k = cam.k();
        let kd: Vec<f64> = (0..9).map(|i| k[(i / 3, i % 3)]).collect();
        write_matrix(&mut out, m, 3, 3, &kd);
        write_matrix(&mut out, d, 1, 5, &cam.dist);
    }
    write_matrix(&mut out, "R", 3, 3, &c.r.concat());
    write_matrix(&mut out, "T", 3, 1, &c.t);
    if let Some(r) = &c.rect {
        write_matrix(&mut out, "R1", 3, 3, &r.r1.concat());
        write_matrix(&mut out, "R2", 3, 3, &r.r2.concat());
        write_matrix(&mut out, "P1", 3, 4, &r.p1.concat());
        write_matrix(&mut out, "P2", 3, 4, &r.p2.concat());
        write_matrix(&mut out, "Q", 4, 4, &r.q.concat());
    }
    out
}
