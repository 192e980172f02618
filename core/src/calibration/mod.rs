//! Multi-position IMU calibration without equipment, after Tedaldi, Pretto and Menegatti,
//! "A robust and easy to implement method for IMU calibration without external
//! equipments", ICRA 2014 (the method of the `imu_tk` library): put the sensor down for
//! an initial still period, then hold it still in a dozen or more orientations spread
//! over the sphere, turning it by hand between them. Gravity's magnitude calibrates the
//! accelerometer (scale, misalignment, bias); the accelerometer's gravity directions
//! before and after each turn calibrate the gyro (scale and misalignment; bias from the
//! initial still period), in the accelerometer's orthogonalised frame.
//!
//! | file | job |
//! | --- | --- |
//! | `mod.rs` | the result ([`ImuCalibration`], serde JSON), its errors, settings and [`calibrate`] |
//! | `static_detector.rs` | the paper's static detector (§III-A) |
//! | `acc_fit.rs` | the accelerometer fit (eq. 6-10) |
//! | `gyr_fit.rs` | the gyroscope fit (eq. 11-16) |
//! | `poses.rs` | whether the poses cover the sphere (distinct, scatter, both signs per axis) |
//! | `progress.rs` | [`CalibrationProgress`]: what a guided procedure tells the user, sample by sample |
//! | `lm.rs` | a small Levenberg-Marquardt solver |
//!
//! Applied to a sample, the calibration gives specific force and angular rate in the
//! accelerometer's orthogonalised frame (x along the accelerometer's x axis, y in its xy
//! plane), which differs from the raw sensor frame by the accelerometer's misalignment,
//! a fraction of a degree.

mod acc_fit;
mod gyr_fit;
mod lm;
mod poses;
mod progress;
mod static_detector;

use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

pub use progress::{Advice, CalibrationProgress, ProgressReport};

use crate::profile::ImuSample;
use crate::protocol::ProfileId;
use static_detector::Interval;

/// Version of the [`ImuCalibration`] file format; a reader refuses others.
pub const FORMAT_VERSION: u32 = 1;

/// `M` from its rows (glam's constructors take columns).
fn from_rows(rows: [[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(&rows).transpose()
}

/// The accelerometer's calibration: `a_O = Tᵃ Kᵃ (a_S + bᵃ)` (paper eq. 6-8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AccelerometerCalibration {
    /// The below-diagonal terms of the unit lower-triangular `Tᵃ`: rows 1-2,
    /// `[T₁₀, T₂₀, T₂₁]` (the paper's −α_yz, α_zy, −α_zx in this frame's convention).
    pub misalignment: [f64; 3],
    /// `Kᵃ`'s diagonal (dimensionless; 1 for a perfect sensor, as the input is in SI).
    pub scale: [f64; 3],
    /// `bᵃ`, added to the raw reading, m/s² (minus the sensor's bias).
    pub bias_m_s2: [f64; 3],
}

impl AccelerometerCalibration {
    /// No correction.
    pub const IDENTITY: Self = Self {
        misalignment: [0.0; 3],
        scale: [1.0; 3],
        bias_m_s2: [0.0; 3],
    };

    fn from_params(p: &[f64; 9]) -> Self {
        Self {
            misalignment: [p[0], p[1], p[2]],
            scale: [p[3], p[4], p[5]],
            bias_m_s2: [p[6], p[7], p[8]],
        }
    }

    fn params(&self) -> [f64; 9] {
        let (m, s, b) = (self.misalignment, self.scale, self.bias_m_s2);
        [m[0], m[1], m[2], s[0], s[1], s[2], b[0], b[1], b[2]]
    }

    /// `Tᵃ Kᵃ`.
    pub fn matrix(&self) -> DMat3 {
        let m = self.misalignment;
        from_rows([[1.0, 0.0, 0.0], [m[0], 1.0, 0.0], [m[1], m[2], 1.0]])
            * DMat3::from_diagonal(DVec3::from_array(self.scale))
    }

    /// Calibrated specific force, m/s², accelerometer orthogonal frame.
    pub fn apply(&self, acc_m_s2: DVec3) -> DVec3 {
        self.matrix() * (acc_m_s2 + DVec3::from_array(self.bias_m_s2))
    }
}

/// The gyroscope's calibration: `ω_O = Tᵍ Kᵍ (ω_S + bᵍ)` (paper eq. 11-13).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GyroscopeCalibration {
    /// The off-diagonal terms of the unit-diagonal `Tᵍ`, row by row:
    /// `[T₀₁, T₀₂, T₁₀, T₁₂, T₂₀, T₂₁]`.
    pub misalignment: [f64; 6],
    /// `Kᵍ`'s diagonal (dimensionless).
    pub scale: [f64; 3],
    /// `bᵍ`, added to the raw reading, rad/s (minus the bias in the initial still period;
    /// it drifts and changes at every power-up, so a tracker keeps estimating it).
    pub bias_rad_s: [f64; 3],
}

impl GyroscopeCalibration {
    /// No correction.
    pub const IDENTITY: Self = Self {
        misalignment: [0.0; 6],
        scale: [1.0; 3],
        bias_rad_s: [0.0; 3],
    };

    fn from_params(p: &[f64; 9], bias_rad_s: DVec3) -> Self {
        Self {
            misalignment: [p[0], p[1], p[2], p[3], p[4], p[5]],
            scale: [p[6], p[7], p[8]],
            bias_rad_s: bias_rad_s.to_array(),
        }
    }

    fn params(&self) -> [f64; 9] {
        let (m, s) = (self.misalignment, self.scale);
        [m[0], m[1], m[2], m[3], m[4], m[5], s[0], s[1], s[2]]
    }

    /// `Tᵍ Kᵍ`.
    pub fn matrix(&self) -> DMat3 {
        let m = self.misalignment;
        from_rows([[1.0, m[0], m[1]], [m[2], 1.0, m[3]], [m[4], m[5], 1.0]])
            * DMat3::from_diagonal(DVec3::from_array(self.scale))
    }

    /// Calibrated angular rate, rad/s, accelerometer orthogonal frame.
    pub fn apply(&self, gyr_rad_s: DVec3) -> DVec3 {
        self.matrix() * (gyr_rad_s + DVec3::from_array(self.bias_rad_s))
    }
}

/// Which device a calibration was made for (from the protocol's Info message).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct DeviceIdentity {
    /// The sensor profile the samples were converted with; a calibration only applies to
    /// samples converted the same way.
    pub profile: ProfileId,
    /// The device id on its board (`None` for a recording without one, e.g. a CSV).
    pub device_id: Option<u8>,
    /// Free text: which instrument, board serial, who calibrated it when.
    pub label: String,
}

/// How well the fits match the data.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Residuals {
    /// RMS over the poses of `|a_O| − g`, m/s².
    pub acc_rms_m_s2: f64,
    /// Largest `||a_O| − g|`, m/s².
    pub acc_max_m_s2: f64,
    /// RMS over the turns of `|u_a − u_g|` (≈ the angle between the gravity direction the
    /// gyro predicts and the accelerometer's, radians).
    pub gyr_rms_rad: f64,
    /// Largest `|u_a − u_g|`, radians.
    pub gyr_max_rad: f64,
}

/// One standard deviation of what the calibration estimated (the fits' covariance,
/// `(JᵀJ)⁻¹·σ²_residual`, largest over the axes): what a tracker should still allow
/// for. 1.0 where the fit gave no covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Uncertainty {
    /// Accelerometer scale (fraction).
    pub acc_scale: f64,
    /// Accelerometer misalignment (fraction, per term).
    pub acc_misalignment: f64,
    /// Accelerometer bias, m/s².
    pub acc_bias_m_s2: f64,
    /// Gyro scale (fraction).
    pub gyr_scale: f64,
    /// Gyro misalignment (fraction, per term).
    pub gyr_misalignment: f64,
    /// Gyro bias (from the initial still period's noise), rad/s.
    pub gyr_bias_rad_s: f64,
}

/// A device's IMU calibration: what `laptrace calibrate` writes (JSON) and what a tracker
/// applies to every sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ImuCalibration {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// The device it was made for.
    pub device: DeviceIdentity,
    /// The accelerometer's correction.
    pub accelerometer: AccelerometerCalibration,
    /// The gyro's correction.
    pub gyroscope: GyroscopeCalibration,
    /// The fits' residuals.
    pub residuals: Residuals,
    /// What is left uncertain.
    pub uncertainty: Uncertainty,
    /// Still poses the fits used (the initial still period is the first).
    pub poses_used: usize,
    /// Of them, orientations at least [`ImuCalibrationSettings::distinct_angle_rad`] apart.
    pub distinct_orientations: usize,
    /// The static detector's threshold that fitted best, in multiples of the initial
    /// still period's variance.
    pub threshold_multiplier: f64,
    /// Local gravity assumed, m/s².
    pub gravity_m_s2: f64,
}

impl ImuCalibration {
    /// The sample in the accelerometer's orthogonal frame, corrected.
    pub fn apply(&self, sample: &ImuSample) -> ImuSample {
        ImuSample {
            acc_m_s2: self.accelerometer.apply(sample.acc_m_s2),
            gyr_rad_s: self.gyroscope.apply(sample.gyr_rad_s),
        }
    }
}

/// Settings of [`calibrate`], with units. The defaults suit a hand-held procedure of a
/// 10 s initial still period and 2-4 s poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuCalibrationSettings {
    /// Length of the initial still period, seconds (the paper's `T_init`; `imu_tk`'s
    /// example uses 30 s, 10 s already fixes the gyro bias to ~0.02 °/s here).
    pub initial_still_s: f64,
    /// Width of the static detector's centred variance window, seconds.
    pub variance_window_s: f64,
    /// Shortest still interval kept as a pose, seconds.
    pub min_pose_s: f64,
    /// The detector's threshold is swept over `k·σ²_init` for `k = 2 ..= this` (as
    /// `imu_tk` does), keeping the `k` with the smallest mean squared accelerometer residual.
    pub max_threshold_multiplier: u32,
    /// Local gravity, m/s².
    pub gravity_m_s2: f64,
    /// Fewest distinct poses: 12, three more than the accelerometer's nine unknowns (the
    /// least that determines them), so the residual can tell a good fit from a bad one
    /// (`imu_tk`'s default minimum of static intervals is also 12).
    pub min_poses: usize,
    /// Poses whose gravity directions are closer than this count as one orientation,
    /// radians.
    pub distinct_angle_rad: f64,
    /// Least smallest eigenvalue of the scatter of the poses' gravity directions (⅓ when
    /// evenly spread; 0 when all poses were reached by turning about one axis).
    pub min_scatter_eigenvalue: f64,
    /// Every sensor axis must have been within this angle of up and of down, radians.
    pub half_axis_max_angle_rad: f64,
    /// Largest RMS of the accelerometer over the initial still period, m/s².
    pub max_initial_acc_std_m_s2: f64,
    /// Largest RMS of the gyro over the initial still period, rad/s.
    pub max_initial_gyr_std_rad_s: f64,
    /// A still pose's gyro rate (mean over the variance window, initial bias removed) stays
    /// below this, rad/s (besides the paper's accelerometer variance test).
    pub max_pose_rate_rad_s: f64,
    /// A pose counts as held (still or not) while the gyro's mean rate over the variance
    /// window stays below this, rad/s (tells motion during the poses from missing poses).
    pub hold_max_rate_rad_s: f64,
    /// Largest accepted accelerometer residual, RMS, m/s² (10 mg: an ADXL335's
    /// non-linearity, ±0.3 % of 3 g, plus margin).
    pub max_acc_residual_m_s2: f64,
    /// Largest accepted gyro residual, RMS, radians (~1.1°).
    pub max_gyr_residual_rad: f64,
}

impl Default for ImuCalibrationSettings {
    fn default() -> Self {
        Self {
            initial_still_s: 10.0,
            variance_window_s: 0.5,
            min_pose_s: 1.0,
            max_threshold_multiplier: 10,
            gravity_m_s2: crate::STANDARD_GRAVITY_M_S2,
            min_poses: 12,
            distinct_angle_rad: 20f64.to_radians(),
            min_scatter_eigenvalue: 0.1,
            half_axis_max_angle_rad: 60f64.to_radians(),
            max_initial_acc_std_m_s2: 0.3,
            max_initial_gyr_std_rad_s: 3f64.to_radians(),
            max_pose_rate_rad_s: 2f64.to_radians(),
            hold_max_rate_rad_s: 30f64.to_radians(),
            max_acc_residual_m_s2: 0.1,
            max_gyr_residual_rad: 0.02,
        }
    }
}

/// Why a recording does not calibrate, each with what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ImuCalibrationError {
    /// Settings or sample period out of range.
    #[error("invalid calibration settings: {0}")]
    InvalidSettings(&'static str),
    /// A sample is NaN or infinite.
    #[error("sample {index} is not finite: the recording is corrupt there")]
    NonFiniteSample {
        /// Its index.
        index: usize,
    },
    /// Not even the initial still period.
    #[error("the recording is {got_s:.1} s long; it needs the {need_s:.0} s initial still period and then the poses: record the whole procedure")]
    TooShort {
        /// Its length, seconds.
        got_s: f64,
        /// The initial still period, seconds.
        need_s: f64,
    },
    /// The sensor moved during the initial still period.
    #[error("the sensor moved during the first {initial_s:.0} s (accelerometer RMS {acc_std_m_s2:.3} m/s², gyro RMS {gyr_std_deg_s:.2} °/s): put it down on a table and leave it alone for the first {initial_s:.0} s")]
    InitialPeriodNotStill {
        /// The initial still period, seconds.
        initial_s: f64,
        /// The accelerometer's RMS over it, m/s².
        acc_std_m_s2: f64,
        /// The gyro's RMS over it, °/s.
        gyr_std_deg_s: f64,
    },
    /// Too few still poses, however the detector's threshold is set.
    #[error("only {found} distinct still poses found (at least {need} needed): hold each of at least {need} orientations still for 2 s, turning the sensor to a new orientation between them")]
    TooFewPoses {
        /// Distinct still poses found (best threshold).
        found: usize,
        /// The minimum.
        need: usize,
    },
    /// Enough poses held, but the sensor was moving during them.
    #[error("{held} poses were held but only {still} were still: the sensor moved during the poses; rest your forearm on the table and hold each pose still for 2 s")]
    MotionDuringPoses {
        /// Poses where the sensor was held (turning slowly or not at all).
        held: usize,
        /// Of them, still enough for the static detector.
        still: usize,
    },
    /// The poses' gravity directions lie near a plane (all poses about one axis).
    #[error("the poses are not spread over the sphere (smallest scatter eigenvalue {eigenvalue:.3}, at least {need:.2} needed; they were reached by turning about the {axis} axis): add poses with the {axis} axis pointing up and down")]
    PosesNotSpread {
        /// Smallest eigenvalue of the scatter of the gravity directions.
        eigenvalue: f64,
        /// The minimum.
        need: f64,
        /// The sensor axis nearest the missing direction.
        axis: &'static str,
    },
    /// Some half-axis was never pointed up.
    #[error("no pose had the {missing} axis pointing up (within {max_angle_deg:.0}°): add poses with the {missing} axis up")]
    AxisNotCovered {
        /// The half-axes (`+x`, `-z`, …) missing, comma-separated.
        missing: String,
        /// The angle allowed, degrees.
        max_angle_deg: f64,
    },
    /// A fit did not converge.
    #[error("the {which} fit did not converge in {iterations} iterations: repeat the procedure, holding each pose still for 2 s and turning smoothly between poses")]
    NotConverged {
        /// `"accelerometer"` or `"gyroscope"`.
        which: &'static str,
        /// Iterations used.
        iterations: usize,
    },
    /// The accelerometer fit leaves too large a residual.
    #[error("the accelerometer fit's residual is {rms_m_s2:.3} m/s² RMS (at most {max_m_s2:.3}): the poses were not still or the sensor is damaged; repeat, holding each pose still for 2 s")]
    AccResidualTooLarge {
        /// The residual, m/s² RMS.
        rms_m_s2: f64,
        /// The limit.
        max_m_s2: f64,
    },
    /// The gyro fit leaves too large a residual.
    #[error("the gyroscope fit's residual is {rms_deg:.2}° RMS (at most {max_deg:.2}°): a turn was too fast for the gyro's range, the sensor moved during the poses or the recording has gaps; repeat, holding each pose still for 2 s and turning smoothly (1-3 s per turn)")]
    GyrResidualTooLarge {
        /// The residual, degrees RMS.
        rms_deg: f64,
        /// The limit, degrees.
        max_deg: f64,
    },
}

fn validate(s: &ImuCalibrationSettings, dt_s: f64) -> Result<(), ImuCalibrationError> {
    let positive = [
        dt_s,
        s.initial_still_s,
        s.variance_window_s,
        s.min_pose_s,
        s.gravity_m_s2,
        s.distinct_angle_rad,
        s.half_axis_max_angle_rad,
        s.max_initial_acc_std_m_s2,
        s.max_initial_gyr_std_rad_s,
        s.hold_max_rate_rad_s,
        s.max_pose_rate_rad_s,
        s.max_acc_residual_m_s2,
        s.max_gyr_residual_rad,
    ];
    if positive.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return Err(ImuCalibrationError::InvalidSettings(
            "the sample period, times, gravity, angles and limits must be positive",
        ));
    }
    if s.max_threshold_multiplier < 2 || s.min_poses < 10 {
        return Err(ImuCalibrationError::InvalidSettings(
            "the threshold sweep must reach at least 2 and at least 10 poses are needed (9 unknowns)",
        ));
    }
    Ok(())
}

/// One threshold's poses and accelerometer fit.
struct Candidate {
    multiplier: f64,
    intervals: Vec<Interval>,
    means: Vec<DVec3>,
    fit: lm::LmResult<9>,
    /// The calibration `fit` gives.
    acc: AccelerometerCalibration,
    mean_sq: f64,
}

/// Calibrates the IMU from a recording of the procedure: `samples` in SI units, sensor
/// frame, `dt_s` apart, starting with the initial still period. `device` is stored in the
/// result. Never panics.
pub fn calibrate(
    samples: &[ImuSample],
    dt_s: f64,
    settings: &ImuCalibrationSettings,
    device: DeviceIdentity,
) -> Result<ImuCalibration, ImuCalibrationError> {
    validate(settings, dt_s)?;
    if let Some(index) = samples
        .iter()
        .position(|s| !(s.acc_m_s2.is_finite() && s.gyr_rad_s.is_finite()))
    {
        return Err(ImuCalibrationError::NonFiniteSample { index });
    }
    let n_init = (settings.initial_still_s / dt_s).round() as usize;
    let min_len = ((settings.min_pose_s / dt_s).round() as usize).max(2);
    if n_init < 2 || samples.len() < n_init + min_len {
        return Err(ImuCalibrationError::TooShort {
            got_s: samples.len() as f64 * dt_s,
            need_s: settings.initial_still_s,
        });
    }
    let init = &samples[..n_init];
    let acc0 = static_detector::moments(init.iter().map(|s| s.acc_m_s2));
    let gyr0 = static_detector::moments(init.iter().map(|s| s.gyr_rad_s));
    let acc_std = acc0.variance.element_sum().sqrt();
    let gyr_std = gyr0.variance.element_sum().sqrt();
    if acc_std > settings.max_initial_acc_std_m_s2 || gyr_std > settings.max_initial_gyr_std_rad_s {
        return Err(ImuCalibrationError::InitialPeriodNotStill {
            initial_s: settings.initial_still_s,
            acc_std_m_s2: acc_std,
            gyr_std_deg_s: gyr_std.to_degrees(),
        });
    }
    let gyr_bias = gyr0.mean;
    let half_window = ((settings.variance_window_s / dt_s / 2.0).round() as usize).max(1);
    let variance = static_detector::windowed_variance(samples, half_window);
    let rate = static_detector::windowed_rate(samples, gyr_bias, half_window);
    // The paper's detector uses the accelerometer alone; a still pose must also not turn
    // (the slow ends of a minimum-jerk turn pass the variance test at the larger
    // thresholds and would bias both the pose's mean and the integration).
    let still_variance: Vec<f64> = variance
        .iter()
        .zip(&rate)
        .map(|(&v, &r)| {
            if r < settings.max_pose_rate_rad_s {
                v
            } else {
                f64::INFINITY
            }
        })
        .collect();
    // σ²_init as the detector measures it (the windowed variance over the initial still
    // period, its median: robust to its ends), floored so a perfectly quantised input still
    // has a threshold.
    let inner = if n_init > 2 * half_window + 1 {
        half_window..n_init - half_window
    } else {
        0..n_init
    };
    let mut init_var = variance[inner].to_vec();
    init_var.sort_by(f64::total_cmp);
    let sigma2_init = init_var
        .get(init_var.len() / 2)
        .copied()
        .unwrap_or(0.0)
        .max(1e-10);

    let mut best: Option<Candidate> = None;
    let mut most_distinct = 0;
    let mut spread_error = None;
    let mut not_converged = None;
    for k in 2..=settings.max_threshold_multiplier {
        let multiplier = f64::from(k);
        let intervals =
            static_detector::static_intervals(&still_variance, multiplier * sigma2_init, min_len);
        let means: Vec<DVec3> = intervals
            .iter()
            .map(|iv| {
                static_detector::moments(samples[iv.start..iv.end].iter().map(|s| s.acc_m_s2)).mean
            })
            .collect();
        let distinct = poses::distinct(&means, settings.distinct_angle_rad).len();
        most_distinct = most_distinct.max(distinct);
        if distinct < settings.min_poses {
            continue;
        }
        // Coverage is judged on the corrected directions: a zero-g offset of a large
        // fraction of g (an analog accelerometer on a mismatched supply) bends the raw
        // ones so far that a pose with an axis straight up reads tens of degrees off it.
        // A set that truly misses a direction still fails: either the fit cannot converge
        // (the raw test's message then says what is missing) or Levenberg-Marquardt's
        // damping keeps the parameters it cannot observe near their starting values, and
        // the corrected poses miss the same direction.
        let fit = acc_fit::fit(&means, settings.gravity_m_s2);
        if !fit.converged {
            match check_spread(&means, settings) {
                Err(e) => spread_error.get_or_insert(e),
                Ok(()) => not_converged.get_or_insert(ImuCalibrationError::NotConverged {
                    which: "accelerometer",
                    iterations: fit.iterations,
                }),
            };
            continue;
        }
        let acc = AccelerometerCalibration::from_params(&fit.params);
        let corrected: Vec<DVec3> = means.iter().map(|&m| acc.apply(m)).collect();
        if let Err(e) = check_spread(&corrected, settings) {
            spread_error.get_or_insert(e);
            continue;
        }
        let mean_sq = fit.cost / means.len() as f64;
        if best.as_ref().is_none_or(|b| mean_sq < b.mean_sq) {
            best = Some(Candidate {
                multiplier,
                intervals,
                means,
                fit,
                acc,
                mean_sq,
            });
        }
    }
    let Some(best) = best else {
        if let Some(e) = spread_error.or(not_converged) {
            return Err(e);
        }
        let held = static_detector::static_intervals(&rate, settings.hold_max_rate_rad_s, min_len);
        if held.len() >= settings.min_poses {
            return Err(ImuCalibrationError::MotionDuringPoses {
                held: held.len(),
                still: most_distinct,
            });
        }
        return Err(ImuCalibrationError::TooFewPoses {
            found: most_distinct,
            need: settings.min_poses,
        });
    };

    let acc = best.acc;
    let acc_errors = acc_fit::magnitude_errors(&acc, &best.means, settings.gravity_m_s2);
    let acc_rms = rms(&acc_errors);
    if acc_rms > settings.max_acc_residual_m_s2 {
        return Err(ImuCalibrationError::AccResidualTooLarge {
            rms_m_s2: acc_rms,
            max_m_s2: settings.max_acc_residual_m_s2,
        });
    }

    let turns: Vec<gyr_fit::Turn> = best
        .intervals
        .windows(2)
        .map(|iv| {
            let (before, after) = (iv[0], iv[1]);
            gyr_fit::Turn {
                up_before: gyr_fit::up_at(&acc, &samples[before.start..before.end], dt_s, true),
                up_after: gyr_fit::up_at(&acc, &samples[after.start..after.end], dt_s, false),
                gyr_rad_s: samples[before.end..after.start]
                    .iter()
                    .map(|s| s.gyr_rad_s - gyr_bias)
                    .collect(),
            }
        })
        .collect();
    let gfit = gyr_fit::fit(&turns, dt_s);
    if !gfit.converged {
        return Err(ImuCalibrationError::NotConverged {
            which: "gyroscope",
            iterations: gfit.iterations,
        });
    }
    let gyr_errors = gyr_fit::direction_errors(&gfit.params, &turns, dt_s);
    let gyr_rms = rms(&gyr_errors);
    if gyr_rms > settings.max_gyr_residual_rad {
        return Err(ImuCalibrationError::GyrResidualTooLarge {
            rms_deg: gyr_rms.to_degrees(),
            max_deg: settings.max_gyr_residual_rad.to_degrees(),
        });
    }
    let gyroscope = GyroscopeCalibration::from_params(&gfit.params, -gyr_bias);

    let max_of = |s: &[f64]| s.iter().copied().fold(0.0, f64::max);
    let acc_sig = best.fit.sigmas().unwrap_or([1.0; 9]);
    let gyr_sig = gfit.sigmas().unwrap_or([1.0; 9]);
    let uncertainty = Uncertainty {
        acc_misalignment: max_of(&acc_sig[0..3]),
        acc_scale: max_of(&acc_sig[3..6]),
        acc_bias_m_s2: max_of(&acc_sig[6..9]),
        gyr_misalignment: max_of(&gyr_sig[0..6]),
        gyr_scale: max_of(&gyr_sig[6..9]),
        gyr_bias_rad_s: (gyr0.variance.max_element() / n_init as f64).sqrt(),
    };
    Ok(ImuCalibration {
        format_version: FORMAT_VERSION,
        device,
        accelerometer: acc,
        gyroscope,
        residuals: Residuals {
            acc_rms_m_s2: acc_rms,
            acc_max_m_s2: acc_errors.iter().fold(0.0, |m, e| m.max(e.abs())),
            gyr_rms_rad: gyr_rms,
            gyr_max_rad: max_of(&gyr_errors),
        },
        uncertainty,
        poses_used: best.intervals.len(),
        distinct_orientations: poses::distinct(&best.means, settings.distinct_angle_rad).len(),
        threshold_multiplier: best.multiplier,
        gravity_m_s2: settings.gravity_m_s2,
    })
}

fn rms(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// The spread tests of [`poses`] on the poses' mean specific forces.
fn check_spread(
    means: &[DVec3],
    settings: &ImuCalibrationSettings,
) -> Result<(), ImuCalibrationError> {
    let (eig, v) = poses::scatter_eigen(means);
    if eig[0] < settings.min_scatter_eigenvalue {
        return Err(ImuCalibrationError::PosesNotSpread {
            eigenvalue: eig[0],
            need: settings.min_scatter_eigenvalue,
            axis: poses::axis_name(v),
        });
    }
    let missing = poses::missing_half_axes(means, settings.half_axis_max_angle_rad);
    if !missing.is_empty() {
        return Err(ImuCalibrationError::AxisNotCovered {
            missing: missing.join(", "),
            max_angle_deg: settings.half_axis_max_angle_rad.to_degrees(),
        });
    }
    Ok(())
}
