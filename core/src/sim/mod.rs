//! A simulated instrument (or two): ground-truth motion through a pivot plus a sensor error
//! model, producing the same raw sample frames a real board sends. Deterministic from its
//! seed.
//!
//! It is the embedded default source of `laptrace serve --simulate` and the ground truth of
//! the tests and of the instrument-mode bench.
//!
//! | file | what |
//! | --- | --- |
//! | `motion.rs` | a plan of motion through a pivot and its evaluation: tip pose, orientation and activity at any time, tremor added |
//! | `task.rs` | what is asked and how it is done: phases, length, objects, the trainee's skill, the stress cases |
//! | `builder.rs` | building a plan move by move, as the trainee's skill executes each move |
//! | `peg_transfer.rs` | the task scripts: FLS-like peg transfer by one hand, bimanual with a hand-over by two |
//! | `tremor.rs` | physiological tremor and slow sway of a hand on the instrument |
//! | `sensor/` | sensor error models: the seed's analog board (+ ADC, oversampling) in `analog.rs`, an MPU-6050 in `mpu6050.rs`, their shared parts in `mod.rs` |
//! | `episodes.rs` | what trainees do besides the plan, as overlays on it: withdrawal from and reinsertion into a port (the same or the other), a bumped box, a slipped IMU, a knock that clips the accelerometer |
//! | `procedure.rs` | the hand-held IMU calibration procedure (still period, poses over the sphere) through the same device's sensor |
//! | `rng.rs` | xoshiro256++, so a seed gives the same samples on every platform |
//!
//! With [`Instruments::Two`], [`Simulator::next_sample`] returns the two devices' samples
//! of a period one after the other (ids `device_id` and `device_id + 1`, left hand first),
//! as a board with two IMUs sends them: call it [`Simulator::samples_per_period`] times per
//! period.
//!
//! [`Simulator::with_episodes`] and [`Simulator::set_episodes`] add [`Episode`]s to an
//! instrument's planned motion; without any, the samples are those of [`Simulator::new`],
//! bit for bit.

mod builder;
mod episodes;
mod motion;
mod peg_transfer;
mod procedure;
pub mod rng;
mod sensor;
mod task;
mod tremor;

use glam::{DQuat, DVec3};

pub use episodes::{Episode, MAX_KNOCK_FREQ_HZ, TRAINEE_KNOCK_PEAK_M_S2};
pub use motion::{minimum_jerk, Activity, InstrumentGeometry, MotionPlan, TipPose};
pub use procedure::{CalibrationProcedure, PoseSet, ProcedureSettings, ProcedureTruth};
pub use sensor::{
    AnalogErrors, AnalogImu, AnalogNoise, AnalogRanges, AnalogReads, Mpu6050Imu, MpuErrors,
    MpuNoise, MpuRanges, SensorErrors,
};

pub use task::{
    Cohort, Skill, TaskSettings, FASTEST_MOVE_S, FASTEST_TURN_RAD_S,
    FAST_TRAINEE_PEAK_TIP_SPEED_M_S,
};
pub use tremor::TREMOR_FADE_S;

use crate::profile::seed_analog;
use crate::protocol::{encode, Info, Message, ProfileId, Sample};
use crate::STANDARD_GRAVITY_M_S2;
use rng::Rng;

/// Firmware version the simulated device reports.
pub const SIM_FIRMWARE_VERSION: [u8; 3] = [0, 1, 0];

/// Which IMU the simulated board carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum SensorModel {
    /// The seed report's analog board (ADXL335 + LPR530AL + LY530ALH) on the ATmega328P's
    /// ADC, read as [`SimConfig::analog_reads`] says.
    #[default]
    SeedAnalog,
    /// An MPU-6050-class I²C IMU at ±4 g, ±500 °/s, DLPF 184/188 Hz.
    Mpu6050,
}

/// One instrument or two.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum Instruments {
    /// One instrument; its pivot is the world origin.
    #[default]
    One,
    /// Left and right hands through two ports `pivot_spacing_m` apart along world x
    /// (world origin midway), performing a bimanual peg transfer.
    Two {
        /// Distance between the pivots, metres (~0.1 in a box trainer).
        pivot_spacing_m: f64,
    },
}

impl Instruments {
    /// Two instruments through ports 0.1 m apart, as in a box trainer: the bimanual set-up
    /// the tests and benches simulate.
    pub const BOX_TRAINER_PAIR: Self = Self::Two {
        pivot_spacing_m: 0.1,
    };
}

/// What to simulate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimConfig {
    /// Fixes the task's targets and timings and every sensor error.
    pub seed: u64,
    /// Samples per second (per device).
    pub sample_rate_hz: f64,
    /// Device id in the frames (of the left instrument, with two; the right one is id + 1).
    pub device_id: u8,
    /// The instrument (both, with two).
    pub geometry: InstrumentGeometry,
    /// The task's phases, length and tremor.
    pub task: TaskSettings,
    /// One instrument or two.
    pub instruments: Instruments,
    /// Which IMU.
    pub sensor: SensorModel,
    /// Analog board: sensor noise.
    pub noise: AnalogNoise,
    /// Analog board: spread of the per-device sensor errors.
    pub errors: AnalogErrors,
    /// Analog board: how the firmware reads the ADC.
    pub analog_reads: AnalogReads,
    /// MPU-6050: sensor noise.
    pub mpu_noise: MpuNoise,
    /// MPU-6050: spread of the per-device sensor errors.
    pub mpu_errors: MpuErrors,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            sample_rate_hz: 1000.0,
            device_id: 0,
            geometry: InstrumentGeometry::default(),
            task: TaskSettings::default(),
            instruments: Instruments::One,
            sensor: SensorModel::SeedAnalog,
            noise: AnalogNoise::default(),
            errors: AnalogErrors::default(),
            analog_reads: AnalogReads::Firmware,
            mpu_noise: MpuNoise::default(),
            mpu_errors: MpuErrors::default(),
        }
    }
}

/// Ground truth at one instant, of one instrument.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Truth {
    /// Time since the start, seconds.
    pub t_s: f64,
    /// The IMU's position (world frame, Z up; origin at the pivot with one instrument),
    /// metres.
    pub sensor_position_m: DVec3,
    /// The instrument tip's position, world frame, metres.
    pub tip_position_m: DVec3,
    /// Orientation of the sensor: `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// True specific force in the sensor frame (what a perfect accelerometer reads), m/s².
    pub specific_force_m_s2: DVec3,
    /// True angular velocity in the sensor frame, rad/s.
    pub gyr_rad_s: DVec3,
    /// Whether the instrument is truly still (left alone in its port, no episode moving
    /// it).
    pub at_rest: bool,
    /// The port the instrument is in now, world frame, metres (the origin with one
    /// instrument, until an [`Episode`] moves it: a bumped box, a reinsertion in another
    /// port). While out of every port ([`Self::in_port`] false) it is the point of the
    /// shaft's line that becomes the port it goes back into; the shaft's line always
    /// passes through it.
    pub pivot_m: DVec3,
    /// Signed length of shaft beyond the pivot (pivot to tip), metres: negative when the
    /// tip is behind the pivot (withdrawn).
    pub depth_m: f64,
    /// Whether the tip is in the port (`depth_m >= 0`): false from the pull-out's crossing
    /// of the pivot to the push-in's.
    pub in_port: bool,
    /// How the sensor has slipped on the handle: `v_instrument = instrument_from_sensor *
    /// v_sensor`, with the instrument's frame the sensor's before any slip (x along the
    /// shaft towards the tip). The identity without a [`Episode::Slip`].
    pub instrument_from_sensor: DQuat,
    /// What the hand is doing (a rest that an episode moves reads as a move).
    pub activity: Activity,
}

/// Step for numerical derivatives of the (analytic, smooth) motion. Central differences
/// with this step are exact to ~1e-6 m/s² on these motions, far below sensor noise, and
/// within 0.3 % on an episode's knock (at most [`MAX_KNOCK_FREQ_HZ`]).
const DIFF_STEP_S: f64 = 1e-4;

#[derive(Debug, Clone)]
enum Imu {
    Analog(Box<AnalogImu>),
    Mpu(Box<Mpu6050Imu>),
}

#[derive(Debug, Clone)]
struct Device {
    id: u8,
    plan: MotionPlan,
    pivot_m: DVec3,
    /// Sorted by start; valid ones only.
    episodes: Vec<Episode>,
    imu: Imu,
    noise_rng: Rng,
    /// The true (specific force, angular velocity) at the start of the next period, if
    /// already computed (the end of the last one).
    next_truth: Option<(u64, (DVec3, DVec3))>,
}

/// The IMU of device `k` (0: the first or left) of `config`, its errors drawn from
/// `config.seed`: the same device in [`Simulator::new`] and in [`CalibrationProcedure`].
fn draw_imu(config: &SimConfig, k: u64) -> Imu {
    let mut sensor_rng = Rng::new(config.seed ^ 0x5EED_5E05_0000_0001 ^ (k << 40));
    match config.sensor {
        SensorModel::SeedAnalog => Imu::Analog(Box::new(AnalogImu::new(
            &mut sensor_rng,
            &config.noise,
            &config.errors,
            seed_analog::ADC_REF_MV,
        ))),
        SensorModel::Mpu6050 => Imu::Mpu(Box::new(Mpu6050Imu::new(
            &mut sensor_rng,
            &config.mpu_noise,
            &config.mpu_errors,
        ))),
    }
}

/// Endless stream of simulated samples of one instrument or two.
#[derive(Debug, Clone)]
pub struct Simulator {
    config: SimConfig,
    devices: Vec<Device>,
    analog_shift: u8,
    next_period: u64,
    next_device: usize,
}

impl Simulator {
    /// A simulator at time zero.
    pub fn new(config: SimConfig) -> Self {
        let mut plan_rng = Rng::new(config.seed);
        let (plans, pivots) = match config.instruments {
            Instruments::One => (
                vec![MotionPlan::peg_transfer_task(
                    &mut plan_rng,
                    config.geometry,
                    &config.task,
                )],
                vec![DVec3::ZERO],
            ),
            Instruments::Two { pivot_spacing_m } => {
                let spacing = if pivot_spacing_m.is_finite() {
                    pivot_spacing_m
                } else {
                    0.1
                };
                let plans = MotionPlan::bimanual_peg_transfer(
                    &mut plan_rng,
                    [config.geometry; 2],
                    &config.task,
                    spacing,
                );
                (
                    plans.to_vec(),
                    vec![
                        DVec3::new(-spacing / 2.0, 0.0, 0.0),
                        DVec3::new(spacing / 2.0, 0.0, 0.0),
                    ],
                )
            }
        };
        let devices = plans
            .into_iter()
            .zip(pivots)
            .enumerate()
            .map(|(i, (plan, pivot_m))| {
                let k = i as u64;
                let imu = draw_imu(&config, k);
                Device {
                    id: config.device_id.wrapping_add(i as u8),
                    plan,
                    pivot_m,
                    episodes: Vec::new(),
                    imu,
                    noise_rng: Rng::new(config.seed ^ 0x0015_E000_0000_0002 ^ (k << 40)),
                    next_truth: None,
                }
            })
            .collect();
        let rate_hz = if config.sample_rate_hz.is_finite() && config.sample_rate_hz > 0.0 {
            config.sample_rate_hz
        } else {
            1000.0
        };
        Self {
            config: SimConfig {
                sample_rate_hz: rate_hz,
                ..config
            },
            devices,
            analog_shift: config.analog_reads.shift(rate_hz),
            next_period: 0,
            next_device: 0,
        }
    }

    /// A simulator at time zero whose (first) instrument goes through `episodes` as well as
    /// its planned motion ([`Self::set_episodes`] for the second).
    pub fn with_episodes(config: SimConfig, episodes: Vec<Episode>) -> Self {
        let mut sim = Self::new(config);
        sim.set_episodes(0, episodes);
        sim
    }

    /// Gives instrument `index` (0: the first or left; 1: the right; past the last: the
    /// last) these episodes instead of any it had, sorted by start; those that are not
    /// [`Episode::is_valid`] are left out. Meant for a simulator at time zero: the samples
    /// already taken are not redone.
    pub fn set_episodes(&mut self, index: usize, mut episodes: Vec<Episode>) {
        episodes.retain(Episode::is_valid);
        episodes.sort_by(|a, b| a.start_s().total_cmp(&b.start_s()));
        let i = index.min(self.devices.len() - 1);
        self.devices[i].episodes = episodes;
        self.devices[i].next_truth = None;
    }

    /// The episodes of instrument `index` (past the last: the last), sorted by start.
    pub fn episodes(&self, index: usize) -> &[Episode] {
        &self.devices[index.min(self.devices.len() - 1)].episodes
    }

    /// The Info message the simulated firmware sends at start-up (of the first device).
    pub fn info(&self) -> Info {
        self.info_of(0)
    }

    /// The Info messages of every simulated device.
    pub fn infos(&self) -> Vec<Info> {
        (0..self.devices.len()).map(|i| self.info_of(i)).collect()
    }

    fn info_of(&self, index: usize) -> Info {
        let id = self
            .devices
            .get(index)
            .map_or(self.config.device_id, |d| d.id);
        let rate = self
            .config
            .sample_rate_hz
            .round()
            .clamp(1.0, f64::from(u16::MAX)) as u16;
        match self.config.sensor {
            SensorModel::SeedAnalog => Info {
                device_id: id,
                firmware_version: SIM_FIRMWARE_VERSION,
                profile: ProfileId::SeedAnalog,
                sample_rate_hz: rate,
                adc_ref_mv: seed_analog::ADC_REF_MV,
                adc_bits: 10 + self.analog_shift,
                oversampling: 1 << (2 * self.analog_shift),
            },
            SensorModel::Mpu6050 => Info {
                device_id: id,
                firmware_version: SIM_FIRMWARE_VERSION,
                profile: ProfileId::Mpu6050,
                sample_rate_hz: rate,
                adc_ref_mv: 0,
                adc_bits: 16,
                oversampling: 1,
            },
        }
    }

    /// How many samples (one per device) make one sample period.
    pub fn samples_per_period(&self) -> usize {
        self.devices.len()
    }

    /// The sensor errors of instrument `index` as they are now (the truth a calibration
    /// is judged against).
    pub fn sensor_errors(&self, index: usize) -> SensorErrors {
        match &self.devices[index.min(self.devices.len() - 1)].imu {
            Imu::Analog(imu) => imu.errors(),
            Imu::Mpu(imu) => imu.errors(),
        }
    }

    /// The task being played (by the first instrument).
    pub fn plan(&self) -> &MotionPlan {
        &self.devices[0].plan
    }

    /// The task played by instrument `index` (past the last: the last).
    pub fn plan_of(&self, index: usize) -> &MotionPlan {
        &self.devices[index.min(self.devices.len() - 1)].plan
    }

    /// Appends the wire frames of the next `periods` sample periods to `out`, each device's
    /// Info message first and again every `info_every_periods` periods (as the firmware
    /// repeats it, so a receiver that joins late learns the profile): what a board sends, and
    /// what a recording holds between its marks. `None` sends the Infos once, at the start.
    pub fn encode_periods(
        &mut self,
        periods: usize,
        info_every_periods: Option<usize>,
        out: &mut Vec<u8>,
    ) {
        for period in 0..periods {
            if infos_due(period, info_every_periods) {
                for info in self.infos() {
                    encode(&Message::Info(info), out);
                }
            }
            for _ in 0..self.samples_per_period() {
                encode(&Message::Sample(self.next_sample()), out);
            }
        }
    }

    /// The next sample: period by period, each device in turn.
    pub fn next_sample(&mut self) -> Sample {
        let n = self.next_period;
        let index = self.next_device;
        self.next_device += 1;
        if self.next_device == self.devices.len() {
            self.next_device = 0;
            self.next_period += 1;
        }
        let rate_hz = self.config.sample_rate_hz;
        let period_s = 1.0 / rate_hz;
        let reads = match self.devices[index].imu {
            Imu::Analog(_) => 1usize << (2 * self.analog_shift),
            Imu::Mpu(_) => 1,
        };
        // The reads of the period, evenly spread from its start (at most 4³). Between the
        // truths at the period's ends the signals are interpolated linearly: over a period
        // of ≤ 1/250 s even the 12 Hz tremor is a straight line to 1e-3 of its amplitude.
        let signals = |sim: &Self, period: u64| {
            let truth = sim.truth_of(index, period as f64 / rate_hz);
            (truth.specific_force_m_s2, truth.gyr_rad_s)
        };
        let start = match self.devices[index].next_truth {
            Some((period, signals)) if period == n => signals,
            _ => signals(self, n),
        };
        let mut truths = [start; 64];
        if reads > 1 {
            let end = signals(self, n + 1);
            self.devices[index].next_truth = Some((n + 1, end));
            for (j, slot) in truths.iter_mut().take(reads).enumerate() {
                let k = j as f64 / reads as f64;
                *slot = (start.0.lerp(end.0, k), start.1.lerp(end.1, k));
            }
        }
        let truths = &truths[..reads];
        let device = &mut self.devices[index];
        let raw = match &mut device.imu {
            Imu::Analog(imu) => imu.sample_period(&mut device.noise_rng, truths, period_s),
            Imu::Mpu(imu) => imu.sample(&mut device.noise_rng, truths[0].0, truths[0].1, period_s),
        };
        Sample {
            device_id: device.id,
            seq: n as u16,
            t_us: (n as f64 * 1e6 / rate_hz).round() as u64 as u32,
            raw,
        }
    }

    /// Ground truth of the (first) instrument at `t_s`.
    pub fn truth_at(&self, t_s: f64) -> Truth {
        self.truth_of(0, t_s)
    }

    /// Ground truth of instrument `index` (0: the first or left; 1: the right) at `t_s`;
    /// an index past the last instrument gives the last.
    pub fn truth_of(&self, index: usize, t_s: f64) -> Truth {
        let device = &self.devices[index.min(self.devices.len() - 1)];
        let plan = &device.plan;
        let now = Posed::of(device, t_s);
        let world_from_sensor = now.world_from_sensor;
        let h = DIFF_STEP_S;
        let (before, after) = (Posed::of(device, t_s - h), Posed::of(device, t_s + h));
        let p0 = now.sensor_m;
        let acc_world_m_s2 = (after.sensor_m - 2.0 * p0 + before.sensor_m) / (h * h);
        let gravity_world_m_s2 = DVec3::new(0.0, 0.0, -STANDARD_GRAVITY_M_S2);
        let specific_force_m_s2 =
            world_from_sensor.inverse() * (acc_world_m_s2 - gravity_world_m_s2);
        // q(t+h) = q(t-h) ⊗ exp(ω·2h/2): ω (sensor frame) is the rotation vector over 2h.
        let q_before = before.world_from_sensor;
        let q_after = after.world_from_sensor;
        let gyr_rad_s = (q_before.inverse() * q_after).to_scaled_axis() / (2.0 * h);
        let planned = plan.activity_at(t_s);
        let moved = now.overlay.moving;
        let activity = if moved && planned == Activity::Rest {
            Activity::Move
        } else {
            planned
        };
        Truth {
            t_s,
            sensor_position_m: device.pivot_m + p0,
            tip_position_m: device.pivot_m + now.tip_m,
            world_from_sensor,
            specific_force_m_s2,
            gyr_rad_s,
            at_rest: activity == Activity::Rest,
            pivot_m: device.pivot_m + now.overlay.pivot_shift_m,
            depth_m: now.depth_m,
            in_port: now.depth_m >= 0.0,
            instrument_from_sensor: now.overlay.instrument_from_sensor,
            activity,
        }
    }
}

/// The pose of one instrument at one instant, its episodes applied; positions relative to
/// its original pivot.
struct Posed {
    sensor_m: DVec3,
    tip_m: DVec3,
    world_from_sensor: DQuat,
    depth_m: f64,
    overlay: episodes::Overlay,
}

impl Posed {
    fn of(device: &Device, t_s: f64) -> Self {
        let plan = &device.plan;
        let pose = plan.pose_at(t_s);
        if device.episodes.is_empty() {
            // The plan alone, computed as it always was (bit-identical samples).
            return Self {
                sensor_m: plan.sensor_position_m(&pose),
                tip_m: pose.tip_m,
                world_from_sensor: plan.world_from_sensor(&pose),
                depth_m: pose.tip_m.length(),
                overlay: episodes::Overlay::NONE,
            };
        }
        let plan_depth_m = pose.tip_m.length();
        let u = pose.tip_m / plan_depth_m;
        let overlay = episodes::Overlay::at(&device.episodes, t_s, plan_depth_m);
        let depth_m = plan_depth_m - overlay.pull_back_m;
        let pivot_m = overlay.pivot_shift_m;
        Self {
            sensor_m: pivot_m - (plan.geometry.sensor_to_tip_m - depth_m) * u,
            tip_m: pivot_m + depth_m * u,
            world_from_sensor: (plan.world_from_sensor(&pose) * overlay.instrument_from_sensor)
                .normalize(),
            depth_m,
            overlay,
        }
    }
}

/// Whether a board sends its Info message before sample period `period`: at the start, and
/// every `info_every_periods` periods when that is given (`Some(0)` reads as every period).
pub(crate) fn infos_due(period: usize, info_every_periods: Option<usize>) -> bool {
    match info_every_periods {
        None => period == 0,
        Some(every) => period.is_multiple_of(every.max(1)),
    }
}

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
    fn two_instruments_interleave_their_devices() {
        let mut sim = Simulator::new(SimConfig {
            instruments: Instruments::BOX_TRAINER_PAIR,
            ..SimConfig::default()
        });
        assert_eq!(sim.samples_per_period(), 2);
        let infos = sim.infos();
        assert_eq!((infos[0].device_id, infos[1].device_id), (0, 1));
        for n in 0..100u32 {
            let (a, b) = (sim.next_sample(), sim.next_sample());
            assert_eq!(
                (a.device_id, b.device_id, a.seq, b.seq),
                (0, 1, n as u16, n as u16)
            );
        }
        let (l, r) = (sim.truth_of(0, 20.0), sim.truth_of(1, 20.0));
        assert!((l.pivot_m.x + 0.05).abs() < 1e-12 && (r.pivot_m.x - 0.05).abs() < 1e-12);
        assert!(((l.tip_position_m - l.pivot_m).length() - l.depth_m).abs() < 1e-12);
    }

    #[test]
    fn a_stream_of_periods_starts_and_repeats_with_the_infos() {
        use crate::protocol::{Decoder, Event};
        let two = SimConfig {
            instruments: Instruments::BOX_TRAINER_PAIR,
            ..SimConfig::default()
        };
        let mut sim = Simulator::new(two);
        let mut bytes = Vec::new();
        sim.encode_periods(250, Some(100), &mut bytes);
        // Infos at periods 0, 100 and 200, then both devices' samples in turn.
        let mut kinds = String::new();
        Decoder::new().push(&bytes, |event| match event {
            Event::Message(Message::Info(i)) => kinds.push(char::from(b'I' + i.device_id)),
            Event::Message(Message::Sample(s)) => kinds.push(char::from(b'a' + s.device_id)),
            _ => kinds.push('?'),
        });
        let period = |k: usize| if k.is_multiple_of(100) { "IJab" } else { "ab" };
        assert_eq!(kinds, (0..250).map(period).collect::<String>());
        // The same samples as the simulator gives one by one, and the next call goes on.
        let mut again = Simulator::new(two);
        let mut once = Vec::new();
        again.encode_periods(1, None, &mut once);
        assert_eq!(once, bytes[..once.len()]);
        assert_eq!(sim.next_sample().seq, 250);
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
        for start_s in [3.0, 15.0] {
            let mut q = sim.truth_at(start_s).world_from_sensor;
            for i in 0..8000 {
                let t = start_s + i as f64 * dt;
                let w = sim.truth_at(t + dt / 2.0).gyr_rad_s;
                q = (q * DQuat::from_scaled_axis(w * dt)).normalize();
            }
            let q_true = sim.truth_at(start_s + 8000.0 * dt).world_from_sensor;
            assert!(q.angle_between(q_true).to_degrees() < 0.05);
        }
    }

    #[test]
    fn counts_convert_back_to_truth_within_sensor_error() {
        for sensor in [SensorModel::SeedAnalog, SensorModel::Mpu6050] {
            let mut sim = Simulator::new(SimConfig {
                sensor,
                ..SimConfig::default()
            });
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
            // Bias (≈0.15-0.3 m/s², ≈2-5 °/s), 1 % scale, noise and quantisation.
            assert!(acc_err < 1.5, "{sensor:?}: acc error {acc_err} m/s²");
            assert!(gyr_err < 0.3, "{sensor:?}: gyro error {gyr_err} rad/s");
            assert!(acc_err > 0.05 && gyr_err > 0.01, "errors are modelled");
        }
    }
}
