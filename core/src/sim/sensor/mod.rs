//! Sensor error models: true specific force and angular velocity in, raw counts out, for
//! the seed's analog IMU read by the ATmega328P's ADC ([`AnalogImu`]) and for an
//! MPU-6050-class digital IMU ([`Mpu6050Imu`]).
//!
//! Both follow the usual inertial sensor error model (Groves, "Principles of GNSS, Inertial,
//! and Multisensor Integrated Navigation Systems", 2nd ed. 2013, §4.4.6, eq. 4.17):
//! `x̃ = b + (I + M)·x + w`, with `b` a fixed offset drawn once per device plus a bias
//! instability, `M` the scale factors (diagonal) and cross-coupling/misalignment
//! (off-diagonal) errors drawn once per device, and `w` white noise at the datasheet's
//! density over the sensor's bandwidth. The bias instability is a first-order Gauss-Markov
//! process (Groves §14.2.7; exact discretisation `b ← e^(−Δt/τ)·b + σ·√(1 − e^(−2Δt/τ))·n`),
//! which for times well under `τ` is a random walk.
//!
//! The analog board's outputs go through its single-pole filters (signal and noise alike),
//! then the ADC: `counts = ⌊V·2¹⁰/V_ref⌋` per read, with the ADC's own noise, and, as the
//! firmware oversamples (Atmel AVR121), `4ⁿ` reads spread evenly over the period summed
//! and shifted right by `n` for `10 + n` bits.
//!
//! Two ways to draw a device's errors. The default ([`AnalogErrors::default`],
//! [`MpuErrors::default`]) draws Gaussians of small σ: a favourable slice of the
//! datasheets, kept so that existing configurations give bit-identical samples.
//! [`AnalogErrors::datasheet_wide`] / [`MpuErrors::datasheet_wide`] draw every term
//! uniformly over its datasheet range ([`AnalogRanges`], [`MpuRanges`], each field citing
//! its table), and add what the default leaves out: the analog board's three chips
//! misaligned with each other, nonlinearity, a warm-up of every zero level over the first
//! minutes (an exponential settling of drawn amplitude and time constant), and the ADC's
//! gain, offset and per-board noise.

mod analog;
mod mpu6050;

pub use analog::{AnalogErrors, AnalogImu, AnalogNoise, AnalogRanges, AnalogReads};
pub use mpu6050::{Mpu6050Imu, MpuErrors, MpuNoise, MpuRanges};

use glam::{DMat3, DVec3};

use super::rng::Rng;

/// A first-order Gauss-Markov process per axis.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GaussMarkov {
    value: [f64; 3],
    sigma: f64,
    tau_s: f64,
}

impl GaussMarkov {
    fn new(rng: &mut Rng, sigma: f64, tau_s: f64) -> Self {
        Self {
            value: std::array::from_fn(|_| sigma * rng.normal()),
            sigma,
            tau_s,
        }
    }

    fn step(&mut self, rng: &mut Rng, dt_s: f64) {
        if self.sigma <= 0.0 || self.tau_s <= 0.0 {
            return;
        }
        let a = (-dt_s / self.tau_s).exp();
        let b = self.sigma * (1.0 - a * a).sqrt();
        for v in &mut self.value {
            *v = a * *v + b * rng.normal();
        }
    }
}

/// `I + M`: scale errors on the diagonal, cross-axis terms off it.
fn sensitivity_errors(rng: &mut Rng, scale: f64, cross_axis: f64) -> DMat3 {
    let mut cols = [[0.0; 3]; 3];
    for (c, col) in cols.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = if r == c {
                1.0 + scale * rng.normal()
            } else {
                cross_axis * rng.normal()
            };
        }
    }
    DMat3::from_cols_array_2d(&cols)
}

/// Uniform in `[−half_width, half_width)`.
fn symmetric(rng: &mut Rng, half_width: f64) -> f64 {
    rng.range(-half_width, half_width)
}

/// Uniform in `[range[0], range[1])`.
fn within(rng: &mut Rng, range: [f64; 2]) -> f64 {
    rng.range(range[0], range[1])
}

/// `I + M` with every term uniform: scale errors `±scale` on the diagonal, cross-axis
/// terms `±cross_axis` off it.
fn uniform_sensitivity(rng: &mut Rng, scale: f64, cross_axis: f64) -> DMat3 {
    let mut cols = [[0.0; 3]; 3];
    for (c, col) in cols.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = if r == c {
                1.0 + symmetric(rng, scale)
            } else {
                symmetric(rng, cross_axis)
            };
        }
    }
    DMat3::from_cols_array_2d(&cols)
}

/// A small rotation, `sensor_from_board`: each component of the rotation vector uniform
/// in `±max_rad`.
fn misalignment(rng: &mut Rng, max_rad: f64) -> DMat3 {
    let v = DVec3::new(
        symmetric(rng, max_rad),
        symmetric(rng, max_rad),
        symmetric(rng, max_rad),
    );
    DMat3::from_quat(glam::DQuat::from_scaled_axis(v))
}

/// An exponential settling `amplitude · (1 − e^(−t/τ))` per axis or channel.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Warmup<const N: usize> {
    amplitude: [f64; N],
    tau_s: f64,
    elapsed_s: f64,
}

impl<const N: usize> Warmup<N> {
    const NONE: Self = Self {
        amplitude: [0.0; N],
        tau_s: 1.0,
        elapsed_s: 0.0,
    };

    /// Settling from zero towards `amplitude` with time constant `tau_s`.
    fn settling(amplitude: [f64; N], tau_s: f64) -> Self {
        Self {
            amplitude,
            tau_s,
            elapsed_s: 0.0,
        }
    }

    fn advance(&mut self, dt_s: f64) {
        self.elapsed_s += dt_s;
    }

    fn value(&self, i: usize) -> f64 {
        if self.amplitude[i] == 0.0 || self.tau_s <= 0.0 {
            return 0.0;
        }
        self.amplitude[i] * (1.0 - (-self.elapsed_s / self.tau_s).exp())
    }
}

/// Three independent standard normals (x, y, z drawn in that order) times `sigma`.
fn normal_vec3(rng: &mut Rng, sigma: f64) -> DVec3 {
    DVec3::new(rng.normal(), rng.normal(), rng.normal()) * sigma
}

/// Nonlinearity as a quadratic bow `x + k·x²/FS`: `k` is the deviation, as a fraction of
/// full scale `FS`, that it reaches at full scale. Both boards' datasheet-wide models use
/// it, per axis.
fn bow(k: f64, x: f64, full_scale: f64) -> f64 {
    x + k * x * x / full_scale
}

/// The terms both boards' datasheet-wide models draw alike, drawn in one place so that
/// their order (which fixes every later draw, hence the samples) stays the same: the
/// accelerometer's and the gyro's nonlinearity `k` per axis, then the warm-up's
/// temperature rise `ΔT` and time constant `τ`.
struct NonlinearityAndWarmup {
    acc_bow: [f64; 3],
    gyr_bow: [f64; 3],
    delta_c: f64,
    tau_s: f64,
}

fn draw_nonlinearity_and_warmup(
    rng: &mut Rng,
    acc_nonlinearity_fs: f64,
    gyr_nonlinearity_fs: f64,
    warmup_delta_c: [f64; 2],
    warmup_tau_s: [f64; 2],
) -> NonlinearityAndWarmup {
    let acc_bow = std::array::from_fn(|_| symmetric(rng, acc_nonlinearity_fs));
    let gyr_bow = std::array::from_fn(|_| symmetric(rng, gyr_nonlinearity_fs));
    let delta_c = within(rng, warmup_delta_c);
    let tau_s = within(rng, warmup_tau_s);
    NonlinearityAndWarmup {
        acc_bow,
        gyr_bow,
        delta_c,
        tau_s,
    }
}

/// RMS of white noise of density `d` through a single-pole low-pass of bandwidth `f`:
/// the equivalent noise bandwidth is `f·π/2`.
fn rms_through_single_pole(density: f64, bandwidth_hz: f64) -> f64 {
    density * (bandwidth_hz * std::f64::consts::FRAC_PI_2).sqrt()
}
/// A device's drawn errors, in SI units and the sensor frame: `x̃ = b + (I + M)·x`, with
/// the drifting part of `b` as it is now.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorErrors {
    /// Accelerometer bias, m/s².
    pub acc_bias_m_s2: DVec3,
    /// Gyro bias, rad/s.
    pub gyr_bias_rad_s: DVec3,
    /// Accelerometer `I + M`.
    pub acc_sensitivity: DMat3,
    /// Gyro `I + M`.
    pub gyr_sensitivity: DMat3,
}

/// Largest |x| over the draws, per term, and whether every draw stayed within `limit`:
/// the range tests of both boards' datasheet-wide draws.
#[cfg(test)]
fn check_uniform_draws(name: &str, values: &[f64], limit: f64) {
    let max = values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    assert!(
        max <= limit,
        "{name}: {max} beyond the datasheet's ±{limit}"
    );
    // Uniform over the range: 2000 draws reach past 90 % of it (a Gaussian of small σ
    // would not).
    assert!(
        max >= 0.9 * limit,
        "{name}: draws span only ±{max} of ±{limit}"
    );
}
