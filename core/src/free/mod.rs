//! Free mode: one IMU tracked on its own, with nothing to constrain it (no pivot), so its
//! tilt holds for minutes (its heading drifts: no magnetometer) and its position for a
//! second or two after each rest.
//! LapTrace's trackers, and the seed's method as a baseline. Instrument (trocar) mode, where
//! a pivot makes position observable, is [`crate::instrument`].
//!
//! | module | job |
//! | --- | --- |
//! | `tracker.rs` | [`Tracker`]: the live tracker, one sample at a time (what the live view runs), state saved and restored |
//! | [`rest`] | rest detection (bias, gravity and zero-velocity updates happen at rest) |
//! | [`ins`] | the error-state Kalman filter: strapdown integration per sample, a Kalman step every `kf_period_s` |
//! | [`live`] | the causal tracker: start-up rest, rest detection, the filter, free-mode position |
//! | [`offline`] | the smoother for recordings: the filter forward, Rauch-Tung-Striebel backward |
//! | [`position`] | free-mode position for recordings: a second smoother over the rests |
//! | [`seed`] | the seed report's Appendix B, reproduced on SI inputs |
//!
//! The one entry point for a whole recording is [`process_batch`] (the `laptrace process`
//! command line and the replay view); the live view drives [`Tracker`] one sample at a
//! time, which runs [`live`] (or [`seed`]).
//!
//! Frames and units: `world_from_sensor` takes sensor-frame vectors to the world frame
//! (`v_world = q ⊗ v_sensor ⊗ q*`), world Z up; the heading (rotation about world Z) is
//! arbitrary and drifts, since nothing without a magnetometer observes it. Positions are in
//! metres, in the world frame, from where tracking started.
//!
//! Accuracy on the BROAD benchmark (real IMU, optical ground truth) is measured by
//! `cargo xtask bench`, beside the peers (VQF, Fusion, Madgwick, Mahony) in the same run.

pub mod ins;
pub mod live;
pub mod offline;
pub mod position;
pub mod rest;
pub mod seed;
mod tracker;

use glam::{DQuat, DVec3};

pub use tracker::{Pose, Tracker, TrackerSettings, TrackerState};

use crate::profile::ImuSample;
use crate::Pass;

/// Which tracker.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Algorithm {
    /// LapTrace's error-state filter (and smoother, offline).
    LapTrace,
    /// The seed report's method (Appendix B), as a baseline.
    Seed,
}

/// Settings of every algorithm.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Settings {
    /// The live filter.
    pub live: live::LiveSettings,
    /// The offline smoother.
    pub offline: offline::OfflineSettings,
    /// The seed's method.
    pub seed: seed::SeedSettings,
}

/// One output sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Output {
    /// `v_world = world_from_sensor * v_sensor`, world Z up, heading arbitrary.
    pub world_from_sensor: DQuat,
    /// Sensor position, world frame, metres, from where tracking started.
    pub position_m: DVec3,
    /// Whether the sample was judged to be at rest.
    pub at_rest: bool,
}

impl Output {
    /// The sample as eight numbers: quaternion w, x, y, z, position x, y, z, rest 0/1.
    /// The one layout of the broad bench's output dumps and of the offline digest's hashes.
    pub fn to_array(&self) -> [f64; 8] {
        let q = self.world_from_sensor;
        [
            q.w,
            q.x,
            q.y,
            q.z,
            self.position_m.x,
            self.position_m.y,
            self.position_m.z,
            f64::from(u8::from(self.at_rest)),
        ]
    }
}

/// Processes a whole recording sampled every `dt_s` seconds: one [`Output`] per input
/// sample, in order.
///
/// - `Pass::Live` runs the causal tracker exactly as the live view does (same output as
///   feeding the samples one by one to [`Tracker`]).
/// - `Pass::Offline` uses the whole recording: the error-state filter forward, a
///   Rauch-Tung-Striebel smoother backward, rests detected acausally, and a second smoother
///   for the free-mode path. More accurate than live; memory grows with the recording
///   (about 3.5 kB per Kalman step, i.e. 35 kB per second of recording at the default
///   0.1 s period, plus the output).
/// - `Algorithm::Seed` is the seed report's method in either mode (it has no offline form).
///
/// Samples before the tracker has started (during its start-up rest) get the first
/// estimate offline, and the identity live (the live view shows `Pose::started`).
pub fn process_batch(
    samples: &[ImuSample],
    dt_s: f64,
    pass: Pass,
    algorithm: Algorithm,
    settings: &Settings,
) -> Vec<Output> {
    match (algorithm, pass) {
        (Algorithm::LapTrace, Pass::Offline) => offline::smooth(samples, dt_s, &settings.offline),
        (Algorithm::LapTrace, Pass::Live) => {
            let mut f = live::LiveFilter::<9>::new(settings.live);
            samples
                .iter()
                .map(|s| {
                    let o = f.update(s, dt_s);
                    Output {
                        world_from_sensor: o.world_from_sensor,
                        position_m: o.position_m,
                        at_rest: o.at_rest,
                    }
                })
                .collect()
        }
        (Algorithm::Seed, _) => {
            let mut t = seed::SeedTracker::new(settings.seed);
            samples.iter().map(|s| t.update(s, dt_s)).collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use std::sync::OnceLock;

    use super::*;
    use crate::profile::SensorProfile;
    use crate::sim::{SimConfig, Simulator, Truth};

    const DT_S: f64 = 1e-3;

    /// 40 s of the simulated peg transfer (the seed's analog board at 1 kHz) with its truth,
    /// made once for all tests.
    fn simulated() -> &'static (Vec<ImuSample>, Vec<Truth>) {
        static DATA: OnceLock<(Vec<ImuSample>, Vec<Truth>)> = OnceLock::new();
        DATA.get_or_init(|| {
            let mut sim = Simulator::new(SimConfig {
                seed: 7,
                ..SimConfig::default()
            });
            let profile = SensorProfile::from_info(&sim.info());
            (0..40_000)
                .map(|i| {
                    let raw = sim.next_sample().raw;
                    (profile.to_si(&raw), sim.truth_at(i as f64 * DT_S))
                })
                .unzip()
        })
    }

    /// Mean tilt error (degrees) over the samples in motion after the first 2 s.
    fn mean_tilt_deg(out: &[Output], truth: &[Truth]) -> f64 {
        let (mut sum, mut n) = (0.0, 0);
        for (o, t) in out.iter().zip(truth).skip(2000) {
            if t.at_rest {
                continue;
            }
            let e = crate::accuracy::error_in_world(o.world_from_sensor, t.world_from_sensor);
            sum += crate::accuracy::tilt_rad(e).to_degrees();
            n += 1;
        }
        sum / n.max(1) as f64
    }

    #[test]
    fn batch_live_is_the_tracker_sample_by_sample() {
        let (samples, _) = simulated();
        let batch = process_batch(
            samples,
            DT_S,
            Pass::Live,
            Algorithm::LapTrace,
            &Settings::default(),
        );
        let mut tracker = Tracker::new(TrackerSettings::default());
        for (s, b) in samples.iter().zip(&batch) {
            let p = tracker.update(s, DT_S);
            assert_eq!(p.world_from_sensor, b.world_from_sensor);
            assert_eq!(p.position_m, b.position_m);
            assert_eq!(p.at_rest, b.at_rest);
        }
    }

    #[test]
    fn live_and_offline_track_the_simulated_tilt() {
        let (samples, truth) = simulated();
        let settings = Settings::default();
        let live = process_batch(samples, DT_S, Pass::Live, Algorithm::LapTrace, &settings);
        let offline = process_batch(samples, DT_S, Pass::Offline, Algorithm::LapTrace, &settings);
        let seed = process_batch(samples, DT_S, Pass::Live, Algorithm::Seed, &settings);
        let (l, o, s) = (
            mean_tilt_deg(&live, truth),
            mean_tilt_deg(&offline, truth),
            mean_tilt_deg(&seed, truth),
        );
        eprintln!("mean tilt error in motion: live {l:.3}°, offline {o:.3}°, seed {s:.2}°");
        // The simulated analog board's own errors (1 % scale factors, its output filter's
        // lag, 10-bit steps) set the floor here; on real data (tests/broad.rs) the smoother
        // is clearly better than the filter.
        assert!(l < 1.0, "live {l:.3}°");
        assert!(o < 1.0, "offline {o:.3}°");
        assert!(s > 3.0 * l, "seed {s:.2}° vs live {l:.3}°");
        assert_eq!(offline.len(), samples.len());
    }

    #[test]
    fn rests_are_found_and_nothing_fast_is_taken_for_rest() {
        // What a false rest costs is its zero-velocity update: the true speed there.
        let (samples, truth) = simulated();
        let flags = offline::rest_flags(samples, DT_S, &live::LiveSettings::default(), false);
        let (mut rest, mut rest_found, mut detected) = (0, 0, 0);
        let (mut worst_speed_m_s, mut sum_speed_m_s) = (0.0f64, 0.0);
        for i in 2000..flags.len() - 1 {
            let t = &truth[i];
            if t.at_rest {
                rest += 1;
                rest_found += usize::from(flags[i]);
            }
            if flags[i] {
                let speed_m_s =
                    (truth[i + 1].sensor_position_m - t.sensor_position_m).length() / DT_S;
                worst_speed_m_s = worst_speed_m_s.max(speed_m_s);
                sum_speed_m_s += speed_m_s;
                detected += 1;
            }
        }
        let found = rest_found as f64 / rest.max(1) as f64;
        let mean_speed_m_s = sum_speed_m_s / detected.max(1) as f64;
        eprintln!(
            "rests found {:.1} %; true speed at detected rests: mean {:.1} mm/s, worst {:.1} mm/s",
            100.0 * found,
            1e3 * mean_speed_m_s,
            1e3 * worst_speed_m_s
        );
        assert!(rest > 1000, "the simulated task has rests");
        assert!(
            found > 0.6,
            "only {:.1} % of the rest samples found",
            100.0 * found
        );
        assert!(mean_speed_m_s < 0.002, "mean speed {mean_speed_m_s:.4} m/s");
        assert!(
            worst_speed_m_s < 0.05,
            "worst speed {worst_speed_m_s:.4} m/s"
        );
    }

    #[test]
    fn gravity_magnitude_is_what_the_accelerometer_reads_at_rest() {
        // An accelerometer that reads 1.2 % high (BROAD's reads 9.82-9.95 m/s²).
        let (samples, truth) = simulated();
        let scaled: Vec<ImuSample> = samples
            .iter()
            .map(|s| ImuSample {
                acc_m_s2: s.acc_m_s2 * 1.012,
                ..*s
            })
            .collect();
        let mut f = live::LiveFilter::<9>::new(live::LiveSettings::default());
        let (mut sum, mut n) = (0.0, 0usize);
        for (s, t) in scaled.iter().zip(truth) {
            f.update(s, DT_S);
            if t.at_rest {
                sum += s.acc_m_s2.length();
                n += 1;
            }
        }
        let read_m_s2 = sum / n as f64;
        let g = f.state().ins.nominal.gravity_m_s2;
        assert!(
            (g - read_m_s2).abs() < 0.02,
            "estimate {g:.3} vs reading {read_m_s2:.3}"
        );
        assert!(
            (g - crate::STANDARD_GRAVITY_M_S2).abs() > 0.05,
            "follows the reading"
        );
    }

    #[test]
    fn seed_saved_state_continues_identically() {
        let (samples, _) = simulated();
        let samples = &samples[..5000];
        let settings = TrackerSettings {
            algorithm: Algorithm::Seed,
            ..TrackerSettings::default()
        };
        let mut whole = Tracker::new(settings);
        let a: Vec<_> = samples.iter().map(|s| whole.update(s, DT_S)).collect();
        let mut first = Tracker::new(settings);
        let mut b: Vec<_> = samples[..2345]
            .iter()
            .map(|s| first.update(s, DT_S))
            .collect();
        let mut second = Tracker::from_state(settings, *first.state());
        b.extend(samples[2345..].iter().map(|s| second.update(s, DT_S)));
        assert_eq!(a, b);
    }

    #[test]
    fn live_filter_split_across_kalman_steps_and_start_up_continues_identically() {
        let (samples, _) = simulated();
        let settings = live::LiveSettings::default();
        let mut whole = live::LiveFilter::<9>::new(settings);
        let a: Vec<_> = samples.iter().map(|s| whole.update(s, DT_S)).collect();
        // Split during the start-up rest, mid-epoch and on an epoch boundary.
        for split in [200, 12_345, 20_000] {
            let mut first = live::LiveFilter::<9>::new(settings);
            let mut b: Vec<_> = samples[..split]
                .iter()
                .map(|s| first.update(s, DT_S))
                .collect();
            let mut second = live::LiveFilter::from_state(settings, *first.state());
            b.extend(samples[split..].iter().map(|s| second.update(s, DT_S)));
            assert_eq!(a, b, "split at {split}");
        }
    }
}
