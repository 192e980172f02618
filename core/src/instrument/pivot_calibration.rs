//! The pivot calibration: what the few seconds of pivoting after the initial rest told
//! the tracker, or why they were not enough.
//!
//! There is no separate calibration algorithm: the filter starts with a wide prior on the
//! depth ([`super::FilterSettings::prior_depth_sigma_m`]) and the pivot constraint makes
//! the sensor-to-pivot distance observable as soon as the shaft turns (the sensor's
//! lateral velocity is that distance times the lateral angular rate). The calibration
//! phase runs from the first motion after the initial rest to the first rest after
//! [`super::CalibrationSettings::min_motion_s`] of motion (or
//! [`super::CalibrationSettings::max_s`]); at its end the filter's estimate and covariance
//! are judged:
//!
//! - the pivot constraints' mean normalised innovation squared (NIS, Bar-Shalom, Li &
//!   Kirubarajan, "Estimation with Applications to Tracking and Navigation", 2001,
//!   §5.4.2) must be small: with a wrong shaft axis the shaft cannot pass through a fixed
//!   point and the NIS is in the hundreds;
//! - the pivot must lie ahead of the sensor (towards the tip): behind it, the axis is
//!   reversed;
//! - the depth must be within the instrument's range;
//! - the distance's standard deviation must be small enough.
//!
//! The depth range is not enforced during the calibration, so that a reversed axis shows.

use glam::DVec3;

use super::ShaftAxis;

/// The result of a pivot calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Calibration {
    /// The shaft axis calibrated with.
    pub shaft_axis: ShaftAxis,
    /// Distance from the sensor to the pivot along the shaft, metres.
    pub sensor_to_pivot_m: f64,
    /// Its standard deviation, metres (the filter's, scaled up by √NIS when the
    /// constraints fit worse than modelled).
    pub sensor_to_pivot_sigma_m: f64,
    /// Depth (pivot to tip) at the end of the calibration, metres.
    pub depth_m: f64,
    /// Lateral offset of the shaft's axis from the sensor, along the two lateral sensor
    /// axes of [`ShaftAxis::lateral`], metres.
    pub shaft_offset_m: [f64; 2],
    /// Angle between the configured axis and the shaft's estimated direction, radians
    /// (the mounting's misalignment; it keeps being refined while tracking).
    pub shaft_misalignment_rad: f64,
    /// Mean normalised innovation squared of the pivot constraints (≈ 1 when the model
    /// fits).
    pub mean_nis: f64,
    /// How much the shaft turned about the pivot: ∫|lateral angular rate| dt, radians.
    pub pivoting_rad: f64,
    /// Time from the first motion to the end of the calibration, seconds.
    pub duration_s: f64,
    /// When the calibration ended, seconds since the first sample.
    pub ended_at_s: f64,
    /// Gyro bias at the end, sensor frame, rad/s.
    pub gyr_bias_rad_s: DVec3,
    /// Gravity as the accelerometer reads it at the initial rest, m/s².
    pub gravity_m_s2: f64,
}

/// Why a recording could not be calibrated (or processed at all).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    /// The calibration failed: the tracker's own verdict, as its status carries it.
    #[error(transparent)]
    Failed(#[from] CalibrationErrorKind),
    /// The recording ended before the calibration did.
    #[error(
        "the recording ended {phase}: after the initial rest, pivot the instrument about its port for a \
         few seconds, then go on with the task"
    )]
    Incomplete {
        /// Where it ended: "during the initial rest", "during the pivot calibration".
        phase: &'static str,
    },
    /// A setting is out of its range.
    #[error("invalid instrument setting: {0}")]
    InvalidSettings(String),
    /// An input sample holds NaN or infinity.
    #[error("sample {index} is not finite (NaN or infinite): check the input at that row")]
    NonFiniteSample {
        /// Its index in the input.
        index: usize,
    },
}

/// Where the calibration stands.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum CalibrationStatus {
    /// Not over yet (initial rest or pivoting).
    #[default]
    Pending,
    /// Done.
    Calibrated(Calibration),
    /// Over, and not good enough; tracking goes on with what the filter has.
    Failed(CalibrationErrorKind),
}

/// How a calibration failed, with its numbers: `Copy` (nothing on the heap), so a
/// [`CalibrationStatus`] stays `Copy`; a [`CalibrationError`] carries it as
/// [`CalibrationError::Failed`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum CalibrationErrorKind {
    /// No still stretch at the start.
    #[error(
        "no initial rest: leave the instrument still in its port for {needed_s:.1} s before moving it \
         (none found in the first {searched_s:.1} s)"
    )]
    NoInitialRest {
        /// How long the rest must be, seconds.
        needed_s: f64,
        /// How much of the recording was searched, seconds.
        searched_s: f64,
    },
    /// The pivoting did not pin the sensor-to-pivot distance down.
    #[error(
        "not enough pivoting to calibrate: sensor-to-pivot distance known to ±{:.1} mm, ±{:.1} mm needed, \
         after {:.0}° of pivoting; pivot the instrument about its port in two directions for a few seconds",
        sigma_m * 1e3, max_sigma_m * 1e3, pivoting_rad.to_degrees()
    )]
    NotEnoughMotion {
        /// Standard deviation reached, metres.
        sigma_m: f64,
        /// Standard deviation needed, metres.
        max_sigma_m: f64,
        /// How much the shaft turned, radians.
        pivoting_rad: f64,
    },
    /// The motion does not fit a shaft along the configured axis.
    #[error(
        "the motion does not fit a shaft along sensor axis {configured} (pivot constraint mean NIS {mean_nis:.0}, \
         ≈1 expected){}",
        match suggested {
            Some(axis) => format!("; it fits shaft axis {axis}: set the shaft axis to {axis}"),
            None => "; check which sensor axis points along the shaft towards the tip".to_owned(),
        }
    )]
    ShaftAxisMismatch {
        /// The axis given.
        configured: ShaftAxis,
        /// One that fits, if one was found.
        suggested: Option<ShaftAxis>,
        /// How badly the configured one fits.
        mean_nis: f64,
    },
    /// The calibrated depth is outside the instrument's range.
    #[error(
        "calibrated depth {:.0} mm is outside the instrument's range {:.0}-{:.0} mm: check --sensor-to-tip-m",
        depth_m * 1e3, min_m * 1e3, max_m * 1e3
    )]
    DepthOutOfRange {
        /// The depth found, metres.
        depth_m: f64,
        /// Least depth, metres.
        min_m: f64,
        /// Largest depth, metres.
        max_m: f64,
    },
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_say_what_to_do() {
        let e = CalibrationError::from(CalibrationErrorKind::ShaftAxisMismatch {
            configured: ShaftAxis::PosX,
            suggested: Some(ShaftAxis::NegY),
            mean_nis: 812.0,
        });
        assert!(e.to_string().contains("set the shaft axis to -y"), "{e}");
        let e = CalibrationError::from(CalibrationErrorKind::NotEnoughMotion {
            sigma_m: 0.012,
            max_sigma_m: 0.003,
            pivoting_rad: 0.1,
        });
        assert!(e.to_string().contains("±12.0 mm"), "{e}");
    }
}
