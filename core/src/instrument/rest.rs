//! Rest detection for instrument mode: is the instrument left alone in its port (a rest:
//! a zero-velocity update is right), or held by hand (a hold: tremor, sway, not still)?
//!
//! The test is a windowed variance detector in the spirit of Skog et al.'s SHOE/GLRT
//! ("Zero-velocity detection—an algorithm evaluation", IEEE TBME 57(11), 2010, eq. 11):
//! the variances of the accelerometer and of the gyro over a window, each divided by the
//! same quantity measured at the initial rest (so the thresholds follow the sensor's own
//! noise, whatever its profile, rate or oversampling), must together stay below a
//! threshold, and the window's mean gyro (bias removed) must be small. Variances about
//! the window's own mean make the test blind to biases. Physiological tremor at 8-12 Hz
//! moves the accelerometer by ~0.1 m/s² and the gyro by ~0.5 °/s: several times the
//! noise of either sensor profile, so holds do not pass as rests.
//!
//! The window is centred on the sample judged, so a rest ends half a window before the
//! motion starts instead of half a window after: the detector delays its output by half a
//! window. That delay is what the whole live pipeline is late by when no smoothing lag
//! is asked for.

use std::collections::VecDeque;

use glam::DVec3;

use crate::profile::ImuSample;
use crate::protocol::ProfileId;

/// Thresholds of the instrument-mode rest detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestSettings {
    /// Length of the centred window, seconds.
    pub window_s: f64,
    /// Largest mean over the two sensors of (window variance / initial-rest variance) for
    /// a rest (1 for pure noise).
    pub variance_ratio: f64,
    /// Largest mean bias-corrected angular rate over the window at rest, rad/s.
    pub max_gyr_rad_s: f64,
    /// Length of the initial rest the tracker starts from, seconds.
    pub initial_rest_s: f64,
    /// Give up looking for the initial rest after this long, seconds.
    pub initial_rest_timeout_s: f64,
    /// Largest accelerometer standard deviation (all axes together) during the initial
    /// rest, m/s².
    pub initial_max_acc_std_m_s2: f64,
    /// Largest gyro standard deviation (all axes together) during the initial rest, rad/s.
    pub initial_max_gyr_std_rad_s: f64,
    /// Largest mean angular rate during the initial rest (a steady rotation has no
    /// variance), rad/s: more than any gyro's bias.
    pub initial_max_gyr_rad_s: f64,
    /// Largest difference between the accelerometer's magnitude at the initial rest and
    /// standard gravity, m/s² (more is a wrong profile or a moving start).
    pub initial_max_gravity_error_m_s2: f64,
    /// Floor on the accelerometer noise measured at the initial rest (all axes together),
    /// m/s²: a sensor quantised without dither can read a constant.
    pub acc_noise_floor_m_s2: f64,
    /// Floor on the gyro noise measured at the initial rest (all axes together), rad/s.
    pub gyr_noise_floor_rad_s: f64,
}

impl Default for RestSettings {
    fn default() -> Self {
        Self {
            window_s: 0.25,
            variance_ratio: 3.0,
            max_gyr_rad_s: 1f64.to_radians(),
            initial_rest_s: 0.5,
            initial_rest_timeout_s: 10.0,
            initial_max_acc_std_m_s2: 0.3,
            initial_max_gyr_std_rad_s: 3f64.to_radians(),
            initial_max_gyr_rad_s: 25f64.to_radians(),
            initial_max_gravity_error_m_s2: 2.0,
            acc_noise_floor_m_s2: 3.0e-3,
            gyr_noise_floor_rad_s: 0.02f64.to_radians(),
        }
    }
}

impl RestSettings {
    /// The defaults with the initial rest's checks widened to what the profile's
    /// datasheets allow an uncalibrated part, so that a board within its specification is
    /// never refused: its mean gyro rate may be as large as the zero-rate offsets on all
    /// three axes at once (MPU-6050, PS-MPU-6000A rev 3.4 Table 6.1: ±20 °/s initial plus
    /// ≤ 1.3 °/s of warm-up per axis (±20 °/s over 125 °C, ΔT ≤ 8 °C), √3 · 21.3 = 37 °/s,
    /// over the default 25 °/s; the analog board's LPR530AL/LY530ALH at an assumed
    /// ±10.4 °/s give 18 °/s, within it). The accelerometer's magnitude check stays at
    /// 2 m/s² for both: the MPU-6050's limits (Table 6.2: ±50/50/80 mg zero-g, ±3 %
    /// sensitivity) give 0.14 g, within it, and an ADXL335 at its limits (rev B Table 1:
    /// ±0.5 g x/y, ±1 g z, ±10 %: 1.33 g) is indistinguishable from a wrong profile or a
    /// moving start until it is calibrated (`crate::calibration`).
    pub fn for_profile(profile: ProfileId) -> Self {
        let defaults = Self::default();
        let zero_rate_all_axes_deg_s = match profile {
            ProfileId::Mpu6050 => 3f64.sqrt() * (20.0 + 20.0 / 125.0 * 8.0),
            ProfileId::SeedAnalog | ProfileId::Unknown => 3f64.sqrt() * (10.0 + 0.05 * 8.0),
        };
        Self {
            initial_max_gyr_rad_s: defaults
                .initial_max_gyr_rad_s
                .max(zero_rate_all_axes_deg_s.to_radians()),
            ..defaults
        }
    }
}

/// Means and variances (summed over the three axes) of a set of samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Moments {
    /// Mean specific force, m/s².
    pub acc_mean_m_s2: DVec3,
    /// Mean angular rate, rad/s.
    pub gyr_mean_rad_s: DVec3,
    /// Variance about the mean, summed over axes, (m/s²)².
    pub acc_var_m2_s4: f64,
    /// Variance about the mean, summed over axes, (rad/s)².
    pub gyr_var_rad2_s2: f64,
}

impl Moments {
    /// Of `samples` (at least one).
    pub fn of(samples: &[ImuSample]) -> Self {
        let n = samples.len().max(1) as f64;
        let acc_mean = samples.iter().map(|s| s.acc_m_s2).sum::<DVec3>() / n;
        let gyr_mean = samples.iter().map(|s| s.gyr_rad_s).sum::<DVec3>() / n;
        let acc_var = samples
            .iter()
            .map(|s| (s.acc_m_s2 - acc_mean).length_squared())
            .sum::<f64>()
            / n;
        let gyr_var = samples
            .iter()
            .map(|s| (s.gyr_rad_s - gyr_mean).length_squared())
            .sum::<f64>()
            / n;
        Self {
            acc_mean_m_s2: acc_mean,
            gyr_mean_rad_s: gyr_mean,
            acc_var_m2_s4: acc_var,
            gyr_var_rad2_s2: gyr_var,
        }
    }
}

/// The centred-window detector, a delay line of half a window.
#[derive(Debug, Clone, PartialEq)]
pub struct RestDetector {
    /// The last samples and their periods (seconds), at most one window.
    ring: VecDeque<(ImuSample, f64)>,
    /// How many of the ring's newest samples have not been judged yet.
    pending: usize,
    /// Window length, samples (odd).
    window: usize,
    /// Half a window, samples: the delay.
    half: usize,
    /// Offsets subtracted before summing (the initial rest's means), so the running sums
    /// stay small.
    acc_ref_m_s2: DVec3,
    gyr_ref_rad_s: DVec3,
    acc_sum: DVec3,
    acc_sq_sum: f64,
    gyr_sum: DVec3,
    gyr_sq_sum: f64,
    /// Noise variances at the initial rest, summed over axes.
    acc_noise_var_m2_s4: f64,
    gyr_noise_var_rad2_s2: f64,
    variance_ratio: f64,
    max_gyr_rad_s: f64,
}

impl RestDetector {
    /// A detector whose thresholds follow the initial rest's `noise`, starting from that
    /// rest's last samples `tail` (all at rest).
    pub fn new(settings: &RestSettings, dt_s: f64, noise: &Moments, tail: &[ImuSample]) -> Self {
        let half = ((settings.window_s / dt_s / 2.0).round() as usize).max(1);
        let window = 2 * half + 1;
        let acc_floor = settings.acc_noise_floor_m_s2.powi(2);
        let gyr_floor = settings.gyr_noise_floor_rad_s.powi(2);
        let mut d = Self {
            ring: VecDeque::with_capacity(window + 1),
            pending: 0,
            window,
            half,
            acc_ref_m_s2: noise.acc_mean_m_s2,
            gyr_ref_rad_s: noise.gyr_mean_rad_s,
            acc_sum: DVec3::ZERO,
            acc_sq_sum: 0.0,
            gyr_sum: DVec3::ZERO,
            gyr_sq_sum: 0.0,
            acc_noise_var_m2_s4: noise.acc_var_m2_s4.max(acc_floor),
            gyr_noise_var_rad2_s2: noise.gyr_var_rad2_s2.max(gyr_floor),
            variance_ratio: settings.variance_ratio,
            max_gyr_rad_s: settings.max_gyr_rad_s,
        };
        let skip = tail.len().saturating_sub(half);
        for s in &tail[skip..] {
            d.add(*s, dt_s);
        }
        d
    }

    fn add(&mut self, s: ImuSample, dt_s: f64) {
        let a = s.acc_m_s2 - self.acc_ref_m_s2;
        let g = s.gyr_rad_s - self.gyr_ref_rad_s;
        self.acc_sum += a;
        self.acc_sq_sum += a.length_squared();
        self.gyr_sum += g;
        self.gyr_sq_sum += g.length_squared();
        self.ring.push_back((s, dt_s));
        if self.ring.len() > self.window {
            if let Some((old, _)) = self.ring.pop_front() {
                let a = old.acc_m_s2 - self.acc_ref_m_s2;
                let g = old.gyr_rad_s - self.gyr_ref_rad_s;
                self.acc_sum -= a;
                self.acc_sq_sum -= a.length_squared();
                self.gyr_sum -= g;
                self.gyr_sq_sum -= g.length_squared();
            }
        }
    }

    fn judge(&self, m: &Moments, gyr_bias_rad_s: DVec3) -> bool {
        let ratio = 0.5
            * (m.acc_var_m2_s4 / self.acc_noise_var_m2_s4
                + m.gyr_var_rad2_s2 / self.gyr_noise_var_rad2_s2);
        ratio < self.variance_ratio
            && (m.gyr_mean_rad_s - gyr_bias_rad_s).length() < self.max_gyr_rad_s
    }

    /// Feeds one sample taken `dt_s` after the previous one; returns the sample half a
    /// window back, its period and whether it is at rest (`gyr_bias_rad_s`: the current
    /// bias estimate).
    pub fn push(
        &mut self,
        s: ImuSample,
        dt_s: f64,
        gyr_bias_rad_s: DVec3,
    ) -> Option<(ImuSample, f64, bool)> {
        self.add(s, dt_s);
        self.pending += 1;
        if self.pending <= self.half {
            return None;
        }
        self.pending -= 1;
        let n = self.ring.len() as f64;
        let acc_mean = self.acc_sum / n;
        let gyr_mean = self.gyr_sum / n;
        let m = Moments {
            acc_mean_m_s2: acc_mean + self.acc_ref_m_s2,
            gyr_mean_rad_s: gyr_mean + self.gyr_ref_rad_s,
            acc_var_m2_s4: (self.acc_sq_sum / n - acc_mean.length_squared()).max(0.0),
            gyr_var_rad2_s2: (self.gyr_sq_sum / n - gyr_mean.length_squared()).max(0.0),
        };
        let (centre, dt) = self.ring[self.ring.len() - 1 - self.half];
        Some((centre, dt, self.judge(&m, gyr_bias_rad_s)))
    }

    /// Mean gyro of up to `m` samples either side of the `n` samples that end with the
    /// last one [`Self::push`] returned (the samples are still in the window): an angular
    /// rate at those samples whose noise is independent of theirs. `None` when no such
    /// samples are held.
    pub fn gyr_around(&self, n: usize, m: usize) -> Option<DVec3> {
        let len = self.ring.len();
        let centre = len.checked_sub(1 + self.pending)?;
        let first = (centre + 1).checked_sub(n)?;
        let before = first.saturating_sub(m)..first;
        let after = (centre + 1)..(centre + 1 + m).min(len);
        let count = before.len() + after.len();
        if count == 0 {
            return None;
        }
        let sum: DVec3 = before.chain(after).map(|i| self.ring[i].0.gyr_rad_s).sum();
        Some(sum / count as f64)
    }

    /// At the end of a recording: the next sample still waiting, judged on the part of
    /// its window that exists; `None` when none is left.
    pub fn finish_next(&mut self, gyr_bias_rad_s: DVec3) -> Option<(ImuSample, f64, bool)> {
        if self.pending == 0 {
            return None;
        }
        let len = self.ring.len();
        let i = len - self.pending;
        self.pending -= 1;
        let from = i.saturating_sub(self.half);
        let window: Vec<ImuSample> = self.ring.range(from..len).map(|&(s, _)| s).collect();
        let m = Moments::of(&window);
        let (s, dt) = self.ring[i];
        Some((s, dt, self.judge(&m, gyr_bias_rad_s)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Rng;

    fn noisy(rng: &mut Rng, acc: DVec3, gyr: DVec3) -> ImuSample {
        let mut n = || DVec3::new(rng.normal(), rng.normal(), rng.normal());
        ImuSample {
            acc_m_s2: acc + n() * 0.02,
            gyr_rad_s: gyr + n() * 0.005,
        }
    }

    #[test]
    fn tremor_is_not_rest_stillness_is_and_the_output_is_delayed() {
        let mut rng = Rng::new(3);
        let dt = 1e-3;
        let g = DVec3::new(0.0, 0.0, 9.81);
        let bias = DVec3::new(0.02, -0.01, 0.03);
        let init: Vec<ImuSample> = (0..500).map(|_| noisy(&mut rng, g, bias)).collect();
        let mut d = RestDetector::new(&RestSettings::default(), dt, &Moments::of(&init), &init);
        assert_eq!(d.half, 125);
        let mut out = Vec::new();
        for i in 0..3000 {
            let t = f64::from(i) * dt;
            // 1 s still, 1 s of 10 Hz tremor (0.15 m/s², 0.3 °/s), 1 s still.
            let tremor = if (1000..2000).contains(&i) {
                (std::f64::consts::TAU * 10.0 * t).sin()
            } else {
                0.0
            };
            let s = noisy(
                &mut rng,
                g + DVec3::Y * 0.15 * tremor,
                bias + DVec3::Z * 0.3f64.to_radians() * tremor,
            );
            out.extend(d.push(s, dt, bias));
        }
        while let Some(x) = d.finish_next(bias) {
            out.push(x);
        }
        assert_eq!(out.len(), 3000);
        let rest: Vec<bool> = out.iter().map(|&(_, _, r)| r).collect();
        assert!(rest[..870].iter().all(|&r| r));
        assert!(rest[1000..2000].iter().all(|&r| !r));
        assert!(rest[2130..].iter().all(|&r| r));
    }
}
