//! Accretion rate: σ-weighted least-squares slope of thickness over a sliding time window, in
//! fixed memory.
//!
//! The window is the last `window_s` of *answers*, ending at the latest one: with no answer (a
//! camera lost, a night of invalid frames) the rate stays what the last hour of data said, and
//! the forecast counts down on the loop's clock from it (see [`time_to_threshold_h`]) until the
//! latest answer is itself `window_s` old. The same on the real and the virtual clock.

use heapless::Deque;

/// Most samples the rate window holds. 64 covers one hour at the one-minute default interval;
/// with shorter intervals the oldest samples leave early and the window is shorter than
/// configured (never longer, never allocating).
pub const RATE_CAPACITY: usize = 64;

/// Smallest σ a sample is weighted with (mm), as in the filter: keeps the weight finite.
const MIN_SIGMA_MM: f64 = 1e-3;

/// Sliding window of `(time s, thickness mm, 1σ mm)` samples with a fixed capacity.
#[derive(Debug, Clone, Default)]
pub struct RateWindow {
    samples: Deque<(f64, f64, f64), RATE_CAPACITY>,
}

impl RateWindow {
    /// An empty window.
    pub fn new() -> Self {
        RateWindow { samples: Deque::new() }
    }

    /// Number of samples held.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// True when no sample is held.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Add a sample with its 1σ (its weight is 1/σ²; a non-finite σ counts as 1 mm) and drop
    /// those older than `window_s` before it (and the oldest one when full). Non-finite values
    /// and samples going back in time are ignored.
    pub fn push(&mut self, now_s: f64, thickness_mm: f64, sigma_mm: f64, window_s: f64) {
        if !now_s.is_finite() || !thickness_mm.is_finite() {
            return;
        }
        let sigma_mm = if sigma_mm.is_finite() { sigma_mm.max(MIN_SIGMA_MM) } else { 1.0 };
        if let Some(&(last_s, _, _)) = self.samples.back() {
            if now_s < last_s {
                return;
            }
        }
        self.expire(now_s, window_s);
        if self.samples.is_full() {
            self.samples.pop_front();
        }
        // Cannot fail: a slot was freed above when full.
        let _ = self.samples.push_back((now_s, thickness_mm, sigma_mm));
    }

    /// Drop samples older than `window_s` before `now_s`.
    pub fn expire(&mut self, now_s: f64, window_s: f64) {
        while let Some(&(t, _, _)) = self.samples.front() {
            if now_s - t > window_s {
                self.samples.pop_front();
            } else {
                break;
            }
        }
    }

    /// σ-weighted least-squares slope (mm/h) when at least `min_samples` cover at least
    /// `min_span_s`.
    pub fn rate_mm_per_h(&self, min_samples: usize, min_span_s: f64) -> Option<f64> {
        let n = self.samples.len();
        if n < min_samples.max(2) {
            return None;
        }
        let (first_s, _, _) = *self.samples.front()?;
        let (last_s, _, _) = *self.samples.back()?;
        if last_s - first_s < min_span_s || last_s <= first_s {
            return None;
        }
        // Times relative to the first sample keep the sums well conditioned.
        let (mut sw, mut st, mut sy) = (0.0, 0.0, 0.0);
        for &(t, y, s) in self.samples.iter() {
            let w = 1.0 / (s * s);
            sw += w;
            st += w * (t - first_s);
            sy += w * y;
        }
        let (mt, my) = (st / sw, sy / sw);
        let (mut stt, mut sty) = (0.0, 0.0);
        for &(t, y, s) in self.samples.iter() {
            let (w, dt) = (1.0 / (s * s), t - first_s - mt);
            stt += w * dt * dt;
            sty += w * dt * (y - my);
        }
        if stt <= 0.0 {
            return None;
        }
        let slope = sty / stt * 3600.0;
        slope.is_finite().then_some(slope)
    }

    /// Time of the latest sample (s).
    pub fn latest_s(&self) -> Option<f64> {
        self.samples.back().map(|&(t, _, _)| t)
    }

    /// Latest thickness held (mm).
    pub fn latest_mm(&self) -> Option<f64> {
        self.samples.back().map(|&(_, y, _)| y)
    }
}

/// Hours until `alarm_mm` at `rate_mm_per_h` from `latest_mm` measured `age_h` ago (the
/// forecast counts down between answers): `None` unless the rate is positive, 0 when the
/// thickness is, or by now would be, at or over the threshold.
pub fn time_to_threshold_h(latest_mm: f64, age_h: f64, alarm_mm: f64, rate_mm_per_h: f64) -> Option<f64> {
    if latest_mm >= alarm_mm {
        return Some(0.0);
    }
    if rate_mm_per_h.is_nan() || rate_mm_per_h <= 0.0 || !age_h.is_finite() {
        return None;
    }
    let h = (alarm_mm - latest_mm) / rate_mm_per_h - age_h.max(0.0);
    h.is_finite().then_some(h.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_growth_gives_its_slope() {
        let mut w = RateWindow::new();
        for i in 0..30 {
            let t = f64::from(i) * 60.0;
            w.push(t, 2.0 + 0.5 * t / 3600.0, 0.3, 3600.0);
        }
        let r = w.rate_mm_per_h(3, 600.0).unwrap_or(f64::NAN);
        assert!((r - 0.5).abs() < 1e-9, "rate {r}");
    }

    #[test]
    fn too_few_or_too_short_gives_none() {
        let mut w = RateWindow::new();
        w.push(0.0, 1.0, 0.3, 3600.0);
        w.push(60.0, 1.1, 0.3, 3600.0);
        assert_eq!(w.rate_mm_per_h(3, 0.0), None);
        w.push(120.0, 1.2, 0.3, 3600.0);
        assert_eq!(w.rate_mm_per_h(3, 600.0), None);
        assert!(w.rate_mm_per_h(3, 100.0).is_some());
    }

    #[test]
    fn window_expires_and_capacity_is_fixed() {
        let mut w = RateWindow::new();
        for i in 0..1000 {
            w.push(f64::from(i), 1.0, 0.3, 3600.0);
        }
        assert_eq!(w.len(), RATE_CAPACITY);
        w.push(10_000.0, 1.0, 0.3, 3600.0);
        assert_eq!(w.len(), 1);
        w.push(f64::NAN, 1.0, 0.3, 3600.0);
        w.push(5.0, 1.0, 0.3, 3600.0); // back in time
        assert_eq!(w.len(), 1);
    }

    #[test]
    fn time_to_threshold() {
        assert_eq!(time_to_threshold_h(5.0, 0.0, 10.0, 1.0), Some(5.0));
        assert_eq!(time_to_threshold_h(5.0, 1.5, 10.0, 1.0), Some(3.5), "counts down between answers");
        assert_eq!(time_to_threshold_h(5.0, 7.0, 10.0, 1.0), Some(0.0));
        assert_eq!(time_to_threshold_h(5.0, 0.0, 10.0, 0.0), None);
        assert_eq!(time_to_threshold_h(5.0, 0.0, 10.0, -1.0), None);
        assert_eq!(time_to_threshold_h(11.0, 0.0, 10.0, -1.0), Some(0.0));
        assert_eq!(time_to_threshold_h(5.0, 0.0, 10.0, f64::NAN), None);
    }

    #[test]
    fn precise_answers_weigh_more() {
        // 1 mm/h measured precisely; two noisy answers far off the line barely move it.
        let mut w = RateWindow::new();
        for i in 0..7 {
            let t = f64::from(i) * 600.0;
            let (y, s) = if i == 3 || i == 6 { (2.0 + t / 3600.0 - 1.5, 1.0) } else { (2.0 + t / 3600.0, 0.1) };
            w.push(t, y, s, 3600.0);
        }
        let r = w.rate_mm_per_h(3, 600.0).unwrap_or(f64::NAN);
        assert!((r - 1.0).abs() < 0.05, "weighted rate {r}");
    }
}
