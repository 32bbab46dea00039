//! The annotated PNG of the latest measurement, kept in the diagnostics folder for remote
//! diagnosis: one file overwritten atomically, never accumulating; drawn with OpenCV, cheaply.

use super::DeviceError;
use crate::measure::locate::Line;
use crate::measure::{Details, Measurement, Quality};
use crate::image::{self, PngCompression};
use opencv::core::{Mat, Point, Scalar, Size};
use opencv::imgproc::{self, FONT_HERSHEY_SIMPLEX, LINE_AA};
use opencv::prelude::*;
use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Name of the file in the diagnostics folder.
pub const LATEST_PNG: &str = "latest.png";
/// Widest annotation drawn (px): larger frames are reduced first, which keeps the PNG encode a
/// few tens of milliseconds on the box.
pub const MAX_WIDTH_PX: u32 = 960;
/// Most texture matches drawn (evenly sampled).
pub const MAX_MATCHES_DRAWN: usize = 200;
/// Room reserved for the text lines (bytes).
const TEXT_CAPACITY: usize = 256;

/// The canvas and its encoded bytes, reused for every measurement.
pub struct Canvas {
    img: Mat,
    png: Vec<u8>,
    text: String,
    path: PathBuf,
    tmp: PathBuf,
    scale: f64,
    size: Size,
}

impl Canvas {
    /// A canvas for rectified images of `width`×`height`, writing into `dir` (created).
    pub fn new(dir: &Path, width: u32, height: u32) -> Result<Canvas, DeviceError> {
        std::fs::create_dir_all(dir).map_err(|source| DeviceError::Io { path: dir.to_path_buf(), source })?;
        let scale = (f64::from(MAX_WIDTH_PX) / f64::from(width.max(1))).min(1.0);
        let size = Size::new(((f64::from(width) * scale).round() as i32).max(1), ((f64::from(height) * scale).round() as i32).max(1));
        let img = Mat::new_rows_cols_with_default(size.height, size.width, opencv::core::CV_8UC3, Scalar::all(0.0))?;
        Ok(Canvas { img, png: Vec::new(), text: String::with_capacity(TEXT_CAPACITY), path: dir.join(LATEST_PNG), tmp: dir.join("latest.png.tmp"), scale, size })
    }

    /// The file written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.img.total() * 3 + self.png.len()
    }

    fn line(&mut self, l: &Line, colour: Scalar, thickness: i32) -> Result<(), DeviceError> {
        let (nx, ny) = l.normal();
        let (x0, y0) = (l.rho * nx, l.rho * ny);
        let span = f64::from(self.size.width + self.size.height) / self.scale;
        let p = |t: f64| Point::new(((x0 - t * ny) * self.scale).round() as i32, ((y0 + t * nx) * self.scale).round() as i32);
        imgproc::line(&mut self.img, p(-span), p(span), colour, thickness, LINE_AA, 0)?;
        Ok(())
    }

    /// One line of text on a dark strip. Each `put_text` costs one small heap allocation (the
    /// `opencv` crate copies a `&str` into a C string), so there is one call per line.
    fn text_line(&mut self, row: i32, colour: Scalar) -> Result<(), DeviceError> {
        let strip = opencv::core::Rect::new(0, 4 + 22 * row, self.size.width, 22);
        imgproc::rectangle(&mut self.img, strip, Scalar::all(0.0), -1, imgproc::LINE_8, 0)?;
        imgproc::put_text(&mut self.img, &self.text, Point::new(8, 20 + 22 * row), FONT_HERSHEY_SIMPLEX, 0.55, colour, 1, LINE_AA, false)?;
        Ok(())
    }

    /// Draws the measurement over the left rectified eye and replaces the file.
    pub fn draw(&mut self, left_rect: &Mat, details: &Details, m: &Measurement, name: &str, count: u32) -> Result<(), DeviceError> {
        imgproc::resize(left_rect, &mut self.img, self.size, 0.0, 0.0, imgproc::INTER_AREA)?;
        let (green, yellow, red, white) = (Scalar::new(0.0, 220.0, 0.0, 0.0), Scalar::new(0.0, 220.0, 255.0, 0.0), Scalar::new(0.0, 0.0, 255.0, 0.0), Scalar::all(255.0));
        if let Some((band, _)) = &details.bands {
            self.line(&band.axis, yellow, 1)?;
        }
        if let Some((sil, _)) = &details.silhouettes {
            self.line(&sil.a.line, green, 1)?;
            self.line(&sil.b.line, green, 1)?;
        }
        let step = (details.texture.len() / MAX_MATCHES_DRAWN).max(1);
        for (mt, _) in details.texture.iter().step_by(step) {
            let c = Point::new((mt[0] * self.scale).round() as i32, (mt[1] * self.scale).round() as i32);
            imgproc::circle(&mut self.img, c, 2, red, -1, LINE_AA, 0)?;
        }
        self.text.clear();
        // Writing into a String cannot fail.
        let _ = write!(self.text, "#{count} {name}");
        self.text_line(0, white)?;
        self.text.clear();
        if m.quality == Quality::Invalid {
            let _ = write!(self.text, "invalid: {:?}", m.reason);
            self.text_line(1, red)?;
        } else {
            let _ = write!(self.text, "D {:.2} +/- {:.2} mm  t {:.2} mm  w {:.3} kg/m", m.diameter_mm, m.diameter_sigma_mm, m.radial_thickness_mm, m.ice_load_kg_per_m);
            self.text_line(1, white)?;
            self.text.clear();
            let _ = write!(self.text, "{:.3} m  {:?} ({:?})  {} matches  {} stations", m.distance_m, m.quality, m.reason, m.matches_used, m.stations_used);
            self.text_line(2, white)?;
        }
        // Fast: the file is for a person, not an archive.
        image::encode_png(&self.img, PngCompression::Fast, &mut self.png)?;
        let io = |p: &Path| {
            let p = p.to_path_buf();
            move |source| DeviceError::Io { path: p, source }
        };
        let mut f = std::fs::File::create(&self.tmp).map_err(io(&self.tmp))?;
        f.write_all(&self.png).map_err(io(&self.tmp))?;
        drop(f);
        std::fs::rename(&self.tmp, &self.path).map_err(io(&self.path))?;
        Ok(())
    }
}
