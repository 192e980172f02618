//! `--simulate`: core's simulated instrument, streamed in real time through the same
//! encoder the firmware mirrors, so the browser cannot tell it from a board.

use std::time::Duration;

use laptrace_core::protocol::{encode, Message};
use laptrace_core::sim::{SimConfig, Simulator};
use tokio::time::{Instant, MissedTickBehavior};

use crate::relay::{Feed, Relay};

/// Name of this source in `/api/health`.
pub const SOURCE_NAME: &str = "simulator";

/// One broadcast chunk per tick: 10 samples at 1 kHz, like a serial read would give.
const TICK: Duration = Duration::from_millis(10);

/// Late ticks on a busy machine are caught up in full, so the rate stays exact; after a
/// longer stall (a suspended laptop, a debugger) only this much is sent at once and the rest
/// of the missed time is skipped, not replayed in a burst.
const MAX_CATCH_UP: Duration = Duration::from_secs(1);

/// The firmware repeats its Info this often, so a late decoder learns the profile.
const INFO_PERIOD: Duration = Duration::from_secs(1);

/// Starts the simulated instrument on its own task.
pub fn spawn(relay: &Relay) -> tokio::task::JoinHandle<()> {
    let feed = relay.add_source(SOURCE_NAME);
    tokio::spawn(run(Simulator::new(SimConfig::default()), feed))
}

/// Streams `sim` forever: each tick encodes as many samples as wall-clock time says are due,
/// counted from a fixed start, so the long-run rate is exactly the simulator's rate.
pub async fn run(mut sim: Simulator, mut feed: Feed) {
    let info = sim.info();
    let rate_hz = f64::from(info.sample_rate_hz.max(1));
    let samples_per_info = (INFO_PERIOD.as_secs_f64() * rate_hz).round().max(1.0) as u64;
    let max_catch_up_samples = (MAX_CATCH_UP.as_secs_f64() * rate_hz).ceil() as u64;

    let mut interval = tokio::time::interval(TICK);
    interval.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut clock_start = Instant::now();
    let mut samples_sent: u64 = 0;
    let mut chunk = Vec::new();
    encode(&Message::Info(info), &mut chunk);
    feed.push(&chunk);
    loop {
        interval.tick().await;
        let mut samples_due = (clock_start.elapsed().as_secs_f64() * rate_hz) as u64;
        if samples_due > samples_sent + max_catch_up_samples {
            let skipped = samples_due - samples_sent - max_catch_up_samples;
            clock_start += Duration::from_secs_f64(skipped as f64 / rate_hz);
            samples_due = samples_sent + max_catch_up_samples;
            tracing::warn!("simulator: stalled; skipped {skipped} samples of wall-clock time");
        }
        chunk.clear();
        while samples_sent < samples_due {
            if samples_sent > 0 && samples_sent.is_multiple_of(samples_per_info) {
                encode(&Message::Info(info), &mut chunk);
            }
            encode(&Message::Sample(sim.next_sample()), &mut chunk);
            samples_sent += 1;
        }
        if !chunk.is_empty() {
            feed.push(&chunk);
        }
    }
}
