//! The measurement's fixed memory: the buffers of every stage, and the caller's [`Details`],
//! both reused from one measurement to the next.

use super::attempt::{Attempt, Scratch};
use super::cylinder::CylinderFit;
use super::edges::Silhouette;
use super::locate::{Band, Locator, MAX_HYPOTHESES};
use super::texture::RectMatch;
use opencv::core::Mat;

/// Buffers reused from one measurement to the next. Lists keep their capacity, so once a pair of
/// a given size has been measured a few times no Rust heap memory is allocated; OpenCV reuses an
/// output `Mat` whose size and type match.
#[derive(Default)]
pub struct Workspace {
    pub(super) grey_l: Mat,
    pub(super) grey_r: Mat,
    pub(super) locator: Locator,
    pub(super) scratch: Scratch,
    /// One slot per locator hypothesis.
    pub(super) attempts: [Attempt; MAX_HYPOTHESES * MAX_HYPOTHESES],
    /// Slots traced by the last `trace_rectified`.
    pub(super) traced: usize,
    /// The last trace's measurement when it ended before any fit (too dark, nothing located).
    pub(super) early: Option<super::Measurement>,
    /// Buffers of the blur-and-shading estimate of the chosen silhouettes.
    pub(super) spread: super::outside::SpreadScratch,
    /// Buffers of the band search guided by the other image's band.
    pub(super) like: super::locate::LikeScratch,
    /// Buffers of the search for a second outline beyond the chosen silhouettes.
    pub(super) outline: super::verify::OutlineScratch,
}

/// Stage times of one measurement (ms), summed over the hypotheses measured; a stage not reached
/// reports 0.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Grey conversion and locating the conductor in both images.
    pub locate_ms: f64,
    /// Silhouette edges.
    pub edges_ms: f64,
    /// Texture correlation and triangulation.
    pub texture_ms: f64,
    /// Cylinder fit.
    pub fit_ms: f64,
    /// Verification of the fitted cylinders against both images.
    pub verify_ms: f64,
}

impl Timings {
    /// `(name, ms)` for every stage, in order.
    pub fn stages(&self) -> [(&'static str, f64); 5] {
        [("locate", self.locate_ms), ("edges", self.edges_ms), ("texture", self.texture_ms), ("fit", self.fit_ms), ("verify", self.verify_ms)]
    }
}

/// Everything the measurement found, for annotation and diagnosis (rectified pixels). Owned by
/// the caller and reused: [`Details::clear`] keeps every buffer.
#[derive(Debug, Clone, Default)]
pub struct Details {
    /// Conductor band in the left and right rectified images.
    pub bands: Option<(Band, Band)>,
    /// Silhouettes in the left and right rectified images.
    pub silhouettes: Option<(Silhouette, Silhouette)>,
    /// Texture matches used for the range (rectified coordinates).
    pub texture: Vec<RectMatch>,
    /// The fitted cylinder (rectified left frame).
    pub fit: Option<CylinderFitSummary>,
    /// What the verification found for the reported (or the rejected) cylinder.
    pub checks: Option<super::verify::Checks>,
    /// Stage times.
    pub timings: Timings,
    /// Key-point matches inside the reported band that lie on the fitted surface and joined
    /// the fit (see [`super::surface`]).
    pub matches_verified: usize,
    /// Key-point matches inside the reported band that do not, reported but not used.
    pub matches_rejected: usize,
    /// The silhouettes' storage while `silhouettes` is `None`, kept for the next measurement.
    spare: Option<(Silhouette, Silhouette)>,
}

/// The cylinder as reported.
#[derive(Debug, Clone, Copy)]
pub struct CylinderFitSummary {
    /// The fit.
    pub fit: CylinderFit,
}

impl Details {
    /// Forgets the last measurement, keeping every buffer for the next.
    pub fn clear(&mut self) {
        self.bands = None;
        if let Some(s) = self.silhouettes.take() {
            self.spare = Some(s);
        }
        self.texture.clear();
        self.fit = None;
        self.checks = None;
        self.timings = Timings::default();
        (self.matches_verified, self.matches_rejected) = (0, 0);
    }

    /// Takes the chosen hypothesis' bands, silhouettes and matches, leaving this one's buffers
    /// in the hypothesis' slot for the next measurement.
    pub(super) fn keep(&mut self, a: &mut Attempt) {
        self.bands = Some(a.bands);
        let mut sils = self.spare.take().unwrap_or_default();
        std::mem::swap(&mut sils.0, &mut a.sil_l);
        std::mem::swap(&mut sils.1, &mut a.sil_r);
        self.silhouettes = Some(sils);
        std::mem::swap(&mut self.texture, &mut a.texture);
        self.fit = a.fit.map(|fit| CylinderFitSummary { fit });
        (self.matches_verified, self.matches_rejected) = (a.extra_verified, a.extra_rejected);
    }
}
