//! Error model of the seed's analog IMU read by the ATmega328P's ADC: true specific force
//! and angular velocity in, raw ADC counts out.
//!
//! Per axis: `V = V_zero + ΔV_zero + S·(1 + ε)·x + n`, then `counts = ⌊V·2^bits/V_ref⌋`
//! clamped to the ADC's range. `ΔV_zero` (a fixed offset, i.e. a bias), `ε` (scale error)
//! are drawn once per device; `n` is white noise at the datasheet density over the
//! board's output bandwidth.

use glam::DVec3;

use super::rng::Rng;
use crate::profile::seed_analog::*;
use crate::STANDARD_GRAVITY_M_S2;

/// Datasheet noise figures and the board's output filters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogNoise {
    /// ADXL335 noise density x, y, z, µg/√Hz (datasheet: 150 x/y, 300 z).
    pub acc_density_ug_sqrt_hz: [f64; 3],
    /// LPR530AL / LY530ALH rate noise density, °/s/√Hz (datasheets: 0.035).
    pub gyr_density_deg_s_sqrt_hz: f64,
    /// Accelerometer output bandwidth set by the board's capacitors, Hz (0.1 µF: 50 Hz).
    pub acc_bandwidth_hz: f64,
    /// Gyro output low-pass bandwidth, Hz (LPR530AL/LY530ALH application circuit: 140 Hz).
    pub gyr_bandwidth_hz: f64,
}

impl Default for AnalogNoise {
    fn default() -> Self {
        Self {
            acc_density_ug_sqrt_hz: [150.0, 150.0, 300.0],
            gyr_density_deg_s_sqrt_hz: 0.035,
            acc_bandwidth_hz: 50.0,
            gyr_bandwidth_hz: 140.0,
        }
    }
}

/// Spread of the per-device errors (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogErrors {
    /// Accelerometer zero-g offset, volts (15 mV ≈ 0.045 g: within the ADXL335's spec).
    pub acc_zero_v: f64,
    /// Gyro zero-rate offset, volts (6 mV ≈ 1.8 °/s).
    pub gyr_zero_v: f64,
    /// Scale error, as a fraction, all axes.
    pub scale: f64,
}

impl Default for AnalogErrors {
    fn default() -> Self {
        Self {
            acc_zero_v: 0.005,
            gyr_zero_v: 0.006,
            scale: 0.01,
        }
    }
}

/// One simulated analog IMU with its errors drawn.
#[derive(Debug, Clone)]
pub struct AnalogImu {
    acc_zero_v: [f64; 3],
    acc_v_per_m_s2: [f64; 3],
    gyr_zero_v: [f64; 3],
    gyr_v_per_rad_s: [f64; 3],
    acc_noise_v: [f64; 3],
    gyr_noise_v: f64,
    counts_per_v: f64,
    max_count: f64,
}

/// RMS of white noise of density `d` through a single-pole low-pass of bandwidth `f`:
/// the equivalent noise bandwidth is `f·π/2`.
fn rms_through_single_pole(density: f64, bandwidth_hz: f64) -> f64 {
    density * (bandwidth_hz * std::f64::consts::FRAC_PI_2).sqrt()
}

impl AnalogImu {
    /// Draws one device's errors; `adc_bits` and `adc_ref_mv` describe the ADC reading it.
    pub fn new(
        rng: &mut Rng,
        noise: &AnalogNoise,
        errors: &AnalogErrors,
        adc_bits: u8,
        adc_ref_mv: u16,
    ) -> Self {
        let acc_v_per_m_s2_nominal = ACC_V_PER_G / STANDARD_GRAVITY_M_S2;
        let gyr_v_per_rad_s_nominal = GYR_V_PER_DEG_S.to_degrees();
        let acc_zero_v = std::array::from_fn(|i| ACC_ZERO_V[i] + errors.acc_zero_v * rng.normal());
        let acc_v_per_m_s2 =
            std::array::from_fn(|_| acc_v_per_m_s2_nominal * (1.0 + errors.scale * rng.normal()));
        let gyr_zero_v = std::array::from_fn(|_| GYR_ZERO_V + errors.gyr_zero_v * rng.normal());
        let gyr_v_per_rad_s =
            std::array::from_fn(|_| gyr_v_per_rad_s_nominal * (1.0 + errors.scale * rng.normal()));
        let acc_noise_v = std::array::from_fn(|i| {
            let density_v = noise.acc_density_ug_sqrt_hz[i] * 1e-6 * ACC_V_PER_G;
            rms_through_single_pole(density_v, noise.acc_bandwidth_hz)
        });
        let gyr_density_v = noise.gyr_density_deg_s_sqrt_hz * GYR_V_PER_DEG_S;
        let full_scale = f64::from(1u32 << adc_bits);
        Self {
            acc_zero_v,
            acc_v_per_m_s2,
            gyr_zero_v,
            gyr_v_per_rad_s,
            acc_noise_v,
            gyr_noise_v: rms_through_single_pole(gyr_density_v, noise.gyr_bandwidth_hz),
            counts_per_v: full_scale / (f64::from(adc_ref_mv) / 1000.0),
            max_count: full_scale - 1.0,
        }
    }

    /// Raw channels (ADC inputs A0..A5) for true specific force and angular velocity,
    /// both in the sensor frame.
    pub fn sample(&self, rng: &mut Rng, specific_force_m_s2: DVec3, gyr_rad_s: DVec3) -> [i16; 6] {
        let mut raw = [0i16; 6];
        let f = specific_force_m_s2.to_array();
        for axis in 0..3 {
            let v = self.acc_zero_v[axis]
                + self.acc_v_per_m_s2[axis] * f[axis]
                + self.acc_noise_v[axis] * rng.normal();
            raw[ACC_CHANNELS[axis]] = self.to_counts(v);
        }
        let w = gyr_rad_s.to_array();
        for (axis, &(channel, sign)) in GYR_AXES.iter().enumerate() {
            let v = self.gyr_zero_v[axis]
                + sign * self.gyr_v_per_rad_s[axis] * w[axis]
                + self.gyr_noise_v * rng.normal();
            raw[channel] = self.to_counts(v);
        }
        raw
    }

    /// The ADC: truncating conversion, clamped at 0 and full scale (ATmega328P §24.7).
    fn to_counts(&self, volts: f64) -> i16 {
        (volts * self.counts_per_v)
            .floor()
            .clamp(0.0, self.max_count) as i16
    }
}
