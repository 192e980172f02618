//! `--simulate`: core's simulated instruments (left and right hands, device ids 0 and 1,
//! each through its own port), streamed in real time through the same encoder the firmware
//! mirrors, so the browser cannot tell them from a board with two IMUs.
//!
//! The simulated instruments start their script (an initial rest in the ports, the
//! pivoting that calibrates them, the task) when something first consumes the stream: a
//! browser, a recording or the bridge's tracking ([`Relay::first_consumer`]). A page
//! opened a minute after the bridge so still sees the whole calibration, as it would with a
//! trainee who rests the instrument in its port once the page is up.
//!
//! `--simulate-trainee` ([`trainee_episodes`]) makes the instruments also do what trainees
//! do besides the task: each is pulled out of its port and put back into the same one
//! once a pass of the task (60 s), the left one first 27 s after the script starts (the
//! first time from 24 s on clear of the plan's rests; the pivot calibration is over by
//! ~11 s), the right one ~16 s later. Without it the samples are those of
//! [`Simulator::new`].

use std::time::Duration;

use glam::DVec3;
use laptrace_core::protocol::{encode, Message};
use laptrace_core::sim::{Episode, Instruments, MotionPlan, SimConfig, Simulator};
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

/// `--simulate-trainee`: the left instrument's first withdrawal starts at the first time
/// from this on, seconds after the script starts, clear of the plan's rests and its
/// pivoting (the tracker calibrates by ~11 s: the first rest after the pivoting).
pub const TRAINEE_FIRST_S: f64 = 24.0;

/// The right instrument's first withdrawal starts at least this long after the left one's
/// has ended, seconds (so the two cards are not out at once).
const TRAINEE_STAGGER_S: f64 = 10.0;

/// Time out of the port of each withdrawal, seconds.
pub const TRAINEE_OUT_S: f64 = 4.0;

/// The withdrawals cover this much of the script, seconds (a pass of the task each); after
/// it the instruments stay in their ports.
pub const TRAINEE_HORIZON_S: f64 = 4.0 * 3600.0;

/// Margin kept clear of the plan's rests and pivoting on either side of a withdrawal,
/// seconds.
const REST_MARGIN_S: f64 = 1.0;

/// One withdrawal from the port and back into the same one, from `start_s`: pulled out
/// over 0.8 s until the tip is 2 cm behind the port, moved about for [`TRAINEE_OUT_S`]
/// (3 cm up at the most), pushed back in over 0.8 s.
fn withdrawal(start_s: f64) -> Episode {
    Episode::Withdrawal {
        start_s,
        pull_s: 0.8,
        clearance_m: 0.02,
        out_s: TRAINEE_OUT_S,
        port_shift_m: DVec3::ZERO,
        wander_m: DVec3::new(0.02, -0.01, 0.03),
    }
}

/// The first start from `earliest_s` on (every 0.5 s) whose withdrawal is clear of the
/// plan's rests and pivoting, within one pass of the task.
fn first_clear_start(plan: &MotionPlan, earliest_s: f64) -> Option<f64> {
    let length_s = withdrawal(0.0).end_s();
    let steps = (plan.duration_s() / 0.5).ceil() as usize;
    (0..=steps)
        .map(|k| earliest_s + k as f64 * 0.5)
        .find(|&t| plan.is_clear_of_rests(t - REST_MARGIN_S, t + length_s + REST_MARGIN_S))
}

/// `--simulate-trainee`'s episodes of each instrument of `sim` (index order): one
/// withdrawal into the same port per pass of its task, at the same place in every pass
/// (the plan repeats), over [`TRAINEE_HORIZON_S`]. The left instrument's first starts at
/// [`TRAINEE_FIRST_S`] or the first time after it clear of the plan's rests and pivoting;
/// each next instrument's at least 10 s (`TRAINEE_STAGGER_S`) after the one before's ended.
pub fn trainee_episodes(sim: &Simulator) -> Vec<Vec<Episode>> {
    let devices = sim.samples_per_period();
    let mut earliest_s = TRAINEE_FIRST_S;
    (0..devices)
        .map(|index| {
            let plan = sim.plan_of(index);
            let Some(first_s) = first_clear_start(plan, earliest_s) else {
                return Vec::new();
            };
            earliest_s = withdrawal(first_s).end_s() + TRAINEE_STAGGER_S;
            let pass_s = plan.duration_s();
            (0..)
                .map(|pass| first_s + pass as f64 * pass_s)
                .take_while(|&t| t < TRAINEE_HORIZON_S)
                .map(withdrawal)
                .collect()
        })
        .collect()
}

/// What `--simulate` streams, with `--simulate-trainee`'s episodes if `trainee`.
pub fn simulator(trainee: bool) -> Simulator {
    let mut sim = Simulator::new(config());
    if trainee {
        for (index, episodes) in trainee_episodes(&sim).into_iter().enumerate() {
            sim.set_episodes(index, episodes);
        }
    }
    sim
}

/// Starts the simulated instruments on their own task, once something consumes the stream
/// (`trainee`: with [`trainee_episodes`]).
pub fn spawn(relay: &Relay, trainee: bool) -> tokio::task::JoinHandle<()> {
    let feed = relay.add_source(SOURCE_NAME);
    let relay = relay.clone();
    tokio::spawn(async move {
        if !relay.has_had_consumer() {
            tracing::info!(
                "simulator: starts its script (rest, pivoting, task) when a browser connects or a recording starts"
            );
        }
        relay.first_consumer().await;
        run(simulator(trainee), feed).await;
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

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::sim::Activity;

    #[test]
    fn without_the_flag_nothing_changes() {
        let sim = simulator(false);
        assert!((0..2).all(|i| sim.episodes(i).is_empty()));
        let mut plain = Simulator::new(config());
        let mut sim = sim;
        for _ in 0..200 {
            assert_eq!(sim.next_sample(), plain.next_sample());
        }
    }

    /// Each instrument is out of its port for [`TRAINEE_OUT_S`] once a pass, back in the
    /// same port, the left one first, after the pivoting and clear of the rests; the right
    /// one later, never out with the left one.
    #[test]
    fn the_trainee_withdraws_each_instrument_once_a_pass() {
        let sim = simulator(true);
        let starts: Vec<Vec<f64>> = (0..2)
            .map(|i| sim.episodes(i).iter().map(Episode::start_s).collect())
            .collect();
        eprintln!(
            "pass {:.1} s / {:.1} s; pivoting ends {:.1} s; first withdrawals at {:.1} s and {:.1} s; {} and {} in all",
            sim.plan_of(0).duration_s(),
            sim.plan_of(1).duration_s(),
            sim.plan_of(0).calibration_end_s(),
            starts[0][0],
            starts[1][0],
            starts[0].len(),
            starts[1].len()
        );
        for (i, s) in starts.iter().enumerate() {
            let plan = sim.plan_of(i);
            assert!(s[0] >= TRAINEE_FIRST_S && s[0] >= plan.calibration_end_s() + 5.0);
            assert!(s.len() > 100, "device {i}: {} withdrawals", s.len());
            assert!(s
                .windows(2)
                .all(|w| (w[1] - w[0] - plan.duration_s()).abs() < 1e-9));
            assert!(*s.last().unwrap() < TRAINEE_HORIZON_S);
        }
        // The first one must come early enough for a browser test.
        assert!(starts[0][0] < 40.0, "left: first at {} s", starts[0][0]);
        assert!(starts[1][0] >= sim.episodes(0)[0].end_s() + TRAINEE_STAGGER_S);
        for (i, s) in starts.iter().enumerate() {
            let end_s = sim.episodes(i)[0].end_s();
            for (t, in_port) in [
                (s[0] - 0.1, true),
                (s[0] + 0.8 + 0.5, false),
                (s[0] + 0.8 + TRAINEE_OUT_S - 0.5, false),
                (end_s + 0.1, true),
            ] {
                let truth = sim.truth_of(i, t);
                assert_eq!(truth.in_port, in_port, "device {i} at {t:.1} s");
                assert!(
                    truth.activity != Activity::Rest,
                    "device {i} rests at {t:.1} s"
                );
            }
            // Back in the same port.
            let before = sim.truth_of(i, s[0] - 0.1).pivot_m;
            let after = sim.truth_of(i, end_s + 0.1).pivot_m;
            assert!(
                (after - before).length() < 1e-9,
                "device {i}: {before} → {after}"
            );
        }
    }
}
