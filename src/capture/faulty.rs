//! A fault-injecting [`FrameSource`] wrapper for tests: drops, timeouts, a camera that vanishes and
//! comes back, a corrupt JPEG, a frame of the wrong size, on a deterministic schedule.

use super::frames::decode_mjpeg;
use super::{CaptureError, FrameSource, StereoPair};
use opencv::core::Size;
use opencv::prelude::*;
use std::path::Path;
use std::time::Duration;

/// One injected fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The pair is lost: the inner pair is read and thrown away, the next one is delivered.
    Drop,
    /// No frame: waits `ms` (as a real camera timeout would), then reports a timeout.
    Timeout {
        /// How long the call blocks (ms).
        ms: u64,
    },
    /// The camera disappears: this call and the next `attempts - 1` calls of `next_into` or
    /// `reopen` fail with `Disconnected`; then `reopen` works again.
    Vanish {
        /// Failed calls before the camera is back.
        attempts: u32,
    },
    /// The left frame arrives as a JPEG with a destroyed header and goes through the real MJPEG
    /// decoder.
    CorruptJpeg,
    /// The pair arrives at another size (the left eye resized), unchecked by the source.
    WrongSize {
        /// Width delivered (px).
        width: i32,
        /// Height delivered (px).
        height: i32,
    },
}

/// When each fault happens: `(call, fault)` with `call` counting `next_into` calls from 0.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Schedule {
    entries: Vec<(u64, Fault)>,
}

impl Schedule {
    /// An empty schedule (a transparent wrapper).
    pub fn new() -> Schedule {
        Schedule::default()
    }

    /// Adds `fault` at the `call`-th `next_into` (0-based).
    pub fn at(mut self, call: u64, fault: Fault) -> Schedule {
        self.entries.push((call, fault));
        self.entries.sort_by_key(|e| e.0);
        self
    }

    /// Adds `fault` at every `period`-th call starting at `first`, up to `until` (exclusive).
    pub fn every(mut self, first: u64, period: u64, until: u64, fault: Fault) -> Schedule {
        let mut c = first;
        while c < until && period > 0 {
            self.entries.push((c, fault));
            c += period;
        }
        self.entries.sort_by_key(|e| e.0);
        self
    }

    fn fault_at(&self, call: u64) -> Option<Fault> {
        self.entries.iter().find(|e| e.0 == call).map(|e| e.1)
    }
}

/// Counts of what was injected (for test assertions).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Injected {
    /// `next_into` calls seen.
    pub calls: u64,
    /// Faults injected (a vanish counts once).
    pub faults: u64,
    /// Calls failed because the camera was gone.
    pub vanished_calls: u64,
}

/// Wraps a source and injects the scheduled faults.
pub struct Faulty<S: FrameSource> {
    inner: S,
    schedule: Schedule,
    vanished_left: u32,
    injected: Injected,
    jpeg: Vec<u8>,
}

impl<S: FrameSource> Faulty<S> {
    /// `inner` with `schedule`.
    pub fn new(inner: S, schedule: Schedule) -> Faulty<S> {
        Faulty { inner, schedule, vanished_left: 0, injected: Injected::default(), jpeg: Vec::new() }
    }

    /// What has been injected so far.
    pub fn injected(&self) -> Injected {
        self.injected
    }

    /// True while a vanished camera is still gone.
    pub fn vanished(&self) -> bool {
        self.vanished_left > 0
    }

    fn gone(&mut self) -> CaptureError {
        self.vanished_left = self.vanished_left.saturating_sub(1);
        self.injected.vanished_calls += 1;
        CaptureError::Disconnected { device: "faulty".into(), message: "injected: device vanished".into() }
    }
}

impl<S: FrameSource> FrameSource for Faulty<S> {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        let call = self.injected.calls;
        self.injected.calls += 1;
        if self.vanished_left > 0 {
            return Err(self.gone());
        }
        let Some(fault) = self.schedule.fault_at(call) else {
            return self.inner.next_into(pair);
        };
        self.injected.faults += 1;
        match fault {
            Fault::Drop => {
                self.inner.next_into(pair)?;
                self.inner.next_into(pair)
            }
            Fault::Timeout { ms } => {
                std::thread::sleep(Duration::from_millis(ms));
                Err(CaptureError::Timeout { ms })
            }
            Fault::Vanish { attempts } => {
                self.vanished_left = attempts.max(1);
                Err(self.gone())
            }
            Fault::CorruptJpeg => {
                self.inner.next_into(pair)?;
                crate::image::encode_jpeg(&pair.left, 95, &mut self.jpeg).map_err(|e| CaptureError::Corrupt { source_name: "faulty".into(), message: e.to_string() })?;
                let n = self.jpeg.len().min(16);
                self.jpeg[..n].fill(0);
                let (w, h) = (pair.left.cols().max(0) as u32, pair.left.rows().max(0) as u32);
                decode_mjpeg(&self.jpeg, w, h, &mut pair.left, "faulty")
            }
            Fault::WrongSize { width, height } => {
                self.inner.next_into(pair)?;
                let src = pair.left.try_clone()?;
                opencv::imgproc::resize(&src, &mut pair.left, Size::new(width.max(1), height.max(1)), 0.0, 0.0, opencv::imgproc::INTER_NEAREST)?;
                Ok(())
            }
        }
    }

    fn describe(&self) -> String {
        format!("faulty({})", self.inner.describe())
    }

    fn reopen(&mut self) -> Result<(), CaptureError> {
        if self.vanished_left > 0 {
            return Err(self.gone());
        }
        self.inner.reopen()
    }

    fn calibration(&self) -> Option<&Path> {
        self.inner.calibration()
    }

    fn pair_name(&self) -> Option<&str> {
        self.inner.pair_name()
    }
}
