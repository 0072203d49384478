//! Time: the one monotonic clock every timestamp of a run is read from, and
//! the pacing of frames.
//!
//! [`Clock`] counts nanoseconds from the run's start on the operating
//! system's monotonic clock (`CLOCK_MONOTONIC` on Linux, via
//! [`std::time::Instant`]); the window thread reads it as each input event
//! arrives and the render thread as each frame is presented, so click and
//! onset times are directly comparable.

use std::time::{Duration, Instant};

/// Nanoseconds since the run started, on the monotonic clock.
#[derive(Debug, Clone, Copy)]
pub struct Clock {
    start: Instant,
}

impl Clock {
    /// A clock reading zero now.
    #[must_use]
    pub fn start() -> Clock {
        Clock {
            start: Instant::now(),
        }
    }

    /// Nanoseconds since [`Clock::start`].
    #[must_use]
    pub fn now_ns(&self) -> u64 {
        self.ns_at(Instant::now())
    }

    /// `instant` on this clock (zero if it is before the start).
    #[must_use]
    pub fn ns_at(&self, instant: Instant) -> u64 {
        u64::try_from(instant.saturating_duration_since(self.start).as_nanos()).unwrap_or(u64::MAX)
    }

    /// The instant `t_ns` on this clock.
    #[must_use]
    pub fn instant(&self, t_ns: u64) -> Instant {
        self.start + Duration::from_nanos(t_ns)
    }
}

/// Frame pacing: when to start drawing the next frame.
///
/// With Fifo presentation on a real display, acquiring the next image blocks
/// until the display has taken the previous frame, and that is what paces
/// frames. Software drivers (and virtual displays) do not block, so the
/// pacer also waits: it wakes [`PACING_FRACTION`] of a refresh period after
/// its previous wake-up, never earlier than now. Waking slightly faster than
/// the refresh means a blocking display is never missed because the pacer
/// woke late; the display's own blocking then sets the rate.
#[derive(Debug, Clone)]
pub struct FramePacer {
    step: Duration,
    next: Option<Instant>,
}

/// The pacer's step as a fraction of the refresh period.
pub const PACING_FRACTION: f64 = 0.98;

impl FramePacer {
    /// A pacer for a display refreshing at `refresh_hz`.
    #[must_use]
    pub fn new(refresh_hz: f64) -> FramePacer {
        FramePacer {
            step: Duration::from_secs_f64(PACING_FRACTION / refresh_hz),
            next: None,
        }
    }

    /// The time between wake-ups when nothing blocks.
    #[must_use]
    pub fn step(&self) -> Duration {
        self.step
    }

    /// Forgets the previous wake-up: the next one is at once.
    pub fn restart(&mut self) {
        self.next = None;
    }

    /// When to wake for the next frame, given that it is `now`; then
    /// advances. The first call returns `now`.
    pub fn next_wake(&mut self, now: Instant) -> Instant {
        let wake = self.next.map_or(now, |next| next.max(now));
        self.next = Some(wake + self.step);
        wake
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pacer_steps_evenly_and_never_schedules_into_the_past() {
        let mut pacer = FramePacer::new(50.0);
        let t0 = Instant::now();
        assert_eq!(pacer.next_wake(t0), t0);
        let step = Duration::from_secs_f64(0.98 / 50.0);
        // On time: wake-ups a step apart, whatever the work in between.
        let w1 = pacer.next_wake(t0 + Duration::from_millis(3));
        assert_eq!(w1, t0 + step);
        // Late (a blocking present): wake at once, and step on from there,
        // with no burst of catch-up frames.
        let late = t0 + Duration::from_millis(100);
        assert_eq!(pacer.next_wake(late), late);
        assert_eq!(pacer.next_wake(late), late + step);
    }

    #[test]
    fn clock_round_trips_instants() {
        let clock = Clock::start();
        let t = clock.now_ns() + 1_234_567;
        assert_eq!(clock.ns_at(clock.instant(t)), t);
    }
}
