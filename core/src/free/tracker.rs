//! The live tracker of one IMU, one sample at a time: what the browser's live view and the
//! bridge's stream summaries run (through [`crate::stream`]).
//!
//! Two algorithms behind one interface, chosen in [`TrackerSettings::algorithm`]:
//! - [`Algorithm::LapTrace`]: the error-state Kalman filter of [`super::live`]
//!   (orientation with gyro-bias estimation at rest and in motion, gravity magnitude from the
//!   rests, zero-velocity updates) with free-mode strapdown position;
//! - [`Algorithm::Seed`]: the seed report's method ([`super::seed`]), as a baseline
//!   the UI can switch to.
//!
//! Heading is unobservable without a magnetometer and drifts with the residual gyro bias.

use glam::{DQuat, DVec3};

use super::live::{LiveFilter, LiveSettings, LiveState};
use super::seed::{SeedSettings, SeedState, SeedTracker};
use super::Algorithm;
use crate::profile::ImuSample;
use crate::STANDARD_GRAVITY_M_S2;

/// Settings of the tracker; every field has a unit, and the defaults suit both sensor
/// profiles.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerSettings {
    /// Which tracker runs.
    pub algorithm: Algorithm,
    /// LapTrace's live filter.
    pub live: LiveSettings,
    /// The seed's method.
    pub seed: SeedSettings,
}

impl Default for TrackerSettings {
    fn default() -> Self {
        Self {
            algorithm: Algorithm::LapTrace,
            live: LiveSettings::default(),
            seed: SeedSettings::default(),
        }
    }
}

/// Everything the tracker carries from one sample to the next: save it (it is `Copy`) and
/// restore it with [`Tracker::from_state`] to continue a stream exactly where it stopped.
///
/// It holds the running algorithm's own state and nothing else; the getters read the
/// latest estimate out of it (for display and tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerState {
    /// Time since the first sample, seconds.
    elapsed_s: f64,
    /// The running algorithm's state.
    filter: FilterState,
}

/// One algorithm's state.
// Unboxed on purpose: the state stays `Copy` (saved by copying it) and the live filter is
// read on every sample; a tracker runs one algorithm, so only one variant is ever held.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
enum FilterState {
    /// LapTrace's filter: every estimate is in it.
    LapTrace(LiveState),
    /// The seed's method, and its last pose: the seed's tracker gives its pose only as its
    /// output, and the velocity is the difference of two of them.
    Seed { seed: SeedState, last: Pose },
}

impl FilterState {
    fn new(algorithm: Algorithm) -> Self {
        match algorithm {
            Algorithm::LapTrace => Self::LapTrace(LiveState::default()),
            Algorithm::Seed => Self::Seed {
                seed: SeedState::default(),
                last: Pose {
                    world_from_sensor: DQuat::IDENTITY,
                    position_m: DVec3::ZERO,
                    velocity_m_s: DVec3::ZERO,
                    free_acc_m_s2: DVec3::ZERO,
                    at_rest: false,
                    started: false,
                },
            },
        }
    }

    fn algorithm(&self) -> Algorithm {
        match self {
            Self::LapTrace(_) => Algorithm::LapTrace,
            Self::Seed { .. } => Algorithm::Seed,
        }
    }
}

impl TrackerState {
    /// A state that has seen nothing, for `algorithm`.
    pub fn new(algorithm: Algorithm) -> Self {
        Self {
            elapsed_s: 0.0,
            filter: FilterState::new(algorithm),
        }
    }

    /// The algorithm this state belongs to.
    pub fn algorithm(&self) -> Algorithm {
        self.filter.algorithm()
    }

    /// `v_world = world_from_sensor * v_sensor`; world Z up, heading arbitrary.
    pub fn world_from_sensor(&self) -> DQuat {
        match &self.filter {
            FilterState::LapTrace(live) => live.ins.nominal.world_from_sensor,
            FilterState::Seed { last, .. } => last.world_from_sensor,
        }
    }

    /// Gyro bias estimate, sensor frame, rad/s (zero for the seed's method, which reports
    /// none).
    pub fn gyr_bias_rad_s(&self) -> DVec3 {
        match &self.filter {
            FilterState::LapTrace(live) => live.ins.nominal.gyr_bias_rad_s,
            FilterState::Seed { .. } => DVec3::ZERO,
        }
    }

    /// Local gravity magnitude as this accelerometer reads it at rest, m/s² (standard
    /// gravity for the seed's method, which estimates none).
    pub fn gravity_m_s2(&self) -> f64 {
        match &self.filter {
            FilterState::LapTrace(live) => live.ins.nominal.gravity_m_s2,
            FilterState::Seed { .. } => STANDARD_GRAVITY_M_S2,
        }
    }

    /// Sensor velocity, world frame, m/s.
    pub fn velocity_m_s(&self) -> DVec3 {
        match &self.filter {
            FilterState::LapTrace(live) => live.free_velocity_m_s,
            FilterState::Seed { last, .. } => last.velocity_m_s,
        }
    }

    /// Sensor position, world frame, metres (origin where the tracker started).
    pub fn position_m(&self) -> DVec3 {
        match &self.filter {
            FilterState::LapTrace(live) => live.free_position_m,
            FilterState::Seed { last, .. } => last.position_m,
        }
    }

    /// Whether the start-up rest has been seen and the estimates initialised.
    pub fn started(&self) -> bool {
        match &self.filter {
            FilterState::LapTrace(live) => live.started,
            FilterState::Seed { last, .. } => last.started,
        }
    }

    /// Whether a rest has been seen since the start, so the velocity is known. A tracker
    /// that joins a stream mid-motion (a browser connecting late) does not know its
    /// velocity and integrates no position until the first rest.
    pub fn velocity_known(&self) -> bool {
        match &self.filter {
            FilterState::LapTrace(live) => live.velocity_known,
            FilterState::Seed { last, .. } => last.started,
        }
    }

    /// Time since the first sample, seconds.
    pub fn elapsed_s(&self) -> f64 {
        self.elapsed_s
    }
}

impl Default for TrackerState {
    /// For the default algorithm, LapTrace's.
    fn default() -> Self {
        Self::new(Algorithm::LapTrace)
    }
}

/// The tracker's estimate after one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// Orientation, `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// Sensor position, world frame, metres.
    pub position_m: DVec3,
    /// Sensor velocity, world frame, m/s.
    pub velocity_m_s: DVec3,
    /// Acceleration with gravity removed, world frame, m/s².
    pub free_acc_m_s2: DVec3,
    /// Whether this sample was at rest (a zero-velocity update was applied).
    pub at_rest: bool,
    /// Whether the tracker has started (false during the start-up rest).
    pub started: bool,
}

/// The live (causal) tracker of one IMU.
#[derive(Debug, Clone, Default)]
pub struct Tracker {
    settings: TrackerSettings,
    state: TrackerState,
}

impl Tracker {
    /// A tracker that has seen nothing.
    pub fn new(settings: TrackerSettings) -> Self {
        Self {
            settings,
            state: TrackerState::new(settings.algorithm),
        }
    }

    /// A tracker continuing from a saved state, with the settings it was saved with. A
    /// state of the other algorithm than `settings.algorithm` cannot continue: the tracker
    /// starts afresh.
    pub fn from_state(settings: TrackerSettings, state: TrackerState) -> Self {
        if state.algorithm() == settings.algorithm {
            Self { settings, state }
        } else {
            Self::new(settings)
        }
    }

    /// The state to save.
    pub fn state(&self) -> &TrackerState {
        &self.state
    }

    /// The settings.
    pub fn settings(&self) -> &TrackerSettings {
        &self.settings
    }

    /// Processes one sample, taken `dt_s` after the previous one.
    #[inline]
    pub fn update(&mut self, imu: &ImuSample, dt_s: f64) -> Pose {
        let st = &mut self.state;
        st.elapsed_s += dt_s;
        match &mut st.filter {
            FilterState::LapTrace(live) => {
                LiveFilter::update_state(&self.settings.live, live, imu, dt_s, None, None)
            }
            FilterState::Seed { seed, last } => {
                let mut t = SeedTracker::from_state(self.settings.seed, *seed);
                let o = t.update(imu, dt_s);
                *seed = *t.state();
                let started = t.calibrated();
                *last = Pose {
                    world_from_sensor: o.world_from_sensor,
                    position_m: o.position_m,
                    velocity_m_s: (o.position_m - last.position_m) / dt_s.max(1e-9),
                    free_acc_m_s2: DVec3::ZERO,
                    at_rest: o.at_rest,
                    started,
                };
                *last
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::SensorProfile;
    use crate::sim::{SimConfig, Simulator};

    /// Runs the tracker over `seconds` of simulated task; returns the worst tilt error (°)
    /// and, for each of `windows_s`, the RMS error of the displacement over the first
    /// `window_s` of each motion that starts from a rest (one pass for all windows).
    fn run_sim(seed: u64, seconds: f64, windows_s: &[f64]) -> (f64, Vec<f64>) {
        let mut sim = Simulator::new(SimConfig {
            seed,
            ..SimConfig::default()
        });
        let profile = SensorProfile::from_info(&sim.info());
        let mut tracker = Tracker::new(TrackerSettings::default());
        let dt = 1e-3;
        let n = (seconds / dt) as usize;
        let mut worst_tilt_deg = 0.0f64;
        let mut sq_sum = vec![0.0; windows_s.len()];
        let mut count = vec![0usize; windows_s.len()];
        let mut anchor: Option<(DVec3, DVec3, f64)> = None;
        for i in 0..n {
            let s = sim.next_sample();
            let pose = tracker.update(&profile.to_si(&s.raw), dt);
            let truth = sim.truth_at(i as f64 * dt);
            if !pose.started {
                continue;
            }
            let up_est = pose.world_from_sensor.inverse() * DVec3::Z;
            let up_true = truth.world_from_sensor.inverse() * DVec3::Z;
            worst_tilt_deg = worst_tilt_deg.max(up_est.angle_between(up_true).to_degrees());
            let t = i as f64 * dt;
            if pose.at_rest {
                anchor = Some((pose.position_m, truth.sensor_position_m, t));
            } else if let Some((p_est0, p_true0, t0)) = anchor {
                // Compare displacements since the last rest, heading-free (horizontal norm
                // and vertical component), since heading is unobservable.
                let d_est = pose.position_m - p_est0;
                let d_true = truth.sensor_position_m - p_true0;
                let e_h = d_est.truncate().length() - d_true.truncate().length();
                let e_v = d_est.z - d_true.z;
                for (k, window_s) in windows_s.iter().enumerate() {
                    if t - t0 <= *window_s {
                        sq_sum[k] += e_h * e_h + e_v * e_v;
                        count[k] += 1;
                    }
                }
            }
        }
        let rms = sq_sum
            .iter()
            .zip(&count)
            .map(|(s, c)| (s / (*c).max(1) as f64).sqrt())
            .collect();
        (worst_tilt_deg, rms)
    }

    #[test]
    fn tilt_stays_within_a_few_degrees_on_the_simulated_task() {
        let (worst_tilt_deg, _) = run_sim(11, 60.0, &[]);
        assert!(
            worst_tilt_deg < 3.0,
            "worst tilt error {worst_tilt_deg:.2}°"
        );
    }

    #[test]
    fn zero_velocity_updates_keep_position_bounded_between_rests() {
        // Free mode is good for a second or two, not for minutes: within the first second
        // after a rest the sensor's displacement is right to a few centimetres. (Without
        // gravity removal a 1° tilt error alone would give 9 cm in that second.)
        let windows_s = [0.5, 1.0, 2.0, 4.0];
        let (_, rms_m) = run_sim(12, 60.0, &windows_s);
        for (window_s, rms_m) in windows_s.iter().zip(&rms_m) {
            eprintln!("displacement RMS over the first {window_s} s of a move: {rms_m:.3} m");
        }
        let displacement_rms_m = rms_m[1];
        assert!(
            displacement_rms_m < 0.03,
            "displacement RMS {displacement_rms_m:.3} m"
        );
    }

    #[test]
    fn start_up_estimates_bias_and_gravity_from_the_first_rest() {
        let mut sim = Simulator::new(SimConfig::default());
        let profile = SensorProfile::from_info(&sim.info());
        let mut tracker = Tracker::new(TrackerSettings::default());
        let mut gyr_mean = DVec3::ZERO;
        for _ in 0..2000 {
            let imu = profile.to_si(&sim.next_sample().raw);
            gyr_mean += imu.gyr_rad_s / 2000.0;
            tracker.update(&imu, 1e-3);
        }
        let st = tracker.state();
        assert!(st.started());
        // The simulated zero-rate offsets are ~2 °/s; the estimate matches the 2 s mean.
        assert!(gyr_mean.length() > 0.005);
        assert!((st.gyr_bias_rad_s() - gyr_mean).length() < 0.004);
        assert!((st.gravity_m_s2() - STANDARD_GRAVITY_M_S2).abs() < 0.4);
    }

    #[test]
    fn joining_mid_motion_integrates_no_position_before_the_first_rest() {
        let mut sim = Simulator::new(SimConfig::default());
        let profile = SensorProfile::from_info(&sim.info());
        for _ in 0..4000 {
            sim.next_sample(); // the task is in motion at 4 s
        }
        assert!(!sim.truth_at(4.0).at_rest);
        let mut tracker = Tracker::new(TrackerSettings::default());
        let mut saw_rest = false;
        for _ in 0..20_000 {
            let pose = tracker.update(&profile.to_si(&sim.next_sample().raw), 1e-3);
            saw_rest |= pose.at_rest;
            if !saw_rest {
                assert_eq!(pose.position_m, DVec3::ZERO);
            }
        }
        assert!(saw_rest && tracker.state().velocity_known());
    }

    /// What a state tells after a sample, for comparing two runs.
    fn estimates(st: &TrackerState) -> (DQuat, DVec3, f64, DVec3, DVec3, [bool; 2], f64) {
        (
            st.world_from_sensor(),
            st.gyr_bias_rad_s(),
            st.gravity_m_s2(),
            st.velocity_m_s(),
            st.position_m(),
            [st.started(), st.velocity_known()],
            st.elapsed_s(),
        )
    }

    #[test]
    fn a_state_saved_mid_recording_continues_identically_in_a_fresh_tracker() {
        let mut sim = Simulator::new(SimConfig::default());
        let profile = SensorProfile::from_info(&sim.info());
        let samples: Vec<ImuSample> = (0..6000)
            .map(|_| profile.to_si(&sim.next_sample().raw))
            .collect();
        for algorithm in [Algorithm::LapTrace, Algorithm::Seed] {
            let settings = TrackerSettings {
                algorithm,
                ..TrackerSettings::default()
            };
            // One uninterrupted run; its state saved at 3.5 s (in motion, after rests).
            let mut whole = Tracker::new(settings);
            let mut saved = None;
            let mut out_whole = Vec::new();
            for (i, s) in samples.iter().enumerate() {
                if i == 3500 {
                    saved = Some(*whole.state());
                }
                out_whole.push((whole.update(s, 1e-3), estimates(whole.state())));
            }
            let saved = saved.expect("saved at 3.5 s");
            assert!(saved.started() && saved.elapsed_s() > 3.4, "{algorithm:?}");
            let mut restored = Tracker::from_state(settings, saved);
            let out_restored: Vec<_> = samples[3500..]
                .iter()
                .map(|s| (restored.update(s, 1e-3), estimates(restored.state())))
                .collect();
            assert_eq!(out_restored, out_whole[3500..], "{algorithm:?}");
            // A state of the other algorithm starts afresh.
            let other = Tracker::from_state(
                TrackerSettings {
                    algorithm: match algorithm {
                        Algorithm::LapTrace => Algorithm::Seed,
                        Algorithm::Seed => Algorithm::LapTrace,
                    },
                    ..settings
                },
                saved,
            );
            assert!(!other.state().started() && other.state().elapsed_s() == 0.0);
        }
    }
}
