//! Throughput of the live tracker natively and as wasm, on the same simulated input, with a
//! checksum of every pose so the two builds can be compared bit for bit.
//!
//! `core` promises that the browser and the bridge compute the same numbers (ARCHITECTURE.md,
//! "one algorithm, one crate"). Rust does not contract `a * b + c` into a fused multiply-add
//! nor reorder float operations, so the two builds agree exactly unless a math function
//! (`sin`, `exp`, …) differs between the platform's libm and the one compiled to wasm; the
//! checksum tells. The instrument-mode tracker's poses are compared too (not timed). `cargo xtask bench` runs [`run`] natively (`examples/bench.rs`) and in
//! headless Chromium (`tests/browser/bench.mjs`, through [`bench_live_tracker`]) and prints
//! the wasm throughput as a fraction of native; the browser tests assert the checksums equal.
//!
//! Only the tracking is timed (the simulator runs before the clock starts, the checksums
//! after it stops): one [`Tracker::update`] per sample, as the live view runs it for each
//! sample it receives.

use laptrace_core::free::{Pose, Tracker, TrackerSettings};
use laptrace_core::instrument::{InstrumentSettings, InstrumentTracker};
use laptrace_core::profile::{ImuSample, SensorProfile};
use laptrace_core::sim::{SimConfig, Simulator};

/// Sample period of the simulated input, seconds (the firmware's 1 kHz).
pub const DT_S: f64 = 1e-3;

/// `n` samples of core's simulated instrument (the seed's analog board at 1 kHz, seed 1, the
/// default peg transfer, looped), in SI units through the profile the device announces.
pub fn simulated_samples(n: usize) -> Vec<ImuSample> {
    let mut sim = Simulator::new(SimConfig::default());
    let profile = SensorProfile::from_info(&sim.info());
    (0..n)
        .map(|_| profile.to_si(&sim.next_sample().raw))
        .collect()
}

/// FNV-1a, 64 bit (Fowler, Noll, Vo; IETF draft-eastlake-fnv): a checksum, not a MAC.
#[derive(Debug, Clone, Copy)]
pub struct Fnv1a(u64);

impl Default for Fnv1a {
    fn default() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }
}

impl Fnv1a {
    /// Adds the bytes of `x`'s bit pattern (so −0.0 and 0.0 differ, as they would on screen
    /// only after arithmetic: exactness is the point).
    pub fn f64(&mut self, x: f64) {
        for b in x.to_bits().to_le_bytes() {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// The hash so far.
    pub fn finish(self) -> u64 {
        self.0
    }
}

/// Adds one pose: orientation and position, every component.
pub fn hash_pose(h: &mut Fnv1a, p: &Pose) {
    let q = p.world_from_sensor;
    for x in [q.w, q.x, q.y, q.z] {
        h.f64(x);
    }
    for x in p.position_m.to_array() {
        h.f64(x);
    }
}

/// The live tracker over `samples`: the checksum of its poses.
pub fn track(samples: &[ImuSample]) -> u64 {
    let mut tracker = Tracker::new(TrackerSettings::default());
    let mut h = Fnv1a::default();
    for s in samples {
        let pose = tracker.update(s, DT_S);
        hash_pose(&mut h, &pose);
    }
    h.finish()
}

/// The live instrument-mode tracker (what the view runs for a device in instrument mode,
/// default geometry: the simulator's) over `samples`: the checksum of its poses (tip,
/// depth, orientation), 0 if the settings are refused. It covers instrument mode's code in
/// the comparison, and its one run is timed: what a replay of an instrument-mode session
/// costs per sample.
pub fn track_instrument(samples: &[ImuSample]) -> u64 {
    let Ok(mut tracker) = InstrumentTracker::new(InstrumentSettings::default(), DT_S) else {
        return 0;
    };
    let mut h = Fnv1a::default();
    let mut add = |p: laptrace_core::instrument::InstrumentPose| {
        let q = p.world_from_sensor;
        for x in [q.w, q.x, q.y, q.z, p.depth_m] {
            h.f64(x);
        }
        for x in p.tip_m.to_array() {
            h.f64(x);
        }
    };
    for s in samples {
        tracker.push(s, DT_S, &mut add);
    }
    tracker.finish(&mut add);
    h.finish()
}

/// Samples the instrument-mode checksum covers at most: a minute (initial rest,
/// calibration, the task's moves and rests); the instrument tracker costs several times
/// the free one, and a million of its samples would take longer than the timed runs.
pub const INSTRUMENT_SAMPLES: usize = 60_000;

/// One measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchResult {
    /// Samples tracked per run.
    pub samples: usize,
    /// Samples per second of the fastest run.
    pub samples_per_s: f64,
    /// [`track`]'s checksum.
    pub checksum: u64,
    /// [`track_instrument`]'s checksum over the first [`INSTRUMENT_SAMPLES`].
    pub instrument_checksum: u64,
    /// Samples per second of that run (poses hashed, one run).
    pub instrument_samples_per_s: f64,
}

impl BenchResult {
    /// As one line of JSON, the checksum as 16 hex digits (a JS number cannot hold 64 bits).
    pub fn to_json(&self) -> String {
        format!(
            "{{\"samples\":{},\"samples_per_s\":{:.1},\"checksum\":\"{:016x}\",\"instrument_checksum\":\"{:016x}\",\"instrument_samples_per_s\":{:.1}}}",
            self.samples,
            self.samples_per_s,
            self.checksum,
            self.instrument_checksum,
            self.instrument_samples_per_s
        )
    }
}

/// The live tracker over `samples`, poses discarded (what is timed: hashing a pose costs
/// about as much as making it, and would be measured with it).
fn track_poses_discarded(samples: &[ImuSample]) {
    let mut tracker = Tracker::new(TrackerSettings::default());
    for s in samples {
        std::hint::black_box(tracker.update(s, DT_S));
    }
}

/// Tracks `n` simulated samples `runs` times (at least once), timing each run with
/// `now_s` (a clock in seconds: `Instant` natively, `performance.now()` in the browser);
/// the checksums come from one more, untimed run of each tracker. The best run counts:
/// the others lost time to something else on the machine.
pub fn run(n: usize, runs: u32, now_s: impl Fn() -> f64) -> BenchResult {
    let samples = simulated_samples(n);
    let mut best_s = f64::INFINITY;
    for _ in 0..runs.max(1) {
        let t0 = now_s();
        track_poses_discarded(std::hint::black_box(&samples));
        best_s = best_s.min(now_s() - t0);
    }
    let instrument_samples = &samples[..n.min(INSTRUMENT_SAMPLES)];
    let t0 = now_s();
    let instrument_checksum = track_instrument(instrument_samples);
    let instrument_s = now_s() - t0;
    BenchResult {
        samples: n,
        samples_per_s: n as f64 / best_s.max(1e-9),
        checksum: track(&samples),
        instrument_checksum,
        instrument_samples_per_s: instrument_samples.len() as f64 / instrument_s.max(1e-9),
    }
}

/// The browser's entry point: [`run`] timed with `performance.now()`; returns
/// [`BenchResult::to_json`].
#[cfg(target_arch = "wasm32")]
#[wasm_bindgen::prelude::wasm_bindgen]
pub fn bench_live_tracker(samples: u32, runs: u32) -> String {
    let performance = web_sys::window().and_then(|w| w.performance());
    let now_s = move || match &performance {
        Some(p) => p.now() * 1e-3,
        None => js_sys::Date::now() * 1e-3,
    };
    run(samples as usize, runs, now_s).to_json()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksum_is_deterministic_and_sees_every_pose() {
        let samples = simulated_samples(3000);
        assert_eq!(track(&samples), track(&samples));
        let mut changed = samples.clone();
        changed[2999].gyr_rad_s.x += 1e-9;
        assert_ne!(track(&samples), track(&changed));
    }

    #[test]
    fn instrument_checksum_sees_the_tracking() {
        // 12 s: the initial rest and the calibration, so poses are emitted and tracked.
        let samples = simulated_samples(12_000);
        let a = track_instrument(&samples);
        assert_ne!(a, 0);
        assert_eq!(a, track_instrument(&samples));
        let mut changed = samples.clone();
        changed[8000].acc_m_s2.y += 1e-6;
        assert_ne!(a, track_instrument(&changed));
    }

    #[test]
    fn json_line() {
        let r = BenchResult {
            samples: 10,
            samples_per_s: 1.5e6,
            checksum: 0xab,
            instrument_checksum: 0x1,
            instrument_samples_per_s: 7e4,
        };
        assert_eq!(
            r.to_json(),
            "{\"samples\":10,\"samples_per_s\":1500000.0,\"checksum\":\"00000000000000ab\",\"instrument_checksum\":\"0000000000000001\",\"instrument_samples_per_s\":70000.0}"
        );
    }
}
