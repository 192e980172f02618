//! An MPU-6050-class digital IMU at the firmware's ±4 g, ±500 °/s and DLPF_CFG = 1: its
//! noise, its per-device errors (Gaussian or datasheet-wide) and [`Mpu6050Imu`].

use glam::{DMat3, DVec3};

use super::{
    bow, draw_nonlinearity_and_warmup, misalignment, normal_vec3, rms_through_single_pole,
    sensitivity_errors, symmetric, uniform_sensitivity, GaussMarkov, NonlinearityAndWarmup,
    SensorErrors, Warmup,
};
use crate::profile::mpu6050::{ACC_LSB_PER_G, GYR_LSB_PER_DEG_S};
use crate::sim::rng::Rng;
use crate::STANDARD_GRAVITY_M_S2;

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
    /// Warm-up temperature rise range, °C (assumption, as [`AnalogRanges::warmup_delta_c`](super::AnalogRanges::warmup_delta_c)).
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
        let NonlinearityAndWarmup {
            acc_bow,
            gyr_bow,
            delta_c,
            tau_s,
        } = draw_nonlinearity_and_warmup(
            rng,
            r.acc_nonlinearity_fs,
            r.gyr_nonlinearity_fs,
            r.warmup_delta_c,
            r.warmup_tau_s,
        );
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
        imu.acc_warmup = Warmup::settling(acc_amplitude, tau_s);
        imu.gyr_warmup = Warmup::settling(gyr_amplitude, tau_s);
        imu
    }

    /// Today's model: Gaussian spreads ([`MpuErrors`]'s fields).
    fn new_gaussian(rng: &mut Rng, noise: &MpuNoise, errors: &MpuErrors) -> Self {
        let acc_offset_m_s2 = normal_vec3(rng, errors.acc_offset_m_s2);
        let gyr_offset_rad_s = normal_vec3(rng, errors.gyr_offset_rad_s);
        let die_from_package = DMat3::from_quat(glam::DQuat::from_scaled_axis(normal_vec3(
            rng,
            errors.package_misalignment_rad,
        )));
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
        let bow = |k: [f64; 3], x: DVec3, full_scale: f64| {
            DVec3::from_array(std::array::from_fn(|i| bow(k[i], x[i], full_scale)))
        };
        let acc_warmup = self.acc_warmup_now();
        let gyr_warmup = self.gyr_warmup_now();
        let acc = bow(
            self.acc_bow,
            self.acc_sensitivity * specific_force_m_s2,
            MPU_ACC_FULL_SCALE_M_S2,
        ) + self.acc_offset_m_s2
            + DVec3::from_array(self.acc_drift.value)
            + acc_warmup
            + normal_vec3(rng, self.acc_noise_m_s2);
        let gyr = bow(
            self.gyr_bow,
            self.gyr_sensitivity * gyr_rad_s,
            MPU_GYR_FULL_SCALE_RAD_S,
        ) + self.gyr_offset_rad_s
            + DVec3::from_array(self.gyr_drift.value)
            + gyr_warmup
            + normal_vec3(rng, self.gyr_noise_rad_s);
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
    use crate::sim::sensor::check_uniform_draws as check;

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
}
