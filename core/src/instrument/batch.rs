//! A whole recording at once: the entry point of `laptrace process --instrument`.
//!
//! ```ignore
//! use laptrace_core::instrument::{process_batch, InstrumentSettings, ShaftAxis};
//! use laptrace_core::Pass;
//! let settings = InstrumentSettings::new(ShaftAxis::PosX, 0.40, ProfileId::SeedAnalog);
//! let out = process_batch(&samples, 1e-3, &settings, Pass::Offline)?;
//! for (s, pose) in samples.iter().zip(&out.samples) {
//!     // CSV row: time_s, quat_w..z and pos_x_m..z (free-mode columns, the sensor's
//!     // pose), then tip_x_m, tip_y_m, tip_z_m, depth_m.
//! }
//! ```
//!
//! Offline, [`process_batch`] collects what [`process_offline`] streams: the poses come
//! out in order, segment by segment, with memory bounded by the segment length (the
//! filter's checkpoints plus one segment of its steps, ~20 MB for an hour at 1 kHz), and
//! the samples are read through a [`SampleSource`], so a caller that streams the poses
//! (`laptrace process`) need hold neither the recording nor its output.

use std::convert::Infallible;
use std::ops::Range;

use super::filter::{ErrVec, N};
use super::pivot_calibration::{
    Calibration, CalibrationError, CalibrationErrorKind, CalibrationStatus,
};
use super::smoother::{OutputSmoother, StepRecord};
use super::tracker::{validate, Core, InstrumentPose, InstrumentTracker};
use super::{InstrumentSettings, ShaftAxis};
use crate::profile::ImuSample;
use crate::Pass;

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
    pass: Pass,
) -> Result<InstrumentOutput, CalibrationError> {
    if pass == Pass::Offline {
        let mut out = Vec::with_capacity(samples.len());
        let calibration = process_offline(
            &mut SliceSource(samples),
            dt_s,
            settings,
            default_segment_samples(samples.len(), dt_s),
            |p| {
                out.push(p);
                Ok(())
            },
        )
        .map_err(|e| match e {
            StreamError::Tracker(e) => e,
            StreamError::Io(never) => match never {},
        })?;
        return Ok(InstrumentOutput {
            calibration,
            samples: out,
        });
    }
    validate(settings, dt_s)?;
    if let Some(index) = samples
        .iter()
        .position(|s| !(s.acc_m_s2.is_finite() && s.gyr_rad_s.is_finite()))
    {
        return Err(CalibrationError::NonFiniteSample { index });
    }
    let (poses, status, phase) = live(samples, dt_s, settings)?;
    let calibration = match status {
        CalibrationStatus::Calibrated(c) => c,
        CalibrationStatus::Pending => return Err(CalibrationError::Incomplete { phase }),
        CalibrationStatus::Failed(kind) => {
            let mut e = CalibrationError::from(kind);
            if let CalibrationError::Failed(CalibrationErrorKind::ShaftAxisMismatch {
                suggested: suggested @ None,
                ..
            }) = &mut e
            {
                let mut buffer = Vec::with_capacity(default_segment_samples(0, dt_s));
                *suggested = axis_that_fits(&mut SliceSource(samples), dt_s, settings, &mut buffer)
                    .unwrap_or(None);
            }
            return Err(e);
        }
    };
    let mut out = Vec::with_capacity(samples.len());
    for (i, pose) in poses.into_iter().enumerate() {
        // Every input comes out exactly once; a gap would be a bug, reported not hidden.
        match pose {
            Some(p) => out.push(p),
            None => {
                return Err(CalibrationError::InvalidSettings(format!(
                    "internal error: sample {i} was not tracked"
                )))
            }
        }
    }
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

/// Random access to a recording's samples, for the offline pass's several sweeps (one
/// forward, then segment by segment backward, then forward again): an in-memory slice
/// ([`SliceSource`]) or anything that can read a range again, such as a file of samples, so
/// that the recording need not be held in memory.
pub trait SampleSource {
    /// Why a read failed ([`std::convert::Infallible`] for samples in memory).
    type Error;
    /// Number of samples.
    fn len(&self) -> usize;
    /// Whether there are none.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Replaces the contents of `out` with the samples of `range` (within `0..len()`), in
    /// order.
    fn read(&mut self, range: Range<usize>, out: &mut Vec<ImuSample>) -> Result<(), Self::Error>;
}

/// Samples in memory.
#[derive(Debug, Clone, Copy)]
pub struct SliceSource<'a>(pub &'a [ImuSample]);

impl SampleSource for SliceSource<'_> {
    type Error = Infallible;
    fn len(&self) -> usize {
        self.0.len()
    }
    fn read(&mut self, range: Range<usize>, out: &mut Vec<ImuSample>) -> Result<(), Infallible> {
        out.clear();
        out.extend_from_slice(&self.0[range]);
        Ok(())
    }
}

/// Why [`process_offline`] stopped.
#[derive(Debug, thiserror::Error)]
pub enum StreamError<E> {
    /// The tracker's own reason (settings, samples, calibration).
    #[error(transparent)]
    Tracker(#[from] CalibrationError),
    /// The source could not be read, or `on_pose` failed.
    #[error("{0}")]
    Io(E),
}

/// Samples per segment of the offline pass for `n` samples `dt_s` apart: `√(16·n)`, at
/// least 2 s. Memory is about `n / segment` checkpoints of the filter (~21 kB each: its
/// covariance and the rest detector's window) plus one segment of step records (~1.4 kB a
/// sample at 1 kHz and 100 Hz updates, mostly the smoother's two covariance-sized factors
/// per step), which this length balances: ~20 MB for an hour at 1 kHz.
pub fn default_segment_samples(n: usize, dt_s: f64) -> usize {
    let floor = (2.0 / dt_s).round().max(1.0) as usize;
    (((16 * n) as f64).sqrt().round() as usize).max(floor)
}

/// [`process_batch`]'s offline mode, streamed: every pose goes to `on_pose` in input order
/// (`index` 0, 1, …), exactly once, and only after the calibration succeeded (an error is
/// returned before any pose). Memory is bounded by the segment length
/// ([`default_segment_samples`]), not by the recording's.
///
/// The fixed-interval Rauch-Tung-Striebel smoother needs the filter's steps in reverse
/// order, the output wants them in forward order. Instead of storing every step (~1.3 kB a
/// sample), the pass checkpoints the filter (one-level checkpointing of the forward sweep
/// for a reverse sweep: Griewank & Walther, "Algorithm 799: revolve", ACM TOMS 26(1), 2000,
/// §2, with one snapshot per segment; Särkkä, "Bayesian Filtering and Smoothing", 2013,
/// §8.2, for the smoother):
///
/// 1. forward over the whole recording with the smoother's factors off, keeping a copy of
///    the pipeline every segment (the checkpoints);
/// 2. segment by segment from the end: the filter re-run from the segment's checkpoint to
///    regenerate its steps, the RTS recursion through them, keeping only the smoothed error
///    where each segment ends (28 numbers a segment);
/// 3. segment by segment from the start: the steps regenerated once more, the recursion
///    run through the segment from its stored end error, the poses emitted forwards and
///    through the output smoother.
///
/// A re-run from a checkpoint repeats the same arithmetic on the same state, so every step
/// and every pose is bit-identical to one uninterrupted pass; `segment_samples` changes
/// memory and time, never the output. The cost is one more filter pass than storing the
/// steps (three in all, the first without the smoother's factors).
pub fn process_offline<S: SampleSource>(
    source: &mut S,
    dt_s: f64,
    settings: &InstrumentSettings,
    segment_samples: usize,
    mut on_pose: impl FnMut(InstrumentPose) -> Result<(), S::Error>,
) -> Result<Calibration, StreamError<S::Error>> {
    validate(settings, dt_s)?;
    let n = source.len();
    let segment = segment_samples.max(1);
    let mut buffer = Vec::with_capacity(segment.min(n));

    // 1. Forward: the filter, keeping only a copy of its state every segment.
    let mut core = Core::new(settings, dt_s);
    core.set_smoothing(false);
    let mut checkpoints: Vec<Core> = Vec::with_capacity(n.div_ceil(segment));
    for start in (0..n).step_by(segment) {
        let end = (start + segment).min(n);
        source
            .read(start..end, &mut buffer)
            .map_err(StreamError::Io)?;
        if let Some(i) = buffer
            .iter()
            .position(|s| !(s.acc_m_s2.is_finite() && s.gyr_rad_s.is_finite()))
        {
            return Err(CalibrationError::NonFiniteSample { index: start + i }.into());
        }
        checkpoints.push(core.clone());
        for s in &buffer {
            core.push(settings, s, dt_s, &mut |_| {});
        }
    }
    core.finish(settings, &mut |_| {});
    let calibration = match core.status() {
        CalibrationStatus::Calibrated(c) => c,
        CalibrationStatus::Pending => {
            return Err(CalibrationError::Incomplete {
                phase: core.phase_name(),
            }
            .into())
        }
        CalibrationStatus::Failed(kind) => {
            let mut e = CalibrationError::from(kind);
            if let CalibrationError::Failed(CalibrationErrorKind::ShaftAxisMismatch {
                suggested: suggested @ None,
                ..
            }) = &mut e
            {
                *suggested = axis_that_fits(source, dt_s, settings, &mut buffer)?;
            }
            return Err(e.into());
        }
    };
    let shaft = *core.shaft();
    drop(core);

    // The steps of segment `c`, regenerated from its checkpoint (the last segment's include
    // those of the end of the recording).
    let mut regenerate = |c: usize,
                          checkpoint: &Core,
                          keep_samples: bool,
                          buffer: &mut Vec<ImuSample>,
                          records: &mut Vec<StepRecord>|
     -> Result<(), S::Error> {
        let start = c * segment;
        let end = (start + segment).min(n);
        source.read(start..end, buffer)?;
        let mut core = checkpoint.clone();
        core.set_smoothing(true);
        records.clear();
        let mut put = |mut r: StepRecord| {
            if !keep_samples {
                r.samples = Vec::new();
            }
            records.push(r);
        };
        for s in buffer.iter() {
            core.push(settings, s, dt_s, &mut put);
        }
        if end == n {
            core.finish(settings, &mut put);
        }
        Ok(())
    };

    // 2. Backward: the smoothed error where each segment ends.
    let mut records: Vec<StepRecord> = Vec::new();
    let mut end_errors: Vec<ErrVec> = vec![[0.0; N]; checkpoints.len()];
    let mut e = [0.0; N];
    for c in (0..checkpoints.len()).rev() {
        end_errors[c] = e;
        regenerate(c, &checkpoints[c], false, &mut buffer, &mut records)
            .map_err(StreamError::Io)?;
        for r in records.iter().rev() {
            e = r.back(&e).0;
        }
    }

    // 3. Forward again: the poses, in order, through the output smoother. Offline, the
    // RTS-smoothed depth has no correction steps to hide: only the orientation is smoothed
    // (the live tracker smooths both itself).
    let mut smoother = OutputSmoother::new(
        0.0,
        settings.orientation_smoothing_s,
        settings.rest_smoothing_s,
        dt_s,
    );
    // The first error of `on_pose` (the poses after it are dropped, then it is returned).
    let mut failed: Option<S::Error> = None;
    let mut emit = |p: InstrumentPose, failed: &mut Option<S::Error>| {
        if failed.is_none() {
            if let Err(e) = on_pose(p) {
                *failed = Some(e);
            }
        }
    };
    let mut next: u64 = 0;
    let mut out_of_order: Option<(u64, u64)> = None;
    let mut errors: Vec<(ErrVec, ErrVec)> = Vec::new();
    for c in 0..checkpoints.len() {
        let checkpoint = std::mem::replace(&mut checkpoints[c], Core::new(settings, dt_s));
        regenerate(c, &checkpoint, true, &mut buffer, &mut records).map_err(StreamError::Io)?;
        drop(checkpoint);
        errors.clear();
        let mut e = end_errors[c];
        for r in records.iter().rev() {
            let (start_e, end_e) = r.back(&e);
            errors.push((start_e, end_e));
            e = start_e;
        }
        for (r, (start_e, end_e)) in records.iter().zip(errors.iter().rev()) {
            r.emit(&shaft, start_e, end_e, &mut |p| {
                // Every input comes out exactly once, in order; anything else would be a
                // bug, reported not hidden.
                if p.index != next && out_of_order.is_none() {
                    out_of_order = Some((next, p.index));
                }
                next += 1;
                smoother.push(p, &mut |q| emit(q, &mut failed));
            });
        }
        if let Some((expected, got)) = out_of_order {
            return Err(CalibrationError::InvalidSettings(format!(
                "internal error: pose of sample {got} where sample {expected} was due"
            ))
            .into());
        }
        if let Some(e) = failed.take() {
            return Err(StreamError::Io(e));
        }
    }
    if next != n as u64 {
        return Err(CalibrationError::InvalidSettings(format!(
            "internal error: {next} poses for {n} samples"
        ))
        .into());
    }
    smoother.finish(&mut |q| emit(q, &mut failed));
    match failed {
        Some(e) => Err(StreamError::Io(e)),
        None => Ok(calibration),
    }
}

/// The shaft axis whose calibration fits best, if any calibrates (only the recording up
/// to the end of the calibration is re-run).
fn axis_that_fits<S: SampleSource>(
    source: &mut S,
    dt_s: f64,
    settings: &InstrumentSettings,
    buffer: &mut Vec<ImuSample>,
) -> Result<Option<ShaftAxis>, StreamError<S::Error>> {
    let n = source.len();
    let block = buffer.capacity().max(1);
    let mut best: Option<(f64, ShaftAxis)> = None;
    for axis in ShaftAxis::ALL {
        if axis == settings.geometry.shaft_axis {
            continue;
        }
        let mut s = *settings;
        s.geometry.shaft_axis = axis;
        let mut core = Core::new(&s, dt_s);
        core.set_smoothing(false);
        'samples: for start in (0..n).step_by(block) {
            source
                .read(start..(start + block).min(n), buffer)
                .map_err(StreamError::Io)?;
            for sample in buffer.iter() {
                core.push(&s, sample, dt_s, &mut |_| {});
                if core.status() != CalibrationStatus::Pending {
                    break 'samples;
                }
            }
        }
        if let CalibrationStatus::Calibrated(c) = core.status() {
            if best.is_none_or(|(nis, _)| c.mean_nis < nis) {
                best = Some((c.mean_nis, axis));
            }
        }
    }
    Ok(best.map(|(_, axis)| axis))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instrument::bench::{settings_for, sim_config, simulate, BenchCase};
    use crate::sim::{AnalogReads, SensorModel, TaskSettings};

    fn case(sensor: SensorModel, rate_hz: f64) -> BenchCase {
        BenchCase {
            sensor,
            analog_reads: AnalogReads::Firmware,
            rate_hz,
            task_s: TaskSettings::default().task_s,
            seed: 3,
        }
    }

    /// The textbook fixed-interval smoother: one uninterrupted filter pass keeping every
    /// step, the RTS recursion back over all of them, then the output smoother forwards.
    fn reference(
        samples: &[ImuSample],
        dt_s: f64,
        settings: &InstrumentSettings,
    ) -> Vec<InstrumentPose> {
        let mut core = Core::new(settings, dt_s);
        let mut records = Vec::new();
        for s in samples {
            core.push(settings, s, dt_s, &mut |r| records.push(r));
        }
        core.finish(settings, &mut |r| records.push(r));
        let shaft = *core.shaft();
        let mut poses: Vec<Option<InstrumentPose>> = vec![None; samples.len()];
        let mut e = [0.0; N];
        for r in records.iter().rev() {
            let (start_e, end_e) = r.back(&e);
            r.emit(&shaft, &start_e, &end_e, &mut |p| {
                poses[p.index as usize] = Some(p);
            });
            e = start_e;
        }
        let mut smoother = OutputSmoother::new(
            0.0,
            settings.orientation_smoothing_s,
            settings.rest_smoothing_s,
            dt_s,
        );
        let mut out = Vec::with_capacity(samples.len());
        for p in poses {
            smoother.push(p.expect("every sample tracked"), &mut |q| out.push(q));
        }
        smoother.finish(&mut |q| out.push(q));
        out
    }

    fn streamed(
        samples: &[ImuSample],
        dt_s: f64,
        settings: &InstrumentSettings,
        segment: usize,
    ) -> Vec<InstrumentPose> {
        let mut out = Vec::new();
        let result = process_offline(&mut SliceSource(samples), dt_s, settings, segment, |p| {
            out.push(p);
            Ok(())
        });
        assert!(result.is_ok(), "segment {segment}: {result:?}");
        out
    }

    /// Every field, bit for bit.
    fn bits(p: &InstrumentPose) -> Vec<u64> {
        let q = p.world_from_sensor;
        let mut v = vec![p.index, u64::from(p.at_rest), u64::from(p.tracking)];
        for x in [
            q.x, q.y, q.z, q.w, p.tip_m.x, p.tip_m.y, p.tip_m.z, p.depth_m,
        ]
        .into_iter()
        .chain(p.sensor_position_m.to_array())
        {
            v.push(x.to_bits());
        }
        v
    }

    /// The segmented pass equals one uninterrupted pass bit for bit, whatever the segment
    /// length: segments of a few samples (boundaries inside filter intervals, the rest
    /// detector's delay, the output smoother's windows), of a rest's length and longer,
    /// and boundaries inside rests (checked: some fall where the poses around them are all
    /// at rest).
    #[test]
    fn segmented_offline_pass_equals_one_uninterrupted_pass() {
        for (sensor, rate_hz, segments) in [
            (SensorModel::SeedAnalog, 100.0, &[1usize, 7, 250, 999][..]),
            (SensorModel::Mpu6050, 100.0, &[13, 600][..]),
            (SensorModel::SeedAnalog, 1000.0, &[1733, 20_000][..]),
        ] {
            let case = case(sensor, rate_hz);
            let rec = simulate(&sim_config(&case));
            let settings = settings_for(&case, rec.sensor_to_tip_m);
            let want = reference(&rec.samples, rec.dt_s, &settings);
            assert_eq!(want.len(), rec.samples.len());
            let mut boundary_in_rest = false;
            for &segment in segments {
                let got = streamed(&rec.samples, rec.dt_s, &settings, segment);
                assert_eq!(
                    got.len(),
                    want.len(),
                    "{sensor:?} {rate_hz} Hz, segment {segment}"
                );
                for (i, (g, w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(
                        bits(g),
                        bits(w),
                        "{sensor:?} {rate_hz} Hz, segment {segment}: sample {i}: {g:?} vs {w:?}"
                    );
                }
                // A boundary with at-rest poses for 0.2 s either side.
                let margin = (0.2 / rec.dt_s) as usize;
                boundary_in_rest |= (segment..want.len().saturating_sub(margin))
                    .step_by(segment)
                    .any(|b| {
                        want[b - margin.min(b)..b + margin]
                            .iter()
                            .all(|p| p.at_rest)
                    });
            }
            assert!(
                boundary_in_rest,
                "{sensor:?} {rate_hz} Hz: no segment boundary in a rest"
            );
            // And the default segment length, through process_batch.
            let out = process_batch(&rec.samples, rec.dt_s, &settings, Pass::Offline).unwrap();
            assert!(out
                .samples
                .iter()
                .zip(&want)
                .all(|(g, w)| bits(g) == bits(w)));
        }
    }

    /// `on_pose`'s error stops the pass and comes back as it is.
    #[test]
    fn a_failing_sink_stops_the_pass() {
        let case = case(SensorModel::SeedAnalog, 100.0);
        let rec = simulate(&sim_config(&case));
        let settings = settings_for(&case, rec.sensor_to_tip_m);
        struct Failing<'a>(&'a [ImuSample]);
        impl SampleSource for Failing<'_> {
            type Error = String;
            fn len(&self) -> usize {
                self.0.len()
            }
            fn read(
                &mut self,
                range: Range<usize>,
                out: &mut Vec<ImuSample>,
            ) -> Result<(), String> {
                out.clear();
                out.extend_from_slice(&self.0[range]);
                Ok(())
            }
        }
        let mut count = 0;
        let e = process_offline(&mut Failing(&rec.samples), rec.dt_s, &settings, 500, |_| {
            count += 1;
            if count == 1000 {
                Err("disk full".to_owned())
            } else {
                Ok(())
            }
        });
        assert!(
            matches!(e, Err(StreamError::Io(ref m)) if m == "disk full"),
            "{e:?}"
        );
        assert_eq!(count, 1000, "no pose after the error");
    }
}
