//! Stage 2 (paper §3.2): image enhancement, MSR → CLAHE → unsharp → wavelet → bilateral → guided,
//! each switchable; the chain ping-pongs between two buffers owned by [`Enhancer`].

pub mod clahe;
pub mod filters;
pub mod msr;
pub mod unsharp;
pub mod wavelet;

use super::preprocess::Channels;
use super::PipelineError;
use opencv::core::Mat;
use opencv::prelude::*;
use serde::{Deserialize, Serialize};

pub use clahe::ClaheConfig;
pub use filters::{BilateralConfig, GuidedConfig};
pub use msr::MsrConfig;
pub use unsharp::UnsharpConfig;
pub use wavelet::WaveletConfig;

/// Settings of the whole enhancement chain.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnhanceConfig {
    /// Run the chain at all (each filter also has its own switch). Default true.
    pub enabled: bool,
    /// Multiscale retinex.
    pub msr: MsrConfig,
    /// CLAHE on L of Lab.
    pub clahe: ClaheConfig,
    /// Unsharp masking.
    pub unsharp: UnsharpConfig,
    /// Haar wavelet soft-threshold denoising.
    pub wavelet: WaveletConfig,
    /// Bilateral filter.
    pub bilateral: BilateralConfig,
    /// Guided filter.
    pub guided: GuidedConfig,
}

impl Default for EnhanceConfig {
    fn default() -> Self {
        EnhanceConfig {
            enabled: true,
            msr: MsrConfig::default(),
            clahe: ClaheConfig::default(),
            unsharp: UnsharpConfig::default(),
            wavelet: WaveletConfig::default(),
            bilateral: BilateralConfig::default(),
            guided: GuidedConfig::default(),
        }
    }
}

impl EnhanceConfig {
    /// Every filter on: the paper's chain.
    pub fn paper() -> EnhanceConfig {
        let mut e = EnhanceConfig::default();
        e.msr.enabled = true;
        e.clahe.enabled = true;
        e.unsharp.enabled = true;
        e.wavelet.enabled = true;
        e.bilateral.enabled = true;
        e.guided.enabled = true;
        e
    }

    /// Checks every enabled filter's values.
    pub fn validate(&self) -> Result<(), PipelineError> {
        self.msr.validate()?;
        self.clahe.validate()?;
        self.unsharp.validate()?;
        self.wavelet.validate()?;
        self.bilateral.validate()?;
        self.guided.validate()
    }

    /// True when at least one filter will run.
    pub fn any(&self) -> bool {
        self.enabled
            && (self.msr.enabled || self.clahe.enabled || self.unsharp.enabled || self.wavelet.enabled || self.bilateral.enabled || self.guided.enabled)
    }
}

/// The filters in chain order, as [`Enhancer::stage_ms`] reports them.
pub const STAGES: [&str; 6] = ["msr", "clahe", "unsharp", "wavelet", "bilateral", "guided"];

/// The enhancement chain with every buffer it needs.
#[derive(Default)]
pub struct Enhancer {
    msr: msr::Msr,
    clahe: clahe::Clahe,
    unsharp: unsharp::Unsharp,
    wavelet: wavelet::Wavelet,
    a: Mat,
    b: Mat,
    stage_ms: [f64; 6],
}

impl Enhancer {
    /// Runs the enabled filters on `src` (8-bit, 1 or 3 channels) into `dst`.
    /// `scale` is the preprocess factor `s` that spatial parameters are multiplied by.
    pub fn apply(&mut self, cfg: &EnhanceConfig, src: &Mat, dst: &mut Mat, scale: f64, ch: Channels) -> Result<(), PipelineError> {
        let mut have = false; // true once self.a holds the current image
        self.stage_ms = [0.0; 6];
        let mut k = 0; // index into STAGES
        macro_rules! stage {
            ($on:expr, |$i:ident, $o:ident| $body:expr) => {
                if cfg.enabled && $on {
                    let t = std::time::Instant::now();
                    {
                        let $i: &Mat = if have { &self.a } else { src };
                        let $o: &mut Mat = &mut self.b;
                        $body?;
                    }
                    std::mem::swap(&mut self.a, &mut self.b);
                    have = true;
                    self.stage_ms[k] = super::ms_since(t);
                }
                k += 1;
            };
        }
        stage!(cfg.msr.enabled, |i, o| self.msr.apply(&cfg.msr, i, o, scale));
        stage!(cfg.clahe.enabled, |i, o| self.clahe.apply(&cfg.clahe, i, o, ch));
        stage!(cfg.unsharp.enabled, |i, o| self.unsharp.apply(&cfg.unsharp, i, o, scale));
        stage!(cfg.wavelet.enabled, |i, o| self.wavelet.apply(&cfg.wavelet, i, o));
        stage!(cfg.bilateral.enabled, |i, o| cfg.bilateral.apply(i, o, scale));
        stage!(cfg.guided.enabled, |i, o| cfg.guided.apply(i, o, scale));
        debug_assert_eq!(k, STAGES.len());
        if have {
            std::mem::swap(dst, &mut self.a);
        } else {
            src.copy_to(dst)?;
        }
        Ok(())
    }
}

impl Enhancer {
    /// Time of each filter in the last [`Enhancer::apply`] (ms, [`STAGES`] order; 0 when off).
    pub fn stage_ms(&self) -> [f64; 6] {
        self.stage_ms
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_keeps_size_and_type_and_reuses_buffers() {
        let img = msr::tests::texture(96, 64);
        let mut e = Enhancer::default();
        let mut out = Mat::default();
        e.apply(&EnhanceConfig::paper(), &img, &mut out, 0.5, Channels::Grey).unwrap();
        assert_eq!((out.rows(), out.cols(), out.typ()), (img.rows(), img.cols(), img.typ()));
        let mut rgb = Mat::default();
        opencv::imgproc::cvt_color(&img, &mut rgb, opencv::imgproc::COLOR_GRAY2RGB, 0).unwrap();
        e.apply(&EnhanceConfig::paper(), &rgb, &mut out, 0.5, Channels::Rgb).unwrap();
        assert_eq!((out.rows(), out.cols(), out.typ()), (rgb.rows(), rgb.cols(), rgb.typ()));
        let off = EnhanceConfig { enabled: false, ..Default::default() };
        e.apply(&off, &img, &mut out, 0.5, Channels::Grey).unwrap();
        assert_eq!(out.data_typed::<u8>().unwrap(), img.data_typed::<u8>().unwrap());
    }
}
