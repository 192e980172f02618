//! A whole recording at once: the entry point of `laptrace process --instrument`.
//!
//! ```ignore
//! use laptrace_core::instrument::{process_batch, InstrumentSettings, Mode, ShaftAxis};
//! let settings = InstrumentSettings::new(ShaftAxis::PosX, 0.40, ProfileId::SeedAnalog);
//! let out = process_batch(&samples, 1e-3, &settings, Mode::Offline)?;
//! for (s, pose) in samples.iter().zip(&out.samples) {
//!     // CSV row: time_s, quat_w..z and pos_x_m..z (free-mode columns, the sensor's
//!     // pose), then tip_x_m, tip_y_m, tip_z_m, depth_m.
//! }
//! ```

use super::calibration::{Calibration, CalibrationError, CalibrationStatus};
use super::filter::N;
use super::smoother::{OutputSmoother, StepRecord};
use super::tracker::{validate, Core, InstrumentPose, InstrumentTracker};
use super::{InstrumentSettings, ShaftAxis};
use crate::profile::ImuSample;

/// Causal, or the whole recording at once.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    /// What the live view shows: the filter with its fixed-lag smoother
    /// ([`InstrumentSettings::live_lag_s`]); each pose uses samples at most that far ahead.
    Live,
    /// Rauch-Tung-Striebel smoothed over the whole recording: more accurate.
    #[default]
    Offline,
}

/// A processed recording.
#[derive(Debug, Clone, PartialEq)]
pub struct InstrumentOutput {
    /// The pivot calibration.
    pub calibration: Calibration,
    /// One pose per input sample, in input order (`samples[i].index == i`). Samples before
    /// the initial rest was found have `tracking == false`.
    pub samples: Vec<InstrumentPose>,
}

/// Tracks a whole recording in instrument mode.
///
/// `samples` in SI units (sensor frame), `dt_s` apart. The recording must start with the
/// instrument still in its port (the initial rest, [`super::RestSettings::initial_rest_s`]),
/// then a few seconds of pivoting about the port (the calibration), then the task.
///
/// Errors: invalid settings or non-finite samples; no initial rest; a recording that ends
/// before its calibration; a calibration that failed (not enough pivoting, a shaft axis
/// that does not fit — with the axis that does, when one does — or a depth outside the
/// instrument's range). Never panics.
pub fn process_batch(
    samples: &[ImuSample],
    dt_s: f64,
    settings: &InstrumentSettings,
    mode: Mode,
) -> Result<InstrumentOutput, CalibrationError> {
    validate(settings, dt_s)?;
    if let Some(index) = samples
        .iter()
        .position(|s| !(s.acc_m_s2.is_finite() && s.gyr_rad_s.is_finite()))
    {
        return Err(CalibrationError::NonFiniteSample { index });
    }
    let (poses, status, phase) = match mode {
        Mode::Live => live(samples, dt_s, settings)?,
        Mode::Offline => offline(samples, dt_s, settings),
    };
    let calibration = match status {
        CalibrationStatus::Calibrated(c) => c,
        CalibrationStatus::Pending => return Err(CalibrationError::Incomplete { phase }),
        CalibrationStatus::Failed(kind) => {
            let mut e = CalibrationError::from(kind);
            if let CalibrationError::ShaftAxisMismatch {
                suggested: suggested @ None,
                ..
            } = &mut e
            {
                *suggested = axis_that_fits(samples, dt_s, settings);
            }
            return Err(e);
        }
    };
    let mut out = Vec::with_capacity(samples.len());
    // Offline, the RTS-smoothed depth has no correction steps to hide: only the orientation
    // is smoothed (the live tracker smooths both itself).
    let mut smoother = OutputSmoother::new(
        0.0,
        settings.orientation_smoothing_s,
        settings.rest_smoothing_s,
        dt_s,
    );
    let mut smoothed = |p| out.push(p);
    for (i, pose) in poses.into_iter().enumerate() {
        // Every input comes out exactly once; a gap would be a bug, reported not hidden.
        match pose {
            Some(p) if mode == Mode::Offline => smoother.push(p, &mut smoothed),
            Some(p) => smoothed(p),
            None => {
                return Err(CalibrationError::InvalidSettings(format!(
                    "internal error: sample {i} was not tracked"
                )))
            }
        }
    }
    smoother.finish(&mut smoothed);
    Ok(InstrumentOutput {
        calibration,
        samples: out,
    })
}

type Poses = Vec<Option<InstrumentPose>>;

fn live(
    samples: &[ImuSample],
    dt_s: f64,
    settings: &InstrumentSettings,
) -> Result<(Poses, CalibrationStatus, &'static str), CalibrationError> {
    let mut poses: Poses = vec![None; samples.len()];
    let mut put = |p: InstrumentPose| {
        if let Some(slot) = poses.get_mut(p.index as usize) {
            *slot = Some(p);
        }
    };
    let mut tracker = InstrumentTracker::new(*settings, dt_s)?;
    for s in samples {
        tracker.push(s, dt_s, &mut put);
    }
    tracker.finish(&mut put);
    let status = tracker.calibration();
    Ok((
        poses,
        status,
        "during the initial rest or the pivot calibration",
    ))
}

/// Samples between checkpoints of the offline smoother, seconds.
const CHECKPOINT_S: f64 = 2.0;

fn offline(
    samples: &[ImuSample],
    dt_s: f64,
    settings: &InstrumentSettings,
) -> (Poses, CalibrationStatus, &'static str) {
    let chunk = ((CHECKPOINT_S / dt_s).round() as usize).max(1);
    // Forward: the filter, keeping only a copy of its state every chunk.
    let mut core = Core::new(settings, dt_s);
    core.set_smoothing(false);
    let mut checkpoints: Vec<(usize, Core)> = Vec::with_capacity(samples.len() / chunk + 1);
    for (i, s) in samples.iter().enumerate() {
        if i % chunk == 0 {
            checkpoints.push((i, core.clone()));
        }
        core.push(settings, s, dt_s, &mut |_| {});
    }
    let mut end_core = core;
    end_core.finish(settings, &mut |_| {});
    let status = end_core.status();
    let phase = end_core.phase_name();
    let shaft = *end_core.shaft();

    // Backward: chunk by chunk from the end, the filter re-run from its checkpoint to
    // regenerate the chunk's step records, then the RTS recursion through them.
    let mut poses: Poses = vec![None; samples.len()];
    let mut e = [0.0; N];
    let mut records: Vec<StepRecord> = Vec::new();
    for c in (0..checkpoints.len()).rev() {
        let start = checkpoints[c].0;
        let end = checkpoints.get(c + 1).map_or(samples.len(), |next| next.0);
        let mut core = checkpoints[c].1.clone();
        core.set_smoothing(true);
        records.clear();
        for s in &samples[start..end] {
            core.push(settings, s, dt_s, &mut |r| records.push(r));
        }
        if end == samples.len() {
            core.finish(settings, &mut |r| records.push(r));
        }
        for r in records.iter().rev() {
            let (start_e, end_e) = r.back(&e);
            r.emit(&shaft, &start_e, &end_e, &mut |p| {
                if let Some(slot) = poses.get_mut(p.index as usize) {
                    *slot = Some(p);
                }
            });
            e = start_e;
        }
    }
    (poses, status, phase)
}

/// The shaft axis whose calibration fits best, if any calibrates (only the recording up
/// to the end of the calibration is re-run).
fn axis_that_fits(
    samples: &[ImuSample],
    dt_s: f64,
    settings: &InstrumentSettings,
) -> Option<ShaftAxis> {
    let mut best: Option<(f64, ShaftAxis)> = None;
    for axis in ShaftAxis::ALL {
        if axis == settings.geometry.shaft_axis {
            continue;
        }
        let mut s = *settings;
        s.geometry.shaft_axis = axis;
        let mut core = Core::new(&s, dt_s);
        core.set_smoothing(false);
        for sample in samples {
            core.push(&s, sample, dt_s, &mut |_| {});
            if core.status() != CalibrationStatus::Pending {
                break;
            }
        }
        if let CalibrationStatus::Calibrated(c) = core.status() {
            if best.is_none_or(|(nis, _)| c.mean_nis < nis) {
                best = Some((c.mean_nis, axis));
            }
        }
    }
    best.map(|(_, axis)| axis)
}
