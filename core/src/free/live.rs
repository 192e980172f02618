//! The live (causal) filter: one sample in, one estimate out, with a state that can be saved
//! and restored anywhere.
//!
//! Start-up: the first rest of `initial_rest_s` gives the first gyro bias (its mean), gravity
//! magnitude and tilt; without one, the filter starts after `initial_rest_timeout_s` from the
//! last sample with a wide bias uncertainty. Then every sample is integrated by the
//! error-state filter ([`super::ins`], 9 states: attitude, gyro bias, velocity) and every
//! `kf_period_s` it takes a Kalman step: a zero-velocity update and a direct bias
//! measurement at rest, the velocity prior in motion.
//!
//! Position is integrated separately from the filter's orientation ("free" strapdown:
//! gravity removed in the world frame, velocity reset at rest): the filter's own velocity is
//! pulled towards zero by the prior in motion, which keeps tilt right but would shrink the
//! path.

use glam::DVec3;

use super::ins::{InitialSigmas, Ins, InsSettings, Nominal, StepRecord};
use super::rest::{RestDetector, RestSettings};
use super::Pose;
use crate::profile::ImuSample;
use crate::rotation::level_from_acc;

/// Settings of the live filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveSettings {
    /// The error-state filter's noise model.
    pub ins: InsSettings,
    /// Rest detector thresholds.
    pub rest: RestSettings,
    /// The first rest must last this long before the filter starts, seconds.
    pub initial_rest_s: f64,
    /// Start anyway (bias unknown) if no rest has come after this, seconds.
    pub initial_rest_timeout_s: f64,
    /// Gyro bias uncertainty when starting without a rest, rad/s. Covers both supported
    /// sensors' zero-rate offsets (LPR530AL/LY530ALH: up to several °/s).
    pub gyr_bias_unknown_rad_s: f64,
    /// Tilt uncertainty of the start-up estimate from the mean accelerometer, rad.
    pub initial_tilt_rad: f64,
    /// Velocity uncertainty when starting without a rest (mid-motion), m/s.
    pub velocity_unknown_m_s: f64,
}

impl Default for LiveSettings {
    fn default() -> Self {
        Self {
            ins: InsSettings::default(),
            rest: RestSettings::default(),
            initial_rest_s: 0.5,
            initial_rest_timeout_s: 3.0,
            gyr_bias_unknown_rad_s: 3f64.to_radians(),
            initial_tilt_rad: 1f64.to_radians(),
            velocity_unknown_m_s: 0.5,
        }
    }
}

/// Everything the live filter carries from one sample to the next.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LiveState<const N: usize = 9> {
    /// The error-state filter (valid once `started`).
    pub ins: Ins<N>,
    /// Rest detector.
    pub rest: RestDetector,
    /// Whether the start-up estimates are in.
    pub started: bool,
    /// Time since the first sample, seconds.
    pub elapsed_s: f64,
    /// Whether a rest has been seen, so the velocity is known. A filter that joins a stream
    /// mid-motion (a browser connecting late) integrates no position until the first rest.
    pub velocity_known: bool,
    /// Free-strapdown velocity, world frame, m/s (zero at rest).
    pub free_velocity_m_s: DVec3,
    /// Free-strapdown position, world frame, metres.
    pub free_position_m: DVec3,
    /// Whether every sample of the current Kalman epoch was at rest.
    epoch_at_rest: bool,
    /// Sums over the start-up rest.
    initial_acc_sum: DVec3,
    initial_gyr_sum: DVec3,
    initial_count: u32,
}

impl<const N: usize> Default for LiveState<N> {
    fn default() -> Self {
        let settings = LiveSettings::default();
        Self {
            ins: Ins::new(
                Nominal::default(),
                InitialSigmas {
                    tilt_rad: settings.initial_tilt_rad,
                    heading_rad: 0.0,
                    gyr_bias_rad_s: settings.gyr_bias_unknown_rad_s,
                    velocity_m_s: 0.0,
                },
            ),
            rest: RestDetector::default(),
            started: false,
            elapsed_s: 0.0,
            velocity_known: false,
            free_velocity_m_s: DVec3::ZERO,
            free_position_m: DVec3::ZERO,
            epoch_at_rest: true,
            initial_acc_sum: DVec3::ZERO,
            initial_gyr_sum: DVec3::ZERO,
            initial_count: 0,
        }
    }
}

/// The live filter, with `N` error states (9 live; the offline smoother's forward pass runs
/// it with 15).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LiveFilter<const N: usize = 9> {
    settings: LiveSettings,
    state: LiveState<N>,
}

impl<const N: usize> LiveFilter<N> {
    /// A filter that has seen nothing.
    pub fn new(settings: LiveSettings) -> Self {
        Self {
            settings,
            state: LiveState::default(),
        }
    }

    /// A filter continuing from a saved state.
    pub fn from_state(settings: LiveSettings, state: LiveState<N>) -> Self {
        Self { settings, state }
    }

    /// The state to save.
    pub fn state(&self) -> &LiveState<N> {
        &self.state
    }

    /// The settings.
    pub fn settings(&self) -> &LiveSettings {
        &self.settings
    }

    /// Processes one sample taken `dt_s` after the previous one.
    #[inline]
    pub fn update(&mut self, imu: &ImuSample, dt_s: f64) -> Pose {
        self.update_with(imu, dt_s, None, None)
    }

    /// [`Self::update`] with the rest decision given (`rest`, e.g. by an acausal detector)
    /// instead of taken by the filter's own detector, and every Kalman step passed to
    /// `on_step` (a smoother records them).
    #[inline]
    pub fn update_with(
        &mut self,
        imu: &ImuSample,
        dt_s: f64,
        rest: Option<bool>,
        on_step: Option<&mut dyn FnMut(StepRecord<N>)>,
    ) -> Pose {
        Self::update_state(&self.settings, &mut self.state, imu, dt_s, rest, on_step)
    }

    /// The update on a state held elsewhere (the tracker keeps it in its own state).
    #[inline]
    pub fn update_state(
        s: &LiveSettings,
        st: &mut LiveState<N>,
        imu: &ImuSample,
        dt_s: f64,
        rest: Option<bool>,
        on_step: Option<&mut dyn FnMut(StepRecord<N>)>,
    ) -> Pose {
        st.elapsed_s += dt_s;
        let nominal = &st.ins.nominal;
        let detected = st.rest.update(
            &s.rest,
            imu.gyr_rad_s - nominal.gyr_bias_rad_s,
            imu.acc_m_s2,
            dt_s,
            st.started,
        );
        let at_rest = rest.unwrap_or(detected);
        if !st.started {
            return Self::start_up(s, st, imu, dt_s, at_rest);
        }
        let force_world_m_s2 = st.ins.integrate(imu.gyr_rad_s, imu.acc_m_s2, dt_s, at_rest);
        st.epoch_at_rest &= at_rest;
        if st.ins.step_due(&s.ins) {
            match on_step {
                Some(record) => record(st.ins.step_recorded(&s.ins, st.epoch_at_rest)),
                None => st.ins.step(&s.ins, st.epoch_at_rest),
            }
            st.epoch_at_rest = true;
        }
        let nominal = &st.ins.nominal;
        let free_acc_m_s2 = force_world_m_s2 - DVec3::new(0.0, 0.0, nominal.gravity_m_s2);
        if at_rest {
            st.free_velocity_m_s = DVec3::ZERO;
            st.velocity_known = true;
        } else if st.velocity_known {
            st.free_position_m += (st.free_velocity_m_s + 0.5 * dt_s * free_acc_m_s2) * dt_s;
            st.free_velocity_m_s += free_acc_m_s2 * dt_s;
        }
        Pose {
            world_from_sensor: nominal.world_from_sensor,
            position_m: st.free_position_m,
            velocity_m_s: st.free_velocity_m_s,
            free_acc_m_s2,
            at_rest,
            started: true,
        }
    }

    #[cold]
    fn start_up(
        s: &LiveSettings,
        st: &mut LiveState<N>,
        imu: &ImuSample,
        dt_s: f64,
        at_rest: bool,
    ) -> Pose {
        if at_rest {
            st.initial_acc_sum += imu.acc_m_s2;
            st.initial_gyr_sum += imu.gyr_rad_s;
            st.initial_count += 1;
        }
        let rest_long_enough = f64::from(st.initial_count) * dt_s >= s.initial_rest_s;
        if rest_long_enough || st.elapsed_s >= s.initial_rest_timeout_s {
            let from_rest = st.initial_count > 0;
            let (acc, gyr, bias_sigma) = if from_rest {
                let n = f64::from(st.initial_count);
                let rest_s = n * dt_s;
                let sigma = (s.ins.gyr_noise_rad_s_sqrt_hz.powi(2)
                    + s.ins.rest_bias_floor_rad_s_sqrt_s.powi(2))
                    / rest_s;
                (st.initial_acc_sum / n, st.initial_gyr_sum / n, sigma.sqrt())
            } else {
                (imu.acc_m_s2, DVec3::ZERO, s.gyr_bias_unknown_rad_s)
            };
            let nominal = Nominal {
                world_from_sensor: level_from_acc(acc),
                gyr_bias_rad_s: gyr,
                gravity_m_s2: acc.length(),
                ..Nominal::default()
            };
            st.ins = Ins::new(
                nominal,
                InitialSigmas {
                    tilt_rad: s.initial_tilt_rad,
                    heading_rad: 0.0,
                    gyr_bias_rad_s: bias_sigma,
                    velocity_m_s: if from_rest {
                        0.0
                    } else {
                        s.velocity_unknown_m_s
                    },
                },
            );
            st.velocity_known = from_rest;
            st.started = true;
        }
        Pose {
            world_from_sensor: st.ins.nominal.world_from_sensor,
            position_m: DVec3::ZERO,
            velocity_m_s: DVec3::ZERO,
            free_acc_m_s2: DVec3::ZERO,
            at_rest,
            started: st.started,
        }
    }
}
