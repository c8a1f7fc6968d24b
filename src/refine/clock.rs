//! The refiner's clock: where a [`Budget::Micros`](super::Budget::Micros) step finds its
//! deadline, and where the timed schedule ([`Schedule::Timed`](super::Schedule::Timed)) and
//! the batch sizes find the cost of a ray.
//!
//! The program uses the [`SystemClock`]. A test injects a [`ManualClock`], which moves only when
//! told — by a test tracer that charges a fixed cost per ray, or by a fixed tick per reading —
//! so that a timed step, and every decision the schedule takes from the times, is the same on
//! every run whatever the machine's load.

use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

/// A monotonic clock.
pub trait Clock: Send + Sync + fmt::Debug {
    /// The time since the clock's origin; never less than an earlier reading.
    fn now(&self) -> Duration;
}

/// The real clock ([`Instant`]), its origin when it was made.
#[derive(Clone, Copy, Debug)]
pub struct SystemClock {
    origin: Instant,
}

impl SystemClock {
    /// The real clock, its origin now.
    pub fn new() -> Self {
        Self {
            origin: Instant::now(),
        }
    }
}

impl Default for SystemClock {
    fn default() -> Self {
        Self::new()
    }
}

impl Clock for SystemClock {
    fn now(&self) -> Duration {
        self.origin.elapsed()
    }
}

/// A clock that moves only when told: by [`Self::advance`], and by `tick` after every
/// reading (0 by default). It starts at 0.
#[derive(Debug, Default)]
pub struct ManualClock {
    now_ns: AtomicU64,
    tick_ns: u64,
}

impl ManualClock {
    /// A clock at 0 that moves only by [`Self::advance`].
    pub fn new() -> Self {
        Self::default()
    }

    /// A clock at 0 that also moves by `tick` after every reading (so a loop that waits on it
    /// ends after a known number of readings).
    pub fn ticking(tick: Duration) -> Self {
        Self {
            now_ns: AtomicU64::new(0),
            tick_ns: nanos(tick),
        }
    }

    /// Moves the clock on by `dt`.
    pub fn advance(&self, dt: Duration) {
        self.now_ns.fetch_add(nanos(dt), Ordering::Relaxed);
    }
}

impl Clock for ManualClock {
    fn now(&self) -> Duration {
        Duration::from_nanos(self.now_ns.fetch_add(self.tick_ns, Ordering::Relaxed))
    }
}

/// `d` in whole nanoseconds, saturating (584 years).
fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_manual_clock_moves_only_when_told() {
        let c = ManualClock::new();
        assert_eq!(c.now(), Duration::ZERO);
        assert_eq!(c.now(), Duration::ZERO);
        c.advance(Duration::from_micros(7));
        assert_eq!(c.now(), Duration::from_micros(7));
        let t = ManualClock::ticking(Duration::from_nanos(3));
        let readings: Vec<Duration> = (0..3).map(|_| t.now()).collect();
        assert_eq!(readings, [0, 3, 6].map(Duration::from_nanos));
        t.advance(Duration::from_nanos(10));
        assert_eq!(t.now(), Duration::from_nanos(19));
    }
}
