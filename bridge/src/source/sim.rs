//! `--simulate`: core's simulated instruments (left and right hands, device ids 0 and 1,
//! each through its own port), streamed in real time through the same encoder the firmware
//! mirrors, so the browser cannot tell them from a board with two IMUs.
//!
//! The simulated instruments start their script (an initial rest in the ports, the
//! pivoting that calibrates them, the task) when something first consumes the stream: a
//! browser, a recording or the bridge's tracking ([`Relay::first_consumer`]). A page
//! opened a minute after the bridge so still sees the whole calibration, as it would with a
//! trainee who rests the instrument in its port once the page is up.

use std::time::Duration;

use laptrace_core::protocol::{encode, Message};
use laptrace_core::sim::{Instruments, SimConfig, Simulator};
use tokio::time::{Instant, MissedTickBehavior};

use crate::relay::{Feed, Relay};

/// Name of this source in `/api/health`.
pub const SOURCE_NAME: &str = "simulator";

/// One broadcast chunk per tick: 10 sample periods at 1 kHz, like a serial read would give.
const TICK: Duration = Duration::from_millis(10);

/// Late ticks on a busy machine are caught up in full, so the rate stays exact; after a
/// longer stall (a suspended laptop, a debugger) only this much is sent at once and the rest
/// of the missed time is skipped, not replayed in a burst.
const MAX_CATCH_UP: Duration = Duration::from_secs(1);

/// The firmware repeats its Info this often, so a late decoder learns the profile.
const INFO_PERIOD: Duration = Duration::from_secs(1);

/// Distance between the two simulated ports, metres (a box trainer's ~10 cm).
pub const PIVOT_SPACING_M: f64 = 0.1;

/// What `--simulate` streams: two instruments, ids 0 (left) and 1 (right), 1 kHz each.
pub fn config() -> SimConfig {
    SimConfig {
        instruments: Instruments::Two {
            pivot_spacing_m: PIVOT_SPACING_M,
        },
        ..SimConfig::default()
    }
}

/// Starts the simulated instruments on their own task, once something consumes the stream.
pub fn spawn(relay: &Relay) -> tokio::task::JoinHandle<()> {
    let feed = relay.add_source(SOURCE_NAME);
    let relay = relay.clone();
    tokio::spawn(async move {
        if !relay.has_had_consumer() {
            tracing::info!(
                "simulator: starts its script (rest, pivoting, task) when a browser connects or a recording starts"
            );
        }
        relay.first_consumer().await;
        run(Simulator::new(config()), feed).await;
    })
}

/// Streams `sim` forever: each tick encodes as many sample periods (one sample per device
/// each) as wall-clock time says are due, counted from a fixed start, so the long-run rate
/// is exactly the simulator's rate. Every device's Info is repeated every second.
pub async fn run(mut sim: Simulator, mut feed: Feed) {
    let infos = sim.infos();
    let per_period = sim.samples_per_period();
    let rate_hz = f64::from(infos[0].sample_rate_hz.max(1));
    let periods_per_info = (INFO_PERIOD.as_secs_f64() * rate_hz).round().max(1.0) as u64;
    let max_catch_up_periods = (MAX_CATCH_UP.as_secs_f64() * rate_hz).ceil() as u64;

    let mut interval = tokio::time::interval(TICK);
    interval.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut clock_start = Instant::now();
    let mut periods_sent: u64 = 0;
    let mut chunk = Vec::new();
    let encode_infos = |chunk: &mut Vec<u8>| {
        for info in &infos {
            encode(&Message::Info(*info), chunk);
        }
    };
    encode_infos(&mut chunk);
    feed.push(&chunk);
    loop {
        interval.tick().await;
        let mut periods_due = (clock_start.elapsed().as_secs_f64() * rate_hz) as u64;
        if periods_due > periods_sent + max_catch_up_periods {
            let skipped = periods_due - periods_sent - max_catch_up_periods;
            clock_start += Duration::from_secs_f64(skipped as f64 / rate_hz);
            periods_due = periods_sent + max_catch_up_periods;
            tracing::warn!(
                "simulator: stalled; skipped {skipped} sample periods of wall-clock time"
            );
        }
        chunk.clear();
        while periods_sent < periods_due {
            if periods_sent > 0 && periods_sent.is_multiple_of(periods_per_info) {
                encode_infos(&mut chunk);
            }
            for _ in 0..per_period {
                encode(&Message::Sample(sim.next_sample()), &mut chunk);
            }
            periods_sent += 1;
        }
        if !chunk.is_empty() {
            feed.push(&chunk);
        }
    }
}
