//! When each frame is due, on a monotonic wall clock given by the caller (seconds), from the
//! source's own clock: `due = start + (t_source - t_source_start) / rate_factor`.
//!
//! * `rate_factor` 0 plays as fast as the frames can be prepared;
//! * a new lap (looping) starts one frame period after the last frame of the previous one;
//! * falling more than [`MAX_LAG_PERIODS`] periods behind (slow disk, busy CPU) restarts the
//!   schedule from now instead of publishing the backlog in a burst, as a camera drops frames
//!   rather than speeding up.

/// How far behind schedule (in frame periods) a frame may be before the schedule restarts.
pub const MAX_LAG_PERIODS: f64 = 2.0;

#[derive(Debug, Clone)]
pub struct Pacer {
    rate_factor: f64,
    /// `(wall, source)` times that the schedule counts from.
    origin: Option<(f64, f64)>,
    last: Option<(f64, f64)>,
    /// Times the schedule restarted because it fell behind.
    pub restarts: u64,
}

impl Pacer {
    pub fn new(rate_factor: f64) -> Pacer {
        Pacer {
            rate_factor: rate_factor.max(0.0),
            origin: None,
            last: None,
            restarts: 0,
        }
    }

    pub fn rate_factor(&self) -> f64 {
        self.rate_factor
    }

    /// Change the pace from `now` on: the next frame keeps its source-time distance from the
    /// last one, at the new factor.
    pub fn set_rate_factor(&mut self, rate_factor: f64, now: f64) {
        self.rate_factor = rate_factor.max(0.0);
        self.origin = self.last.map(|(_, src)| (now, src));
    }

    /// Wall time at which the frame with source time `source` is due. `new_lap` marks the
    /// first frame after the source looped; `period` is the nominal frame period (source
    /// seconds).
    pub fn due(&mut self, source: f64, now: f64, period: f64, new_lap: bool) -> f64 {
        if self.rate_factor <= 0.0 {
            self.last = Some((now, source));
            return now;
        }
        let wall_period = period / self.rate_factor;
        let went_back = self.last.is_some_and(|(_, s)| source < s);
        let origin = match (self.origin, self.last) {
            (None, _) => (now, source),
            (Some(_), Some((last_wall, _))) if new_lap || went_back => {
                (last_wall + wall_period, source)
            }
            (Some(o), _) => o,
        };
        let mut due = origin.0 + (source - origin.1) / self.rate_factor;
        self.origin = Some(origin);
        if due < now - MAX_LAG_PERIODS * wall_period {
            self.origin = Some((now, source));
            self.restarts += 1;
            due = now;
        }
        self.last = Some((due, source));
        due
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn real_time_scaled_and_looping() {
        let mut p = Pacer::new(1.0);
        let period = 1.0 / 30.0;
        // Start at wall 100 s; frames every 1/30 s of source time.
        let dues: Vec<f64> = (0..3)
            .map(|i| p.due(i as f64 * period, 100.0, period, false))
            .collect();
        assert!((dues[1] - dues[0] - period).abs() < 1e-12);
        assert!((dues[2] - 100.0 - 2.0 * period).abs() < 1e-12);
        // Loop: source time goes back to 0; the next lap starts one period after the last.
        let lap = p.due(0.0, dues[2], period, true);
        assert!((lap - dues[2] - period).abs() < 1e-12, "{lap}");
        // Twice as fast.
        let mut p = Pacer::new(2.0);
        let a = p.due(5.0, 0.0, period, false);
        let b = p.due(6.0, 0.0, period, false);
        assert!((b - a - 0.5).abs() < 1e-12);
        // As fast as possible.
        let mut p = Pacer::new(0.0);
        assert_eq!(p.due(3.0, 7.0, period, false), 7.0);
    }

    #[test]
    fn no_burst_after_a_stall_and_rate_change() {
        let mut p = Pacer::new(1.0);
        let period = 0.1;
        p.due(0.0, 0.0, period, false);
        p.due(0.1, 0.05, period, false);
        // The machine stalled for 5 s: the next frame goes now, the schedule restarts.
        assert_eq!(p.due(0.2, 5.0, period, false), 5.0);
        assert_eq!(p.restarts, 1);
        assert!((p.due(0.3, 5.0, period, false) - 5.1).abs() < 1e-12);
        // Half speed from wall 5.1 on: the next frame, 0.1 s of source later, is 0.2 s later.
        p.set_rate_factor(0.5, 5.1);
        assert!((p.due(0.4, 5.1, period, false) - 5.3).abs() < 1e-12);
    }
}
