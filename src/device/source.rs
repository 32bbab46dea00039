//! The frame source a board asks for: stored pairs for `replay`, the V4L2 camera otherwise (opened
//! lazily, so a camera missing at boot is a fault that the loop retries, not a failed start).

use crate::board::{CameraConfig, Layout};
use crate::capture::replay::Replay;
use crate::capture::{CaptureError, FrameSource, StereoPair, StoredPairs};
use std::path::{Path, PathBuf};

/// The source and the calibrations its pairs carry (for [`super::Calibrations::load`]).
pub struct Opened {
    /// The source.
    pub source: Box<dyn FrameSource>,
    /// Per-pair calibration files (stored pairs only).
    pub pair_calibrations: Vec<PathBuf>,
}

/// Stored pairs from `dir` (looping unless `once`), with their calibrations.
pub fn stored(dir: &Path, once: bool) -> Result<Opened, CaptureError> {
    let replay = Replay::open(dir, once)?;
    let pair_calibrations = replay.pairs().iter().filter_map(|p| p.calib.clone()).collect();
    Ok(Opened { source: Box::new(OncePairs::new(StoredPairs::new(replay), once)), pair_calibrations })
}

/// The board's camera: stored pairs for `replay` (`frames` overrides the folder), V4L2 otherwise.
pub fn open(camera: &CameraConfig, frames: Option<&Path>, once: bool) -> Result<Opened, CaptureError> {
    if let Some(dir) = frames {
        return stored(dir, once);
    }
    match camera.layout {
        Layout::Replay => {
            let dir = camera.devices.first().ok_or_else(|| CaptureError::Config("camera.devices is empty".into()))?;
            stored(dir, once)
        }
        Layout::SideBySide | Layout::TwoDevices => Ok(Opened { source: Box::new(LazyCamera::new(camera.clone())), pair_calibrations: Vec::new() }),
    }
}

/// Stored pairs that end right after the last pair with `--once` (instead of one interval later).
struct OncePairs {
    inner: StoredPairs,
    once: bool,
    delivered: usize,
}

impl OncePairs {
    fn new(inner: StoredPairs, once: bool) -> OncePairs {
        OncePairs { inner, once, delivered: 0 }
    }
}

impl FrameSource for OncePairs {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        if self.once && self.delivered >= self.inner.replay().pairs().len() {
            return Err(CaptureError::EndOfStream);
        }
        self.delivered += 1;
        self.inner.next_into(pair)
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
    fn calibration(&self) -> Option<&Path> {
        self.inner.calibration()
    }
    fn pair_name(&self) -> Option<&str> {
        self.inner.pair_name()
    }
}

/// A V4L2 camera opened on first use and reopened on request.
pub struct LazyCamera {
    cfg: CameraConfig,
    #[cfg(all(feature = "v4l", target_os = "linux"))]
    cam: Option<crate::capture::v4l::V4lSource>,
}

impl LazyCamera {
    /// A camera for `cfg`, not yet opened.
    pub fn new(cfg: CameraConfig) -> LazyCamera {
        LazyCamera {
            cfg,
            #[cfg(all(feature = "v4l", target_os = "linux"))]
            cam: None,
        }
    }
}

#[cfg(all(feature = "v4l", target_os = "linux"))]
impl FrameSource for LazyCamera {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        if self.cam.is_none() {
            self.cam = Some(crate::capture::v4l::V4lSource::open(&self.cfg)?);
        }
        match self.cam.as_mut() {
            Some(c) => c.next_into(pair),
            None => Err(CaptureError::Config("camera not open".into())),
        }
    }
    fn describe(&self) -> String {
        let devs: Vec<String> = self.cfg.devices.iter().map(|p| p.display().to_string()).collect();
        format!("V4L2 {:?} {}", self.cfg.layout, devs.join(" + "))
    }
    fn reopen(&mut self) -> Result<(), CaptureError> {
        // Close first: a replugged camera may come back under the same path.
        self.cam = None;
        self.cam = Some(crate::capture::v4l::V4lSource::open(&self.cfg)?);
        Ok(())
    }
}

#[cfg(not(all(feature = "v4l", target_os = "linux")))]
impl FrameSource for LazyCamera {
    fn next_into(&mut self, _pair: &mut StereoPair) -> Result<(), CaptureError> {
        Err(CaptureError::Config(format!("layout {:?} needs the `v4l` feature on Linux", self.cfg.layout)))
    }
    fn describe(&self) -> String {
        "V4L2 (not built)".into()
    }
}
