//! Warnings that a flood could repeat (refused connections): at most one per period, with
//! how many happened since the last, so a hostile client cannot fill the journal.

use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Counts events; says when one is due to be warned about.
#[derive(Debug)]
pub struct Throttle {
    period: Duration,
    /// (events since the last warning, when that warning was).
    state: Mutex<(u64, Option<Instant>)>,
}

impl Throttle {
    pub const fn new(period: Duration) -> Self {
        Self {
            period,
            state: Mutex::new((0, None)),
        }
    }

    /// The period between warnings.
    pub fn period(&self) -> Duration {
        self.period
    }

    /// Counts one event; `Some(n)` (the events since the last warning, this one included)
    /// when a warning is due now.
    pub fn event(&self) -> Option<u64> {
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let (count, last) = &mut *state;
        *count += 1;
        if last.is_some_and(|t| t.elapsed() < self.period) {
            return None;
        }
        *last = Some(Instant::now());
        Some(std::mem::take(count))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_warning_per_period_with_the_count() {
        let t = Throttle::new(Duration::from_millis(200));
        assert_eq!(t.event(), Some(1));
        assert_eq!(t.event(), None);
        assert_eq!(t.event(), None);
        std::thread::sleep(Duration::from_millis(250));
        assert_eq!(t.event(), Some(3));
    }
}
