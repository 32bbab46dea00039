//! Accretion rate: least-squares slope of thickness over a sliding time window, in fixed memory.

use heapless::Deque;

/// Most samples the rate window holds. 64 covers one hour at the one-minute default interval;
/// with shorter intervals the oldest samples leave early and the window is shorter than
/// configured (never longer, never allocating).
pub const RATE_CAPACITY: usize = 64;

/// Sliding window of `(time s, thickness mm)` samples with a fixed capacity.
#[derive(Debug, Clone, Default)]
pub struct RateWindow {
    samples: Deque<(f64, f64), RATE_CAPACITY>,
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

    /// Add a sample and drop those older than `window_s` before `now_s` (and the oldest one when
    /// full). Non-finite values and samples going back in time are ignored.
    pub fn push(&mut self, now_s: f64, thickness_mm: f64, window_s: f64) {
        if !now_s.is_finite() || !thickness_mm.is_finite() {
            return;
        }
        if let Some(&(last_s, _)) = self.samples.back() {
            if now_s < last_s {
                return;
            }
        }
        self.expire(now_s, window_s);
        if self.samples.is_full() {
            self.samples.pop_front();
        }
        // Cannot fail: a slot was freed above when full.
        let _ = self.samples.push_back((now_s, thickness_mm));
    }

    /// Drop samples older than `window_s` before `now_s`.
    pub fn expire(&mut self, now_s: f64, window_s: f64) {
        while let Some(&(t, _)) = self.samples.front() {
            if now_s - t > window_s {
                self.samples.pop_front();
            } else {
                break;
            }
        }
    }

    /// Least-squares slope (mm/h) when at least `min_samples` cover at least `min_span_s`.
    pub fn rate_mm_per_h(&self, min_samples: usize, min_span_s: f64) -> Option<f64> {
        let n = self.samples.len();
        if n < min_samples.max(2) {
            return None;
        }
        let (first_s, _) = *self.samples.front()?;
        let (last_s, _) = *self.samples.back()?;
        if last_s - first_s < min_span_s || last_s <= first_s {
            return None;
        }
        // Times relative to the first sample keep the sums well conditioned.
        let nf = n as f64;
        let (mut st, mut sy) = (0.0, 0.0);
        for &(t, y) in self.samples.iter() {
            st += t - first_s;
            sy += y;
        }
        let (mt, my) = (st / nf, sy / nf);
        let (mut stt, mut sty) = (0.0, 0.0);
        for &(t, y) in self.samples.iter() {
            let dt = t - first_s - mt;
            stt += dt * dt;
            sty += dt * (y - my);
        }
        if stt <= 0.0 {
            return None;
        }
        let slope = sty / stt * 3600.0;
        slope.is_finite().then_some(slope)
    }

    /// Latest thickness held (mm).
    pub fn latest_mm(&self) -> Option<f64> {
        self.samples.back().map(|&(_, y)| y)
    }
}

/// Hours until `alarm_mm` at `rate_mm_per_h` from `latest_mm`: `None` unless the rate is
/// positive, 0 when the thickness is already at or over the threshold.
pub fn time_to_threshold_h(latest_mm: f64, alarm_mm: f64, rate_mm_per_h: f64) -> Option<f64> {
    if latest_mm >= alarm_mm {
        return Some(0.0);
    }
    if rate_mm_per_h.is_nan() || rate_mm_per_h <= 0.0 {
        return None;
    }
    let h = (alarm_mm - latest_mm) / rate_mm_per_h;
    h.is_finite().then_some(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_growth_gives_its_slope() {
        let mut w = RateWindow::new();
        for i in 0..30 {
            let t = f64::from(i) * 60.0;
            w.push(t, 2.0 + 0.5 * t / 3600.0, 3600.0);
        }
        let r = w.rate_mm_per_h(3, 600.0).unwrap_or(f64::NAN);
        assert!((r - 0.5).abs() < 1e-9, "rate {r}");
    }

    #[test]
    fn too_few_or_too_short_gives_none() {
        let mut w = RateWindow::new();
        w.push(0.0, 1.0, 3600.0);
        w.push(60.0, 1.1, 3600.0);
        assert_eq!(w.rate_mm_per_h(3, 0.0), None);
        w.push(120.0, 1.2, 3600.0);
        assert_eq!(w.rate_mm_per_h(3, 600.0), None);
        assert!(w.rate_mm_per_h(3, 100.0).is_some());
    }

    #[test]
    fn window_expires_and_capacity_is_fixed() {
        let mut w = RateWindow::new();
        for i in 0..1000 {
            w.push(f64::from(i), 1.0, 3600.0);
        }
        assert_eq!(w.len(), RATE_CAPACITY);
        w.push(10_000.0, 1.0, 3600.0);
        assert_eq!(w.len(), 1);
        w.push(f64::NAN, 1.0, 3600.0);
        w.push(5.0, 1.0, 3600.0); // back in time
        assert_eq!(w.len(), 1);
    }

    #[test]
    fn time_to_threshold() {
        assert_eq!(time_to_threshold_h(5.0, 10.0, 1.0), Some(5.0));
        assert_eq!(time_to_threshold_h(5.0, 10.0, 0.0), None);
        assert_eq!(time_to_threshold_h(5.0, 10.0, -1.0), None);
        assert_eq!(time_to_threshold_h(11.0, 10.0, -1.0), Some(0.0));
        assert_eq!(time_to_threshold_h(5.0, 10.0, f64::NAN), None);
    }
}
