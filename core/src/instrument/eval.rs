//! Instrument mode against the simulator's ground truth: the scores of issue 4 and the
//! bench that `examples/instrument_bench.rs` prints (pure: it returns numbers, it prints
//! nothing).
//!
//! Scoring (issue 4): over the task (every sample after the calibration phase), after
//! removing the one constant rotation about the vertical through the pivot that best
//! aligns the estimated tip path with the true one (heading is unobservable without a
//! magnetometer; closed-form 2-D Procrustes, Umeyama, "Least-squares estimation of
//! transformation parameters between two point patterns", IEEE TPAMI 13(4), 1991, with
//! rotation only):
//!
//! - tip RMSE: `√mean |R_z(ψ)·tip_est − tip_true|²`;
//! - depth RMSE: `√mean (depth_est − depth_true)²`;
//! - tip path length: `Σ |tipₖ₊₁ − tipₖ|` over the same samples, as a relative error.
//!
//! Free mode, for contrast: the free-mode tracker ([`crate::tracker::Tracker`]) on the
//! same samples, its tip taken as the sensor position plus the shaft, started from the
//! true sensor position, heading aligned the same way.

use glam::{DQuat, DVec3};

use super::{process_batch, InstrumentPose, InstrumentSettings, Mode, SensorNoise};
use crate::profile::{ImuSample, SensorProfile};
use crate::protocol::Sample;
use crate::sim::{Activity, AnalogReads, SensorModel, SimConfig, Simulator, TaskSettings};
use crate::tracker::{Tracker, TrackerSettings};

/// The part of the truth the scores need, per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipTruth {
    /// Tip, world frame (pivot at the origin), metres.
    pub tip_m: DVec3,
    /// Depth, metres.
    pub depth_m: f64,
    /// The sensor's position, metres.
    pub sensor_position_m: DVec3,
    /// `world_from_sensor`.
    pub world_from_sensor: DQuat,
    /// What the hand did.
    pub activity: Activity,
}

/// A simulated recording in SI units with its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    /// The samples, sensor frame, SI units (through the device's profile).
    pub samples: Vec<ImuSample>,
    /// The truth at each sample.
    pub truth: Vec<TipTruth>,
    /// Sample period, seconds.
    pub dt_s: f64,
    /// Index of the first sample after the calibration phase (where scoring starts).
    pub task_start: usize,
    /// Sensor to tip, metres.
    pub sensor_to_tip_m: f64,
}

/// Simulates one pass of `config`'s task (one instrument), converting counts to SI units
/// through the profile the simulated device announces.
pub fn simulate(config: &SimConfig) -> Recording {
    simulate_with(config, |_| {})
}

/// [`simulate`], handing each raw sample to `on_sample` as the board would send it (for a
/// test that writes the same pass as a recording and scores it against this truth).
pub fn simulate_with(config: &SimConfig, mut on_sample: impl FnMut(&Sample)) -> Recording {
    let mut sim = Simulator::new(SimConfig {
        instruments: crate::sim::Instruments::One,
        ..*config
    });
    let profile = SensorProfile::from_info(&sim.info());
    let rate = f64::from(sim.info().sample_rate_hz.max(1));
    let dt_s = 1.0 / rate;
    let n = (sim.plan().duration_s() * rate).floor() as usize;
    let mut samples = Vec::with_capacity(n);
    let mut truth = Vec::with_capacity(n);
    let mut task_start = None;
    let mut seen_calibration = false;
    for i in 0..n {
        let sample = sim.next_sample();
        on_sample(&sample);
        samples.push(profile.to_si(&sample.raw));
        let t = sim.truth_at(i as f64 * dt_s);
        seen_calibration |= t.activity == Activity::Calibration;
        if task_start.is_none() && seen_calibration && t.activity != Activity::Calibration {
            task_start = Some(i);
        }
        truth.push(TipTruth {
            tip_m: t.tip_position_m,
            depth_m: t.depth_m,
            sensor_position_m: t.sensor_position_m,
            world_from_sensor: t.world_from_sensor,
            activity: t.activity,
        });
    }
    Recording {
        samples,
        truth,
        dt_s,
        task_start: task_start.unwrap_or(0),
        sensor_to_tip_m: config.geometry.sensor_to_tip_m,
    }
}

/// Errors of one run.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TipErrors {
    /// Tip position RMSE after the heading alignment, metres.
    pub tip_rmse_m: f64,
    /// Depth RMSE, metres (NaN for free mode).
    pub depth_rmse_m: f64,
    /// Estimated path length / true path length − 1.
    pub path_length_error: f64,
    /// True tip path length, metres.
    pub true_path_length_m: f64,
    /// The heading rotation removed, radians.
    pub heading_offset_rad: f64,
    /// Samples scored.
    pub samples: usize,
}

/// The rotation about world Z that best maps `est` onto `truth` (least squares).
pub fn heading_alignment(est: &[DVec3], truth: &[DVec3]) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for (e, t) in est.iter().zip(truth) {
        s += e.x * t.y - e.y * t.x;
        c += e.x * t.x + e.y * t.y;
    }
    s.atan2(c)
}

fn path_length(points: &[DVec3]) -> f64 {
    points.windows(2).map(|w| (w[1] - w[0]).length()).sum()
}

/// Scores tips (and depths, if given) against `truth[from..]`.
pub fn score_tips(
    tips: &[DVec3],
    depths: Option<&[f64]>,
    truth: &[TipTruth],
    from: usize,
) -> TipErrors {
    let n = tips.len().min(truth.len());
    if from >= n {
        return TipErrors::default();
    }
    let est = &tips[from..n];
    let true_tips: Vec<DVec3> = truth[from..n].iter().map(|t| t.tip_m).collect();
    let psi = heading_alignment(est, &true_tips);
    let rz = DQuat::from_rotation_z(psi);
    let aligned: Vec<DVec3> = est.iter().map(|&p| rz * p).collect();
    let count = aligned.len() as f64;
    let tip_sq: f64 = aligned
        .iter()
        .zip(&true_tips)
        .map(|(a, t)| (*a - *t).length_squared())
        .sum();
    let depth_rmse_m = match depths {
        Some(d) => (d[from..n]
            .iter()
            .zip(&truth[from..n])
            .map(|(e, t)| (e - t.depth_m).powi(2))
            .sum::<f64>()
            / count)
            .sqrt(),
        None => f64::NAN,
    };
    let true_len = path_length(&true_tips);
    TipErrors {
        tip_rmse_m: (tip_sq / count).sqrt(),
        depth_rmse_m,
        path_length_error: path_length(&aligned) / true_len - 1.0,
        true_path_length_m: true_len,
        heading_offset_rad: psi,
        samples: aligned.len(),
    }
}

/// Scores instrument-mode poses.
pub fn score(poses: &[InstrumentPose], rec: &Recording) -> TipErrors {
    let tips: Vec<DVec3> = poses.iter().map(|p| p.tip_m).collect();
    let depths: Vec<f64> = poses.iter().map(|p| p.depth_m).collect();
    score_tips(&tips, Some(&depths), &rec.truth, rec.task_start)
}

/// Free mode on the same samples: the free-mode tracker's sensor position (from the true
/// starting position) plus the shaft along sensor x.
pub fn free_mode(rec: &Recording) -> TipErrors {
    let mut tracker = Tracker::new(TrackerSettings::default());
    let p0 = rec
        .truth
        .first()
        .map_or(DVec3::ZERO, |t| t.sensor_position_m);
    let tips: Vec<DVec3> = rec
        .samples
        .iter()
        .map(|s| {
            let pose = tracker.update(s, rec.dt_s);
            p0 + pose.position_m + pose.world_from_sensor * (DVec3::X * rec.sensor_to_tip_m)
        })
        .collect();
    score_tips(&tips, None, &rec.truth, rec.task_start)
}

/// One bench configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchCase {
    /// Which IMU.
    pub sensor: SensorModel,
    /// How the analog board is read.
    pub analog_reads: AnalogReads,
    /// Samples per second.
    pub rate_hz: f64,
    /// Length of the peg transfer, seconds.
    pub task_s: f64,
    /// Simulator seed.
    pub seed: u64,
}

/// The results of one configuration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchRow {
    /// What was run.
    pub case: BenchCase,
    /// Effective ADC bits (analog) or 16.
    pub bits: u8,
    /// Instrument mode, live (fixed-lag smoother).
    pub live: TipErrors,
    /// Instrument mode, offline (RTS smoother).
    pub offline: TipErrors,
    /// Free mode.
    pub free: TipErrors,
    /// Calibrated sensor-to-pivot distance minus the truth at the calibration's end,
    /// metres (NaN when the calibration failed).
    pub calibration_error_m: f64,
    /// Its reported standard deviation, metres.
    pub calibration_sigma_m: f64,
}

/// The simulator configuration of a bench case.
pub fn sim_config(case: &BenchCase) -> SimConfig {
    SimConfig {
        seed: case.seed,
        sample_rate_hz: case.rate_hz,
        sensor: case.sensor,
        analog_reads: case.analog_reads,
        task: TaskSettings {
            task_s: case.task_s,
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    }
}

/// Instrument settings for a simulated case (shaft along +x, the sensor's preset noise).
pub fn settings_for(case: &BenchCase, sensor_to_tip_m: f64) -> InstrumentSettings {
    let mut s = InstrumentSettings::default();
    s.geometry.sensor_to_tip_m = sensor_to_tip_m;
    s.filter.noise = match case.sensor {
        SensorModel::SeedAnalog => SensorNoise::seed_analog(),
        SensorModel::Mpu6050 => SensorNoise::mpu6050(),
    };
    s
}

const FAILED: TipErrors = TipErrors {
    tip_rmse_m: f64::NAN,
    depth_rmse_m: f64::NAN,
    path_length_error: f64::NAN,
    true_path_length_m: f64::NAN,
    heading_offset_rad: f64::NAN,
    samples: 0,
};

/// Runs one case: simulation, live, offline and free mode.
pub fn run_case(case: &BenchCase) -> BenchRow {
    let config = sim_config(case);
    let rec = simulate(&config);
    let settings = settings_for(case, rec.sensor_to_tip_m);
    let bits = match case.sensor {
        SensorModel::SeedAnalog => 10 + case.analog_reads.shift(case.rate_hz),
        SensorModel::Mpu6050 => 16,
    };
    let live = process_batch(&rec.samples, rec.dt_s, &settings, Mode::Live);
    let offline = process_batch(&rec.samples, rec.dt_s, &settings, Mode::Offline);
    let (calibration_error_m, calibration_sigma_m) = match &offline {
        Ok(out) => {
            let c = &out.calibration;
            let i =
                ((c.ended_at_s / rec.dt_s).round() as usize).min(rec.truth.len().saturating_sub(1));
            let true_d = rec.sensor_to_tip_m - rec.truth[i].depth_m;
            (c.sensor_to_pivot_m - true_d, c.sensor_to_pivot_sigma_m)
        }
        Err(_) => (f64::NAN, f64::NAN),
    };
    BenchRow {
        case: *case,
        bits,
        live: live.map_or(FAILED, |o| score(&o.samples, &rec)),
        offline: offline.map_or(FAILED, |o| score(&o.samples, &rec)),
        free: free_mode(&rec),
        calibration_error_m,
        calibration_sigma_m,
    }
}

/// The bench's configurations: per sensor (analog at the firmware's oversampling, and at
/// single 10-bit reads for contrast; MPU-6050), task lengths 1, 2, 5, 10 min at 1 kHz and
/// rates 100, 250, 500 Hz at 5 min.
pub fn bench_cases(seed: u64) -> Vec<BenchCase> {
    let mut cases = Vec::new();
    let sensors = [
        (SensorModel::SeedAnalog, AnalogReads::Firmware),
        (SensorModel::Mpu6050, AnalogReads::Firmware),
    ];
    for (sensor, analog_reads) in sensors {
        for task_s in [60.0, 120.0, 300.0, 600.0] {
            cases.push(BenchCase {
                sensor,
                analog_reads,
                rate_hz: 1000.0,
                task_s,
                seed,
            });
        }
        for rate_hz in [100.0, 250.0, 500.0] {
            cases.push(BenchCase {
                sensor,
                analog_reads,
                rate_hz,
                task_s: 300.0,
                seed,
            });
        }
    }
    cases.push(BenchCase {
        sensor: SensorModel::SeedAnalog,
        analog_reads: AnalogReads::Single,
        rate_hz: 1000.0,
        task_s: 300.0,
        seed,
    });
    cases
}
