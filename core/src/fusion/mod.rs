//! Orientation fusion and free-mode position (placeholder doc, completed below).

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

/// Processes a whole recording.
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
