//! The arguments of `laptrace process` (the work is in [`crate::tracking::process`]).

use std::path::PathBuf;

use clap::{Args, ValueEnum};
use laptrace_core::instrument::ShaftAxis;
use laptrace_core::Pass;

/// What the input file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum InputFormat {
    /// CSV in the layout of the BROAD trials (plain or gzip): a header row naming at least
    /// `t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z` (s, rad/s, m/s²); other columns are ignored.
    Broad,
    /// A recording of `laptrace serve --data-dir` (`.ltraw`: PROTOCOL.md frames of raw counts).
    Raw,
}

/// Which tracker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ProcessAlgorithm {
    /// LapTrace's error-state filter (and smoother, offline).
    Laptrace,
    /// The seed report's method, as a baseline (free mode only; it has no offline form).
    Seed,
}

/// The IMU's noise preset for instrument mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum SensorKind {
    /// The seed's analog board (ADXL335, LPR530AL, LY530ALH).
    Analog,
    /// An MPU-6050-class digital IMU.
    Mpu6050,
}

/// Options of `laptrace process`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "\
Output: one CSV row per input sample, columns
  time_s,quat_w,quat_x,quat_y,quat_z,pos_x_m,pos_y_m,pos_z_m
and with --instrument also tip_x_m,tip_y_m,tip_z_m,depth_m. The quaternion (scalar first)
takes sensor-frame vectors to the world frame, world Z up, heading arbitrary (no
magnetometer). Free mode: positions from where tracking started. Instrument mode: origin at
the pivot, pos_* the sensor, tip_* the tip, depth_m the shaft beyond the pivot.

The trackers assume one sample period: the median step of the time stamps (BROAD's t_s, or
the devices' clocks in a recording); gaps and lost samples are reported on stderr.

A recording with several devices (two instruments) needs --device ID: each device is its own
instrument and its own output file. The output is written to OUT.tmp and renamed to OUT when
complete, so a failure never leaves a partial OUT behind.")]
pub struct ProcessArgs {
    /// The input: a BROAD-layout CSV (`.csv`, `.csv.gz`) or a recording (`.ltraw`).
    #[arg(value_name = "INPUT")]
    pub input: PathBuf,

    /// The output CSV (an existing file is replaced only once the new one is complete).
    #[arg(long, value_name = "OUT.csv")]
    pub out: PathBuf,

    /// Input format [default: from the extension: .csv/.csv.gz → broad, .ltraw → raw].
    #[arg(long, value_enum)]
    pub format: Option<InputFormat>,

    /// `live`: what the live view shows, each pose from the samples up to it (instrument
    /// mode: plus its 1 s fixed lag); `offline`: the whole recording at once
    /// (Rauch-Tung-Striebel smoothed), more accurate.
    #[arg(long, value_name = "live|offline", default_value = "offline")]
    pub mode: Pass,

    /// Which tracker.
    #[arg(long, value_enum, default_value = "laptrace")]
    pub algorithm: ProcessAlgorithm,

    /// In a recording with several devices, the one to process (its device id).
    #[arg(long, value_name = "ID")]
    pub device: Option<u8>,

    /// Instrument (trocar) mode: the shaft passes through a fixed pivot. The recording must
    /// start at rest, then a few seconds of pivoting about the port (the calibration).
    #[arg(long, requires_all = ["shaft_axis", "sensor_to_tip_m"])]
    pub instrument: bool,

    /// Instrument mode: the sensor axis that points along the shaft towards the tip (one of
    /// x, -x, y, -y, z, -z).
    #[arg(
        long,
        value_name = "AXIS",
        requires = "instrument",
        allow_hyphen_values = true
    )]
    pub shaft_axis: Option<ShaftAxis>,

    /// Instrument mode: distance from the IMU to the tip along the shaft, metres.
    #[arg(long, value_name = "L", requires = "instrument")]
    pub sensor_to_tip_m: Option<f64>,

    /// Instrument mode: the IMU's noise preset [default: a recording's Info says; CSV input:
    /// analog].
    #[arg(long, value_enum, requires = "instrument")]
    pub sensor: Option<SensorKind>,

    /// Correct every sample with this IMU calibration (`laptrace calibrate`'s JSON) before
    /// tracking; in instrument mode the filter's scale and misalignment priors shrink to
    /// what it left. Refused if it was made for another sensor profile.
    #[arg(long, value_name = "CAL.json")]
    pub imu_calibration: Option<PathBuf>,
}
