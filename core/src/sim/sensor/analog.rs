//! The seed's analog board (ADXL335 + LPR530AL + LY530ALH) read by the ATmega328P's ADC:
//! its noise, its per-device errors (Gaussian or datasheet-wide) and [`AnalogImu`].

use glam::{DMat3, DVec3};

use super::{
    bow, draw_nonlinearity_and_warmup, misalignment, rms_through_single_pole, sensitivity_errors,
    symmetric, uniform_sensitivity, within, GaussMarkov, NonlinearityAndWarmup, SensorErrors,
    Warmup,
};
use crate::profile::seed_analog::*;
use crate::sim::rng::Rng;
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
        let NonlinearityAndWarmup {
            acc_bow,
            gyr_bow,
            delta_c,
            tau_s,
        } = draw_nonlinearity_and_warmup(
            rng,
            ranges.acc_nonlinearity_fs,
            ranges.gyr_nonlinearity_fs,
            ranges.warmup_delta_c,
            ranges.warmup_tau_s,
        );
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
        imu.warmup_v = Warmup::settling(amplitude, tau_s);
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
            let f = bow(self.acc_bow[axis], f[axis], ANALOG_ACC_FULL_SCALE_M_S2);
            v[ch] = self.acc_zero_v[axis]
                + self.acc_drift.value[axis]
                + self.acc_v_per_m_s2 * f
                + self.warmup_v.value(ch);
        }
        let w = (self.gyr_sensitivity * gyr_rad_s).to_array();
        for (axis, &(channel, sign)) in GYR_AXES.iter().enumerate() {
            let w = bow(self.gyr_bow[axis], w[axis], ANALOG_GYR_FULL_SCALE_RAD_S);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::sensor::check_uniform_draws as check;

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
