//! Reconnect delays: quick first retry (a bridge restart takes about a second), doubling up
//! to a cap so a bridge that stays down costs one attempt every couple of seconds.

/// Exponential backoff between `initial_ms` and `max_ms`.
#[derive(Clone, Debug)]
pub struct Backoff {
    initial_ms: u32,
    max_ms: u32,
    next_ms: u32,
}

impl Backoff {
    pub fn new(initial_ms: u32, max_ms: u32) -> Self {
        Self {
            initial_ms,
            max_ms,
            next_ms: initial_ms,
        }
    }

    /// The delay before the next attempt; each call doubles the one after it, up to the cap.
    pub fn next_delay_ms(&mut self) -> u32 {
        let delay = self.next_ms;
        self.next_ms = self.next_ms.saturating_mul(2).min(self.max_ms);
        delay
    }

    /// Back to the quick first retry, once a connection has succeeded.
    pub fn reset(&mut self) {
        self.next_ms = self.initial_ms;
    }
}

impl Default for Backoff {
    /// 0.5 s, 1 s, 2 s, 2 s, ...
    fn default() -> Self {
        Self::new(500, 2000)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_up_to_the_cap_and_resets() {
        let mut backoff = Backoff::default();
        let delays: Vec<u32> = (0..5).map(|_| backoff.next_delay_ms()).collect();
        assert_eq!(delays, [500, 1000, 2000, 2000, 2000]);
        backoff.reset();
        assert_eq!(backoff.next_delay_ms(), 500);
    }
}
