//! Sensor profiles: how a device's six raw channels become SI units in the sensor frame.
//!
//! The sensor frame is the accelerometer's (x, y, z as printed on the board). A profile says,
//! for each sensor-frame axis, which raw channel carries it, the raw value at zero and the raw
//! change per unit (signed, which also covers axes wired the other way round).

use glam::DVec3;

use crate::protocol::{Info, ProfileId};
use crate::STANDARD_GRAVITY_M_S2;

/// One sensor-frame axis: `value_si = (raw[channel] - zero_raw) / raw_per_si`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisMap {
    /// Index into [`crate::protocol::Sample::raw`].
    pub channel: usize,
    /// Raw value when the quantity is zero.
    pub zero_raw: f64,
    /// Raw change per SI unit (per m/s² or per rad/s); negative for an axis wired reversed.
    pub raw_per_si: f64,
}

/// A calibrated-enough conversion from raw channels to SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorProfile {
    /// Which hardware this describes.
    pub id: ProfileId,
    /// Accelerometer x, y, z.
    pub acc: [AxisMap; 3],
    /// Gyroscope x, y, z.
    pub gyr: [AxisMap; 3],
}

/// One sample in SI units, sensor frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Specific force (what an accelerometer measures: acceleration minus gravity), m/s².
    pub acc_m_s2: DVec3,
    /// Angular velocity, rad/s.
    pub gyr_rad_s: DVec3,
}

/// The seed report's analog IMU (SparkFun 6DOF Razor, product 9431: ADXL335 accelerometer,
/// LPR530AL pitch/roll and LY530ALH yaw gyros at their 4X outputs), wired as in the report's
/// Figure 14 and Appendix B, and read by the ATmega328P's ADC.
pub mod seed_analog {
    /// ADC input of each quantity (Appendix B: `analogRead(0)` is the gyro's Y output, 1 its X
    /// output, 2 the yaw gyro, 3/4/5 the accelerometer's Z/Y/X).
    pub const CHANNEL_GYR_OUT_Y: usize = 0;
    /// ADC input of the LPR530AL's X output.
    pub const CHANNEL_GYR_OUT_X: usize = 1;
    /// ADC input of the LY530ALH's Z (yaw) output.
    pub const CHANNEL_GYR_OUT_Z: usize = 2;
    /// ADC input of the ADXL335's Z output.
    pub const CHANNEL_ACC_Z: usize = 3;
    /// ADC input of the ADXL335's Y output.
    pub const CHANNEL_ACC_Y: usize = 4;
    /// ADC input of the ADXL335's X output.
    pub const CHANNEL_ACC_X: usize = 5;

    /// Zero-g output voltages of the accelerometer's x, y, z (report Table 3).
    pub const ACC_ZERO_V: [f64; 3] = [1.65, 1.65, 1.80];
    /// Accelerometer sensitivity at 3.3 V supply (report Table 3; ADXL335 datasheet).
    pub const ACC_V_PER_G: f64 = 0.330;
    /// Zero-rate output voltage of the gyros (report Table 3).
    pub const GYR_ZERO_V: f64 = 1.23;
    /// Gyro sensitivity at the 4X outputs, ±300 °/s range (report Tables 2-3).
    pub const GYR_V_PER_DEG_S: f64 = 0.00333;
    /// Sensor-frame gyro axis = sign × the gyro output on its channel. Appendix B:
    /// `angVelX = -gyroY`, `angVelY = gyroX`, `angVelZ = gyroZ` "to achieve RH frame".
    pub const GYR_AXES: [(usize, f64); 3] = [
        (CHANNEL_GYR_OUT_Y, -1.0),
        (CHANNEL_GYR_OUT_X, 1.0),
        (CHANNEL_GYR_OUT_Z, 1.0),
    ];
    /// ADC channel of the accelerometer's x, y, z.
    pub const ACC_CHANNELS: [usize; 3] = [CHANNEL_ACC_X, CHANNEL_ACC_Y, CHANNEL_ACC_Z];
    /// AREF of the report's board, millivolts.
    pub const ADC_REF_MV: u16 = 3300;
}

/// MPU-6050 register scales at the ranges our firmware configures: ±4 g and ±500 °/s
/// (InvenSense MPU-6000/6050 Product Specification rev 3.4, Tables 6.1-6.2).
pub mod mpu6050 {
    /// Accelerometer LSB per g at AFS_SEL = 1.
    pub const ACC_LSB_PER_G: f64 = 8192.0;
    /// Gyro LSB per °/s at FS_SEL = 1.
    pub const GYR_LSB_PER_DEG_S: f64 = 65.5;
}

impl SensorProfile {
    /// The seed's analog board read by an ADC of `adc_bits` effective bits at `adc_ref_mv`.
    /// A raw value spans `2^adc_bits` steps over AREF (ATmega328P datasheet §24.7:
    /// ADC = V_in · 1024 / V_ref for single 10-bit reads; oversampled values are scaled up).
    pub fn seed_analog(adc_ref_mv: u16, adc_bits: u8) -> Self {
        use seed_analog::*;
        let raw_per_volt = f64::from(1u32 << adc_bits) / (f64::from(adc_ref_mv) / 1000.0);
        let acc = std::array::from_fn(|axis| AxisMap {
            channel: ACC_CHANNELS[axis],
            zero_raw: ACC_ZERO_V[axis] * raw_per_volt,
            raw_per_si: ACC_V_PER_G / STANDARD_GRAVITY_M_S2 * raw_per_volt,
        });
        let gyr = std::array::from_fn(|axis| {
            let (channel, sign) = GYR_AXES[axis];
            AxisMap {
                channel,
                zero_raw: GYR_ZERO_V * raw_per_volt,
                raw_per_si: sign * GYR_V_PER_DEG_S.to_degrees() * raw_per_volt,
            }
        });
        Self {
            id: ProfileId::SeedAnalog,
            acc,
            gyr,
        }
    }

    /// An MPU-6050-class IMU; channels 0-2 accelerometer x, y, z, 3-5 gyro x, y, z (register
    /// order ACCEL_XOUT_H … GYRO_ZOUT_L).
    pub fn mpu6050() -> Self {
        use mpu6050::*;
        let acc = std::array::from_fn(|axis| AxisMap {
            channel: axis,
            zero_raw: 0.0,
            raw_per_si: ACC_LSB_PER_G / STANDARD_GRAVITY_M_S2,
        });
        let gyr = std::array::from_fn(|axis| AxisMap {
            channel: 3 + axis,
            zero_raw: 0.0,
            raw_per_si: GYR_LSB_PER_DEG_S.to_degrees(),
        });
        Self {
            id: ProfileId::Mpu6050,
            acc,
            gyr,
        }
    }

    /// The profile an Info message describes. Unknown hardware is read as the seed's board
    /// at the reported ADC settings, the reference profile.
    pub fn from_info(info: &Info) -> Self {
        match info.profile {
            ProfileId::Mpu6050 => Self::mpu6050(),
            ProfileId::SeedAnalog | ProfileId::Unknown => {
                let adc_ref_mv = if info.adc_ref_mv == 0 {
                    seed_analog::ADC_REF_MV
                } else {
                    info.adc_ref_mv
                };
                Self::seed_analog(adc_ref_mv, info.adc_bits.clamp(8, 16))
            }
        }
    }

    /// Converts raw channels to SI units in the sensor frame.
    pub fn to_si(&self, raw: &[i16; 6]) -> ImuSample {
        let axis = |m: &AxisMap| (f64::from(raw[m.channel]) - m.zero_raw) / m.raw_per_si;
        ImuSample {
            acc_m_s2: DVec3::new(axis(&self.acc[0]), axis(&self.acc[1]), axis(&self.acc[2])),
            gyr_rad_s: DVec3::new(axis(&self.gyr[0]), axis(&self.gyr[1]), axis(&self.gyr[2])),
        }
    }
}

impl Default for SensorProfile {
    /// The reference profile: the seed's board, single 10-bit reads at AREF 3.3 V.
    fn default() -> Self {
        Self::seed_analog(seed_analog::ADC_REF_MV, 10)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_board_at_rest_flat_reads_one_g_up() {
        let p = SensorProfile::default();
        // Flat, at rest: x/y at their zero, z at zero + 1 g; gyros at 1.23 V.
        let counts = |v: f64| (v / 3.3 * 1024.0).round() as i16;
        let mut raw = [0i16; 6];
        raw[seed_analog::CHANNEL_ACC_X] = counts(1.65);
        raw[seed_analog::CHANNEL_ACC_Y] = counts(1.65);
        raw[seed_analog::CHANNEL_ACC_Z] = counts(1.80 + 0.330);
        for v in &mut raw[..3] {
            *v = counts(1.23);
        }
        let s = p.to_si(&raw);
        assert!((s.acc_m_s2.z - 9.81).abs() < 0.1, "{:?}", s.acc_m_s2);
        assert!(s.acc_m_s2.x.abs() < 0.1 && s.acc_m_s2.y.abs() < 0.1);
        assert!(s.gyr_rad_s.length() < 0.02, "{:?}", s.gyr_rad_s);
    }

    #[test]
    fn seed_gyro_axes_follow_appendix_b() {
        let p = SensorProfile::default();
        let zero = (1.23 / 3.3 * 1024.0_f64).round() as i16;
        let mut raw = [zero; 6];
        let at_zero = p.to_si(&raw).gyr_rad_s;
        // +100 counts on the gyro's Y output (A0) is a negative rotation about sensor x.
        raw[seed_analog::CHANNEL_GYR_OUT_Y] += 100;
        let d = p.to_si(&raw).gyr_rad_s - at_zero;
        let expected: f64 = 100.0 * 3.3 / 1024.0 / 0.00333; // °/s
        assert!((d.x + expected.to_radians()).abs() < 1e-9);
        assert!(d.y.abs() < 1e-9 && d.z.abs() < 1e-9);
    }

    #[test]
    fn oversampled_values_scale_with_their_bits() {
        let p10 = SensorProfile::seed_analog(3300, 10);
        let p12 = SensorProfile::seed_analog(3300, 12);
        let mut raw10 = [400i16; 6];
        raw10[seed_analog::CHANNEL_ACC_X] = 600;
        let raw12 = raw10.map(|v| v * 4);
        let (a, b) = (p10.to_si(&raw10), p12.to_si(&raw12));
        assert!((a.acc_m_s2 - b.acc_m_s2).length() < 1e-12);
        assert!((a.gyr_rad_s - b.gyr_rad_s).length() < 1e-12);
    }

    #[test]
    fn mpu6050_scales() {
        let p = SensorProfile::mpu6050();
        let s = p.to_si(&[0, 0, 8192, 655, 0, 0]);
        assert!((s.acc_m_s2.z - STANDARD_GRAVITY_M_S2).abs() < 1e-9);
        assert!((s.gyr_rad_s.x - 10f64.to_radians()).abs() < 1e-9);
    }
}
