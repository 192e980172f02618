//! Instrument (trocar) mode: a laparoscopic instrument whose shaft passes through a fixed
//! incision, the pivot. Orientation gives three of its four degrees of freedom; only the
//! insertion depth needs inertial integration, and the pivot makes that observable
//! whenever the shaft turns. This is what makes inertial-only tracking good for minutes.
//!
//! | file | job |
//! | --- | --- |
//! | `mod.rs` | the instrument's geometry and every setting |
//! | `rest.rs` | rest detection that tells a rest (instrument left alone) from a hold (tremor) |
//! | `filter.rs` | the error-state Kalman filter: strapdown + pivot constraint + zero-velocity updates |
//! | `smoother.rs` | Rauch-Tung-Striebel smoothing: fixed-lag (live) and fixed-interval (offline); the output's last smoothing (rests, the port crossing, orientation noise) |
//! | `tracker.rs` | [`InstrumentTracker`]: the live pipeline, one sample at a time, state saved and restored |
//! | `consistency.rs` | the filter's watch on its own innovations (a slipped IMU, a bumped port) |
//! | `port.rs` | whether the shaft is in its port: withdrawals, and the fit that finds a port again |
//! | `pivot_calibration.rs` | the pivot calibration's result and its failures (the IMU's own calibration is [`crate::calibration`]) |
//! | `batch.rs` | [`process_batch`]: a whole recording, live or offline (what `laptrace process --instrument` calls) |
//! | [`bench`](mod@bench) | simulated recordings ([`bench::SimRecording`]), scoring against the simulator's truth and the bench behind `examples/instrument_bench.rs` |
//!
//! ## Model
//!
//! World frame: origin at the pivot, Z up, heading fixed at the start (unobservable
//! without a magnetometer). Sensor frame: the accelerometer's. The shaft is the line
//! `{o + λ·e}` in the sensor frame, `e` the configured [`ShaftAxis`] (towards the tip) and
//! `o ⟂ e` a small lateral offset (the IMU sits on the handle, not exactly on the axis),
//! estimated. With `p` the sensor's position, `R` `world_from_sensor`:
//!
//! - the pivot lies on the shaft: the lateral part of `Rᵀ·p` is `−o`;
//! - the shaft only slides through the port: the body point at the pivot has no lateral
//!   velocity, `lateral(Rᵀ·v − ω × Rᵀ·p) = 0`;
//! - `depth_m = L + e·(Rᵀ·p)` (`L` = sensor to tip), `tip = p + R·(o + L·e)`.
//!
//! For a point at distance `s` from the pivot along the shaft direction `u` this is
//! `a = s̈·u + 2ṡ·u̇ + s·ü` (the form) integrated once: the filter compares the
//! lateral velocity `s·(ω × u)` with the integrated accelerometer instead of comparing the
//! lateral acceleration `s·(α × u)` with a differentiated gyro, so no angular acceleration
//! (the noise that biased the prototype's depth by ~10 mm on the analog board) is needed,
//! and `s̈` is driven by the measured along-shaft acceleration rather than jerk noise.
//! The angular rate in that constraint's Jacobian is taken from the samples around the
//! update interval, not in it, so the gyro noise in the residual and in the Jacobian do
//! not correlate (an errors-in-variables bias that otherwise pulls the depth ~4 mm deep).
//!
//! ## Limits (measured on the simulator: `examples/instrument_bench.rs`)
//!
//! - Heading is unobservable without a magnetometer; it drifts with the gyro bias's
//!   residual between rests (a few tenths of a degree over minutes).
//! - Gravity tells tilt from accelerometer error only through the parts of the error
//!   that change with orientation; a rotation of the accelerometer's axes against the
//!   gyro's reads as a tilt. With separate chips (the analog board) or cross-axis errors
//!   of ~1 %, the shaft's elevation can be off by a few tenths of a degree for a whole
//!   recording (≈ 1 mm at the tip). A one-time multi-position accelerometer calibration
//!   would remove it: [`crate::calibration`], applied with [`SensorNoise::calibrated`]
//!   (`examples/calibration_bench.rs`).
//! - Depth scales with the ratio of the accelerometer's to the gyro's scale factor; the
//!   filter estimates both, but a residual of 1 % is 2-3 mm of depth.
//! - A hold with no tremor at all reads as a rest (zero-velocity update while the hand
//!   sways by a millimetre a second).

mod batch;
pub mod bench;
mod consistency;
mod filter;
mod pivot_calibration;
mod port;
mod rest;
mod smoother;
mod tracker;

use std::fmt;
use std::str::FromStr;

use glam::DVec3;

pub use batch::{
    default_segment_samples, process_batch, process_offline, InstrumentOutput, SampleSource,
    SliceSource, StreamError,
};
pub use consistency::ConsistencySettings;
pub use pivot_calibration::{
    Calibration, CalibrationError, CalibrationErrorKind, CalibrationStatus,
};
pub use port::{fit_pivot, DriftPrior, NoPivot, PivotFit, PortSettings, StepPose};
pub use rest::RestSettings;
pub use tracker::{Estimates, InstrumentPose, InstrumentState, InstrumentTracker};

use crate::calibration::ImuCalibration;
use crate::protocol::ProfileId;

/// The sensor axis that points along the shaft towards the tip.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ShaftAxis {
    /// +x (the simulator's mounting).
    #[default]
    PosX,
    /// −x.
    NegX,
    /// +y.
    PosY,
    /// −y.
    NegY,
    /// +z.
    PosZ,
    /// −z.
    NegZ,
}

impl ShaftAxis {
    /// All six, in the order x, −x, y, −y, z, −z.
    pub const ALL: [ShaftAxis; 6] = [
        ShaftAxis::PosX,
        ShaftAxis::NegX,
        ShaftAxis::PosY,
        ShaftAxis::NegY,
        ShaftAxis::PosZ,
        ShaftAxis::NegZ,
    ];

    /// Unit vector along the shaft towards the tip, sensor frame.
    pub fn unit(self) -> DVec3 {
        match self {
            ShaftAxis::PosX => DVec3::X,
            ShaftAxis::NegX => DVec3::NEG_X,
            ShaftAxis::PosY => DVec3::Y,
            ShaftAxis::NegY => DVec3::NEG_Y,
            ShaftAxis::PosZ => DVec3::Z,
            ShaftAxis::NegZ => DVec3::NEG_Z,
        }
    }

    /// The two other sensor axes (the shaft's lateral directions), sensor frame.
    pub fn lateral(self) -> [DVec3; 2] {
        match self {
            ShaftAxis::PosX | ShaftAxis::NegX => [DVec3::Y, DVec3::Z],
            ShaftAxis::PosY | ShaftAxis::NegY => [DVec3::Z, DVec3::X],
            ShaftAxis::PosZ | ShaftAxis::NegZ => [DVec3::X, DVec3::Y],
        }
    }

    /// The opposite direction.
    pub fn reversed(self) -> Self {
        match self {
            ShaftAxis::PosX => ShaftAxis::NegX,
            ShaftAxis::NegX => ShaftAxis::PosX,
            ShaftAxis::PosY => ShaftAxis::NegY,
            ShaftAxis::NegY => ShaftAxis::PosY,
            ShaftAxis::PosZ => ShaftAxis::NegZ,
            ShaftAxis::NegZ => ShaftAxis::PosZ,
        }
    }

    /// As the command line writes it: `x`, `-x`, `y`, `-y`, `z`, `-z`.
    pub fn name(self) -> &'static str {
        match self {
            ShaftAxis::PosX => "x",
            ShaftAxis::NegX => "-x",
            ShaftAxis::PosY => "y",
            ShaftAxis::NegY => "-y",
            ShaftAxis::PosZ => "z",
            ShaftAxis::NegZ => "-z",
        }
    }
}

impl fmt::Display for ShaftAxis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A shaft axis that is none of `x`, `-x`, `y`, `-y`, `z`, `-z`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown shaft axis {0:?}: use one of x, -x, y, -y, z, -z (the sensor axis that points along the shaft towards the tip)")]
pub struct ParseShaftAxisError(pub String);

impl FromStr for ShaftAxis {
    type Err = ParseShaftAxisError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "x" | "+x" => Ok(ShaftAxis::PosX),
            "-x" => Ok(ShaftAxis::NegX),
            "y" | "+y" => Ok(ShaftAxis::PosY),
            "-y" => Ok(ShaftAxis::NegY),
            "z" | "+z" => Ok(ShaftAxis::PosZ),
            "-z" => Ok(ShaftAxis::NegZ),
            _ => Err(ParseShaftAxisError(s.to_owned())),
        }
    }
}

/// As its name: `"x"`, `"-x"`, … `"-z"`.
impl serde::Serialize for ShaftAxis {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.serialize_str(self.name())
    }
}

/// From any spelling [`ShaftAxis::from_str`] reads; the error says which six there are.
impl<'de> serde::Deserialize<'de> for ShaftAxis {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// The instrument: how the IMU sits on it and how far it can go in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Sensor axis along the shaft towards the tip.
    pub shaft_axis: ShaftAxis,
    /// Distance from the IMU to the tip along the shaft, metres (0.40: a 36 cm grasper
    /// plus its handle).
    pub sensor_to_tip_m: f64,
    /// Least depth (pivot to tip) the instrument can have while in its port, metres.
    pub min_depth_m: f64,
    /// Largest depth, metres; 0: `sensor_to_tip_m` less [`HANDLE_M`] (the handle cannot
    /// enter the port).
    pub max_depth_m: f64,
}

/// Length of handle between the IMU and the start of the shaft assumed when
/// [`Geometry::max_depth_m`] is 0, metres.
pub const HANDLE_M: f64 = 0.05;

impl Default for Geometry {
    fn default() -> Self {
        Self {
            shaft_axis: ShaftAxis::PosX,
            sensor_to_tip_m: 0.40,
            min_depth_m: 0.0,
            max_depth_m: 0.0,
        }
    }
}

impl Geometry {
    /// `(min, max)` depth, metres, with the default applied.
    pub fn depth_range_m(&self) -> (f64, f64) {
        let max = if self.max_depth_m > 0.0 {
            self.max_depth_m
        } else {
            self.sensor_to_tip_m - HANDLE_M
        };
        (self.min_depth_m, max)
    }
}

/// Noise of the IMU as the filter models it (continuous-time densities), with presets
/// for the two profiles. The white-noise levels the filter's measurements use come from
/// the initial rest instead (they depend on the rate and the oversampling).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    /// Gyro angle random walk, rad/s/√Hz.
    pub gyr_rad_s_sqrt_hz: f64,
    /// Accelerometer velocity random walk, m/s²/√Hz.
    pub acc_m_s2_sqrt_hz: f64,
    /// Gyro bias random walk, rad/s per √s.
    pub gyr_bias_walk_rad_s_sqrt_s: f64,
    /// Accelerometer bias random walk (also absorbs the scale and misalignment errors'
    /// effect as the orientation changes), m/s² per √s.
    pub acc_bias_walk_m_s2_sqrt_s: f64,
    /// Accelerometer bias before any motion, standard deviation per axis, m/s².
    pub acc_bias_sigma_m_s2: f64,
    /// Accelerometer scale-factor error, standard deviation per axis (fraction).
    pub acc_scale_sigma: f64,
    /// Accelerometer cross-axis sensitivity (misalignment), standard deviation per term
    /// (fraction).
    pub acc_cross_axis_sigma: f64,
    /// Gyro scale-factor error, standard deviation per axis (fraction).
    pub gyr_scale_sigma: f64,
    /// Gyro cross-axis sensitivity, standard deviation per term (fraction).
    pub gyr_cross_axis_sigma: f64,
}

impl SensorNoise {
    /// The seed's analog board (ADXL335 150-300 µg/√Hz, LPR530AL/LY530ALH 0.035 °/s/√Hz,
    /// plus the ADC's quantisation and noise).
    pub fn seed_analog() -> Self {
        Self {
            gyr_rad_s_sqrt_hz: 0.05f64.to_radians(),
            acc_m_s2_sqrt_hz: 2.0e-3,
            gyr_bias_walk_rad_s_sqrt_s: 0.005f64.to_radians(),
            acc_bias_walk_m_s2_sqrt_s: 1.0e-3,
            acc_bias_sigma_m_s2: 0.2,
            acc_scale_sigma: 0.02,
            acc_cross_axis_sigma: 0.015,
            gyr_scale_sigma: 0.02,
            gyr_cross_axis_sigma: 0.015,
        }
    }

    /// An MPU-6050 (datasheet: 400 µg/√Hz, 0.005 °/s/√Hz).
    pub fn mpu6050() -> Self {
        Self {
            gyr_rad_s_sqrt_hz: 0.008f64.to_radians(),
            acc_m_s2_sqrt_hz: 4.0e-3,
            gyr_bias_walk_rad_s_sqrt_s: 0.002f64.to_radians(),
            acc_bias_walk_m_s2_sqrt_s: 1.0e-3,
            acc_bias_sigma_m_s2: 0.3,
            acc_scale_sigma: 0.02,
            acc_cross_axis_sigma: 0.02,
            gyr_scale_sigma: 0.02,
            gyr_cross_axis_sigma: 0.02,
        }
    }

    /// The seed's analog board with the priors its datasheets bound (ADXL335 rev B Table 1,
    /// LPR530AL/LY530ALH Table 3; the ranges of `sim::AnalogRanges::datasheet`): a
    /// uniform over `±a` has σ = a/√3. Accelerometer bias: the z 0 g limit ±1 g (the
    /// largest axis). Scale: ±10 %. Cross-axis: ±1 % plus ±1° of alignment. Bias walks: a
    /// warm-up of `tempco · ΔT` (ADXL335 ±1 mg/°C, LPR530AL 0.05 °/s/°C, ΔT ≤ 8 °C) settling
    /// over τ ≥ 60 s, as a random walk reaching it in τ: `tempco·ΔT/√τ`. Densities as
    /// [`SensorNoise::seed_analog`] (the filter measures the white noise at the rest).
    pub fn seed_analog_datasheet() -> Self {
        let g = crate::STANDARD_GRAVITY_M_S2;
        let sqrt3 = 3f64.sqrt();
        let cross = (0.01f64.powi(2) + 1f64.to_radians().powi(2)).sqrt() / sqrt3;
        Self {
            acc_bias_sigma_m_s2: g / sqrt3,
            acc_scale_sigma: 0.10 / sqrt3,
            acc_cross_axis_sigma: cross,
            gyr_scale_sigma: 0.10 / sqrt3,
            gyr_cross_axis_sigma: cross,
            acc_bias_walk_m_s2_sqrt_s: 1e-3 * g * 8.0 / 60f64.sqrt(),
            gyr_bias_walk_rad_s_sqrt_s: (0.05f64 * 8.0).to_radians() / 60f64.sqrt(),
            ..Self::seed_analog()
        }
    }

    /// An MPU-6050 with the priors its datasheet bounds (PS-MPU-6000A rev 3.4, Tables
    /// 6.1-6.2; the ranges of `sim::MpuRanges::datasheet`), σ = a/√3 of each `±a`:
    /// accelerometer bias ±80 mg (z, the largest), scale ±3 %, cross-axis ±2 %; bias walks
    /// from the warm-up as in [`SensorNoise::seed_analog_datasheet`]: zero-g ±60 mg over
    /// 70 °C and ZRO ±20 °/s over 125 °C, ΔT ≤ 8 °C, τ ≥ 60 s.
    pub fn mpu6050_datasheet() -> Self {
        let g = crate::STANDARD_GRAVITY_M_S2;
        let sqrt3 = 3f64.sqrt();
        Self {
            acc_bias_sigma_m_s2: 0.080 * g / sqrt3,
            acc_scale_sigma: 0.03 / sqrt3,
            acc_cross_axis_sigma: 0.02 / sqrt3,
            gyr_scale_sigma: 0.03 / sqrt3,
            gyr_cross_axis_sigma: 0.02 / sqrt3,
            acc_bias_walk_m_s2_sqrt_s: 0.060 * g / 70.0 * 8.0 / 60f64.sqrt(),
            gyr_bias_walk_rad_s_sqrt_s: (20.0f64 / 125.0 * 8.0).to_radians() / 60f64.sqrt(),
            ..Self::mpu6050()
        }
    }

    /// The preset for a sensor profile (unknown hardware: the seed's board).
    pub fn for_profile(profile: ProfileId) -> Self {
        match profile {
            ProfileId::Mpu6050 => Self::mpu6050(),
            ProfileId::SeedAnalog | ProfileId::Unknown => Self::seed_analog(),
        }
    }
}

impl SensorNoise {
    /// The priors for samples that an [`ImuCalibration`] has corrected (apply it to every
    /// sample with [`ImuCalibration::apply`]): the scale and cross-axis priors shrink to
    /// what the calibration left (three of its standard deviations, at least the floors
    /// below), the accelerometer bias prior too; the bias random walks and the gyro bias
    /// (re-estimated at every rest) stay, as they drift. Never widens a prior.
    pub fn calibrated(self, calibration: &ImuCalibration) -> Self {
        let u = &calibration.uncertainty;
        let shrink = |prior: f64, sigma: f64, floor: f64| {
            let left = (3.0 * sigma).max(floor);
            if left.is_finite() {
                prior.min(left)
            } else {
                prior
            }
        };
        Self {
            acc_bias_sigma_m_s2: shrink(
                self.acc_bias_sigma_m_s2,
                u.acc_bias_m_s2,
                CALIBRATED_ACC_BIAS_FLOOR_M_S2,
            ),
            acc_scale_sigma: shrink(self.acc_scale_sigma, u.acc_scale, CALIBRATED_SCALE_FLOOR),
            acc_cross_axis_sigma: shrink(
                self.acc_cross_axis_sigma,
                u.acc_misalignment,
                CALIBRATED_SCALE_FLOOR,
            ),
            gyr_scale_sigma: shrink(self.gyr_scale_sigma, u.gyr_scale, CALIBRATED_SCALE_FLOOR),
            gyr_cross_axis_sigma: shrink(
                self.gyr_cross_axis_sigma,
                u.gyr_misalignment,
                CALIBRATED_SCALE_FLOOR,
            ),
            ..self
        }
    }
}

/// Least accelerometer bias prior after a calibration, m/s²: the bias moves with
/// temperature and between power-ups (ADXL335: ±1 mg/°C; MPU-6050: ±35-60 mg over
/// temperature, datasheet rev 3.4 Table 6.2) by more than the fit's own uncertainty.
const CALIBRATED_ACC_BIAS_FLOOR_M_S2: f64 = 0.03;

/// Least scale and cross-axis prior after a calibration (fraction): the fits' residual
/// sensitivity error on the simulator is up to 0.1 % (accelerometer) and 0.3 % (gyro),
/// `tests/calibration.rs`.
const CALIBRATED_SCALE_FLOOR: f64 = 0.003;

impl Default for SensorNoise {
    fn default() -> Self {
        Self::seed_analog()
    }
}

/// Tuning of the instrument filter. Rates and times are independent of the sample rate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterSettings {
    /// How often the covariance is propagated and the constraints applied, Hz (the
    /// strapdown runs at the sample rate; every sample's constraint residual is averaged
    /// into the update). At most the sample rate.
    pub update_rate_hz: f64,
    /// The IMU's noise.
    pub noise: SensorNoise,
    /// How far the pivot may wander laterally (abdominal wall, trocar play), metres.
    pub pivot_position_sigma_m: f64,
    /// Lateral velocity of the shaft at the pivot the model allows besides the gyro
    /// noise's share, m/s.
    pub pivot_velocity_sigma_m_s: f64,
    /// Velocity at a detected rest, m/s.
    pub zero_velocity_sigma_m_s: f64,
    /// Lateral offset of the IMU from the shaft's axis before calibration, metres per axis.
    pub shaft_offset_sigma_m: f64,
    /// Angle between the configured sensor axis and the shaft before calibration (the
    /// mounting's tolerance plus the accelerometer's misalignment), radians per axis.
    pub shaft_direction_sigma_rad: f64,
    /// Tilt uncertainty after the initial rest (the accelerometer bias tilts gravity),
    /// radians.
    pub initial_tilt_sigma_rad: f64,
    /// Local gravity, m/s² (standard gravity is within 0.03 of it anywhere on Earth's
    /// surface); the accelerometer's reading beyond it at rest is its bias.
    pub gravity_m_s2: f64,
    /// Uncertainty of `gravity_m_s2`, m/s².
    pub gravity_sigma_m_s2: f64,
    /// Depth assumed before calibration, metres.
    pub prior_depth_m: f64,
    /// Its standard deviation, metres.
    pub prior_depth_sigma_m: f64,
}

impl Default for FilterSettings {
    fn default() -> Self {
        Self {
            update_rate_hz: 100.0,
            noise: SensorNoise::default(),
            pivot_position_sigma_m: 1.0e-3,
            pivot_velocity_sigma_m_s: 1.0e-3,
            zero_velocity_sigma_m_s: 1.0e-3,
            shaft_offset_sigma_m: 0.01,
            shaft_direction_sigma_rad: 2f64.to_radians(),
            initial_tilt_sigma_rad: 2f64.to_radians(),
            gravity_m_s2: crate::STANDARD_GRAVITY_M_S2,
            gravity_sigma_m_s2: 0.03,
            prior_depth_m: 0.15,
            prior_depth_sigma_m: 0.08,
        }
    }
}

/// When the pivot calibration ends and what it must reach.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationSettings {
    /// The calibration ends at the first rest after this much motion, seconds.
    pub min_motion_s: f64,
    /// … or this long after the motion began, seconds.
    pub max_s: f64,
    /// Largest acceptable standard deviation of the sensor-to-pivot distance, metres.
    pub max_sigma_m: f64,
    /// Largest acceptable mean normalised innovation squared of the pivot constraints
    /// (≲ 1 when the model fits; a wrong shaft axis gives several to hundreds).
    pub max_mean_nis: f64,
    /// Largest acceptable angle between the configured axis and the shaft's estimated
    /// direction, radians (a wrong axis is 90° off; mountings are within a few degrees).
    pub max_misalignment_rad: f64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        Self {
            min_motion_s: 2.0,
            max_s: 20.0,
            max_sigma_m: 8.0e-3,
            max_mean_nis: 3.0,
            max_misalignment_rad: 10f64.to_radians(),
        }
    }
}

/// Everything instrument mode needs, with units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstrumentSettings {
    /// The instrument.
    pub geometry: Geometry,
    /// The filter.
    pub filter: FilterSettings,
    /// Rest detection.
    pub rest: RestSettings,
    /// Pivot calibration.
    pub calibration: CalibrationSettings,
    /// Withdrawals from the port and reinsertions.
    pub port: PortSettings,
    /// How the filter's consistency is averaged.
    pub consistency: ConsistencySettings,
    /// Delay of the live output, seconds: the live pose is smoothed over this much of the
    /// future (a fixed-lag smoother), which removes the jumps of a causal filter at each
    /// correction. 0: the filter's own estimate (still delayed by half the rest
    /// detector's window).
    pub live_lag_s: f64,
    /// Width of the centred window that smooths the live output's depth, seconds (a live
    /// output is late by half of it more; offline, the smoothed depth has no correction
    /// steps to hide and keeps its tremor). 0: off.
    pub depth_smoothing_s: f64,
    /// Width of the centred window that smooths the output orientation, seconds: the
    /// gyro's noise above the instrument's motion (~25 Hz) adds path length. 0: off.
    pub orientation_smoothing_s: f64,
    /// Width of the window over which the output is averaged at a detected rest, seconds
    /// (the instrument is still there; only the estimate's noise would move it); also of
    /// the Hann window over where the shaft crosses the port (which does not move
    /// quickly). 0: off.
    pub rest_smoothing_s: f64,
}

impl Default for InstrumentSettings {
    fn default() -> Self {
        Self {
            geometry: Geometry::default(),
            filter: FilterSettings::default(),
            rest: RestSettings::default(),
            calibration: CalibrationSettings::default(),
            port: PortSettings::default(),
            consistency: ConsistencySettings::default(),
            live_lag_s: 1.0,
            depth_smoothing_s: 0.3,
            orientation_smoothing_s: 0.04,
            rest_smoothing_s: 0.5,
        }
    }
}

impl InstrumentSettings {
    /// The defaults for an instrument with the IMU's `shaft_axis` along the shaft,
    /// `sensor_to_tip_m` from IMU to tip, read through `profile`.
    pub fn new(shaft_axis: ShaftAxis, sensor_to_tip_m: f64, profile: ProfileId) -> Self {
        let mut s = Self::default();
        s.geometry.shaft_axis = shaft_axis;
        s.geometry.sensor_to_tip_m = sensor_to_tip_m;
        s.filter.noise = SensorNoise::for_profile(profile);
        s.rest = RestSettings::for_profile(profile);
        s
    }

    /// These settings for samples corrected by `calibration` ([`SensorNoise::calibrated`]).
    pub fn with_imu_calibration(mut self, calibration: &ImuCalibration) -> Self {
        self.filter.noise = self.filter.noise.calibrated(calibration);
        self
    }
}
