//! Instrument mode against the simulator's ground truth: the accuracy scores and the
//! bench that `examples/instrument_bench.rs` prints (pure: it returns numbers, it prints
//! nothing).
//!
//! Scoring: over the task (every sample after the calibration phase), after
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
//! Free mode, for contrast: the free-mode tracker ([`crate::free::Tracker`]) on the
//! same samples, its tip taken as the sensor position plus the shaft, started from the
//! true sensor position, heading aligned the same way.

use glam::{DQuat, DVec3};

use super::{process_batch, InstrumentPose, InstrumentSettings, SensorNoise, ShaftAxis};
use crate::free::{Tracker, TrackerSettings};
use crate::profile::{ImuSample, SensorProfile};
use crate::protocol::{ProfileId, Sample};
use crate::sim::{
    Activity, AnalogErrors, AnalogReads, Episode, MpuErrors, SensorModel, SimConfig, Simulator,
    TaskSettings,
};
use crate::Pass;

/// The part of the truth the scores need, per sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipTruth {
    /// Tip, world frame (the original pivot at the origin), metres.
    pub tip_m: DVec3,
    /// Depth, metres (signed: negative while withdrawn behind the pivot).
    pub depth_m: f64,
    /// Whether the tip is in the port (see [`crate::sim::Truth::in_port`]).
    pub in_port: bool,
    /// The port the instrument is in now, world frame, metres (the origin until an
    /// episode moves it; see [`crate::sim::Truth::pivot_m`]).
    pub pivot_m: DVec3,
    /// The sensor's position, metres.
    pub sensor_position_m: DVec3,
    /// `world_from_sensor`.
    pub world_from_sensor: DQuat,
    /// What the hand did.
    pub activity: Activity,
}

/// A simulated recording in SI units with its truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRecording {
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
pub fn simulate(config: &SimConfig) -> SimRecording {
    simulate_with(config, |_| {})
}

/// [`simulate`], handing each raw sample to `on_sample` as the board would send it (for a
/// test that writes the same pass as a recording and scores it against this truth).
pub fn simulate_with(config: &SimConfig, on_sample: impl FnMut(&Sample)) -> SimRecording {
    simulate_episodes_with(config, &[], on_sample)
}

/// [`simulate`] with the instrument going through `episodes` as well as its planned task
/// ([`Episode::trainee_set`] draws a realistic set); no episodes give [`simulate`]'s
/// recording.
pub fn simulate_episodes(config: &SimConfig, episodes: &[Episode]) -> SimRecording {
    simulate_episodes_with(config, episodes, |_| {})
}

/// [`simulate_episodes`], handing each raw sample to `on_sample` as [`simulate_with`] does.
pub fn simulate_episodes_with(
    config: &SimConfig,
    episodes: &[Episode],
    mut on_sample: impl FnMut(&Sample),
) -> SimRecording {
    let mut sim = Simulator::new(SimConfig {
        instruments: crate::sim::Instruments::One,
        ..*config
    });
    if !episodes.is_empty() {
        sim.set_episodes(0, episodes.to_vec());
    }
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
            in_port: t.in_port,
            pivot_m: t.pivot_m,
            sensor_position_m: t.sensor_position_m,
            world_from_sensor: t.world_from_sensor,
            activity: t.activity,
        });
    }
    SimRecording {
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
pub fn score(poses: &[InstrumentPose], rec: &SimRecording) -> TipErrors {
    let tips: Vec<DVec3> = poses.iter().map(|p| p.tip_m).collect();
    let depths: Vec<f64> = poses.iter().map(|p| p.depth_m).collect();
    score_tips(&tips, Some(&depths), &rec.truth, rec.task_start)
}

/// Free mode on the same samples: the free-mode tracker's sensor position (from the true
/// starting position) plus the shaft along sensor x.
pub fn free_mode(rec: &SimRecording) -> TipErrors {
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

impl BenchCase {
    /// The case a simulator configuration plays (its sensor, reads, rate, task length and
    /// seed), for scoring a recording simulated from it.
    pub fn of(config: &SimConfig) -> Self {
        Self {
            sensor: config.sensor,
            analog_reads: config.analog_reads,
            rate_hz: config.sample_rate_hz,
            task_s: config.task.task_s,
            seed: config.seed,
        }
    }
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

/// Instrument settings for a simulated case: what the bridge uses for the sensor's profile
/// (shaft along +x).
pub fn settings_for(case: &BenchCase, sensor_to_tip_m: f64) -> InstrumentSettings {
    let profile = match case.sensor {
        SensorModel::SeedAnalog => ProfileId::SeedAnalog,
        SensorModel::Mpu6050 => ProfileId::Mpu6050,
    };
    InstrumentSettings::new(ShaftAxis::PosX, sensor_to_tip_m, profile)
}

/// Changes `settings` to the priors the sensor's datasheets bound
/// ([`SensorNoise::seed_analog_datasheet`], [`SensorNoise::mpu6050_datasheet`]), and the
/// checks that follow from them: the tilt after the initial rest is as uncertain as the
/// largest horizontal bias makes it, and the initial rest's accelerometer magnitude may
/// differ from gravity by as much as the datasheet's bias and scale limits allow (ADXL335
/// rev B Table 1: 0 g ±0.5 g x/y, ±1 g z, sensitivity ±10 %: 1.33 g; MPU-6050 Table 6.2:
/// ±50/50/80 mg, ±3 %: 0.14 g, within the default 2 m/s²). The initial rest's gyro-rate
/// check already follows the profile's datasheet (`RestSettings::for_profile`).
pub fn datasheet_priors(settings: &mut InstrumentSettings, sensor: SensorModel) {
    let g = crate::STANDARD_GRAVITY_M_S2;
    let max_bias_m_s2 = match sensor {
        SensorModel::SeedAnalog => {
            settings.filter.noise = SensorNoise::seed_analog_datasheet();
            ((0.5f64.powi(2) * 2.0 + 1.0).sqrt() + 0.1) * g
        }
        SensorModel::Mpu6050 => {
            settings.filter.noise = SensorNoise::mpu6050_datasheet();
            ((0.05f64.powi(2) * 2.0 + 0.08f64.powi(2)).sqrt() + 0.03) * g
        }
    };
    let f = &mut settings.filter;
    f.initial_tilt_sigma_rad = f.initial_tilt_sigma_rad.max(
        (f.noise.acc_bias_sigma_m_s2 / f.gravity_m_s2)
            .min(1.0)
            .asin(),
    );
    settings.rest.initial_max_gravity_error_m_s2 = settings
        .rest
        .initial_max_gravity_error_m_s2
        .max(max_bias_m_s2);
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
    let mut row = score_recording(case, &rec, &settings);
    row.free = free_mode(&rec);
    row
}

/// Which per-device sensor error model the simulator draws from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ErrorModel {
    /// [`AnalogErrors::default`] / [`MpuErrors::default`]: Gaussian, small spreads.
    Today,
    /// [`AnalogErrors::datasheet_wide`] / [`MpuErrors::datasheet_wide`]: every term uniform
    /// over its datasheet range.
    DatasheetWide,
    /// [`ErrorModel::DatasheetWide`] with the accelerometer's zero-g offsets removed: the
    /// board as after a static per-board calibration of its zero levels (as the seed report
    /// measured its own board's), every other term still datasheet-wide.
    DatasheetWideZeroGCalibrated,
}

impl ErrorModel {
    /// All, today's first.
    pub const ALL: [ErrorModel; 3] = [
        ErrorModel::Today,
        ErrorModel::DatasheetWide,
        ErrorModel::DatasheetWideZeroGCalibrated,
    ];
}

/// [`sim_config`] with the given error model.
pub fn sim_config_with(case: &BenchCase, model: ErrorModel) -> SimConfig {
    let mut config = sim_config(case);
    if model != ErrorModel::Today {
        config.errors = AnalogErrors::datasheet_wide();
        config.mpu_errors = MpuErrors::datasheet_wide();
    }
    if model == ErrorModel::DatasheetWideZeroGCalibrated {
        if let Some(r) = config.errors.ranges.as_mut() {
            r.acc_zero_v = [0.0; 3];
        }
        if let Some(r) = config.mpu_errors.ranges.as_mut() {
            r.acc_offset_m_s2 = [0.0; 3];
        }
    }
    config
}

/// Seeds the filter may be tuned on.
pub const TUNING_SEEDS: std::ops::RangeInclusive<u64> = 1..=10;
/// Seeds never tuned on: the worst-case bench's.
pub const HELD_OUT_SEEDS: std::ops::RangeInclusive<u64> = 1000..=1031;

/// Instrument mode (live and offline, no free mode) on `rec`, each sample passed through
/// `correct` first (a sensor calibration's correction, or the identity), with `settings`.
pub fn run_recording_with(
    case: &BenchCase,
    rec: &SimRecording,
    settings: &InstrumentSettings,
    correct: impl Fn(ImuSample) -> ImuSample,
) -> BenchRow {
    let corrected = SimRecording {
        samples: rec.samples.iter().map(|&s| correct(s)).collect(),
        ..rec.clone()
    };
    score_recording(case, &corrected, settings)
}

/// Simulates `case` under `model` and runs instrument mode (no free mode) with the case's
/// settings changed by `tweak`, each sample passed through `correct` (the hook for a
/// "calibrated" column).
pub fn run_case_with(
    case: &BenchCase,
    model: ErrorModel,
    correct: impl Fn(ImuSample) -> ImuSample,
    tweak: impl Fn(&mut InstrumentSettings),
) -> BenchRow {
    run_config_with(case, &sim_config_with(case, model), correct, tweak)
}

/// [`run_case_with`] on an explicit simulator configuration (e.g. with some error terms
/// switched off).
pub fn run_config_with(
    case: &BenchCase,
    config: &SimConfig,
    correct: impl Fn(ImuSample) -> ImuSample,
    tweak: impl Fn(&mut InstrumentSettings),
) -> BenchRow {
    let rec = simulate(config);
    let mut settings = settings_for(case, rec.sensor_to_tip_m);
    tweak(&mut settings);
    run_recording_with(case, &rec, &settings, correct)
}

/// Live and offline instrument mode on `rec` (free mode left as [`FAILED`]).
fn score_recording(
    case: &BenchCase,
    rec: &SimRecording,
    settings: &InstrumentSettings,
) -> BenchRow {
    let settings = *settings;
    let bits = match case.sensor {
        SensorModel::SeedAnalog => 10 + case.analog_reads.shift(case.rate_hz),
        SensorModel::Mpu6050 => 16,
    };
    let live = process_batch(&rec.samples, rec.dt_s, &settings, Pass::Live);
    let offline = process_batch(&rec.samples, rec.dt_s, &settings, Pass::Offline);
    let rec = &rec;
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
        live: live.map_or(FAILED, |o| score(&o.samples, rec)),
        offline: offline.map_or(FAILED, |o| score(&o.samples, rec)),
        free: FAILED,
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

/// The targets for 5-minute tasks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Targets {
    /// Tip RMSE, metres.
    pub tip_rmse_m: f64,
    /// Depth RMSE, metres.
    pub depth_rmse_m: f64,
    /// |path length error|, fraction.
    pub path_length_error: f64,
}

impl Targets {
    /// The instrument-mode targets: analog tip 5 mm offline / 7.5 live, MPU-6050 3 / 4.5; depth
    /// 3 mm; path ±3 % offline, ±5 % live.
    pub fn for_sensor(sensor: SensorModel, pass: Pass) -> Self {
        let tip = match sensor {
            SensorModel::SeedAnalog => 5e-3,
            SensorModel::Mpu6050 => 3e-3,
        };
        let live = matches!(pass, Pass::Live);
        Self {
            tip_rmse_m: if live { 1.5 * tip } else { tip },
            depth_rmse_m: 3e-3,
            path_length_error: if live { 0.05 } else { 0.03 },
        }
    }

    /// Whether `e` meets all three (a failed run meets none).
    pub fn met_by(&self, e: &TipErrors) -> bool {
        e.tip_rmse_m <= self.tip_rmse_m
            && e.depth_rmse_m <= self.depth_rmse_m
            && e.path_length_error.abs() <= self.path_length_error
    }
}

/// One score over many seeds: the worst and the 90th percentile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// The largest (a failed run, NaN, counts as infinite).
    pub worst: f64,
    /// The 90th percentile (nearest rank).
    pub p90: f64,
    /// The median (nearest rank).
    pub median: f64,
}

/// [`Spread`] of `values` (NaN counts as +∞; empty gives NaN).
pub fn spread(values: &[f64]) -> Spread {
    let mut v: Vec<f64> = values
        .iter()
        .map(|&x| if x.is_nan() { f64::INFINITY } else { x })
        .collect();
    if v.is_empty() {
        return Spread {
            worst: f64::NAN,
            p90: f64::NAN,
            median: f64::NAN,
        };
    }
    v.sort_by(f64::total_cmp);
    // Nearest rank: the ⌈p·n⌉-th smallest.
    let rank = |p: f64| v[((p * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1];
    Spread {
        worst: v[v.len() - 1],
        p90: rank(0.9),
        median: rank(0.5),
    }
}

/// A table cell "worst / p90" of |`values`| times `scale` with `digits` decimals, the worst
/// with its sign (a path length error says which way it is off); "failed (n)" when `n`
/// runs failed (NaN).
pub fn signed_worst_cell(values: &[f64], scale: f64, digits: usize) -> String {
    let abs: Vec<f64> = values.iter().map(|v| v.abs()).collect();
    let s = spread(&abs);
    if s.worst.is_infinite() {
        return format!("failed ({})", values.iter().filter(|v| v.is_nan()).count());
    }
    let signed = values
        .iter()
        .copied()
        .find(|v| v.abs() == s.worst)
        .unwrap_or(f64::NAN);
    format!(
        "{:+.*} / {:.*}",
        digits,
        signed * scale,
        digits,
        s.p90 * scale
    )
}

/// Over many seeds, for one mode: tip, depth and |path| spreads and how many seeds met the
/// targets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Tip RMSE, metres.
    pub tip_rmse_m: Spread,
    /// Depth RMSE, metres.
    pub depth_rmse_m: Spread,
    /// |path length error|, fraction.
    pub path_length_error: Spread,
    /// Seeds meeting all three targets.
    pub met: usize,
    /// Seeds.
    pub seeds: usize,
}

/// Summarises per-seed errors against `targets`.
pub fn summarize(errors: &[TipErrors], targets: &Targets) -> Summary {
    let pick = |f: fn(&TipErrors) -> f64| spread(&errors.iter().map(f).collect::<Vec<_>>());
    Summary {
        tip_rmse_m: pick(|e| e.tip_rmse_m),
        depth_rmse_m: pick(|e| e.depth_rmse_m),
        path_length_error: pick(|e| e.path_length_error.abs()),
        met: errors.iter().filter(|e| targets.met_by(e)).count(),
        seeds: errors.len(),
    }
}

/// The worst-case bench's configurations for one seed: 5-minute tasks at 1 kHz, analog at
/// the firmware's oversampling, analog single 10-bit reads, MPU-6050.
pub fn worst_case_cases(seed: u64) -> [BenchCase; 3] {
    let case = |sensor, analog_reads| BenchCase {
        sensor,
        analog_reads,
        rate_hz: 1000.0,
        task_s: 300.0,
        seed,
    };
    [
        case(SensorModel::SeedAnalog, AnalogReads::Firmware),
        case(SensorModel::SeedAnalog, AnalogReads::Single),
        case(SensorModel::Mpu6050, AnalogReads::Firmware),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spread_takes_nearest_ranks_and_counts_failures_as_worst() {
        let v: Vec<f64> = (1..=20).map(f64::from).collect();
        let s = spread(&v);
        assert_eq!((s.worst, s.p90, s.median), (20.0, 18.0, 10.0));
        let s = spread(&[1.0, f64::NAN, 2.0]);
        assert!(s.worst.is_infinite());
    }

    #[test]
    fn targets_are_looser_live() {
        let e = TipErrors {
            tip_rmse_m: 6e-3,
            depth_rmse_m: 2e-3,
            path_length_error: -0.04,
            ..TipErrors::default()
        };
        assert!(!Targets::for_sensor(SensorModel::SeedAnalog, Pass::Offline).met_by(&e));
        assert!(Targets::for_sensor(SensorModel::SeedAnalog, Pass::Live).met_by(&e));
        assert!(!Targets::for_sensor(SensorModel::Mpu6050, Pass::Live).met_by(&e));
    }
}
