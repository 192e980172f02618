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

use glam::{DMat3, DVec3};

use super::rng::Rng;
use crate::profile::mpu6050::{ACC_LSB_PER_G, GYR_LSB_PER_DEG_S};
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
    /// The ADC's own noise per read (transition noise, supply and reference ripple on an
    /// Arduino board), RMS in 10-bit LSB. The ATmega328P datasheet (§28.8) gives only the
    /// ±2 LSB absolute accuracy; 0.5 LSB is a typical measured figure and the dither that
    /// oversampling needs (AVR121 §3.1).
    pub adc_noise_lsb: f64,
}

impl Default for AnalogNoise {
    fn default() -> Self {
        Self {
            acc_density_ug_sqrt_hz: [150.0, 150.0, 300.0],
            gyr_density_deg_s_sqrt_hz: 0.035,
            acc_bandwidth_hz: 50.0,
            gyr_bandwidth_hz: 140.0,
            adc_noise_lsb: 0.5,
        }
    }
}

/// Spread of the per-device errors (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogErrors {
    /// Accelerometer zero-g offset, volts (5 mV ≈ 0.015 g, within the ADXL335's spec).
    pub acc_zero_v: f64,
    /// Gyro zero-rate offset, volts (6 mV ≈ 1.8 °/s).
    pub gyr_zero_v: f64,
    /// Scale error, as a fraction, all axes.
    pub scale: f64,
    /// Cross-axis sensitivity (misalignment), as a fraction, each off-diagonal term
    /// (ADXL335: ±1 %; LPR530AL: ±1 %).
    pub cross_axis: f64,
    /// Accelerometer zero-g drift (bias instability), stationary RMS, volts
    /// (0.33 mV = 1 mg: the ADXL335's ±1 mg/°C over a degree of warm-up).
    pub acc_drift_v: f64,
    /// Gyro zero-rate drift, stationary RMS, volts (0.17 mV = 0.05 °/s: the LPR530AL's
    /// 0.05 °/s/°C over a degree).
    pub gyr_drift_v: f64,
    /// Correlation time of the drifts, seconds.
    pub drift_tau_s: f64,
    /// `None` (the default): the Gaussian spreads above, a favourable slice of the
    /// datasheets. `Some`: every per-device term drawn uniformly over its datasheet range
    /// instead (the fields above then set only the drifts: `acc_drift_v`, `gyr_drift_v`,
    /// `drift_tau_s`).
    pub ranges: Option<AnalogRanges>,
}

impl Default for AnalogErrors {
    fn default() -> Self {
        Self {
            acc_zero_v: 0.005,
            gyr_zero_v: 0.006,
            scale: 0.01,
            cross_axis: 0.005,
            acc_drift_v: 0.33e-3,
            gyr_drift_v: 0.05 * GYR_V_PER_DEG_S,
            drift_tau_s: 300.0,
            ranges: None,
        }
    }
}

impl AnalogErrors {
    /// Every per-device error drawn uniformly over its datasheet range
    /// ([`AnalogRanges::datasheet`]); drifts as [`AnalogErrors::default`].
    pub fn datasheet_wide() -> Self {
        Self {
            ranges: Some(AnalogRanges::datasheet()),
            ..Self::default()
        }
    }
}

/// Per-device error ranges of the analog board (SparkFun 6DOF Razor: ADXL335, LPR530AL for
/// x/y, LY530ALH for z, on the ATmega328P's ADC). Each term is drawn once per device,
/// uniformly over `±value` (or `[min, max]`): the datasheets give limits, not
/// distributions, and a uniform over the limits spans them where a Gaussian of small σ
/// stays near nominal. Where a datasheet gives only a typical `±` figure, the range is
/// `±typical`; where it gives nothing, the figure is marked as an assumption.
///
/// Sources: Analog Devices ADXL335 data sheet rev B, Table 1 (V_S = 3 V, 25 °C; its
/// outputs are ratiometric, so volts scale by 3.3/3); ST LPR530AL and LY530ALH data sheets
/// (Table 3, mechanical characteristics at V_dd = 3 V, 25 °C), which give typical values
/// only; Microchip/Atmel ATmega328P data sheet (DS40002061A), Table 28-7 (ADC accuracy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalogRanges {
    /// ADXL335 0 g voltage offset from nominal, ± volts per axis x, y, z at 3.3 V
    /// (Table 1: x/y 1.35-1.65 V, z 1.2-1.8 V at 3 V, i.e. ±150/±300 mV, × 3.3/3).
    pub acc_zero_v: [f64; 3],
    /// ADXL335 sensitivity tolerance, ± fraction per axis (Table 1: 270-330 mV/g, ±10 %).
    pub acc_scale: f64,
    /// ADXL335 cross-axis sensitivity, ± fraction per off-diagonal term (Table 1: ±1 %).
    pub acc_cross_axis: f64,
    /// ADXL335 package alignment error, ± radians per rotation axis (Table 1: ±1°): the
    /// accelerometer's frame against the board's.
    pub acc_alignment_rad: f64,
    /// ADXL335 nonlinearity, ± fraction of full scale (Table 1: ±0.3 % of ±3 g),
    /// modelled as a quadratic bow that reaches it at full scale.
    pub acc_nonlinearity_fs: f64,
    /// ADXL335 0 g offset versus temperature, ± volts/°C (Table 1: ±1 mg/°C × 0.33 V/g).
    pub acc_zero_tempco_v_per_c: f64,
    /// LPR530AL / LY530ALH zero-rate level offset from 1.23 V, ± volts. The datasheets
    /// give 1.23 V typical and no limits: ±33 mV (±10 °/s at 3.33 mV/°/s) is an assumption,
    /// half the MPU-6050's ±20 °/s limit (PS-MPU-6000A Table 6.1).
    pub gyr_zero_v: f64,
    /// LPR530AL / LY530ALH sensitivity tolerance, ± fraction (3.33 mV/°/s typical, no
    /// limits given: ±10 %, the ADXL335's, is an assumption).
    pub gyr_scale: f64,
    /// Gyro cross-axis sensitivity, ± fraction per off-diagonal term (not specified by ST:
    /// ±1 %, the ADXL335's figure, is an assumption).
    pub gyr_cross_axis: f64,
    /// Placement of each gyro chip on the board, ± radians per rotation axis (not in a
    /// datasheet: ±1°, the ADXL335's package alignment, as for a hand-soldered part). The
    /// LPR530AL gives sensor x and y, the LY530ALH z: three chips misaligned with each
    /// other.
    pub gyr_alignment_rad: f64,
    /// Gyro nonlinearity, ± fraction of full scale (Table 3: ±1 % FS of ±300 °/s, typical).
    pub gyr_nonlinearity_fs: f64,
    /// Gyro zero-rate level versus temperature, ± volts/°C (Table 3: 0.05 °/s/°C typical
    /// × 3.33 mV/°/s).
    pub gyr_zero_tempco_v_per_c: f64,
    /// Warm-up: the sensors' temperature rises by a drawn `ΔT` in this range, °C, settling
    /// exponentially, so every zero level moves by `tempco · ΔT · (1 − e^(−t/τ))` over the
    /// first minutes of a session. Not a datasheet figure: self-heating of the board and
    /// the warmth of the hand on the handle, an assumption.
    pub warmup_delta_c: [f64; 2],
    /// The warm-up's time constant `τ` range, seconds (assumption).
    pub warmup_tau_s: [f64; 2],
    /// ADC noise per read, RMS 10-bit LSB, range. ATmega328P Table 28-7 gives only the
    /// absolute accuracy (2 LSB at a 200 kHz ADC clock, 4.5 LSB at 1 MHz, INL/DNL/offset/
    /// gain included); 0.3-1.0 LSB brackets the transition noise that the published
    /// measurement of the Arduino's ADC (E. Bonet, "Response of the Arduino ADC") shows
    /// smearing each code transition over a fraction of an LSB. The range is an
    /// assumption around today's 0.5, not a measured figure.
    pub adc_noise_lsb: [f64; 2],
    /// ADC offset error, ± 10-bit LSB, all channels alike (Table 28-7: 2 LSB typical).
    pub adc_offset_lsb: f64,
    /// ADC gain error, ± 10-bit LSB at full scale, all channels alike (Table 28-7: 2 LSB
    /// typical).
    pub adc_gain_lsb: f64,
}

impl AnalogRanges {
    /// The datasheets' ranges (see the fields).
    pub fn datasheet() -> Self {
        let ratiometric = 3.3 / 3.0;
        Self {
            acc_zero_v: [
                0.150 * ratiometric,
                0.150 * ratiometric,
                0.300 * ratiometric,
            ],
            acc_scale: 0.10,
            acc_cross_axis: 0.01,
            acc_alignment_rad: 1f64.to_radians(),
            acc_nonlinearity_fs: 0.003,
            acc_zero_tempco_v_per_c: 1e-3 * ACC_V_PER_G,
            gyr_zero_v: 10.0 * GYR_V_PER_DEG_S,
            gyr_scale: 0.10,
            gyr_cross_axis: 0.01,
            gyr_alignment_rad: 1f64.to_radians(),
            gyr_nonlinearity_fs: 0.01,
            gyr_zero_tempco_v_per_c: 0.05 * GYR_V_PER_DEG_S,
            warmup_delta_c: [0.0, 8.0],
            warmup_tau_s: [60.0, 600.0],
            adc_noise_lsb: [0.3, 1.0],
            adc_offset_lsb: 2.0,
            adc_gain_lsb: 2.0,
        }
    }

    /// No error at all (each term can then be switched on alone).
    pub fn none() -> Self {
        Self {
            acc_zero_v: [0.0; 3],
            acc_scale: 0.0,
            acc_cross_axis: 0.0,
            acc_alignment_rad: 0.0,
            acc_nonlinearity_fs: 0.0,
            acc_zero_tempco_v_per_c: 0.0,
            gyr_zero_v: 0.0,
            gyr_scale: 0.0,
            gyr_cross_axis: 0.0,
            gyr_alignment_rad: 0.0,
            gyr_nonlinearity_fs: 0.0,
            gyr_zero_tempco_v_per_c: 0.0,
            warmup_delta_c: [0.0, 0.0],
            warmup_tau_s: [60.0, 60.0],
            adc_noise_lsb: [0.5, 0.5],
            adc_offset_lsb: 0.0,
            adc_gain_lsb: 0.0,
        }
    }
}

/// Full scales of the analog board's sensors, for the nonlinearity: ±3 g (ADXL335 Table 1)
/// and ±300 °/s at the 4X outputs (LPR530AL / LY530ALH Table 3).
const ANALOG_ACC_FULL_SCALE_M_S2: f64 = 3.0 * STANDARD_GRAVITY_M_S2;
const ANALOG_GYR_FULL_SCALE_RAD_S: f64 = 300.0 * std::f64::consts::PI / 180.0;

/// How the firmware reads the analog board's ADC.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AnalogReads {
    /// One 10-bit read per channel and period (the seed report's firmware).
    Single,
    /// `4ⁿ` reads per channel spread over the period, summed and shifted right by `n`:
    /// `10 + n` bits (Atmel AVR121). `n` at most 3.
    Oversampled {
        /// `n`: extra bits.
        shift: u8,
    },
    /// As LapTrace's analog firmware does at the sample rate: the largest `n ≤ 2` with
    /// `4ⁿ · rate ≤ 4000` bursts/s, so 1000 and 500 Hz give 11 bits, 250 Hz and below
    /// 12 bits (`firmware/laptrace_analog/laptrace_analog.ino`, `shiftForRate`).
    Firmware,
}

impl AnalogReads {
    /// `n` at `sample_rate_hz`.
    pub fn shift(self, sample_rate_hz: f64) -> u8 {
        match self {
            AnalogReads::Single => 0,
            AnalogReads::Oversampled { shift } => shift.min(3),
            AnalogReads::Firmware => {
                let mut n = 2u8;
                while n > 0 && sample_rate_hz * f64::from(1u32 << (2 * n)) > 4000.0 {
                    n -= 1;
                }
                n
            }
        }
    }
}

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

/// RMS of white noise of density `d` through a single-pole low-pass of bandwidth `f`:
/// the equivalent noise bandwidth is `f·π/2`.
fn rms_through_single_pole(density: f64, bandwidth_hz: f64) -> f64 {
    density * (bandwidth_hz * std::f64::consts::FRAC_PI_2).sqrt()
}

impl AnalogNoise {
    /// The stationary RMS noise (volts) and the output filter's bandwidth (Hz) of each of
    /// the six ADC channels, in channel order: each sensor's datasheet density through the
    /// board's single-pole filter (what the firmware test also puts on the pins).
    pub fn per_channel(&self) -> ([f64; 6], [f64; 6]) {
        let gyr_rms_v = rms_through_single_pole(
            self.gyr_density_deg_s_sqrt_hz * GYR_V_PER_DEG_S,
            self.gyr_bandwidth_hz,
        );
        let mut noise_rms_v = [gyr_rms_v; 6];
        let mut bandwidth_hz = [self.gyr_bandwidth_hz; 6];
        for axis in 0..3 {
            let density_v = self.acc_density_ug_sqrt_hz[axis] * 1e-6 * ACC_V_PER_G;
            noise_rms_v[ACC_CHANNELS[axis]] =
                rms_through_single_pole(density_v, self.acc_bandwidth_hz);
            bandwidth_hz[ACC_CHANNELS[axis]] = self.acc_bandwidth_hz;
        }
        (noise_rms_v, bandwidth_hz)
    }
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

/// One simulated analog IMU with its errors drawn, and its filters' state.
#[derive(Debug, Clone)]
pub struct AnalogImu {
    acc_zero_v: [f64; 3],
    acc_v_per_m_s2: f64,
    acc_sensitivity: DMat3,
    gyr_zero_v: [f64; 3],
    gyr_v_per_rad_s: f64,
    gyr_sensitivity: DMat3,
    acc_drift: GaussMarkov,
    gyr_drift: GaussMarkov,
    /// Stationary RMS of the filtered noise, volts, per ADC channel.
    noise_rms_v: [f64; 6],
    /// Output filter bandwidth per ADC channel, Hz.
    bandwidth_hz: [f64; 6],
    /// The board filters' outputs now (signal + noise), volts, per ADC channel.
    filtered_v: Option<[f64; 6]>,
    noise_v: [f64; 6],
    /// Per channel the filters' coefficients `(e^(−2πf·Δt), √(1 − e^(−4πf·Δt)))` at the
    /// read interval `Δt` they were computed for.
    filter_coefficients: Option<(f64, [(f64, f64); 6])>,
    adc_noise_v: f64,
    counts_per_v: f64,
    max_count: f64,
    /// Nonlinearity: per axis `k` of the bow `x + k·x²/FS` (zero in the default model).
    acc_bow: [f64; 3],
    gyr_bow: [f64; 3],
    /// The zero levels' warm-up, volts per ADC channel.
    warmup_v: Warmup<6>,
    /// ADC gain (1 + gain error) and offset, counts.
    adc_gain: f64,
    adc_offset_counts: f64,
}

impl AnalogImu {
    /// Draws one device's errors; `adc_ref_mv` is the ADC's reference.
    pub fn new(rng: &mut Rng, noise: &AnalogNoise, errors: &AnalogErrors, adc_ref_mv: u16) -> Self {
        match &errors.ranges {
            None => Self::new_gaussian(rng, noise, errors, adc_ref_mv),
            Some(ranges) => Self::new_wide(rng, noise, errors, ranges, adc_ref_mv),
        }
    }

    /// Every per-device term uniform over its datasheet range ([`AnalogRanges`]).
    fn new_wide(
        rng: &mut Rng,
        noise: &AnalogNoise,
        errors: &AnalogErrors,
        ranges: &AnalogRanges,
        adc_ref_mv: u16,
    ) -> Self {
        let acc_zero_v =
            std::array::from_fn(|i| ACC_ZERO_V[i] + symmetric(rng, ranges.acc_zero_v[i]));
        let gyr_zero_v = std::array::from_fn(|_| GYR_ZERO_V + symmetric(rng, ranges.gyr_zero_v));
        let acc_sensitivity = uniform_sensitivity(rng, ranges.acc_scale, ranges.acc_cross_axis)
            * misalignment(rng, ranges.acc_alignment_rad);
        // Sensor x and y come from the LPR530AL, z from the LY530ALH: each row of the
        // gyro's matrix is its own chip's misalignment.
        let lpr530al = misalignment(rng, ranges.gyr_alignment_rad);
        let ly530alh = misalignment(rng, ranges.gyr_alignment_rad);
        let chips = DMat3::from_cols(lpr530al.row(0), lpr530al.row(1), ly530alh.row(2)).transpose();
        let gyr_sensitivity =
            uniform_sensitivity(rng, ranges.gyr_scale, ranges.gyr_cross_axis) * chips;
        let acc_bow = std::array::from_fn(|_| symmetric(rng, ranges.acc_nonlinearity_fs));
        let gyr_bow = std::array::from_fn(|_| symmetric(rng, ranges.gyr_nonlinearity_fs));
        let delta_c = within(rng, ranges.warmup_delta_c);
        let tau_s = within(rng, ranges.warmup_tau_s);
        let mut amplitude = [0.0; 6];
        for axis in 0..3 {
            amplitude[ACC_CHANNELS[axis]] =
                symmetric(rng, ranges.acc_zero_tempco_v_per_c) * delta_c;
            amplitude[GYR_AXES[axis].0] = symmetric(rng, ranges.gyr_zero_tempco_v_per_c) * delta_c;
        }
        let adc_noise_lsb = within(rng, ranges.adc_noise_lsb);
        let adc_offset_counts = symmetric(rng, ranges.adc_offset_lsb);
        let adc_gain = 1.0 + symmetric(rng, ranges.adc_gain_lsb) / 1024.0;
        let mut imu = Self::assemble(
            rng,
            noise,
            errors,
            adc_ref_mv,
            (acc_zero_v, acc_sensitivity),
            (gyr_zero_v, gyr_sensitivity),
        );
        imu.adc_noise_v = adc_noise_lsb * f64::from(adc_ref_mv) / 1000.0 / 1024.0;
        imu.acc_bow = acc_bow;
        imu.gyr_bow = gyr_bow;
        imu.warmup_v = Warmup {
            amplitude,
            tau_s,
            elapsed_s: 0.0,
        };
        imu.adc_gain = adc_gain;
        imu.adc_offset_counts = adc_offset_counts;
        imu
    }

    /// Today's model: Gaussian spreads ([`AnalogErrors`]'s fields).
    fn new_gaussian(
        rng: &mut Rng,
        noise: &AnalogNoise,
        errors: &AnalogErrors,
        adc_ref_mv: u16,
    ) -> Self {
        let acc_zero_v = std::array::from_fn(|i| ACC_ZERO_V[i] + errors.acc_zero_v * rng.normal());
        let gyr_zero_v = std::array::from_fn(|_| GYR_ZERO_V + errors.gyr_zero_v * rng.normal());
        let acc_sensitivity = sensitivity_errors(rng, errors.scale, errors.cross_axis);
        let gyr_sensitivity = sensitivity_errors(rng, errors.scale, errors.cross_axis);
        Self::assemble(
            rng,
            noise,
            errors,
            adc_ref_mv,
            (acc_zero_v, acc_sensitivity),
            (gyr_zero_v, gyr_sensitivity),
        )
    }

    /// The drifts, noise and filters (drawn in the same order in both models).
    fn assemble(
        rng: &mut Rng,
        noise: &AnalogNoise,
        errors: &AnalogErrors,
        adc_ref_mv: u16,
        (acc_zero_v, acc_sensitivity): ([f64; 3], DMat3),
        (gyr_zero_v, gyr_sensitivity): ([f64; 3], DMat3),
    ) -> Self {
        let acc_drift = GaussMarkov::new(rng, errors.acc_drift_v, errors.drift_tau_s);
        let gyr_drift = GaussMarkov::new(rng, errors.gyr_drift_v, errors.drift_tau_s);
        let (noise_rms_v, bandwidth_hz) = noise.per_channel();
        let noise_v = std::array::from_fn(|ch| noise_rms_v[ch] * rng.normal());
        let volts_per_lsb = f64::from(adc_ref_mv) / 1000.0 / 1024.0;
        Self {
            acc_zero_v,
            acc_v_per_m_s2: ACC_V_PER_G / STANDARD_GRAVITY_M_S2,
            acc_sensitivity,
            gyr_zero_v,
            gyr_v_per_rad_s: GYR_V_PER_DEG_S.to_degrees(),
            gyr_sensitivity,
            acc_drift,
            gyr_drift,
            noise_rms_v,
            bandwidth_hz,
            filtered_v: None,
            noise_v,
            filter_coefficients: None,
            adc_noise_v: noise.adc_noise_lsb * volts_per_lsb,
            counts_per_v: 1.0 / volts_per_lsb,
            max_count: 1023.0,
            acc_bow: [0.0; 3],
            gyr_bow: [0.0; 3],
            warmup_v: Warmup::NONE,
            adc_gain: 1.0,
            adc_offset_counts: 0.0,
        }
    }

    /// The device's errors now (offsets and drifts converted through the nominal
    /// sensitivities; the ADC's truncation bias not included).
    pub fn errors(&self) -> SensorErrors {
        let acc_bias = std::array::from_fn(|i| {
            (self.acc_zero_v[i] + self.acc_drift.value[i] + self.warmup_v.value(ACC_CHANNELS[i])
                - ACC_ZERO_V[i])
                / self.acc_v_per_m_s2
        });
        let gyr_bias = std::array::from_fn(|axis| {
            let (channel, sign) = GYR_AXES[axis];
            sign * (self.gyr_zero_v[axis]
                + self.gyr_drift.value[axis]
                + self.warmup_v.value(channel)
                - GYR_ZERO_V)
                / self.gyr_v_per_rad_s
        });
        SensorErrors {
            acc_bias_m_s2: DVec3::from_array(acc_bias),
            gyr_bias_rad_s: DVec3::from_array(gyr_bias),
            acc_sensitivity: self.acc_sensitivity,
            gyr_sensitivity: self.gyr_sensitivity,
        }
    }

    /// The board's six output voltages (ADC inputs A0..A5) for the truth, before its
    /// output filters, with the device's offsets, drifts and sensitivity errors.
    fn unfiltered_volts(&self, specific_force_m_s2: DVec3, gyr_rad_s: DVec3) -> [f64; 6] {
        let mut v = [0.0; 6];
        let f = (self.acc_sensitivity * specific_force_m_s2).to_array();
        for axis in 0..3 {
            let ch = ACC_CHANNELS[axis];
            let f = f[axis] + self.acc_bow[axis] * f[axis] * f[axis] / ANALOG_ACC_FULL_SCALE_M_S2;
            v[ch] = self.acc_zero_v[axis]
                + self.acc_drift.value[axis]
                + self.acc_v_per_m_s2 * f
                + self.warmup_v.value(ch);
        }
        let w = (self.gyr_sensitivity * gyr_rad_s).to_array();
        for (axis, &(channel, sign)) in GYR_AXES.iter().enumerate() {
            let w = w[axis] + self.gyr_bow[axis] * w[axis] * w[axis] / ANALOG_GYR_FULL_SCALE_RAD_S;
            v[channel] = self.gyr_zero_v[axis]
                + self.gyr_drift.value[axis]
                + sign * self.gyr_v_per_rad_s * w
                + self.warmup_v.value(channel);
        }
        v
    }

    /// One sample period: `truths` holds the true (specific force, angular velocity) at
    /// each of the `4ⁿ` evenly spaced reads of the period (`n = log₄ truths.len()`), which
    /// lasts `period_s`. Returns the raw values the firmware sends: per channel the sum of
    /// the reads shifted right by `n`.
    pub fn sample_period(
        &mut self,
        rng: &mut Rng,
        truths: &[(DVec3, DVec3)],
        period_s: f64,
    ) -> [i16; 6] {
        let reads = truths.len().max(1);
        let shift = (reads.trailing_zeros() / 2).min(3);
        let read_dt_s = period_s / reads as f64;
        self.acc_drift.step(rng, period_s);
        self.gyr_drift.step(rng, period_s);
        self.warmup_v.advance(period_s);
        let coefficients = match self.filter_coefficients {
            Some((dt, c)) if dt == read_dt_s => c,
            _ => {
                let c = std::array::from_fn(|ch| {
                    let a = (-std::f64::consts::TAU * self.bandwidth_hz[ch] * read_dt_s).exp();
                    (a, (1.0 - a * a).sqrt())
                });
                self.filter_coefficients = Some((read_dt_s, c));
                c
            }
        };
        let mut sum = [0u32; 6];
        for &(f, w) in truths {
            let input = self.unfiltered_volts(f, w);
            // Single-pole output filters, exactly discretised at the read interval; the
            // noise is the same filter's response to white noise (first-order
            // autoregressive, stationary RMS kept).
            let filtered = self.filtered_v.get_or_insert(input);
            for ch in 0..6 {
                let (a, b) = coefficients[ch];
                filtered[ch] = a * filtered[ch] + (1.0 - a) * input[ch];
                self.noise_v[ch] = a * self.noise_v[ch] + b * self.noise_rms_v[ch] * rng.normal();
            }
            let filtered = *filtered;
            for ch in 0..6 {
                let v = filtered[ch] + self.noise_v[ch] + self.adc_noise_v * rng.normal();
                sum[ch] += self.to_counts(v);
            }
        }
        sum.map(|s| (s >> shift) as i16)
    }

    /// The ADC: truncating conversion, clamped at 0 and full scale (ATmega328P §24.7), with
    /// its gain and offset errors (zero and one in the default model).
    fn to_counts(&self, volts: f64) -> u32 {
        (volts * self.counts_per_v * self.adc_gain + self.adc_offset_counts)
            .floor()
            .clamp(0.0, self.max_count) as u32
    }
}

/// Datasheet noise of an MPU-6050 (InvenSense MPU-6000/6050 Product Specification rev 3.4,
/// Tables 6.1-6.2) at the firmware's DLPF_CFG = 1.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpuNoise {
    /// Accelerometer power spectral density, µg/√Hz (datasheet: 400).
    pub acc_density_ug_sqrt_hz: f64,
    /// Gyro rate noise spectral density, °/s/√Hz (datasheet: 0.005).
    pub gyr_density_deg_s_sqrt_hz: f64,
    /// Accelerometer DLPF bandwidth, Hz (DLPF_CFG = 1: 184 Hz).
    pub acc_bandwidth_hz: f64,
    /// Gyro DLPF bandwidth, Hz (DLPF_CFG = 1: 188 Hz).
    pub gyr_bandwidth_hz: f64,
}

impl Default for MpuNoise {
    fn default() -> Self {
        Self {
            acc_density_ug_sqrt_hz: 400.0,
            gyr_density_deg_s_sqrt_hz: 0.005,
            acc_bandwidth_hz: 184.0,
            gyr_bandwidth_hz: 188.0,
        }
    }
}

/// Spread of an MPU-6050's per-device errors (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpuErrors {
    /// Accelerometer zero-g offset, m/s² (datasheet: ±50 mg x/y, ±80 mg z initial).
    pub acc_offset_m_s2: f64,
    /// Gyro zero-rate offset, rad/s (datasheet: ±20 °/s initial; typically a few °/s).
    pub gyr_offset_rad_s: f64,
    /// Accelerometer scale error, as a fraction (datasheet: ±3 % initial tolerance).
    pub acc_scale: f64,
    /// Misalignment of the sensor die in its package, common to the accelerometer and
    /// the gyro (both are on one die), standard deviation of each component of the
    /// rotation vector, radians. Most of the datasheet's ±2 % cross-axis sensitivity.
    pub package_misalignment_rad: f64,
    /// Accelerometer cross-axis sensitivity besides the package misalignment (the axes'
    /// non-orthogonality), as a fraction.
    pub acc_cross_axis: f64,
    /// Gyro scale error, as a fraction (datasheet: ±3 % initial tolerance).
    pub gyr_scale: f64,
    /// Gyro cross-axis sensitivity besides the package misalignment, as a fraction.
    pub gyr_cross_axis: f64,
    /// Accelerometer bias instability, stationary RMS, m/s² (0.5 mg).
    pub acc_drift_m_s2: f64,
    /// Gyro bias instability, stationary RMS, rad/s (0.02 °/s).
    pub gyr_drift_rad_s: f64,
    /// Correlation time of the drifts, seconds.
    pub drift_tau_s: f64,
    /// `None` (the default): the Gaussian spreads above. `Some`: every per-device term
    /// drawn uniformly over its datasheet range instead (the fields above then set only
    /// the drifts: `acc_drift_m_s2`, `gyr_drift_rad_s`, `drift_tau_s`).
    pub ranges: Option<MpuRanges>,
}

impl MpuErrors {
    /// Every per-device error drawn uniformly over its datasheet range
    /// ([`MpuRanges::datasheet`]); drifts as [`MpuErrors::default`].
    pub fn datasheet_wide() -> Self {
        Self {
            ranges: Some(MpuRanges::datasheet()),
            ..Self::default()
        }
    }
}

/// Per-device error ranges of an MPU-6050, drawn uniformly over `±value` per device
/// (InvenSense PS-MPU-6000A-00 rev 3.4, Table 6.1 gyroscope and Table 6.2 accelerometer,
/// at ±500 °/s and ±4 g; V_DD = 3.3 V, 25 °C).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MpuRanges {
    /// Accelerometer zero-g initial calibration tolerance, ± m/s² per axis (Table 6.2:
    /// ±50 mg x/y, ±80 mg z).
    pub acc_offset_m_s2: [f64; 3],
    /// Accelerometer initial calibration tolerance (sensitivity), ± fraction (Table 6.2:
    /// ±3 %).
    pub acc_scale: f64,
    /// Accelerometer cross-axis sensitivity, ± fraction per term (Table 6.2: ±2 %).
    pub acc_cross_axis: f64,
    /// Accelerometer nonlinearity, ± fraction of full scale (Table 6.2: 0.5 %, best-fit
    /// straight line), a quadratic bow reaching it at ±4 g.
    pub acc_nonlinearity_fs: f64,
    /// Accelerometer zero-g level change versus temperature, ± m/s²/°C per axis (Table
    /// 6.2: ±35 mg x/y, ±60 mg z over 0-70 °C).
    pub acc_zero_tempco_m_s2_per_c: [f64; 3],
    /// Gyro initial ZRO tolerance, ± rad/s (Table 6.1: ±20 °/s).
    pub gyr_offset_rad_s: f64,
    /// Gyro sensitivity scale factor tolerance, ± fraction (Table 6.1: ±3 %).
    pub gyr_scale: f64,
    /// Gyro cross-axis sensitivity, ± fraction per term (Table 6.1: ±2 %).
    pub gyr_cross_axis: f64,
    /// Gyro nonlinearity, ± fraction of full scale (Table 6.1: 0.2 %), at ±500 °/s.
    pub gyr_nonlinearity_fs: f64,
    /// Gyro ZRO variation over temperature, ± rad/s/°C (Table 6.1: ±20 °/s over −40 to
    /// +85 °C).
    pub gyr_zero_tempco_rad_s_per_c: f64,
    /// The package's placement on the board, ± radians per rotation axis, common to the
    /// accelerometer and the gyro (one die; not a datasheet figure: ±1°, an assumption).
    pub package_alignment_rad: f64,
    /// Warm-up temperature rise range, °C (assumption, as [`AnalogRanges::warmup_delta_c`]).
    pub warmup_delta_c: [f64; 2],
    /// Warm-up time constant range, seconds (assumption).
    pub warmup_tau_s: [f64; 2],
}

impl MpuRanges {
    /// The datasheet's ranges (see the fields).
    pub fn datasheet() -> Self {
        let g = STANDARD_GRAVITY_M_S2;
        Self {
            acc_offset_m_s2: [0.050 * g, 0.050 * g, 0.080 * g],
            acc_scale: 0.03,
            acc_cross_axis: 0.02,
            acc_nonlinearity_fs: 0.005,
            acc_zero_tempco_m_s2_per_c: [0.035 * g / 70.0, 0.035 * g / 70.0, 0.060 * g / 70.0],
            gyr_offset_rad_s: 20f64.to_radians(),
            gyr_scale: 0.03,
            gyr_cross_axis: 0.02,
            gyr_nonlinearity_fs: 0.002,
            gyr_zero_tempco_rad_s_per_c: 20f64.to_radians() / 125.0,
            package_alignment_rad: 1f64.to_radians(),
            warmup_delta_c: [0.0, 8.0],
            warmup_tau_s: [60.0, 600.0],
        }
    }

    /// No error at all (each term can then be switched on alone).
    pub fn none() -> Self {
        Self {
            acc_offset_m_s2: [0.0; 3],
            acc_scale: 0.0,
            acc_cross_axis: 0.0,
            acc_nonlinearity_fs: 0.0,
            acc_zero_tempco_m_s2_per_c: [0.0; 3],
            gyr_offset_rad_s: 0.0,
            gyr_scale: 0.0,
            gyr_cross_axis: 0.0,
            gyr_nonlinearity_fs: 0.0,
            gyr_zero_tempco_rad_s_per_c: 0.0,
            package_alignment_rad: 0.0,
            warmup_delta_c: [0.0, 0.0],
            warmup_tau_s: [60.0, 60.0],
        }
    }
}

/// The MPU-6050's full scales at the firmware's ranges, for the nonlinearity.
const MPU_ACC_FULL_SCALE_M_S2: f64 = 4.0 * STANDARD_GRAVITY_M_S2;
const MPU_GYR_FULL_SCALE_RAD_S: f64 = 500.0 * std::f64::consts::PI / 180.0;

impl Default for MpuErrors {
    fn default() -> Self {
        Self {
            acc_offset_m_s2: 0.02 * STANDARD_GRAVITY_M_S2,
            gyr_offset_rad_s: 3f64.to_radians(),
            acc_scale: 0.01,
            package_misalignment_rad: 0.01,
            acc_cross_axis: 0.003,
            gyr_scale: 0.01,
            gyr_cross_axis: 0.003,
            acc_drift_m_s2: 0.5e-3 * STANDARD_GRAVITY_M_S2,
            gyr_drift_rad_s: 0.02f64.to_radians(),
            drift_tau_s: 300.0,
            ranges: None,
        }
    }
}

/// One simulated MPU-6050 with its errors drawn.
#[derive(Debug, Clone)]
pub struct Mpu6050Imu {
    acc_offset_m_s2: DVec3,
    gyr_offset_rad_s: DVec3,
    acc_sensitivity: DMat3,
    gyr_sensitivity: DMat3,
    acc_drift: GaussMarkov,
    gyr_drift: GaussMarkov,
    acc_noise_m_s2: f64,
    gyr_noise_rad_s: f64,
    /// Nonlinearity `k` per axis (zero in the default model).
    acc_bow: [f64; 3],
    gyr_bow: [f64; 3],
    /// Warm-up of the offsets, SI units.
    acc_warmup: Warmup<3>,
    gyr_warmup: Warmup<3>,
}

impl Mpu6050Imu {
    /// Draws one device's errors.
    pub fn new(rng: &mut Rng, noise: &MpuNoise, errors: &MpuErrors) -> Self {
        match &errors.ranges {
            None => Self::new_gaussian(rng, noise, errors),
            Some(ranges) => Self::new_wide(rng, noise, errors, ranges),
        }
    }

    /// Every per-device term uniform over its datasheet range ([`MpuRanges`]).
    fn new_wide(rng: &mut Rng, noise: &MpuNoise, errors: &MpuErrors, r: &MpuRanges) -> Self {
        let acc_offset_m_s2 = DVec3::from_array(std::array::from_fn(|i| {
            symmetric(rng, r.acc_offset_m_s2[i])
        }));
        let gyr_offset_rad_s =
            DVec3::from_array(std::array::from_fn(|_| symmetric(rng, r.gyr_offset_rad_s)));
        let die_from_board = misalignment(rng, r.package_alignment_rad);
        let acc_sensitivity =
            uniform_sensitivity(rng, r.acc_scale, r.acc_cross_axis) * die_from_board;
        let gyr_sensitivity =
            uniform_sensitivity(rng, r.gyr_scale, r.gyr_cross_axis) * die_from_board;
        let acc_bow = std::array::from_fn(|_| symmetric(rng, r.acc_nonlinearity_fs));
        let gyr_bow = std::array::from_fn(|_| symmetric(rng, r.gyr_nonlinearity_fs));
        let delta_c = within(rng, r.warmup_delta_c);
        let tau_s = within(rng, r.warmup_tau_s);
        let acc_amplitude =
            std::array::from_fn(|i| symmetric(rng, r.acc_zero_tempco_m_s2_per_c[i]) * delta_c);
        let gyr_amplitude =
            std::array::from_fn(|_| symmetric(rng, r.gyr_zero_tempco_rad_s_per_c) * delta_c);
        let mut imu = Self::assemble(
            rng,
            noise,
            errors,
            (acc_offset_m_s2, acc_sensitivity),
            (gyr_offset_rad_s, gyr_sensitivity),
        );
        imu.acc_bow = acc_bow;
        imu.gyr_bow = gyr_bow;
        imu.acc_warmup = Warmup {
            amplitude: acc_amplitude,
            tau_s,
            elapsed_s: 0.0,
        };
        imu.gyr_warmup = Warmup {
            amplitude: gyr_amplitude,
            tau_s,
            elapsed_s: 0.0,
        };
        imu
    }

    /// Today's model: Gaussian spreads ([`MpuErrors`]'s fields).
    fn new_gaussian(rng: &mut Rng, noise: &MpuNoise, errors: &MpuErrors) -> Self {
        let mut vec = |sigma: f64| DVec3::new(rng.normal(), rng.normal(), rng.normal()) * sigma;
        let acc_offset_m_s2 = vec(errors.acc_offset_m_s2);
        let gyr_offset_rad_s = vec(errors.gyr_offset_rad_s);
        let die_from_package = DMat3::from_quat(glam::DQuat::from_scaled_axis(
            DVec3::new(rng.normal(), rng.normal(), rng.normal()) * errors.package_misalignment_rad,
        ));
        let acc_sensitivity =
            sensitivity_errors(rng, errors.acc_scale, errors.acc_cross_axis) * die_from_package;
        let gyr_sensitivity =
            sensitivity_errors(rng, errors.gyr_scale, errors.gyr_cross_axis) * die_from_package;
        Self::assemble(
            rng,
            noise,
            errors,
            (acc_offset_m_s2, acc_sensitivity),
            (gyr_offset_rad_s, gyr_sensitivity),
        )
    }

    /// The drifts and noise (drawn in the same order in both models).
    fn assemble(
        rng: &mut Rng,
        noise: &MpuNoise,
        errors: &MpuErrors,
        (acc_offset_m_s2, acc_sensitivity): (DVec3, DMat3),
        (gyr_offset_rad_s, gyr_sensitivity): (DVec3, DMat3),
    ) -> Self {
        // The registers are sampled from the DLPF's output: white at the register rate
        // with the RMS of the datasheet density over the filter's noise bandwidth.
        let acc_noise_m_s2 = rms_through_single_pole(
            noise.acc_density_ug_sqrt_hz * 1e-6 * STANDARD_GRAVITY_M_S2,
            noise.acc_bandwidth_hz,
        );
        let gyr_noise_rad_s = rms_through_single_pole(
            noise.gyr_density_deg_s_sqrt_hz.to_radians(),
            noise.gyr_bandwidth_hz,
        );
        Self {
            acc_offset_m_s2,
            gyr_offset_rad_s,
            acc_sensitivity,
            gyr_sensitivity,
            acc_drift: GaussMarkov::new(rng, errors.acc_drift_m_s2, errors.drift_tau_s),
            gyr_drift: GaussMarkov::new(rng, errors.gyr_drift_rad_s, errors.drift_tau_s),
            acc_noise_m_s2,
            gyr_noise_rad_s,
            acc_bow: [0.0; 3],
            gyr_bow: [0.0; 3],
            acc_warmup: Warmup::NONE,
            gyr_warmup: Warmup::NONE,
        }
    }

    fn acc_warmup_now(&self) -> DVec3 {
        DVec3::from_array(std::array::from_fn(|i| self.acc_warmup.value(i)))
    }

    fn gyr_warmup_now(&self) -> DVec3 {
        DVec3::from_array(std::array::from_fn(|i| self.gyr_warmup.value(i)))
    }

    /// The device's errors now.
    pub fn errors(&self) -> SensorErrors {
        SensorErrors {
            acc_bias_m_s2: self.acc_offset_m_s2
                + DVec3::from_array(self.acc_drift.value)
                + self.acc_warmup_now(),
            gyr_bias_rad_s: self.gyr_offset_rad_s
                + DVec3::from_array(self.gyr_drift.value)
                + self.gyr_warmup_now(),
            acc_sensitivity: self.acc_sensitivity,
            gyr_sensitivity: self.gyr_sensitivity,
        }
    }

    /// Raw registers (accelerometer x, y, z, gyro x, y, z at ±4 g and ±500 °/s) for the true
    /// specific force and angular velocity, `period_s` after the last sample.
    pub fn sample(
        &mut self,
        rng: &mut Rng,
        specific_force_m_s2: DVec3,
        gyr_rad_s: DVec3,
        period_s: f64,
    ) -> [i16; 6] {
        self.acc_drift.step(rng, period_s);
        self.gyr_drift.step(rng, period_s);
        self.acc_warmup.advance(period_s);
        self.gyr_warmup.advance(period_s);
        let bow =
            |k: [f64; 3], x: DVec3, full_scale: f64| x + DVec3::from_array(k) * x * x / full_scale;
        let acc_warmup = self.acc_warmup_now();
        let gyr_warmup = self.gyr_warmup_now();
        let mut noise = |sigma: f64| DVec3::new(rng.normal(), rng.normal(), rng.normal()) * sigma;
        let acc = bow(
            self.acc_bow,
            self.acc_sensitivity * specific_force_m_s2,
            MPU_ACC_FULL_SCALE_M_S2,
        ) + self.acc_offset_m_s2
            + DVec3::from_array(self.acc_drift.value)
            + acc_warmup
            + noise(self.acc_noise_m_s2);
        let gyr = bow(
            self.gyr_bow,
            self.gyr_sensitivity * gyr_rad_s,
            MPU_GYR_FULL_SCALE_RAD_S,
        ) + self.gyr_offset_rad_s
            + DVec3::from_array(self.gyr_drift.value)
            + gyr_warmup
            + noise(self.gyr_noise_rad_s);
        let acc_lsb = acc * (ACC_LSB_PER_G / STANDARD_GRAVITY_M_S2);
        let gyr_lsb = gyr * GYR_LSB_PER_DEG_S.to_degrees();
        let to_i16 = |x: f64| x.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16;
        [
            to_i16(acc_lsb.x),
            to_i16(acc_lsb.y),
            to_i16(acc_lsb.z),
            to_i16(gyr_lsb.x),
            to_i16(gyr_lsb.y),
            to_i16(gyr_lsb.z),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn firmware_oversampling_follows_the_sketch() {
        let f = AnalogReads::Firmware;
        assert_eq!(
            [
                f.shift(1000.0),
                f.shift(500.0),
                f.shift(250.0),
                f.shift(100.0)
            ],
            [1, 1, 2, 2]
        );
        assert_eq!(f.shift(2000.0), 0);
        assert_eq!(AnalogReads::Oversampled { shift: 2 }.shift(1000.0), 2);
    }

    #[test]
    fn oversampled_reads_resolve_below_one_count() {
        // A constant input between two 10-bit codes: single reads see one code or the
        // next; 16 dithered reads average to the fraction.
        let mut rng = Rng::new(9);
        let noise = AnalogNoise::default();
        let errors = AnalogErrors {
            acc_zero_v: 0.0,
            gyr_zero_v: 0.0,
            scale: 0.0,
            cross_axis: 0.0,
            acc_drift_v: 0.0,
            gyr_drift_v: 0.0,
            ..AnalogErrors::default()
        };
        let mut imu = AnalogImu::new(&mut rng, &noise, &errors, 3300);
        let f = DVec3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2);
        let truths = [(f, DVec3::ZERO); 16];
        let n = 2000;
        let mut mean = 0.0;
        for _ in 0..n {
            mean +=
                f64::from(imu.sample_period(&mut rng, &truths, 1e-2)[CHANNEL_ACC_Z]) / f64::from(n);
        }
        // 12-bit code of 1.80 + 0.33 V, minus the truncations: half a count of each 10-bit
        // read (2 counts at 12 bits) and 3/8 of a count on average from the shift.
        let expected = (1.80 + 0.33) / 3.3 * 4096.0 - 2.375;
        assert!((mean - expected).abs() < 0.3, "{mean} vs {expected}");
    }

    #[test]
    fn mpu_noise_matches_the_datasheet_density() {
        let mut rng = Rng::new(2);
        let errors = MpuErrors {
            acc_offset_m_s2: 0.0,
            gyr_offset_rad_s: 0.0,
            acc_scale: 0.0,
            package_misalignment_rad: 0.0,
            acc_cross_axis: 0.0,
            gyr_scale: 0.0,
            gyr_cross_axis: 0.0,
            acc_drift_m_s2: 0.0,
            gyr_drift_rad_s: 0.0,
            ..MpuErrors::default()
        };
        let mut imu = Mpu6050Imu::new(&mut rng, &MpuNoise::default(), &errors);
        let n = 20_000;
        let (mut acc_sq, mut gyr_sq) = (0.0, 0.0);
        for _ in 0..n {
            let raw = imu.sample(&mut rng, DVec3::ZERO, DVec3::ZERO, 1e-3);
            acc_sq += f64::from(raw[0]).powi(2) / f64::from(n);
            gyr_sq += f64::from(raw[3]).powi(2) / f64::from(n);
        }
        // 400 µg/√Hz over 184·π/2 Hz: 6.8 mg = 56 LSB; 0.005 °/s/√Hz over 188·π/2 Hz:
        // 0.086 °/s = 5.6 LSB.
        assert!((acc_sq.sqrt() - 55.7).abs() < 2.0, "{}", acc_sq.sqrt());
        assert!((gyr_sq.sqrt() - 5.63).abs() < 0.3, "{}", gyr_sq.sqrt());
    }

    /// Largest |x| over the draws, per term, and whether every draw stayed within `limit`.
    fn check(name: &str, values: &[f64], limit: f64) {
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

    #[test]
    fn analog_datasheet_draws_stay_within_and_span_the_ranges() {
        let r = AnalogRanges::datasheet();
        let errors = AnalogErrors::datasheet_wide();
        let imus: Vec<AnalogImu> = (0..2000)
            .map(|seed| AnalogImu::new(&mut Rng::new(seed), &AnalogNoise::default(), &errors, 3300))
            .collect();
        for axis in 0..3 {
            let zero: Vec<f64> = imus
                .iter()
                .map(|m| m.acc_zero_v[axis] - ACC_ZERO_V[axis])
                .collect();
            check("ADXL335 0 g offset", &zero, r.acc_zero_v[axis]);
            let zero: Vec<f64> = imus
                .iter()
                .map(|m| m.gyr_zero_v[axis] - GYR_ZERO_V)
                .collect();
            check("gyro zero-rate offset", &zero, r.gyr_zero_v);
            let bow: Vec<f64> = imus.iter().map(|m| m.acc_bow[axis]).collect();
            check("ADXL335 nonlinearity", &bow, r.acc_nonlinearity_fs);
            let bow: Vec<f64> = imus.iter().map(|m| m.gyr_bow[axis]).collect();
            check("gyro nonlinearity", &bow, r.gyr_nonlinearity_fs);
            let warm: Vec<f64> = imus
                .iter()
                .map(|m| m.warmup_v.amplitude[ACC_CHANNELS[axis]])
                .collect();
            check(
                "ADXL335 warm-up",
                &warm,
                r.acc_zero_tempco_v_per_c * r.warmup_delta_c[1],
            );
            let warm: Vec<f64> = imus
                .iter()
                .map(|m| m.warmup_v.amplitude[GYR_AXES[axis].0])
                .collect();
            check(
                "gyro warm-up",
                &warm,
                r.gyr_zero_tempco_v_per_c * r.warmup_delta_c[1],
            );
        }
        let lsb_v = 3.3 / 1024.0;
        let adc: Vec<f64> = imus.iter().map(|m| m.adc_noise_v / lsb_v).collect();
        assert!(adc
            .iter()
            .all(|&n| (r.adc_noise_lsb[0]..=r.adc_noise_lsb[1]).contains(&n)));
        check(
            "ADC offset",
            &imus.iter().map(|m| m.adc_offset_counts).collect::<Vec<_>>(),
            r.adc_offset_lsb,
        );
        let gain: Vec<f64> = imus.iter().map(|m| (m.adc_gain - 1.0) * 1024.0).collect();
        check("ADC gain", &gain, r.adc_gain_lsb);
        // Sensitivity matrices: scale ±10 % on the diagonal; off it the cross-axis ±1 %
        // plus up to √3·1° of rotation (each rotation-vector component within ±1°).
        let tilt = (3f64.sqrt() * r.acc_alignment_rad).sin();
        for (name, scale, cross, m) in [
            (
                "ADXL335",
                r.acc_scale,
                r.acc_cross_axis,
                imus.iter().map(|m| m.acc_sensitivity).collect::<Vec<_>>(),
            ),
            (
                "gyros",
                r.gyr_scale,
                r.gyr_cross_axis,
                imus.iter().map(|m| m.gyr_sensitivity).collect(),
            ),
        ] {
            for i in 0..3 {
                for j in 0..3 {
                    let v: Vec<f64> = m
                        .iter()
                        .map(|m| m.col(j)[i] - f64::from(u8::from(i == j)))
                        .collect();
                    let limit = if i == j {
                        scale
                            + (1.0 + scale) * (1.0 - tilt.powi(2).mul_add(-1.0, 1.0).sqrt())
                            + 2.0 * cross * tilt
                    } else {
                        cross * (1.0 + tilt) + (1.0 + scale) * tilt + cross * tilt
                    };
                    let max = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
                    assert!(max <= limit, "{name} ({i},{j}): {max} beyond {limit}");
                    if i == j {
                        assert!(max >= 0.9 * scale, "{name} scale spans only {max}");
                    }
                }
            }
        }
    }

    #[test]
    fn mpu_datasheet_draws_stay_within_and_span_the_ranges() {
        let r = MpuRanges::datasheet();
        let errors = MpuErrors::datasheet_wide();
        let imus: Vec<Mpu6050Imu> = (0..2000)
            .map(|seed| Mpu6050Imu::new(&mut Rng::new(seed), &MpuNoise::default(), &errors))
            .collect();
        for axis in 0..3 {
            let v: Vec<f64> = imus.iter().map(|m| m.acc_offset_m_s2[axis]).collect();
            check("MPU zero-g", &v, r.acc_offset_m_s2[axis]);
            let v: Vec<f64> = imus.iter().map(|m| m.gyr_offset_rad_s[axis]).collect();
            check("MPU ZRO", &v, r.gyr_offset_rad_s);
            let v: Vec<f64> = imus.iter().map(|m| m.acc_warmup.amplitude[axis]).collect();
            check(
                "MPU zero-g warm-up",
                &v,
                r.acc_zero_tempco_m_s2_per_c[axis] * r.warmup_delta_c[1],
            );
            let v: Vec<f64> = imus.iter().map(|m| m.gyr_warmup.amplitude[axis]).collect();
            check(
                "MPU ZRO warm-up",
                &v,
                r.gyr_zero_tempco_rad_s_per_c * r.warmup_delta_c[1],
            );
            let v: Vec<f64> = imus.iter().map(|m| m.gyr_bow[axis]).collect();
            check("MPU gyro nonlinearity", &v, r.gyr_nonlinearity_fs);
        }
        // The drift is included in errors(): the bias at t = 0 is the offset plus a drift
        // of ~0.5 mg, so it may pass the limit by a few drift σ only.
        let slack = 5.0 * errors.acc_drift_m_s2;
        for m in &imus {
            let b = m.errors().acc_bias_m_s2;
            for axis in 0..3 {
                assert!(b[axis].abs() <= r.acc_offset_m_s2[axis] + slack);
            }
        }
    }

    #[test]
    fn warm_up_settles_to_its_amplitude() {
        let mut rng = Rng::new(4);
        let mut imu = Mpu6050Imu::new(&mut rng, &MpuNoise::default(), &MpuErrors::datasheet_wide());
        let start = imu.errors().gyr_bias_rad_s - DVec3::from_array(imu.gyr_drift.value);
        for _ in 0..(20.0 * imu.gyr_warmup.tau_s) as usize {
            imu.sample(&mut rng, DVec3::ZERO, DVec3::ZERO, 1.0);
        }
        let end = imu.errors().gyr_bias_rad_s - DVec3::from_array(imu.gyr_drift.value);
        let moved = end - start;
        for axis in 0..3 {
            assert!((moved[axis] - imu.gyr_warmup.amplitude[axis]).abs() < 1e-9);
        }
    }

    #[test]
    fn analog_warm_up_moves_the_zero_levels() {
        let mut rng = Rng::new(5);
        let mut imu = AnalogImu::new(
            &mut rng,
            &AnalogNoise::default(),
            &AnalogErrors::datasheet_wide(),
            3300,
        );
        let drift = |imu: &AnalogImu| {
            let b = imu.errors().gyr_bias_rad_s;
            b - DVec3::from_array(std::array::from_fn(|axis| {
                GYR_AXES[axis].1 * imu.gyr_drift.value[axis] / imu.gyr_v_per_rad_s
            }))
        };
        let start = drift(&imu);
        let truths = [(DVec3::new(0.0, 0.0, STANDARD_GRAVITY_M_S2), DVec3::ZERO); 4];
        for _ in 0..(20.0 * imu.warmup_v.tau_s) as usize {
            imu.sample_period(&mut rng, &truths, 1.0);
        }
        let moved = drift(&imu) - start;
        for (axis, &(channel, sign)) in GYR_AXES.iter().enumerate() {
            let expected = sign * imu.warmup_v.amplitude[channel] / imu.gyr_v_per_rad_s;
            assert!(expected != 0.0);
            assert!(
                (moved[axis] - expected).abs() < 1e-9,
                "{moved} vs {expected}"
            );
        }
    }
}
