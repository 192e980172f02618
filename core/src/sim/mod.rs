//! A simulated instrument: ground-truth motion through a pivot plus a sensor error model,
//! producing the same raw sample frames a real board sends. Deterministic from its seed.
//!
//! It is the embedded default source of `laptrace serve --simulate` and the ground truth of
//! the tests.

mod motion;
pub mod rng;
mod sensor;

use glam::{DQuat, DVec3};

pub use motion::{minimum_jerk, InstrumentGeometry, MotionPlan, TipPose};
pub use sensor::{AnalogErrors, AnalogImu, AnalogNoise};

use crate::profile::seed_analog;
use crate::protocol::{Info, ProfileId, Sample};
use crate::STANDARD_GRAVITY_M_S2;
use rng::Rng;

/// Firmware version the simulated device reports.
pub const SIM_FIRMWARE_VERSION: [u8; 3] = [0, 1, 0];

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Fixes the task's targets and timings and every sensor error.
    pub seed: u64,
    /// Samples per second.
    pub sample_rate_hz: f64,
    /// Device id in the frames.
    pub device_id: u8,
    /// The instrument.
    pub geometry: InstrumentGeometry,
    /// Sensor noise.
    pub noise: AnalogNoise,
    /// Per-device sensor errors.
    pub errors: AnalogErrors,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            sample_rate_hz: 1000.0,
            device_id: 0,
            geometry: InstrumentGeometry::default(),
            noise: AnalogNoise::default(),
            errors: AnalogErrors::default(),
        }
    }
}

/// Ground truth at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Time since the start, seconds.
    pub t_s: f64,
    /// The IMU's position (world frame, origin at the pivot, Z up), metres.
    pub sensor_position_m: DVec3,
    /// The instrument tip's position, metres.
    pub tip_position_m: DVec3,
    /// Orientation of the sensor: `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// True specific force in the sensor frame (what a perfect accelerometer reads), m/s².
    pub specific_force_m_s2: DVec3,
    /// True angular velocity in the sensor frame, rad/s.
    pub gyr_rad_s: DVec3,
    /// Whether the instrument is held still.
    pub at_rest: bool,
}

/// Step for numerical derivatives of the (analytic, smooth) motion. Central differences
/// with this step are exact to ~1e-6 m/s² on these motions, far below sensor noise.
const DIFF_STEP_S: f64 = 1e-4;

/// Endless stream of simulated samples of one instrument.
#[derive(Debug, Clone)]
pub struct Simulator {
    config: SimConfig,
    plan: MotionPlan,
    imu: AnalogImu,
    noise_rng: Rng,
    next_index: u64,
}

impl Simulator {
    /// A simulator at time zero.
    pub fn new(config: SimConfig) -> Self {
        let mut plan_rng = Rng::new(config.seed);
        let plan = MotionPlan::peg_transfer(&mut plan_rng, config.geometry);
        let mut sensor_rng = Rng::new(config.seed ^ 0x5EED_5E05_0000_0001);
        let imu = AnalogImu::new(
            &mut sensor_rng,
            &config.noise,
            &config.errors,
            ADC_BITS,
            seed_analog::ADC_REF_MV,
        );
        Self {
            config,
            plan,
            imu,
            noise_rng: Rng::new(config.seed ^ 0x0015_E000_0000_0002),
            next_index: 0,
        }
    }

    /// The Info message the simulated firmware sends at start-up.
    pub fn info(&self) -> Info {
        Info {
            device_id: self.config.device_id,
            firmware_version: SIM_FIRMWARE_VERSION,
            profile: ProfileId::SeedAnalog,
            sample_rate_hz: self.config.sample_rate_hz.round() as u16,
            adc_ref_mv: seed_analog::ADC_REF_MV,
            adc_bits: ADC_BITS,
            oversampling: 1,
        }
    }

    /// The task being played.
    pub fn plan(&self) -> &MotionPlan {
        &self.plan
    }

    /// The sample period after the last one returned (its time and raw counts).
    pub fn next_sample(&mut self) -> Sample {
        let n = self.next_index;
        self.next_index += 1;
        let truth = self.truth_at(n as f64 / self.config.sample_rate_hz);
        let raw = self.imu.sample(
            &mut self.noise_rng,
            truth.specific_force_m_s2,
            truth.gyr_rad_s,
        );
        Sample {
            device_id: self.config.device_id,
            seq: n as u16,
            t_us: (n as f64 * 1e6 / self.config.sample_rate_hz).round() as u64 as u32,
            raw,
        }
    }

    /// Ground truth at `t_s`.
    pub fn truth_at(&self, t_s: f64) -> Truth {
        let pose = self.plan.pose_at(t_s);
        let world_from_sensor = self.plan.world_from_sensor(&pose);
        let position = |t: f64| self.plan.sensor_position_m(&self.plan.pose_at(t));
        let h = DIFF_STEP_S;
        let p0 = position(t_s);
        let acc_world_m_s2 = (position(t_s + h) - 2.0 * p0 + position(t_s - h)) / (h * h);
        let gravity_world_m_s2 = DVec3::new(0.0, 0.0, -STANDARD_GRAVITY_M_S2);
        let specific_force_m_s2 =
            world_from_sensor.inverse() * (acc_world_m_s2 - gravity_world_m_s2);
        // q(t+h) = q(t-h) ⊗ exp(ω·2h/2): ω (sensor frame) is the rotation vector over 2h.
        let q_before = self.plan.world_from_sensor(&self.plan.pose_at(t_s - h));
        let q_after = self.plan.world_from_sensor(&self.plan.pose_at(t_s + h));
        let gyr_rad_s = (q_before.inverse() * q_after).to_scaled_axis() / (2.0 * h);
        Truth {
            t_s,
            sensor_position_m: p0,
            tip_position_m: pose.tip_m,
            world_from_sensor,
            specific_force_m_s2,
            gyr_rad_s,
            at_rest: self.plan.is_still_at(t_s),
        }
    }
}

/// Single 10-bit reads, as the seed's firmware made them.
const ADC_BITS: u8 = 10;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profile::SensorProfile;

    #[test]
    fn same_seed_same_samples_other_seed_other_task() {
        let mut a = Simulator::new(SimConfig::default());
        let mut b = Simulator::new(SimConfig::default());
        let mut c = Simulator::new(SimConfig {
            seed: 2,
            ..SimConfig::default()
        });
        let mut differs = false;
        for _ in 0..5000 {
            let (sa, sb, sc) = (a.next_sample(), b.next_sample(), c.next_sample());
            assert_eq!(sa, sb);
            differs |= sa.raw != sc.raw;
        }
        assert!(differs);
    }

    #[test]
    fn timestamps_and_sequence_advance_per_period() {
        let mut sim = Simulator::new(SimConfig::default());
        for n in 0..70_000u32 {
            let s = sim.next_sample();
            assert_eq!(s.seq, n as u16);
            assert_eq!(s.t_us, n * 1000);
        }
    }

    #[test]
    fn truth_is_consistent_with_itself() {
        let sim = Simulator::new(SimConfig::default());
        // At rest the accelerometer reads gravity only; in motion, integrating the gyro
        // reproduces the orientation.
        let rest = sim.truth_at(1.0);
        assert!(rest.at_rest);
        assert!((rest.specific_force_m_s2.length() - STANDARD_GRAVITY_M_S2).abs() < 1e-6);
        assert!(rest.gyr_rad_s.length() < 1e-9);
        let dt = 1e-3;
        let mut q = sim.truth_at(3.0).world_from_sensor;
        for i in 0..8000 {
            let t = 3.0 + i as f64 * dt;
            let w = sim.truth_at(t + dt / 2.0).gyr_rad_s;
            q = (q * DQuat::from_scaled_axis(w * dt)).normalize();
        }
        let q_true = sim.truth_at(3.0 + 8000.0 * dt).world_from_sensor;
        assert!(q.angle_between(q_true).to_degrees() < 0.05);
    }

    #[test]
    fn counts_convert_back_to_truth_within_sensor_error() {
        let mut sim = Simulator::new(SimConfig::default());
        let profile = SensorProfile::from_info(&sim.info());
        let mut acc_err = 0.0f64;
        let mut gyr_err = 0.0f64;
        let n = 20_000;
        for i in 0..n {
            let s = sim.next_sample();
            let truth = sim.truth_at(f64::from(i) / 1000.0);
            let si = profile.to_si(&s.raw);
            acc_err = acc_err.max((si.acc_m_s2 - truth.specific_force_m_s2).length());
            gyr_err = gyr_err.max((si.gyr_rad_s - truth.gyr_rad_s).length());
        }
        // Bias (≈0.15 m/s², ≈2 °/s), 1 % scale, noise and one count of quantisation.
        assert!(acc_err < 1.0, "acc error {acc_err} m/s²");
        assert!(gyr_err < 0.2, "gyro error {gyr_err} rad/s");
        assert!(acc_err > 0.05 && gyr_err > 0.01, "errors are modelled");
    }
}
