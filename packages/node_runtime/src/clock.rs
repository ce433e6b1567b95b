//! Node time: the system clock, or `/clock` when `use_sim_time` is set.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::time::{SystemTime, UNIX_EPOCH};

use interfaces::builtin_interfaces::msg::Time;

/// Cloneable handle; libraries take the time values it gives, never the clock itself.
#[derive(Debug, Clone, Default)]
pub struct Clock {
    use_sim_time: Arc<AtomicBool>,
    /// Latest `/clock` in nanoseconds; negative until the first message.
    sim_nanos: Arc<AtomicI64>,
}

impl Clock {
    pub fn new(use_sim_time: bool) -> Clock {
        let clock = Clock::default();
        clock.sim_nanos.store(-1, Ordering::Relaxed);
        clock.set_use_sim_time(use_sim_time);
        clock
    }

    pub fn set_use_sim_time(&self, on: bool) {
        self.use_sim_time.store(on, Ordering::Relaxed);
    }

    pub fn use_sim_time(&self) -> bool {
        self.use_sim_time.load(Ordering::Relaxed)
    }

    /// Record a `/clock` message. Time never runs backwards except on a reset to zero
    /// (a restarted simulation or a looping bag), as rclcpp's time source allows.
    pub fn on_clock(&self, time: &Time) {
        let nanos = to_nanos(time);
        let previous = self.sim_nanos.load(Ordering::Relaxed);
        if nanos >= previous || nanos == 0 || previous < 0 {
            self.sim_nanos.store(nanos, Ordering::Relaxed);
        }
    }

    /// Whether sim time is on but no `/clock` has arrived yet (time reads zero).
    pub fn waiting_for_clock(&self) -> bool {
        self.use_sim_time() && self.sim_nanos.load(Ordering::Relaxed) < 0
    }

    pub fn now(&self) -> Time {
        if self.use_sim_time() {
            from_nanos(self.sim_nanos.load(Ordering::Relaxed).max(0))
        } else {
            let since = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default();
            Time {
                sec: since.as_secs() as i32,
                nanosec: since.subsec_nanos(),
            }
        }
    }
}

pub fn to_nanos(t: &Time) -> i64 {
    t.sec as i64 * 1_000_000_000 + t.nanosec as i64
}

/// A wait or a timeout of `seconds` as clock nanoseconds (a negative one as none).
pub fn seconds_to_nanos(seconds: f64) -> i64 {
    (seconds.max(0.0) * 1e9) as i64
}

pub fn from_nanos(nanos: i64) -> Time {
    Time {
        sec: nanos.div_euclid(1_000_000_000) as i32,
        nanosec: nanos.rem_euclid(1_000_000_000) as u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_time_follows_clock_messages() {
        let c = Clock::new(true);
        assert!(c.waiting_for_clock());
        assert_eq!(c.now(), Time::default());
        c.on_clock(&Time {
            sec: 5,
            nanosec: 10,
        });
        assert_eq!(
            c.now(),
            Time {
                sec: 5,
                nanosec: 10
            }
        );
        c.on_clock(&Time { sec: 4, nanosec: 0 });
        assert_eq!(c.now().sec, 5, "no running backwards");
        c.on_clock(&Time::default());
        assert_eq!(c.now().sec, 0, "a reset to zero is taken");
        c.set_use_sim_time(false);
        assert!(c.now().sec > 1_700_000_000);
    }
}
