//! Orientation fusion and free-mode position: LapTrace's trackers, and the seed's method as a
//! baseline.
//!
//! | module | job |
//! | --- | --- |
//! | [`ins`] | the error-state Kalman filter: strapdown integration per sample, a Kalman step every `kf_period_s` |
//! | [`live`] | the causal tracker: start-up rest, rest detection, the filter, free-mode position |
//! | [`offline`] | the smoother for recordings: the filter forward, Rauch-Tung-Striebel backward |
//! | [`position`] | free-mode position for recordings: a second smoother over the rests |
//! | [`seed`] | the seed report's Appendix B, reproduced on SI inputs |
//! | [`quat`], [`linalg`] | the exponential map and the small matrices the filters share |
//!
//! The one entry point for a whole recording is [`process_batch`] (the `laptrace process`
//! command line and the replay view); the live view drives [`crate::tracker::Tracker`] one
//! sample at a time, which runs [`live`] (or [`seed`]).
//!
//! Frames and units: `world_from_sensor` takes sensor-frame vectors to the world frame
//! (`v_world = q ⊗ v_sensor ⊗ q*`), world Z up; the heading (rotation about world Z) is
//! arbitrary and drifts, since nothing without a magnetometer observes it. Positions are in
//! metres, in the world frame, from where tracking started.
//!
//! Accuracy on the BROAD benchmark (real IMU, optical ground truth) is measured by
//! `cargo xtask bench`; the numbers are in the closing note of issue 3.

pub mod ins;
pub mod linalg;
pub mod live;
pub mod offline;
pub mod position;
pub mod quat;
pub mod seed;

use glam::{DQuat, DVec3};

use crate::profile::ImuSample;

/// Gain of a first-order low-pass with time constant `tau_s` sampled every `dt_s`
/// (exact discretisation: 1 − e^(−dt/τ)); 1 for τ ≤ 0.
pub fn gain_from_tau(dt_s: f64, tau_s: f64) -> f64 {
    crate::rest::low_pass_gain(dt_s, tau_s)
}

/// Causal (one sample at a time, as the live view needs) or offline (the whole recording
/// at once, future samples included).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Causal.
    Live,
    /// Uses the whole recording.
    Offline,
}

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

/// Processes a whole recording sampled every `dt_s` seconds: one [`Output`] per input
/// sample, in order.
///
/// - `Mode::Live` runs the causal tracker exactly as the live view does (same output as
///   feeding the samples one by one to [`crate::tracker::Tracker`]).
/// - `Mode::Offline` uses the whole recording: the error-state filter forward, a
///   Rauch-Tung-Striebel smoother backward, rests detected acausally, and a second smoother
///   for the free-mode path. More accurate than live; memory grows with the recording
///   (about 3 kB per Kalman step, i.e. 30 kB per second at the default 0.1 s period).
/// - `Algorithm::Seed` is the seed report's method in either mode (it has no offline form).
///
/// Samples before the tracker has started (its start-up rest) get the first estimate
/// offline, and the start-up orientation (level from the accelerometer, or identity before
/// any) live.
pub fn process_batch(
    samples: &[ImuSample],
    dt_s: f64,
    mode: Mode,
    algorithm: Algorithm,
    settings: &Settings,
) -> Vec<Output> {
    match (algorithm, mode) {
        (Algorithm::LapTrace, Mode::Offline) => offline::smooth(samples, dt_s, &settings.offline),
        (Algorithm::LapTrace, Mode::Live) => {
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
