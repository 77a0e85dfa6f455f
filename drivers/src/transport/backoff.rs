//! Capped exponential backoff for reconnecting sources.

use std::time::Duration;

/// Deterministic capped exponential backoff: `initial, 2*initial, 4*initial,
/// ... max, max, ...`, reset to `initial` once a connection delivered data.
///
/// No jitter: each source is a single client of its own sensor, so there is
/// no herd to spread, and a fixed schedule makes reconnect behaviour
/// reproducible in tests and explainable from the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Backoff {
    initial: Duration,
    max: Duration,
    next: Duration,
    attempt: u32,
}

impl Backoff {
    pub fn new(initial: Duration, max: Duration) -> Self {
        let initial = initial.max(Duration::from_millis(1));
        let max = max.max(initial);
        Self { initial, max, next: initial, attempt: 0 }
    }

    /// The delay before the next attempt, and advances the schedule.
    pub fn next_delay(&mut self) -> Duration {
        let d = self.next;
        self.next = self.next.saturating_mul(2).min(self.max);
        self.attempt = self.attempt.saturating_add(1);
        d
    }

    /// Attempts since the last reset (1 after the first `next_delay`).
    pub fn attempt(&self) -> u32 {
        self.attempt
    }

    /// Back to `initial`: the link worked.
    pub fn reset(&mut self) {
        self.next = self.initial;
        self.attempt = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_to_the_cap_then_stays() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_millis(500));
        let got: Vec<u128> = (0..6).map(|_| b.next_delay().as_millis()).collect();
        assert_eq!(got, vec![100, 200, 400, 500, 500, 500]);
        assert_eq!(b.attempt(), 6);
    }

    #[test]
    fn reset_starts_over() {
        let mut b = Backoff::new(Duration::from_millis(100), Duration::from_secs(5));
        b.next_delay();
        b.next_delay();
        b.reset();
        assert_eq!(b.attempt(), 0);
        assert_eq!(b.next_delay(), Duration::from_millis(100));
    }

    #[test]
    fn max_below_initial_is_raised_to_initial() {
        let mut b = Backoff::new(Duration::from_secs(2), Duration::from_secs(1));
        assert_eq!(b.next_delay(), Duration::from_secs(2));
        assert_eq!(b.next_delay(), Duration::from_secs(2));
    }
}
