//! The output CSV, one row per sample: free mode's poses, or instrument mode's (live, or
//! offline written as the poses come), with the pivot calibration reported on stderr.

use std::fmt::Write as _;
use std::io::Write;

use anyhow::{anyhow, bail};
use glam::DVec3;
use laptrace_core::free::{self, Algorithm, Settings};
use laptrace_core::instrument::{self, InstrumentSettings};
use laptrace_core::protocol::ProfileId;
use laptrace_core::Pass;

use super::sample_file::SampleFile;
use super::samples::RecordingInfo;
use super::time_step::TimeStep;
use crate::cmd::process::{ProcessAlgorithm, ProcessArgs, SensorKind};
use crate::cmd::progress;

/// The output header of free mode.
pub const FREE_HEADER: &str = "time_s,quat_w,quat_x,quat_y,quat_z,pos_x_m,pos_y_m,pos_z_m";
/// The columns instrument mode adds after [`FREE_HEADER`].
pub const INSTRUMENT_COLUMNS: &str = "tip_x_m,tip_y_m,tip_z_m,depth_m";

pub(super) fn free_csv(
    args: &ProcessArgs,
    store: &mut SampleFile,
    step: &TimeStep,
    w: &mut dyn Write,
) -> anyhow::Result<()> {
    let algorithm = match args.algorithm {
        ProcessAlgorithm::Laptrace => Algorithm::LapTrace,
        ProcessAlgorithm::Seed => Algorithm::Seed,
    };
    let (samples, times_s) = store.read_all()?;
    let tracking = progress::spinner(&format!("tracking {} samples (free mode)", samples.len()));
    let out = free::process_batch(
        &samples,
        step.median_s,
        args.mode,
        algorithm,
        &Settings::default(),
    );
    tracking.finish_and_clear();
    drop(samples);
    let mut row = String::with_capacity(200);
    writeln!(w, "{FREE_HEADER}")?;
    for (t_s, o) in times_s.iter().zip(&out) {
        row.clear();
        pose_columns(&mut row, *t_s, o.world_from_sensor, o.position_m);
        row.push('\n');
        w.write_all(row.as_bytes())?;
    }
    Ok(())
}

/// One instrument-mode CSV row.
fn instrument_row(row: &mut String, t_s: f64, p: &instrument::InstrumentPose) {
    row.clear();
    pose_columns(row, t_s, p.world_from_sensor, p.sensor_position_m);
    let _ = writeln!(
        row,
        ",{:.6},{:.6},{:.6},{:.6}",
        p.tip_m.x, p.tip_m.y, p.tip_m.z, p.depth_m
    );
}

pub(super) fn instrument_csv(
    args: &ProcessArgs,
    store: &mut SampleFile,
    info: &RecordingInfo,
    step: &TimeStep,
    name: &str,
    imu_calibration: Option<&laptrace_core::calibration::ImuCalibration>,
    w: &mut dyn Write,
) -> anyhow::Result<()> {
    let (Some(axis), Some(sensor_to_tip_m)) = (args.shaft_axis, args.sensor_to_tip_m) else {
        bail!("--instrument needs --shaft-axis AXIS and --sensor-to-tip-m L");
    };
    let profile = match args.sensor {
        Some(SensorKind::Analog) => ProfileId::SeedAnalog,
        Some(SensorKind::Mpu6050) => ProfileId::Mpu6050,
        None => info.profile.unwrap_or(ProfileId::SeedAnalog),
    };
    let mut settings = InstrumentSettings::new(axis, sensor_to_tip_m, profile);
    if let Some(cal) = imu_calibration {
        // The samples are corrected: the filter's scale and misalignment priors shrink.
        settings = settings.with_imu_calibration(cal);
    }
    // Core's message says what to change; on the command line, which flag that is.
    let explain = |e: instrument::CalibrationError| {
        let at = match &e {
            instrument::CalibrationError::NonFiniteSample { index } => {
                format!(" ({})", info.origin.name(*index))
            }
            instrument::CalibrationError::Failed(
                instrument::CalibrationErrorKind::ShaftAxisMismatch {
                    suggested: Some(axis),
                    ..
                },
            ) => format!(" (use --shaft-axis {axis})"),
            _ => String::new(),
        };
        anyhow!("{name}: instrument mode: {e}{at}")
    };
    let header = format!("{FREE_HEADER},{INSTRUMENT_COLUMNS}");
    let mut row = String::with_capacity(250);
    let n = store.len();
    let calibration = match args.mode {
        Pass::Live => {
            let (samples, times_s) = store.read_all()?;
            let tracking =
                progress::spinner(&format!("tracking {n} samples (instrument mode, live)"));
            let out = instrument::process_batch(&samples, step.median_s, &settings, Pass::Live)
                .map_err(explain)?;
            tracking.finish_and_clear();
            drop(samples);
            if out.samples.len() != n {
                bail!(
                    "internal error: {} poses for {n} samples",
                    out.samples.len()
                );
            }
            writeln!(w, "{header}")?;
            for (t_s, p) in times_s.iter().zip(&out.samples) {
                instrument_row(&mut row, *t_s, p);
                w.write_all(row.as_bytes())?;
            }
            out.calibration
        }
        Pass::Offline => {
            // The poses come in order, the times from the file in blocks beside them.
            let mut times = store.times_reader()?;
            writeln!(w, "{header}")?;
            // The offline pass reads the samples three times (forward, backward, forward).
            let tracking = progress::items(
                3 * n as u64,
                "tracking (instrument mode, offline: 3 sweeps)",
                "samples",
            );
            let mut source = progress::Ticking::new(store, tracking.clone());
            let calibration = instrument::process_offline(
                &mut source,
                step.median_s,
                &settings,
                instrument::default_segment_samples(n, step.median_s),
                |p| {
                    let t_s = times.time_of(p.index as usize)?;
                    instrument_row(&mut row, t_s, &p);
                    w.write_all(row.as_bytes())?;
                    Ok(())
                },
            )
            .map_err(|e| match e {
                instrument::StreamError::Tracker(e) => explain(e),
                instrument::StreamError::Io(e) => e,
            })?;
            tracking.finish_and_clear();
            calibration
        }
    };
    let c = &calibration;
    eprintln!(
        "pivot calibration: sensor to pivot {:.1} ± {:.1} mm, depth {:.1} mm, shaft {:.1}° off axis {}, \
         mean NIS {:.2}, {:.0}° of pivoting over {:.1} s (ended at {:.1} s)",
        c.sensor_to_pivot_m * 1e3,
        c.sensor_to_pivot_sigma_m * 1e3,
        c.depth_m * 1e3,
        c.shaft_misalignment_rad.to_degrees(),
        c.shaft_axis,
        c.mean_nis,
        c.pivoting_rad.to_degrees(),
        c.duration_s,
        c.ended_at_s
    );
    Ok(())
}

/// `time_s` (µs), the quaternion (1e-9, far below any tracker's error) and a position (µm).
fn pose_columns(csv: &mut String, t_s: f64, q: glam::DQuat, p_m: DVec3) {
    // Scalar first, w ≥ 0 (q and −q are the same rotation).
    let q = if q.w < 0.0 { -q } else { q };
    let _ = write!(
        csv,
        "{t_s:.6},{:.9},{:.9},{:.9},{:.9},{:.6},{:.6},{:.6}",
        q.w, q.x, q.y, q.z, p_m.x, p_m.y, p_m.z
    );
}
