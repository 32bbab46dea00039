//! Replay of stored pairs from a folder: the simulation mode's camera, through the same loop.

use super::{CaptureError, FrameSource, StereoPair};
use crate::image::{self, Mode};
use opencv::core::Mat;
use opencv::prelude::*;
use std::path::{Path, PathBuf};
use std::time::SystemTime;

/// One stored pair: its two image files and, if present, a calibration beside them.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredPair {
    /// Left image file.
    pub left: PathBuf,
    /// Right image file.
    pub right: PathBuf,
    /// `calib.yml` in the pair's folder, if there is one.
    pub calib: Option<PathBuf>,
    /// A short name (folder or file stem) for logs.
    pub name: String,
}

/// Finds the pairs under `dir`: a folder with `left.png`/`right.png`, a folder of such folders
/// (name order), or `left_*.png` / `right_*.png` files paired by suffix.
pub fn discover(dir: &Path) -> Result<Vec<StoredPair>, CaptureError> {
    let err = |m: String| CaptureError::Config(format!("{}: {m}", dir.display()));
    if !dir.is_dir() {
        return Err(err("not a folder".into()));
    }
    let single = |d: &Path| -> Option<StoredPair> {
        let (l, r) = (d.join("left.png"), d.join("right.png"));
        (l.is_file() && r.is_file()).then(|| StoredPair {
            left: l,
            right: r,
            calib: Some(d.join("calib.yml")).filter(|c| c.is_file()),
            name: d.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
        })
    };
    if let Some(p) = single(dir) {
        return Ok(vec![p]);
    }
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir).map_err(|e| err(e.to_string()))?.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    let mut pairs: Vec<StoredPair> = entries.iter().filter(|p| p.is_dir()).filter_map(|d| single(d)).collect();
    if pairs.is_empty() {
        for l in entries.iter().filter(|p| p.is_file()) {
            let Some(name) = l.file_name().and_then(|n| n.to_str()) else { continue };
            if let Some(suffix) = name.strip_prefix("left_") {
                let r = dir.join(format!("right_{suffix}"));
                if r.is_file() {
                    let calib = Some(dir.join("calib.yml")).filter(|c| c.is_file());
                    pairs.push(StoredPair { left: l.clone(), right: r, calib, name: suffix.rsplit_once('.').map_or(suffix, |s| s.0).to_string() });
                }
            }
        }
    }
    if pairs.is_empty() {
        return Err(err("no stereo pairs (left.png + right.png, folders of them, or left_*/right_* files)".into()));
    }
    Ok(pairs)
}

/// Replays stored pairs in order, looping unless `once`.
pub struct Replay {
    pairs: Vec<StoredPair>,
    next: usize,
    once: bool,
    sequence: u64,
    bytes: Vec<u8>,
    /// The PNG decoder's buffers, kept so that a steady-state replay allocates nothing.
    decoder: image::Decoder,
    current: Option<usize>,
}

impl Replay {
    /// A replay of the pairs found under `dir`.
    pub fn open(dir: &Path, once: bool) -> Result<Replay, CaptureError> {
        Ok(Replay::from_pairs(discover(dir)?, once))
    }

    /// A replay of an explicit list of pairs.
    pub fn from_pairs(pairs: Vec<StoredPair>, once: bool) -> Replay {
        Replay { pairs, next: 0, once, sequence: 0, bytes: Vec::new(), decoder: image::Decoder::new(), current: None }
    }

    /// The pair delivered last.
    pub fn current(&self) -> Option<&StoredPair> {
        self.current.and_then(|i| self.pairs.get(i))
    }

    /// The pairs, in replay order.
    pub fn pairs(&self) -> &[StoredPair] {
        &self.pairs
    }

    fn decode(decoder: &mut image::Decoder, bytes: &mut Vec<u8>, path: &Path, out: &mut Mat) -> Result<(), CaptureError> {
        let corrupt = |m: String| CaptureError::Corrupt { source_name: path.display().to_string(), message: m };
        bytes.clear();
        use std::io::Read;
        let mut f = std::fs::File::open(path).map_err(|e| corrupt(e.to_string()))?;
        f.read_to_end(bytes).map_err(|e| corrupt(e.to_string()))?;
        image::decode_with(decoder, bytes, Mode::Colour, out).map_err(|e| corrupt(e.to_string()))
    }
}

impl FrameSource for Replay {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        if self.next >= self.pairs.len() {
            if self.once || self.pairs.is_empty() {
                return Err(CaptureError::EndOfStream);
            }
            self.next = 0;
        }
        let i = self.next;
        self.next += 1;
        self.current = Some(i);
        let p = &self.pairs[i];
        Self::decode(&mut self.decoder, &mut self.bytes, &p.left, &mut pair.left)?;
        pair.t_left = SystemTime::now();
        Self::decode(&mut self.decoder, &mut self.bytes, &p.right, &mut pair.right)?;
        pair.t_right = SystemTime::now();
        if pair.left.size()? != pair.right.size()? {
            return Err(CaptureError::WrongSize { width: pair.right.cols(), height: pair.right.rows(), expected_width: pair.left.cols(), expected_height: pair.left.rows() });
        }
        self.sequence += 1;
        pair.sequence = self.sequence;
        Ok(())
    }

    fn describe(&self) -> String {
        format!("replay of {} stored pair(s){}", self.pairs.len(), if self.once { ", once" } else { ", looping" })
    }
}
