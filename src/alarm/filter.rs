//! Gate and filter between the measurement and the alarm: only answers precise enough and
//! consistent with a fixed conductor move the level, through a Kalman filter on (thickness, rate).
//!
//! Why a filter and not the raw number: one `degraded` answer of 311 ± 143 mm on a 70 mm
//! conductor counted as 141 mm of ice (issue 15). Three defences, in order:
//! 1. the **gate**: an answer's radial-thickness σ must be at most `max_sigma_mm` (a degraded
//!    answer only when the board accepts degraded, and under the same gate);
//! 2. **consistency** with what a fixed conductor can do: its distance stays within
//!    `max_distance_change_pct` of the tracked distance, and its thickness cannot change faster
//!    than `max_rate_mm_per_h` (plus 3σ of noise) since the last used answer;
//! 3. the **filter**: a constant-rate Kalman filter weighs each used answer by its own σ, with a
//!    Huber weight; an answer more than 3σ from its prediction is an `outlier` (answers often
//!    understate their σ: −1.5 ± 0.6 mm on 4.4 mm of ice was seen) and is not used alone.
//!
//! Shedding is a real, sudden drop: a drop (or a new distance, or an outlier) that `shed_confirm` consecutive
//! answers agree on restarts the filter at the new value, and the alarm then clears through its
//! normal debounce. A sudden *rise* is never confirmed: ice cannot grow that fast, and a
//! consistent wrong answer (a neighbouring line) must not raise an alarm; the allowance grows
//! with the time since the last used answer, so a real rise after a gap is taken.

use crate::measure::{Measurement, Quality};
use heapless::{Deque, Vec as HVec};

/// Longest run of inconsistent answers kept to confirm a drop (`shed_confirm` is at most this).
pub const MAX_CONFIRM: usize = 16;
/// Distances kept for the tracked (median) distance of the conductor.
const DISTANCE_TRACK: usize = 9;
/// Huber threshold on the normalised innovation: beyond 2σ an answer's weight falls as 1/|r|.
const HUBER_K: f64 = 2.0;
/// Width of the noise term in the consistency bounds (σ).
const BOUND_SIGMAS: f64 = 3.0;

/// What the filter did with one answer (input register `answer_use`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Used: it moved the filtered thickness.
    Used,
    /// Used, and it restarted the filter: a drop (shedding) or a new distance confirmed by
    /// `shed_confirm` consecutive answers that agree with each other.
    Restarted,
    /// No number to use (an invalid measurement, a camera fault).
    #[default]
    NoNumber,
    /// Refused by the gate: σ above `max_sigma_mm`, or degraded while the board refuses degraded.
    Gated,
    /// Inconsistent: the distance jumped away from the tracked distance of the fixed conductor.
    DistanceJump,
    /// Inconsistent: the thickness changed faster than `max_rate_mm_per_h` allows.
    TooFast,
    /// Inconsistent: physically possible, but more than 3σ from the filter's prediction (an
    /// answer whose own σ understates its error); confirmed like a drop.
    Outlier,
}

impl Verdict {
    /// Register code: 0 used, 1 used and restarted, 2 no number, 3 gated, 4 distance jump, 5 too
    /// fast, 6 outlier.
    pub fn code(self) -> u16 {
        match self {
            Verdict::Used => 0,
            Verdict::Restarted => 1,
            Verdict::NoNumber => 2,
            Verdict::Gated => 3,
            Verdict::DistanceJump => 4,
            Verdict::TooFast => 5,
            Verdict::Outlier => 6,
        }
    }

    /// True when the answer moved the filtered thickness.
    pub fn used(self) -> bool {
        matches!(self, Verdict::Used | Verdict::Restarted)
    }

    /// True for the two consistency failures (the CSV's and the plot's `inconsistent`).
    pub fn inconsistent(self) -> bool {
        matches!(self, Verdict::DistanceJump | Verdict::TooFast | Verdict::Outlier)
    }
}

/// The filter's settings (from the board's `[alarm]`, see [`super::AlarmConfig`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterParams {
    /// Largest radial-thickness σ an answer may have to be used (mm).
    pub max_sigma_mm: f64,
    /// Use `degraded` answers (under the same σ gate).
    pub accept_degraded: bool,
    /// Fastest physical change of radial thickness (mm/h).
    pub max_rate_mm_per_h: f64,
    /// Largest change of the distance from the tracked distance (% of it).
    pub max_distance_change_pct: f64,
    /// Consecutive agreeing answers that confirm a drop or a new distance.
    pub shed_confirm: u16,
    /// How fast the accretion rate itself may change (mm/h per hour): the process noise.
    pub rate_change_mm_per_h2: f64,
}

/// One answer as the filter sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Answer {
    t_mm: f64,
    sigma_mm: f64,
    distance_m: f64,
    at_s: f64,
}

/// The filter's state: thickness (mm), rate (mm/s), their covariance, the tracked distance.
#[derive(Debug, Clone)]
struct Track {
    t_mm: f64,
    rate_mm_per_s: f64,
    p: [[f64; 2]; 2],
    last_s: f64,
    used: u32,
    distances: Deque<f64, DISTANCE_TRACK>,
}

impl Track {
    fn start(a: &Answer, prior_rate_mm_per_s: f64) -> Track {
        let mut distances = Deque::new();
        if a.distance_m.is_finite() {
            let _ = distances.push_back(a.distance_m);
        }
        Track { t_mm: a.t_mm, rate_mm_per_s: 0.0, p: [[a.sigma_mm * a.sigma_mm, 0.0], [0.0, prior_rate_mm_per_s * prior_rate_mm_per_s]], last_s: a.at_s, used: 1, distances }
    }

    fn distance_m(&self) -> Option<f64> {
        let mut v: HVec<f64, DISTANCE_TRACK> = self.distances.iter().copied().collect();
        if v.is_empty() {
            return None;
        }
        v.sort_unstable_by(f64::total_cmp);
        Some(v[v.len() / 2])
    }

    /// Constant-rate prediction to `at_s`; the rate walks with spectral density `q` (mm²/s³).
    fn predict(&mut self, at_s: f64, q: f64) {
        let dt = (at_s - self.last_s).max(0.0);
        self.t_mm += self.rate_mm_per_s * dt;
        let [[a, b], [_, d]] = self.p;
        let (p00, p01, p11) = (a + 2.0 * dt * b + dt * dt * d, b + dt * d, d);
        self.p = [[p00 + q * dt.powi(3) / 3.0, p01 + q * dt * dt / 2.0], [p01 + q * dt * dt / 2.0, p11 + q * dt]];
        self.last_s = at_s.max(self.last_s);
    }

    /// Kalman update with a Huber weight (a far answer counts as if its σ were larger).
    fn update(&mut self, a: &Answer, q: f64) {
        self.predict(a.at_s, q);
        let y = a.t_mm - self.t_mm;
        let r = a.sigma_mm * a.sigma_mm;
        let s = self.p[0][0] + r;
        let z = y.abs() / s.sqrt();
        let s = if z > HUBER_K { self.p[0][0] + r * z / HUBER_K } else { s };
        let (k0, k1) = (self.p[0][0] / s, self.p[1][0] / s);
        self.t_mm += k0 * y;
        self.rate_mm_per_s += k1 * y;
        let [[p00, p01], [p10, p11]] = self.p;
        self.p = [[(1.0 - k0) * p00, (1.0 - k0) * p01], [p10 - k1 * p00, p11 - k1 * p01]];
        self.used = self.used.saturating_add(1);
        if a.distance_m.is_finite() {
            if self.distances.is_full() {
                self.distances.pop_front();
            }
            let _ = self.distances.push_back(a.distance_m);
        }
    }
}

/// Gate, consistency checks and Kalman filter of one conductor's answers. Fixed memory.
#[derive(Debug, Clone)]
pub struct IceFilter {
    params: FilterParams,
    track: Option<Track>,
    run: HVec<Answer, MAX_CONFIRM>,
}

impl IceFilter {
    /// An empty filter.
    pub fn new(params: FilterParams) -> IceFilter {
        IceFilter { params, track: None, run: HVec::new() }
    }

    fn q(&self) -> f64 {
        let a = self.params.rate_change_mm_per_h2 / 3600.0 / 3600.0; // mm/s per s
        a * a * 3600.0
    }

    fn prior_rate(&self) -> f64 {
        self.params.max_rate_mm_per_h / 3600.0 / 3.0
    }

    /// The gate alone: would this answer be looked at?
    pub fn passes_gate(&self, m: &Measurement) -> Verdict {
        let numbers = m.radial_thickness_mm.is_finite();
        match m.quality {
            Quality::Invalid => return Verdict::NoNumber,
            _ if !numbers => return Verdict::NoNumber,
            Quality::Degraded if !self.params.accept_degraded => return Verdict::Gated,
            _ => {}
        }
        let s = m.radial_thickness_sigma_mm;
        if s.is_finite() && s >= 0.0 && s <= self.params.max_sigma_mm {
            Verdict::Used
        } else {
            Verdict::Gated
        }
    }

    /// Feeds one answer taken at `now_s`; says what was done with it.
    pub fn observe(&mut self, m: &Measurement, now_s: f64) -> Verdict {
        let gate = self.passes_gate(m);
        if gate != Verdict::Used {
            return gate;
        }
        let a = Answer { t_mm: m.radial_thickness_mm, sigma_mm: m.radial_thickness_sigma_mm.max(1e-3), distance_m: m.distance_m, at_s: now_s };
        let (q, prior) = (self.q(), self.prior_rate());
        let Some(track) = self.track.as_mut() else {
            self.track = Some(Track::start(&a, prior));
            return Verdict::Used;
        };
        let mut verdict = check(&self.params, track, &a);
        if verdict == Verdict::Used {
            let mut predicted = track.clone();
            predicted.predict(a.at_s, q);
            let s = predicted.p[0][0] + a.sigma_mm * a.sigma_mm;
            if (a.t_mm - predicted.t_mm).abs() > BOUND_SIGMAS * s.sqrt() {
                verdict = Verdict::Outlier;
            }
        }
        if verdict == Verdict::Used {
            track.update(&a, q);
            self.run.clear();
            return Verdict::Used;
        }
        // A drop or a new distance may be real: keep a run of answers that agree with each other.
        // An outlier is within the physical rate: confirmed whichever way it went.
        let confirmable = verdict != Verdict::TooFast || a.t_mm < track.t_mm;
        if !confirmable {
            self.run.clear();
            return verdict;
        }
        let agrees = self.run.last().map_or(true, |b| agree(&self.params, b, &a));
        if !agrees || self.run.is_full() {
            self.run.clear();
        }
        let _ = self.run.push(a);
        if self.run.len() >= usize::from(self.params.shed_confirm.max(1)).min(MAX_CONFIRM) {
            let mut fresh = Track::start(&self.run[0], prior);
            for b in self.run.iter().skip(1) {
                fresh.update(b, q);
            }
            self.track = Some(fresh);
            self.run.clear();
            return Verdict::Restarted;
        }
        verdict
    }

    /// The filtered radial thickness (mm), once an answer was used.
    pub fn thickness_mm(&self) -> Option<f64> {
        self.track.as_ref().map(|t| t.t_mm)
    }

    /// 1σ of the filtered thickness (mm).
    pub fn sigma_mm(&self) -> Option<f64> {
        self.track.as_ref().map(|t| t.p[0][0].max(0.0).sqrt())
    }

    /// The filter's rate (mm/h).
    pub fn rate_mm_per_h(&self) -> Option<f64> {
        self.track.as_ref().map(|t| t.rate_mm_per_s * 3600.0)
    }

    /// Answers used since the filter (re)started.
    pub fn used(&self) -> u32 {
        self.track.as_ref().map_or(0, |t| t.used)
    }

    /// The tracked (median) distance of the conductor (m).
    pub fn distance_m(&self) -> Option<f64> {
        self.track.as_ref().and_then(Track::distance_m)
    }
}

/// The consistency checks of one answer against the track.
fn check(p: &FilterParams, track: &Track, a: &Answer) -> Verdict {
    if let (Some(d), true) = (track.distance_m(), a.distance_m.is_finite()) {
        if (a.distance_m - d).abs() > p.max_distance_change_pct / 100.0 * d {
            return Verdict::DistanceJump;
        }
    }
    let dt = (a.at_s - track.last_s).max(0.0);
    let allowance = p.max_rate_mm_per_h / 3600.0 * dt + BOUND_SIGMAS * (a.sigma_mm * a.sigma_mm + track.p[0][0].max(0.0)).sqrt();
    if (a.t_mm - track.t_mm).abs() > allowance {
        return Verdict::TooFast;
    }
    Verdict::Used
}

/// Two inconsistent answers that tell the same story (same distance, same thickness within
/// noise and the physical rate).
fn agree(p: &FilterParams, b: &Answer, a: &Answer) -> bool {
    let near = |x: f64, y: f64| !(x.is_finite() && y.is_finite()) || (x - y).abs() <= p.max_distance_change_pct / 100.0 * y.abs();
    let dt = (a.at_s - b.at_s).abs();
    let allowance = p.max_rate_mm_per_h / 3600.0 * dt + BOUND_SIGMAS * (a.sigma_mm * a.sigma_mm + b.sigma_mm * b.sigma_mm).sqrt();
    near(a.distance_m, b.distance_m) && (a.t_mm - b.t_mm).abs() <= allowance
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::Reason;

    fn params() -> FilterParams {
        FilterParams { max_sigma_mm: 1.0, accept_degraded: true, max_rate_mm_per_h: 25.0, max_distance_change_pct: 5.0, shed_confirm: 3, rate_change_mm_per_h2: 10.0 }
    }

    fn answer(t_mm: f64, sigma_mm: f64, distance_m: f64, quality: Quality) -> Measurement {
        Measurement { radial_thickness_mm: t_mm, radial_thickness_sigma_mm: sigma_mm, distance_m, quality, reason: Reason::None, ..Measurement::invalid(Reason::None) }
    }

    #[test]
    fn large_sigma_degraded_answer_never_moves_the_level() {
        let mut f = IceFilter::new(params());
        for i in 0..5 {
            assert_eq!(f.observe(&answer(1.0, 0.2, 6.0, Quality::Ok), 300.0 * f64::from(i)), Verdict::Used);
        }
        let before = f.thickness_mm();
        // The answer: degraded 311 ± 143 mm of diameter on a 70 mm conductor.
        assert_eq!(f.observe(&answer(141.0, 71.5, 6.0, Quality::Degraded), 1500.0), Verdict::Gated);
        assert_eq!(f.observe(&answer(2.0, f64::NAN, 6.0, Quality::Ok), 1800.0), Verdict::Gated);
        assert_eq!(f.thickness_mm(), before);
        let no_degraded = IceFilter::new(FilterParams { accept_degraded: false, ..params() });
        assert_eq!(no_degraded.passes_gate(&answer(1.0, 0.2, 6.0, Quality::Degraded)), Verdict::Gated);
        assert_eq!(f.passes_gate(&answer(1.0, 0.2, 6.0, Quality::Degraded)), Verdict::Used, "degraded under the gate counts");
        assert_eq!(f.passes_gate(&Measurement::invalid(Reason::CameraFault)), Verdict::NoNumber);
    }

    #[test]
    fn a_distance_jump_is_inconsistent() {
        let mut f = IceFilter::new(params());
        for i in 0..4 {
            f.observe(&answer(3.0, 0.2, 6.0, Quality::Ok), 300.0 * f64::from(i));
        }
        assert_eq!(f.observe(&answer(3.1, 0.2, 6.6, Quality::Ok), 1200.0), Verdict::DistanceJump);
        assert_eq!(f.observe(&answer(3.1, 0.2, 6.1, Quality::Ok), 1500.0), Verdict::Used, "within 5 %");
        // A degraded answer that understates its σ (seen: -1.5 ± 0.6 mm on 4.4 mm of ice).
        assert_eq!(f.observe(&answer(-1.5, 0.6, 6.0, Quality::Degraded), 2400.0), Verdict::Outlier);
        assert!((f.thickness_mm().unwrap_or(0.0) - 3.0).abs() < 0.2);
        assert!((f.distance_m().unwrap_or(0.0) - 6.0).abs() < 1e-9);
    }

    #[test]
    fn faster_than_ice_can_grow_is_inconsistent_and_a_rise_is_never_confirmed() {
        let mut f = IceFilter::new(params());
        for i in 0..4 {
            f.observe(&answer(2.0, 0.2, 6.0, Quality::Ok), 300.0 * f64::from(i));
        }
        // 28 mm more within 5 to 30 minutes: 56 mm/h and faster.
        for i in 0..6 {
            assert_eq!(f.observe(&answer(30.0, 0.2, 6.0, Quality::Ok), 1200.0 + 300.0 * f64::from(i)), Verdict::TooFast, "answer {i}");
        }
        assert!(f.thickness_mm().unwrap_or(99.0) < 2.5);
        // 70 minutes after the last used answer the same value is within 25 mm/h, but far from
        // the prediction: an outlier until three answers agree on it.
        assert_eq!(f.observe(&answer(30.0, 0.2, 6.0, Quality::Ok), 900.0 + 4200.0), Verdict::Outlier);
        assert_eq!(f.observe(&answer(30.1, 0.2, 6.0, Quality::Ok), 900.0 + 4500.0), Verdict::Outlier);
        // The third agrees (restart), unless the prediction has widened enough after 80 minutes.
        assert!(f.observe(&answer(30.0, 0.2, 6.0, Quality::Ok), 900.0 + 4800.0).used());
        assert!(f.thickness_mm().unwrap_or(0.0) > 20.0, "{:?}", f.thickness_mm());
    }

    #[test]
    fn shedding_is_confirmed_by_consecutive_agreeing_answers() {
        let mut f = IceFilter::new(params());
        for i in 0..10 {
            f.observe(&answer(12.0, 0.2, 6.0, Quality::Ok), 300.0 * f64::from(i));
        }
        let t0 = 3000.0;
        assert_eq!(f.observe(&answer(0.5, 0.2, 6.0, Quality::Ok), t0), Verdict::TooFast);
        assert_eq!(f.observe(&answer(0.4, 0.2, 6.0, Quality::Ok), t0 + 300.0), Verdict::TooFast);
        assert!(f.thickness_mm().unwrap_or(0.0) > 11.0, "not yet");
        assert_eq!(f.observe(&answer(0.6, 0.2, 6.0, Quality::Ok), t0 + 600.0), Verdict::Restarted);
        assert!((f.thickness_mm().unwrap_or(99.0) - 0.5).abs() < 0.2, "{:?}", f.thickness_mm());
        assert_eq!(f.used(), 3);
        // A single low outlier does not restart.
        f.observe(&answer(0.5, 0.2, 6.0, Quality::Ok), t0 + 900.0);
        let mut g = IceFilter::new(params());
        for i in 0..10 {
            g.observe(&answer(12.0, 0.2, 6.0, Quality::Ok), 300.0 * f64::from(i));
        }
        assert_eq!(g.observe(&answer(0.5, 0.2, 6.0, Quality::Ok), t0), Verdict::TooFast);
        assert_eq!(g.observe(&answer(12.1, 0.2, 6.0, Quality::Ok), t0 + 300.0), Verdict::Used);
        assert_eq!(g.observe(&answer(0.5, 0.2, 6.0, Quality::Ok), t0 + 600.0), Verdict::TooFast);
        assert_eq!(g.observe(&answer(0.5, 0.2, 6.0, Quality::Ok), t0 + 900.0), Verdict::TooFast, "the run restarted after the good answer");
    }

    #[test]
    fn linear_growth_is_tracked_without_lag() {
        let mut f = IceFilter::new(params());
        let mut rng = crate::synth::Rng::new(7);
        for i in 0..48 {
            let t_s = 300.0 * f64::from(i);
            let truth = 1.0 + 4.0 * t_s / 3600.0; // 4 mm/h
            f.observe(&answer(truth + 0.2 * rng.normal(), 0.2, 6.0, Quality::Ok), t_s);
        }
        let truth = 1.0 + 4.0 * 300.0 * 47.0 / 3600.0;
        let t = f.thickness_mm().unwrap_or(0.0);
        assert!((t - truth).abs() < 0.3, "filtered {t} truth {truth}");
        let r = f.rate_mm_per_h().unwrap_or(0.0);
        assert!((r - 4.0).abs() < 1.5, "rate {r}"); // the rate walks (10 mm/h per hour): noisy by design
        assert!(f.sigma_mm().unwrap_or(1.0) < 0.2);
    }
}
