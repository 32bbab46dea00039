//! Frame sources: the `FrameSource` trait and its implementations (V4L2, replay, fault injection).

pub mod faulty;
pub mod frames;
pub mod replay;
#[cfg(all(feature = "v4l", target_os = "linux"))]
pub mod v4l;

use opencv::core::Mat;
use std::path::Path;
use std::time::SystemTime;

/// What can go wrong getting a stereo pair.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// No frame arrived within the timeout.
    #[error("timeout after {ms} ms waiting for a frame")]
    Timeout {
        /// The timeout (ms).
        ms: u64,
    },
    /// The device is gone (unplugged, driver error).
    #[error("camera {device} disconnected: {message}")]
    Disconnected {
        /// Device path or name.
        device: String,
        /// What the OS said.
        message: String,
    },
    /// A frame could not be decoded.
    #[error("corrupt frame from {source_name}: {message}")]
    Corrupt {
        /// Which stream.
        source_name: String,
        /// What is wrong.
        message: String,
    },
    /// A frame has a size other than the configured one.
    #[error("frame is {width}x{height}, expected {expected_width}x{expected_height}")]
    WrongSize {
        /// Width received (px).
        width: i32,
        /// Height received (px).
        height: i32,
        /// Expected width (px).
        expected_width: i32,
        /// Expected height (px).
        expected_height: i32,
    },
    /// The left and right frames are too far apart in time.
    #[error("left and right frames {skew_ms} ms apart (tolerance {tolerance_ms} ms)")]
    Unpaired {
        /// Time between the two captures (ms).
        skew_ms: u64,
        /// Allowed (ms).
        tolerance_ms: u64,
    },
    /// A replay ran out of pairs (only with `--once`).
    #[error("end of the replayed sequence")]
    EndOfStream,
    /// The source is misconfigured (no pairs in a folder, bad path).
    #[error("{0}")]
    Config(String),
    /// OpenCV failed.
    #[error("opencv: {0}")]
    OpenCv(#[from] opencv::Error),
}

impl CaptureError {
    /// True for errors worth retrying (the camera may come back).
    pub fn is_transient(&self) -> bool {
        !matches!(self, CaptureError::EndOfStream | CaptureError::Config(_))
    }
}

/// A stereo pair, filled in place by [`FrameSource::next_into`] (buffers are reused).
#[derive(Debug)]
pub struct StereoPair {
    /// Left image, 8-bit BGR.
    pub left: Mat,
    /// Right image, 8-bit BGR.
    pub right: Mat,
    /// When the left frame was captured.
    pub t_left: SystemTime,
    /// When the right frame was captured.
    pub t_right: SystemTime,
    /// Sequence number from the source.
    pub sequence: u64,
}

impl Default for StereoPair {
    fn default() -> Self {
        StereoPair { left: Mat::default(), right: Mat::default(), t_left: SystemTime::UNIX_EPOCH, t_right: SystemTime::UNIX_EPOCH, sequence: 0 }
    }
}

/// Anything that delivers stereo pairs: a camera, a folder of stored pairs, a fault injector.
pub trait FrameSource: Send {
    /// Fills `pair` with the next stereo pair (reusing its buffers) or says why it cannot.
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError>;
    /// A short human-readable description (device paths, folder).
    fn describe(&self) -> String;
    /// Reopens the source after a failure; the default does nothing.
    fn reopen(&mut self) -> Result<(), CaptureError> {
        Ok(())
    }
    /// The calibration that belongs to the pair delivered last, when the source carries one
    /// (stored pairs with their own `calib.yml`); `None` means the board's calibration.
    fn calibration(&self) -> Option<&Path> {
        None
    }
    /// A short name of the pair delivered last (a stored pair's folder), for logs.
    fn pair_name(&self) -> Option<&str> {
        None
    }
}

impl<S: FrameSource + ?Sized> FrameSource for Box<S> {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        (**self).next_into(pair)
    }
    fn describe(&self) -> String {
        (**self).describe()
    }
    fn reopen(&mut self) -> Result<(), CaptureError> {
        (**self).reopen()
    }
    fn calibration(&self) -> Option<&Path> {
        (**self).calibration()
    }
    fn pair_name(&self) -> Option<&str> {
        (**self).pair_name()
    }
}

/// Stored pairs that report each pair's own calibration and name: [`replay::Replay`] as the
/// device loop sees it.
pub struct StoredPairs {
    replay: replay::Replay,
}

impl StoredPairs {
    /// Wraps a replay.
    pub fn new(replay: replay::Replay) -> StoredPairs {
        StoredPairs { replay }
    }

    /// The replay inside.
    pub fn replay(&self) -> &replay::Replay {
        &self.replay
    }
}

impl FrameSource for StoredPairs {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        self.replay.next_into(pair)
    }
    fn describe(&self) -> String {
        self.replay.describe()
    }
    fn calibration(&self) -> Option<&Path> {
        self.replay.current().and_then(|p| p.calib.as_deref())
    }
    fn pair_name(&self) -> Option<&str> {
        self.replay.current().map(|p| p.name.as_str())
    }
}
