//! V4L2 capture (Linux, `v4l` feature): memory-mapped streaming from one side-by-side device or two
//! devices paired by timestamp; the logic above the ioctls lives in [`super::frames`].

use super::frames::{self, check_applied, decode_mjpeg, decode_yuyv, negotiate, plan_controls, ControlOffer, FormatOffer, Negotiated, SizeOffer};
use super::{CaptureError, FrameSource, StereoPair};
use crate::board::{CameraConfig, Layout, PixelFormat};
use opencv::core::Mat;
use std::io;
use std::path::PathBuf;
use std::time::{Duration, SystemTime};
use v4l::buffer::Type;
use v4l::io::mmap::Stream;
use v4l::io::traits::{CaptureStream, Stream as _};
use v4l::video::capture::Parameters;
use v4l::video::Capture;
use v4l::{Device, Format, FourCC};

/// Memory-mapped buffers per device: enough for the driver to keep filling while one is decoded.
pub const BUFFERS_PER_DEVICE: u32 = 4;

/// Linux `ENODEV`: the device was unplugged.
const ENODEV: i32 = 19;

/// One opened device and its stream.
struct Eye {
    path: PathBuf,
    stream: Option<Stream<'static>>,
    format: Negotiated,
    stride: u32,
}

fn disconnected(path: &std::path::Path, e: &io::Error) -> CaptureError {
    CaptureError::Disconnected { device: path.display().to_string(), message: e.to_string() }
}

/// What a device offers: formats and their frame sizes.
fn offers(dev: &Device) -> io::Result<Vec<FormatOffer>> {
    let mut out = Vec::new();
    for f in dev.enum_formats()? {
        let sizes = dev
            .enum_framesizes(f.fourcc)?
            .into_iter()
            .map(|s| match s.size {
                v4l::framesize::FrameSizeEnum::Discrete(d) => SizeOffer::Discrete { width: d.width, height: d.height },
                v4l::framesize::FrameSizeEnum::Stepwise(s) => SizeOffer::Stepwise {
                    min_width: s.min_width,
                    max_width: s.max_width,
                    step_width: s.step_width,
                    min_height: s.min_height,
                    max_height: s.max_height,
                    step_height: s.step_height,
                },
            })
            .collect();
        out.push(FormatOffer { fourcc: f.fourcc.repr, sizes });
    }
    Ok(out)
}

impl Eye {
    fn open(path: &std::path::Path, cfg: &CameraConfig) -> Result<Eye, CaptureError> {
        let dev = Device::with_path(path).map_err(|e| disconnected(path, &e))?;
        let offered = offers(&dev).map_err(|e| disconnected(path, &e))?;
        let format = negotiate(&offered, cfg.pixel_format, cfg.width, cfg.height)?;
        if format.fallback {
            tracing::warn!(device = %path.display(), "board format {:?} not offered at {}x{}; using {:?}", cfg.pixel_format, cfg.width, cfg.height, format.pixel_format);
        }
        let asked = Format::new(format.width, format.height, FourCC::new(&frames::fourcc_of(format.pixel_format)));
        let applied = dev.set_format(&asked).map_err(|e| disconnected(path, &e))?;
        check_applied(&format, applied.fourcc.repr, applied.width, applied.height)?;
        if let Err(e) = dev.set_params(&Parameters::with_fps(cfg.fps)) {
            tracing::warn!(device = %path.display(), "cannot set {} frames/s: {e}", cfg.fps);
        }
        let controls: Vec<ControlOffer> = match dev.query_controls() {
            Ok(list) => list.iter().map(|c| ControlOffer { id: c.id, minimum: c.minimum, maximum: c.maximum }).collect(),
            Err(e) => {
                tracing::warn!(device = %path.display(), "cannot list controls: {e}");
                Vec::new()
            }
        };
        let (writes, notes) = plan_controls(&controls, cfg.exposure_us, cfg.gain);
        for n in notes {
            tracing::warn!(device = %path.display(), "{n}");
        }
        for (id, value) in writes {
            if let Err(e) = dev.set_control(v4l::Control { id, value: v4l::control::Value::Integer(value) }) {
                tracing::warn!(device = %path.display(), "control {id:#x} = {value}: {e}");
            }
        }
        let mut stream = Stream::with_buffers(&dev, Type::VideoCapture, BUFFERS_PER_DEVICE).map_err(|e| disconnected(path, &e))?;
        stream.set_timeout(Duration::from_millis(u64::from(cfg.timeout_ms)));
        tracing::info!(device = %path.display(), "streaming {:?} {}x{} px, {} buffers", format.pixel_format, format.width, format.height, BUFFERS_PER_DEVICE);
        Ok(Eye { path: path.to_path_buf(), stream: Some(stream), format, stride: applied.stride })
    }

    // `time_t` is i64 here but i32 on armv7: the conversions are not useless there.
    #[allow(clippy::useless_conversion)]
    /// Discards the frames already queued (they may be a whole interval old), then waits for a
    /// fresh one and decodes it into `out`. Returns its capture timestamp (µs, driver clock).
    fn grab(&mut self, timeout_ms: u32, out: &mut Mat) -> Result<i64, CaptureError> {
        let Eye { path, stream, format, stride, .. } = self;
        let Some(stream) = stream.as_mut() else {
            return Err(CaptureError::Disconnected { device: path.display().to_string(), message: "not streaming".into() });
        };
        stream.set_timeout(Duration::ZERO);
        for _ in 0..BUFFERS_PER_DEVICE {
            match stream.next() {
                Ok(_) => {}
                Err(e) if e.kind() == io::ErrorKind::TimedOut => break,
                Err(e) => return Err(disconnected(path, &e)),
            }
        }
        stream.set_timeout(Duration::from_millis(u64::from(timeout_ms)));
        let (bytes, meta) = match stream.next() {
            Ok(x) => x,
            Err(e) if e.kind() == io::ErrorKind::TimedOut => return Err(CaptureError::Timeout { ms: u64::from(timeout_ms) }),
            Err(e) => return Err(disconnected(path, &e)),
        };
        let used = (meta.bytesused as usize).min(bytes.len());
        let name = path.to_str().unwrap_or("camera");
        match format.pixel_format {
            PixelFormat::Mjpeg => decode_mjpeg(&bytes[..used], format.width, format.height, out, name)?,
            PixelFormat::Yuyv => decode_yuyv(&bytes[..used], format.width, format.height, *stride, out, name)?,
        }
        Ok(i64::from(meta.timestamp.sec) * 1_000_000 + i64::from(meta.timestamp.usec))
    }

    /// Stops streaming. A stream whose STREAMOFF fails for another reason than an unplugged
    /// device is leaked rather than dropped: the `v4l` crate panics in that case on drop.
    fn close(&mut self) {
        if let Some(mut s) = self.stream.take() {
            match s.stop() {
                Ok(()) => drop(s),
                Err(e) if e.raw_os_error() == Some(ENODEV) => drop(s),
                Err(e) => {
                    tracing::warn!(device = %self.path.display(), "STREAMOFF failed ({e}); leaking its buffers");
                    std::mem::forget(s);
                }
            }
        }
    }
}

impl Drop for Eye {
    fn drop(&mut self) {
        self.close();
    }
}

/// A V4L2 stereo camera: one side-by-side device or two devices, as the board says.
pub struct V4lSource {
    cfg: CameraConfig,
    eyes: Vec<Eye>,
    /// The decoded side-by-side frame before the split (reused).
    frame: Mat,
    sequence: u64,
}

impl V4lSource {
    /// Opens the board's devices and starts streaming.
    pub fn open(cfg: &CameraConfig) -> Result<V4lSource, CaptureError> {
        if !matches!(cfg.layout, Layout::SideBySide | Layout::TwoDevices) {
            return Err(CaptureError::Config(format!("layout {:?} is not a V4L2 camera", cfg.layout)));
        }
        let mut s = V4lSource { cfg: cfg.clone(), eyes: Vec::with_capacity(2), frame: Mat::default(), sequence: 0 };
        s.open_eyes()?;
        Ok(s)
    }

    fn open_eyes(&mut self) -> Result<(), CaptureError> {
        for e in &mut self.eyes {
            e.close();
        }
        self.eyes.clear();
        for p in &self.cfg.devices {
            self.eyes.push(Eye::open(p, &self.cfg)?);
        }
        Ok(())
    }
}

impl FrameSource for V4lSource {
    fn next_into(&mut self, pair: &mut StereoPair) -> Result<(), CaptureError> {
        let timeout = self.cfg.timeout_ms;
        match self.cfg.layout {
            Layout::SideBySide => {
                let eye = self.eyes.first_mut().ok_or_else(|| CaptureError::Config("no device open".into()))?;
                eye.grab(timeout, &mut self.frame)?;
                frames::split_side_by_side(&self.frame, &mut pair.left, &mut pair.right)?;
                let now = SystemTime::now();
                (pair.t_left, pair.t_right) = (now, now);
            }
            _ => {
                let (l, r) = self.eyes.split_at_mut(1);
                let (Some(le), Some(re)) = (l.first_mut(), r.first_mut()) else {
                    return Err(CaptureError::Config("two devices needed".into()));
                };
                let (pl, pr) = (&mut pair.left, &mut pair.right);
                let tl = le.grab(timeout, pl)?;
                let tr = re.grab(timeout, pr)?;
                let tol_us = i64::from(self.cfg.pairing_tolerance_ms) * 1000;
                let (mut last_l, mut last_r) = (tl, tr);
                frames::pair_streams(
                    tl,
                    tr,
                    tol_us,
                    || le.grab(timeout, pl).inspect(|t| last_l = *t),
                    || re.grab(timeout, pr).inspect(|t| last_r = *t),
                )?;
                // Wall-clock times from the driver clock: the later frame is "now".
                let now = SystemTime::now();
                let latest = last_l.max(last_r);
                let back = |t: i64| now.checked_sub(Duration::from_micros((latest - t).max(0) as u64)).unwrap_or(now);
                (pair.t_left, pair.t_right) = (back(last_l), back(last_r));
            }
        }
        self.sequence += 1;
        pair.sequence = self.sequence;
        Ok(())
    }

    fn describe(&self) -> String {
        let devs: Vec<String> = self.cfg.devices.iter().map(|p| p.display().to_string()).collect();
        format!("V4L2 {:?} {} {:?} {}x{} @ {} frames/s", self.cfg.layout, devs.join(" + "), self.cfg.pixel_format, self.cfg.width, self.cfg.height, self.cfg.fps)
    }

    fn reopen(&mut self) -> Result<(), CaptureError> {
        self.open_eyes()
    }
}
