//! Rest detection: is the instrument being held still?
//!
//! Rests are where the tracker re-estimates gyro bias and gravity and resets velocity
//! (zero-velocity updates), so a false "rest" during motion corrupts everything after it.
//! The test follows VQF's (Laidig & Seel, "VQF: Highly accurate IMU orientation estimation
//! with bias estimation and magnetic disturbance rejection", Information Fusion 91, 2023,
//! §4.3): both signals must stay close to their own low-pass filtered values, measured as
//! a low-passed squared deviation, and the low-passed gyro must be small, for a minimum
//! time. Comparing with the signal's own low-pass (not with zero) makes the test blind to
//! an unknown gyro bias. Smoothing the squared deviation keeps single noisy samples of a
//! 10-bit analog board from breaking a rest; a single sample deviating by
//! `onset_factor` times the threshold ends it at once (VQF tests every sample), so the first
//! samples of a motion do not count as rest while the smoothed deviation catches up.

use glam::DVec3;

/// Thresholds of the rest detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestSettings {
    /// Time constant of the signal low-pass and of the deviation filter, seconds.
    pub filter_tau_s: f64,
    /// RMS deviation of the gyro from its low-pass below which it is still, rad/s.
    pub gyr_deviation_rad_s: f64,
    /// RMS deviation of the accelerometer from its low-pass, m/s².
    pub acc_deviation_m_s2: f64,
    /// A single sample deviating by this many times the threshold ends a rest at once.
    pub onset_factor: f64,
    /// Largest low-passed magnitude of the bias-corrected gyro that can still be a rest,
    /// rad/s. Stops a slow steady rotation (which has no deviation) from passing as rest.
    pub gyr_max_rad_s: f64,
    /// The same limit while the gyro bias is still unknown: no gyro of ours has a bigger
    /// bias than this, rad/s.
    pub gyr_max_unknown_bias_rad_s: f64,
    /// How long the conditions must hold before a rest is declared, seconds.
    pub min_duration_s: f64,
}

impl Default for RestSettings {
    fn default() -> Self {
        Self {
            filter_tau_s: 0.1,
            gyr_deviation_rad_s: 2.0f64.to_radians(),
            acc_deviation_m_s2: 0.2,
            onset_factor: 1.5,
            gyr_max_rad_s: 1.5f64.to_radians(),
            gyr_max_unknown_bias_rad_s: 8.0f64.to_radians(),
            min_duration_s: 0.3,
        }
    }
}

/// State of the rest detector (serialisable through its fields, restorable).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RestDetector {
    /// Low-passed gyro, rad/s.
    pub gyr_lp_rad_s: DVec3,
    /// Low-passed accelerometer, m/s².
    pub acc_lp_m_s2: DVec3,
    /// Low-passed squared gyro deviation, (rad/s)².
    pub gyr_dev2: f64,
    /// Low-passed squared accelerometer deviation, (m/s²)².
    pub acc_dev2: f64,
    /// How long the rest conditions have held, seconds.
    pub still_for_s: f64,
    /// Whether any sample has been seen (the filters start at the first one).
    pub primed: bool,
    /// The sample period and time constant the low-pass gain was computed for (so that
    /// `exp` runs only when one of them changes).
    pub gain_for_s: (f64, f64),
    /// Low-pass gain for `gain_for_s`.
    pub gain: f64,
}

impl RestDetector {
    /// Feeds one sample; returns whether the sensor is at rest now. `gyr_rad_s` has the
    /// current bias estimate removed when `bias_known`.
    #[inline]
    pub fn update(
        &mut self,
        settings: &RestSettings,
        gyr_rad_s: DVec3,
        acc_m_s2: DVec3,
        dt_s: f64,
        bias_known: bool,
    ) -> bool {
        if !self.primed {
            *self = Self {
                gyr_lp_rad_s: gyr_rad_s,
                acc_lp_m_s2: acc_m_s2,
                primed: true,
                // Unknown until shown otherwise: start "moving".
                gyr_dev2: settings.gyr_deviation_rad_s.powi(2) * 4.0,
                acc_dev2: settings.acc_deviation_m_s2.powi(2) * 4.0,
                still_for_s: 0.0,
                gain_for_s: (0.0, 0.0),
                gain: 0.0,
            };
        }
        if (dt_s, settings.filter_tau_s) != self.gain_for_s {
            self.gain_for_s = (dt_s, settings.filter_tau_s);
            self.gain = low_pass_gain(dt_s, settings.filter_tau_s);
        }
        let k = self.gain;
        self.gyr_lp_rad_s += k * (gyr_rad_s - self.gyr_lp_rad_s);
        self.acc_lp_m_s2 += k * (acc_m_s2 - self.acc_lp_m_s2);
        let gyr_d2 = (gyr_rad_s - self.gyr_lp_rad_s).length_squared();
        let acc_d2 = (acc_m_s2 - self.acc_lp_m_s2).length_squared();
        self.gyr_dev2 += k * (gyr_d2 - self.gyr_dev2);
        self.acc_dev2 += k * (acc_d2 - self.acc_dev2);
        let gyr_max_rad_s = if bias_known {
            settings.gyr_max_rad_s
        } else {
            settings.gyr_max_unknown_bias_rad_s
        };
        let gyr_th2 = settings.gyr_deviation_rad_s * settings.gyr_deviation_rad_s;
        let acc_th2 = settings.acc_deviation_m_s2 * settings.acc_deviation_m_s2;
        let onset2 = settings.onset_factor * settings.onset_factor;
        let still = self.gyr_dev2 < gyr_th2
            && self.acc_dev2 < acc_th2
            && gyr_d2 < onset2 * gyr_th2
            && acc_d2 < onset2 * acc_th2
            && self.gyr_lp_rad_s.length_squared() < gyr_max_rad_s * gyr_max_rad_s;
        self.still_for_s = if still { self.still_for_s + dt_s } else { 0.0 };
        self.is_rest(settings)
    }

    /// Whether the last sample was at rest.
    pub fn is_rest(&self, settings: &RestSettings) -> bool {
        self.still_for_s >= settings.min_duration_s
    }
}

/// Gain of a first-order low-pass with time constant `tau_s` sampled every `dt_s`
/// (exact discretisation: 1 − e^(−dt/τ)).
pub fn low_pass_gain(dt_s: f64, tau_s: f64) -> f64 {
    if tau_s <= 0.0 {
        1.0
    } else {
        1.0 - libm::exp(-dt_s / tau_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Rng;

    #[test]
    fn still_with_noise_and_bias_is_rest_motion_is_not() {
        let s = RestSettings::default();
        let mut d = RestDetector::default();
        let mut rng = Rng::new(1);
        let dt = 0.001;
        let bias = DVec3::new(0.03, -0.02, 0.01);
        let mut rest_at = None;
        for i in 0..2000 {
            let gyr = bias + DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.01;
            let acc = DVec3::new(0.0, 0.0, 9.81)
                + DVec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.03;
            if d.update(&s, gyr, acc, dt, false) && rest_at.is_none() {
                rest_at = Some(i);
            }
        }
        let rest_at = rest_at.expect("a still sensor is detected as at rest");
        assert!(rest_at < 1000, "detected after {rest_at} ms");
        // A gentle 1 Hz wobble of 5°/s amplitude is motion (bias now known and removed).
        for i in 0..1000 {
            let t = f64::from(i) * dt;
            let gyr = DVec3::X * (5f64.to_radians() * (std::f64::consts::TAU * t).sin());
            let acc = DVec3::new(0.0, 0.0, 9.81);
            d.update(&s, gyr, acc, dt, true);
            if i > 300 {
                assert!(!d.is_rest(&s), "wobble read as rest at {i} ms");
            }
        }
    }
}
