//! Contrast-limited adaptive histogram equalisation (Zuiderveld 1994; paper §3.2) on the L channel
//! of CIE Lab for colour images, directly on grey ones.

use super::super::preprocess::Channels;
use crate::pipeline::{check_range, PipelineError};
use opencv::core::{self, Mat, Ptr, Size};
use opencv::imgproc::{self, CLAHE};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

/// Settings of CLAHE.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClaheConfig {
    /// Run CLAHE. Default true.
    pub enabled: bool,
    /// Clip limit, in multiples of the mean histogram bin height (OpenCV's `clipLimit`).
    /// Default 2.0 (the paper's and OpenCV's usual value); → 0 leaves the image nearly unchanged.
    pub clip_limit: f64,
    /// Tiles per side (OpenCV's `tileGridSize`). Default 8.
    pub tiles: i32,
}

impl Default for ClaheConfig {
    fn default() -> Self {
        ClaheConfig { enabled: true, clip_limit: 2.0, tiles: 8 }
    }
}

impl ClaheConfig {
    /// Checks the values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        check_range("clahe.clip_limit", self.clip_limit, 0.0, 100.0)?;
        check_range("clahe.tiles", self.tiles as f64, 1.0, 64.0)
    }
}

/// CLAHE with its OpenCV object and Lab buffers.
#[derive(Default)]
pub struct Clahe {
    clahe: Option<Ptr<CLAHE>>,
    lab: Mat,
    l: Mat,
    l2: Mat,
}

impl Clahe {
    /// Applies CLAHE to an 8-bit grey or 3-channel image (`ch` says which order) into `dst`.
    pub fn apply(&mut self, cfg: &ClaheConfig, src: &Mat, dst: &mut Mat, ch: Channels) -> Result<(), PipelineError> {
        let tiles = Size::new(cfg.tiles, cfg.tiles);
        let clahe = match &mut self.clahe {
            Some(c) => {
                c.set_clip_limit(cfg.clip_limit)?;
                c.set_tiles_grid_size(tiles)?;
                c
            }
            None => self.clahe.insert(imgproc::create_clahe(cfg.clip_limit, tiles)?),
        };
        if src.channels() == 1 {
            clahe.apply(src, dst)?;
            return Ok(());
        }
        let (to, from) = match ch {
            Channels::Rgb => (imgproc::COLOR_RGB2Lab, imgproc::COLOR_Lab2RGB),
            _ => (imgproc::COLOR_BGR2Lab, imgproc::COLOR_Lab2BGR),
        };
        imgproc::cvt_color(src, &mut self.lab, to, 0)?;
        core::extract_channel(&self.lab, &mut self.l, 0)?;
        clahe.apply(&self.l, &mut self.l2)?;
        core::insert_channel(&self.l2, &mut self.lab, 0)?;
        imgproc::cvt_color(&self.lab, dst, from, 0)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use opencv::core::{Scalar, CV_8UC1};

    fn low_contrast() -> Mat {
        let mut m = Mat::new_rows_cols_with_default(128, 128, CV_8UC1, Scalar::all(0.0)).unwrap();
        for y in 0..128 {
            for x in 0..128 {
                *m.at_2d_mut::<u8>(y, x).unwrap() = (100 + (x * 7 + y * 3) % 21) as u8;
            }
        }
        m
    }

    fn sd(m: &Mat) -> f64 {
        let (mut mean, mut sd) = (Mat::default(), Mat::default());
        core::mean_std_dev(m, &mut mean, &mut sd, &core::no_array()).unwrap();
        *sd.at::<f64>(0).unwrap()
    }

    #[test]
    fn clip_limit_bounds_contrast_gain() {
        let img = low_contrast();
        let mut c = Clahe::default();
        let mut out = Mat::default();
        let mut sds = Vec::new();
        for clip in [0.01, 1.0, 2.0, 4.0, 40.0] {
            c.apply(&ClaheConfig { clip_limit: clip, tiles: 4, ..Default::default() }, &img, &mut out, Channels::Grey).unwrap();
            sds.push(sd(&out));
        }
        let s0 = sd(&img);
        // The clip limit bounds the LUT slope by about (clip + 1): contrast gain ≤ clip + 1 (+ slack
        // for the bilinear blend between tiles); a tiny clip is nearly the identity.
        for (clip, s) in [0.01, 1.0, 2.0, 4.0].iter().zip(&sds) {
            assert!(*s <= (clip + 1.3) * s0, "clip {clip}: contrast {s0} -> {s}");
        }
        for w in sds.windows(2) {
            assert!(w[1] >= w[0] - 0.5, "contrast must not fall as the clip limit rises: {sds:?}");
        }
        assert!(sds[4] > 3.0 * s0, "an unclipped CLAHE should stretch a 21-level image: {sds:?}");
    }

    #[test]
    fn colour_keeps_grey_grey() {
        let g = low_contrast();
        let mut rgb = Mat::default();
        imgproc::cvt_color(&g, &mut rgb, imgproc::COLOR_GRAY2RGB, 0).unwrap();
        let mut out = Mat::default();
        Clahe::default().apply(&ClaheConfig::default(), &rgb, &mut out, Channels::Rgb).unwrap();
        assert_eq!(out.channels(), 3);
        let p = *out.at_2d::<opencv::core::Vec3b>(60, 60).unwrap();
        assert!((p[0] as i32 - p[1] as i32).abs() <= 2 && (p[1] as i32 - p[2] as i32).abs() <= 2, "{p:?}");
    }
}
