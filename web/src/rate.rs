//! Samples per second as received by this browser, which is what tells a user whether the
//! bridge and the network keep up with the device (the device's own rate is in its Info).

use std::collections::VecDeque;

/// Counts events in a sliding window of `window_ms` milliseconds of page time.
#[derive(Clone, Debug)]
pub struct RateMeter {
    window_ms: f64,
    /// (arrival time in ms, count) per batch, oldest first.
    batches: VecDeque<(f64, u64)>,
    in_window: u64,
}

impl RateMeter {
    pub fn new(window_ms: f64) -> Self {
        Self {
            window_ms,
            batches: VecDeque::new(),
            in_window: 0,
        }
    }

    /// Records `count` events that arrived at `now_ms` (e.g. `performance.now()`).
    pub fn record(&mut self, now_ms: f64, count: u64) {
        if count == 0 {
            return;
        }
        self.batches.push_back((now_ms, count));
        self.in_window += count;
        self.expire(now_ms);
    }

    /// Events per second over the window ending at `now_ms`, rounded to an integer.
    pub fn per_second(&mut self, now_ms: f64) -> u64 {
        self.expire(now_ms);
        (self.in_window as f64 * 1000.0 / self.window_ms).round() as u64
    }

    fn expire(&mut self, now_ms: f64) {
        while let Some(&(t_ms, count)) = self.batches.front() {
            if t_ms > now_ms - self.window_ms {
                break;
            }
            self.batches.pop_front();
            self.in_window -= count;
        }
    }
}

impl Default for RateMeter {
    /// A one-second window, so the number reads directly as "samples/s".
    fn default() -> Self {
        Self::new(1000.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steady_stream_reads_its_rate() {
        let mut meter = RateMeter::default();
        // 1000 samples/s arriving in 20-sample WebSocket chunks every 20 ms, for 3 s.
        let mut t_ms = 0.0;
        while t_ms < 3000.0 {
            meter.record(t_ms, 20);
            t_ms += 20.0;
        }
        assert_eq!(meter.per_second(t_ms - 20.0), 1000);
    }

    #[test]
    fn stops_reading_once_the_stream_stops() {
        let mut meter = RateMeter::default();
        meter.record(0.0, 500);
        meter.record(500.0, 500);
        assert_eq!(meter.per_second(999.0), 1000);
        assert_eq!(meter.per_second(1200.0), 500);
        assert_eq!(meter.per_second(1500.0), 0);
        assert_eq!(meter.per_second(10_000.0), 0);
    }

    #[test]
    fn window_scales_to_per_second() {
        let mut meter = RateMeter::new(250.0);
        meter.record(100.0, 50);
        assert_eq!(meter.per_second(100.0), 200);
    }

    #[test]
    fn empty_batches_are_ignored() {
        let mut meter = RateMeter::default();
        meter.record(0.0, 0);
        assert_eq!(meter.per_second(0.0), 0);
    }
}
