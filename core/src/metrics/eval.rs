//! The metrics on the simulator: each metric on the tracker's output against the same metric
//! on the ground truth, and how well each separates simulated expert-like from novice-like
//! trainees (the metrics' validation; what `examples/metrics_bench.rs` prints). Pure: it
//! returns numbers.

use glam::DVec3;

use super::{
    instrument_metrics, InstrumentMetrics, MetricSettings, MetricsError, TrajectorySample,
};
use crate::instrument::bench::{settings_for, simulate, BenchCase, SimRecording};
use crate::instrument::{process_batch, CalibrationError, InstrumentPose};
use crate::sim::rng::Rng;
use crate::sim::{AnalogReads, Cohort, SensorModel, SimConfig, Skill, TaskSettings};
use crate::Pass;

/// The metrics that have accuracy targets (tracker against truth), with each one's
/// largest relative error.
pub const ACCURACY_TARGETS: [(&str, f64); 7] = [
    ("task_time_s", 0.05),
    ("path_length_m", 0.05),
    ("depth_path_m", 0.05),
    ("angular_path_rad", 0.05),
    ("normalized_jerk", 0.10),
    ("ldlj", 0.10),
    ("sparc", 0.10),
];

/// `(tip, depth)` per sample of `rec` (pivot at the origin), from its task's start (after
/// the pivot calibration) on, as metric samples.
fn task_trajectory(
    rec: &SimRecording,
    per_sample: impl Iterator<Item = (DVec3, f64)>,
) -> Vec<TrajectorySample> {
    per_sample
        .enumerate()
        .skip(rec.task_start)
        .map(|(i, (tip_m, depth_m))| TrajectorySample {
            t_s: i as f64 * rec.dt_s,
            tip_m,
            depth_m,
            shaft_unit: tip_m.normalize_or_zero(),
        })
        .collect()
}

/// The truth of `rec` from its task's start (after the pivot calibration) on.
pub fn truth_trajectory(rec: &SimRecording) -> Vec<TrajectorySample> {
    task_trajectory(rec, rec.truth.iter().map(|t| (t.tip_m, t.depth_m)))
}

/// `samples` with white noise of `sigma_m` (standard deviation per axis, independent per
/// sample) added to the tip: the robustness check of path length.
pub fn with_tip_noise(
    samples: &[TrajectorySample],
    sigma_m: f64,
    rng: &mut Rng,
) -> Vec<TrajectorySample> {
    samples
        .iter()
        .map(|p| TrajectorySample {
            tip_m: p.tip_m + sigma_m * DVec3::new(rng.normal(), rng.normal(), rng.normal()),
            ..*p
        })
        .collect()
}

/// [`with_tip_noise`], with the depth and the shaft direction following the noisy tip
/// through `pivot_m`: what a tracker whose tip is noisy would also report for them.
pub fn with_tip_noise_through_pivot(
    samples: &[TrajectorySample],
    sigma_m: f64,
    pivot_m: DVec3,
    rng: &mut Rng,
) -> Vec<TrajectorySample> {
    samples
        .iter()
        .map(|p| {
            let e = DVec3::new(rng.normal(), rng.normal(), rng.normal());
            TrajectorySample::through_pivot(p.t_s, p.tip_m + sigma_m * e, pivot_m)
        })
        .collect()
}

/// The tracker's output over the same samples as [`truth_trajectory`] (its world frame
/// has the pivot at the origin; its heading is its own, which no metric sees).
pub fn tracked_trajectory(poses: &[InstrumentPose], rec: &SimRecording) -> Vec<TrajectorySample> {
    task_trajectory(rec, poses.iter().map(|p| (p.tip_m, p.depth_m)))
}

/// Why a case gave no metrics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The tracker failed.
    #[error("tracker: {0}")]
    Tracker(#[from] CalibrationError),
    /// The metrics failed.
    #[error("metrics: {0}")]
    Metrics(#[from] MetricsError),
}

/// One simulated recording's metrics on truth and on the tracker's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Paired {
    /// On the ground truth.
    pub truth: InstrumentMetrics,
    /// On the tracker's output (offline or live, as asked).
    pub tracked: InstrumentMetrics,
}

/// Simulates `config`, tracks it (`mode`) and computes the metrics of both.
pub fn evaluate(
    config: &SimConfig,
    mode: Pass,
    settings: &MetricSettings,
) -> Result<Paired, EvalError> {
    let rec = simulate(config);
    let case = BenchCase::of(config);
    let out = process_batch(
        &rec.samples,
        rec.dt_s,
        &settings_for(&case, rec.sensor_to_tip_m),
        mode,
    )?;
    Ok(Paired {
        truth: instrument_metrics(&truth_trajectory(&rec), settings)?,
        tracked: instrument_metrics(&tracked_trajectory(&out.samples, &rec), settings)?,
    })
}

/// A 5-minute peg transfer as planned (the metrics' accuracy case).
pub fn accuracy_config(sensor: SensorModel, rate_hz: f64, seed: u64) -> SimConfig {
    SimConfig {
        seed,
        sample_rate_hz: rate_hz,
        sensor,
        analog_reads: AnalogReads::Firmware,
        task: TaskSettings {
            task_s: 300.0,
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    }
}

/// Objects in a cohort task: both fields of the FLS board, there and back.
pub const COHORT_OBJECTS: u32 = 12;

/// Subject `subject` of `cohort` doing the fixed cohort task ([`COHORT_OBJECTS`] objects;
/// the subject's seed fixes both the task's targets and the subject's [`Skill`]).
pub fn cohort_config(cohort: Cohort, sensor: SensorModel, rate_hz: f64, subject: u64) -> SimConfig {
    SimConfig {
        seed: subject,
        sample_rate_hz: rate_hz,
        sensor,
        analog_reads: AnalogReads::Firmware,
        task: TaskSettings {
            objects: COHORT_OBJECTS,
            skill: Skill::of(cohort, subject),
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    }
}

/// Cohen's d of `b` against `a`: `(mean_b − mean_a) / pooled σ` (Cohen, "Statistical Power
/// Analysis for the Behavioral Sciences", 2nd ed., 1988, §2.2).
pub fn cohen_d(a: &[f64], b: &[f64]) -> f64 {
    let stats = |x: &[f64]| {
        let n = x.len() as f64;
        let m = x.iter().sum::<f64>() / n;
        (
            n,
            m,
            x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0),
        )
    };
    let (na, ma, va) = stats(a);
    let (nb, mb, vb) = stats(b);
    let pooled = (((na - 1.0) * va + (nb - 1.0) * vb) / (na + nb - 2.0)).sqrt();
    (mb - ma) / pooled
}

/// Area under the ROC curve of telling `b` from `a` by "larger is `b`": the Mann-Whitney
/// probability `P(b > a) + ½·P(b = a)` (Hanley & McNeil, "The meaning and use of the area
/// under a receiver operating characteristic (ROC) curve", Radiology 143, 1982). 0.5 is
/// chance; below 0.5, `b` is the smaller.
pub fn auc(a: &[f64], b: &[f64]) -> f64 {
    let mut wins = 0.0;
    for x in b {
        for y in a {
            wins += if x > y {
                1.0
            } else if x == y {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (a.len() * b.len()) as f64
}
