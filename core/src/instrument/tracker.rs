//! The live instrument tracker, one sample at a time: initial rest → filter (with the
//! pivot calibration at its start) → fixed-lag smoother → poses.
//!
//! ```text
//! samples ─▶ [search for the initial rest] ─▶ rest detector (½ window delay)
//!        ─▶ filter (strapdown every sample, covariance + constraints every 1/update_rate_hz)
//!        ─▶ step records ─▶ fixed-lag smoother (live_lag_s) ─▶ InstrumentPose
//! ```
//!
//! Poses come out late (half the rest window plus the lag) and in input order; each
//! carries its input index. [`InstrumentTracker::finish`] flushes the rest at the end of
//! a recording. The whole pipeline's state is one value ([`InstrumentState`]): clone it
//! to save, give it back to [`InstrumentTracker::from_state`] to continue exactly where it
//! stopped.

use glam::{DQuat, DVec3};

use super::consistency::Consistency;
use super::filter::{Anchor, Filter, SampleNoise, Shaft, ShaftLine, Step, BA, N, V};
use super::pivot_calibration::{Calibration, CalibrationErrorKind, CalibrationStatus};
use super::port::{DriftPrior, PortState, StepPose};
use super::rest::{Moments, RestDetector};
use super::smoother::{FixedLag, Gain, OutputSmoother, SampleRecord, StepRecord};
use super::{CalibrationError, InstrumentSettings};
use crate::profile::ImuSample;
use crate::STANDARD_GRAVITY_M_S2;

/// The tracker's estimate for one input sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstrumentPose {
    /// Index of the input sample (0 for the first one pushed).
    pub index: u64,
    /// `v_world = world_from_sensor * v_sensor`; world Z up, origin at the pivot.
    pub world_from_sensor: DQuat,
    /// The instrument's tip, world frame, metres.
    pub tip_m: DVec3,
    /// Length of shaft beyond the pivot, metres.
    pub depth_m: f64,
    /// The IMU's position, world frame, metres.
    pub sensor_position_m: DVec3,
    /// Whether the sample was judged at rest.
    pub at_rest: bool,
    /// False for samples before the initial rest was found (their pose is meaningless).
    pub tracking: bool,
    /// False while the instrument is out of its port (withdrawn): the pose is a free
    /// strapdown's, centimetres off within seconds; metrics leave these samples out.
    pub in_port: bool,
}

/// The filter's estimates of what it calibrates while it tracks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimates {
    /// Orientation now.
    pub world_from_sensor: DQuat,
    /// Gyro bias, sensor frame, rad/s.
    pub gyr_bias_rad_s: DVec3,
    /// Accelerometer bias, sensor frame, m/s².
    pub acc_bias_m_s2: DVec3,
    /// Accelerometer sensitivity error `K` (`f̃ = (I + K)·f + b`).
    pub acc_sensitivity: glam::DMat3,
    /// Gyro sensitivity error `G` (`ω̃ = (I + G)·ω + b_g`).
    pub gyr_sensitivity: glam::DMat3,
    /// The shaft's direction towards the tip, sensor frame.
    pub shaft_direction: DVec3,
    /// The shaft's lateral offset from the sensor, sensor frame, metres.
    pub shaft_offset_m: DVec3,
    /// Distance from the sensor to the pivot along the shaft now, metres.
    pub sensor_to_pivot_m: f64,
    /// Its standard deviation, metres.
    pub sensor_to_pivot_sigma_m: f64,
    /// Standard deviation of the tilt, radians.
    pub tilt_sigma_rad: f64,
    /// Standard deviation of the heading (grows without bound: no magnetometer), radians.
    pub heading_sigma_rad: f64,
    /// The pivot rows' recent normalised innovation squared (≈ 1 when the filter is
    /// consistent; see `consistency.rs`).
    pub pivot_mean_nis: f64,
}

/// Phase of a running filter.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    /// The rest of the initial rest.
    InitialRest,
    /// From the first motion to the calibration's end.
    Calibrating {
        started_s: f64,
        motion_s: f64,
        pivoting_rad: f64,
    },
    /// After the calibration.
    Tracking,
}

#[derive(Debug, Clone, PartialEq)]
struct Running {
    rest: RestDetector,
    filter: Filter,
    phase: Phase,
    interval: Vec<SampleRecord>,
    samples_per_update: usize,
    /// Index of the next sample out of the rest detector's delay line.
    next_out: u64,
    /// Time of the last sample out of the delay line, seconds since the first input.
    filter_time_s: f64,
    /// Whether the shaft is in its port.
    port: PortState,
    /// The pivot rows' recent NIS.
    consistency: Consistency,
}

#[derive(Debug, Clone, PartialEq)]
enum Stage {
    /// Looking for the initial rest; the samples of the current block and the index of
    /// its first.
    Searching {
        block: Vec<(ImuSample, f64)>,
        first: u64,
    },
    Running(Box<Running>),
}

/// The pipeline before the smoother: what the offline smoother replays from checkpoints.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Core {
    nominal_dt_s: f64,
    next_in: u64,
    elapsed_s: f64,
    stage: Stage,
    status: CalibrationStatus,
    last_good: Option<ImuSample>,
    /// Non-finite input samples replaced by the previous one.
    pub(crate) replaced: u64,
    shaft: Shaft,
    smoothing: bool,
}

fn finite(s: &ImuSample) -> bool {
    s.acc_m_s2.is_finite() && s.gyr_rad_s.is_finite()
}

impl Core {
    pub(crate) fn new(settings: &InstrumentSettings, nominal_dt_s: f64) -> Self {
        Self {
            nominal_dt_s,
            next_in: 0,
            elapsed_s: 0.0,
            stage: Stage::Searching {
                block: Vec::new(),
                first: 0,
            },
            status: CalibrationStatus::Pending,
            last_good: None,
            replaced: 0,
            shaft: Shaft::new(&settings.geometry),
            smoothing: true,
        }
    }

    pub(crate) fn shaft(&self) -> &Shaft {
        &self.shaft
    }

    pub(crate) fn status(&self) -> CalibrationStatus {
        self.status
    }

    /// Whether the filter's steps carry what the smoother needs (a forward pass whose
    /// records are dropped can skip it; the output is the same).
    pub(crate) fn set_smoothing(&mut self, on: bool) {
        self.smoothing = on;
        if let Stage::Running(r) = &mut self.stage {
            r.filter.smoothing = on;
        }
    }

    pub(crate) fn estimates(&self) -> Option<Estimates> {
        let Stage::Running(r) = &self.stage else {
            return None;
        };
        let f = &r.filter;
        let n = &f.nominal;
        let (d, sigma) = f.sensor_to_pivot_m();
        let sd = |i: usize| f.cov[i][i].max(0.0).sqrt();
        Some(Estimates {
            world_from_sensor: n.world_from_sensor,
            gyr_bias_rad_s: n.gyr_bias_rad_s,
            acc_bias_m_s2: n.acc_bias_m_s2,
            acc_sensitivity: n.acc_sensitivity,
            gyr_sensitivity: n.gyr_sensitivity,
            shaft_direction: n.shaft.dir,
            shaft_offset_m: n.shaft.offset(),
            sensor_to_pivot_m: d,
            sensor_to_pivot_sigma_m: sigma,
            tilt_sigma_rad: sd(super::filter::TH).hypot(sd(super::filter::TH + 1)),
            heading_sigma_rad: sd(super::filter::TH + 2),
            pivot_mean_nis: r.consistency.mean_nis(),
        })
    }

    /// Where the recording stands, for an incomplete calibration's message.
    pub(crate) fn phase_name(&self) -> &'static str {
        match &self.stage {
            Stage::Searching { .. } => "before an initial rest was found",
            Stage::Running(r) => match r.phase {
                Phase::InitialRest => "during the initial rest",
                Phase::Calibrating { .. } => "during the pivot calibration",
                Phase::Tracking => "after the calibration",
            },
        }
    }

    pub(crate) fn push(
        &mut self,
        settings: &InstrumentSettings,
        sample: &ImuSample,
        dt_s: f64,
        out: &mut impl FnMut(StepRecord),
    ) {
        let sample = if finite(sample) {
            self.last_good = Some(*sample);
            *sample
        } else if let Some(good) = self.last_good {
            self.replaced += 1;
            good
        } else {
            // Nothing to hold yet: the sample is lost, but keeps its place in the output.
            self.replaced += 1;
            let index = self.next_in;
            self.next_in += 1;
            out(StepRecord {
                samples: vec![SampleRecord {
                    index,
                    world_from_sensor: DQuat::IDENTITY,
                    position_m: DVec3::ZERO,
                    at_rest: false,
                }],
                gain: Gain::None,
                correction: [0.0; N],
                shaft: ShaftLine::of_axis(settings.geometry.shaft_axis),
                tracking: false,
                duration_s: 0.0,
                in_port: true,
            });
            return;
        };
        let dt_s = if dt_s.is_finite() && dt_s > 0.0 {
            dt_s
        } else {
            self.nominal_dt_s
        };
        self.next_in += 1;
        self.elapsed_s += dt_s;
        if let Stage::Running(r) = &mut self.stage {
            if let Some((s, dt, rest)) = r.rest.push(sample, dt_s, r.filter.nominal.gyr_bias_rad_s)
            {
                r.advance(settings, &s, dt, rest, &mut self.status, out);
            }
            return;
        }
        if let Stage::Searching { block, .. } = &mut self.stage {
            block.push((sample, dt_s));
        }
        self.search(settings, out);
    }

    /// The end of the recording: everything still in the pipeline comes out.
    pub(crate) fn finish(
        &mut self,
        settings: &InstrumentSettings,
        out: &mut impl FnMut(StepRecord),
    ) {
        match &mut self.stage {
            Stage::Searching { block, first } => {
                emit_untracked(std::mem::take(block), *first, out);
                if self.status == CalibrationStatus::Pending {
                    self.status = CalibrationStatus::Failed(CalibrationErrorKind::NoInitialRest {
                        needed_s: settings.rest.initial_rest_s,
                        searched_s: self.elapsed_s,
                    });
                }
            }
            Stage::Running(r) => {
                while let Some((s, dt, rest)) = r.rest.finish_next(r.filter.nominal.gyr_bias_rad_s)
                {
                    r.advance(settings, &s, dt, rest, &mut self.status, out);
                }
                if !r.interval.is_empty() {
                    r.step(settings, &mut self.status, out);
                }
                if let Phase::Calibrating { .. } = r.phase {
                    r.judge(settings, &mut self.status);
                }
            }
        }
    }

    fn search(&mut self, settings: &InstrumentSettings, out: &mut impl FnMut(StepRecord)) {
        let Stage::Searching { block, first } = &mut self.stage else {
            return;
        };
        let duration_s: f64 = block.iter().map(|&(_, dt)| dt).sum();
        if duration_s < settings.rest.initial_rest_s {
            return;
        }
        let samples: Vec<ImuSample> = block.iter().map(|&(s, _)| s).collect();
        let m = Moments::of(&samples);
        let rs = &settings.rest;
        let still = m.acc_var_m2_s4.sqrt() <= rs.initial_max_acc_std_m_s2
            && m.gyr_var_rad2_s2.sqrt() <= rs.initial_max_gyr_std_rad_s
            && m.gyr_mean_rad_s.length() <= rs.initial_max_gyr_rad_s
            && (m.acc_mean_m_s2.length() - STANDARD_GRAVITY_M_S2).abs()
                <= rs.initial_max_gravity_error_m_s2;
        if !still {
            // Slide by half a block.
            let keep = block.split_off(block.len() / 2);
            let dropped = std::mem::replace(block, keep);
            let n = dropped.len() as u64;
            emit_untracked(dropped, *first, out);
            *first += n;
            if self.status == CalibrationStatus::Pending
                && self.elapsed_s > rs.initial_rest_timeout_s
            {
                self.status = CalibrationStatus::Failed(CalibrationErrorKind::NoInitialRest {
                    needed_s: rs.initial_rest_s,
                    searched_s: self.elapsed_s,
                });
            }
            return;
        }
        // Found: start the filter at the block's end, every block sample at its pose.
        if let CalibrationStatus::Failed(CalibrationErrorKind::NoInitialRest { .. }) = self.status {
            self.status = CalibrationStatus::Pending;
        }
        let noise = SampleNoise {
            gyr_rad_s: (m.gyr_var_rad2_s2 / 3.0)
                .sqrt()
                .max(settings.rest.gyr_noise_floor_rad_s / 3f64.sqrt()),
            acc_m_s2: (m.acc_var_m2_s4 / 3.0)
                .sqrt()
                .max(settings.rest.acc_noise_floor_m_s2 / 3f64.sqrt()),
            dt_s: self.nominal_dt_s,
        };
        let last = samples[samples.len() - 1];
        let mut filter = Filter::new(
            &settings.filter,
            &settings.geometry,
            m.acc_mean_m_s2,
            m.gyr_mean_rad_s,
            samples.len(),
            noise,
            last,
        );
        filter.smoothing = self.smoothing;
        let rest = RestDetector::new(&settings.rest, self.nominal_dt_s, &m, &samples);
        let samples_per_update =
            ((1.0 / (settings.filter.update_rate_hz * self.nominal_dt_s)).round() as usize).max(1);
        let q = filter.nominal.world_from_sensor;
        let p = filter.nominal.position_m;
        let first_index = *first;
        let record = StepRecord {
            samples: (0..samples.len() as u64)
                .map(|i| SampleRecord {
                    index: first_index + i,
                    world_from_sensor: q,
                    position_m: p,
                    at_rest: true,
                })
                .collect(),
            // The identity carries the first step's smoothed error unchanged over the
            // whole block: it is one pose.
            gain: Gain::Identity,
            correction: [0.0; N],
            shaft: filter.nominal.shaft,
            tracking: true,
            duration_s,
            in_port: true,
        };
        out(record);
        self.stage = Stage::Running(Box::new(Running {
            rest,
            filter,
            phase: Phase::InitialRest,
            interval: Vec::with_capacity(samples_per_update),
            samples_per_update,
            next_out: first_index + samples.len() as u64,
            filter_time_s: self.elapsed_s,
            port: PortState::In,
            consistency: Consistency::default(),
        }));
    }
}

fn emit_untracked(block: Vec<(ImuSample, f64)>, first: u64, out: &mut impl FnMut(StepRecord)) {
    if block.is_empty() {
        return;
    }
    let duration_s = block.iter().map(|&(_, dt)| dt).sum();
    out(StepRecord {
        samples: (0..block.len() as u64)
            .map(|i| SampleRecord {
                index: first + i,
                world_from_sensor: DQuat::IDENTITY,
                position_m: DVec3::ZERO,
                at_rest: false,
            })
            .collect(),
        gain: Gain::None,
        correction: [0.0; N],
        shaft: ShaftLine::of_axis(crate::instrument::ShaftAxis::PosX),
        tracking: false,
        duration_s,
        in_port: true,
    });
}

impl Running {
    fn advance(
        &mut self,
        settings: &InstrumentSettings,
        s: &ImuSample,
        dt_s: f64,
        rest: bool,
        status: &mut CalibrationStatus,
        out: &mut impl FnMut(StepRecord),
    ) {
        self.filter.propagate(s, dt_s, rest);
        self.filter_time_s += dt_s;
        self.interval.push(SampleRecord {
            index: self.next_out,
            world_from_sensor: self.filter.nominal.world_from_sensor,
            position_m: self.filter.nominal.position_m,
            at_rest: rest,
        });
        self.next_out += 1;
        if self.filter.interval_samples() >= self.samples_per_update {
            self.step(settings, status, out);
        }
    }

    fn step(
        &mut self,
        settings: &InstrumentSettings,
        status: &mut CalibrationStatus,
        out: &mut impl FnMut(StepRecord),
    ) {
        let line = self.filter.nominal.shaft;
        // The angular rate for the pivot constraint's Jacobian, from the samples around
        // the interval rather than in it (see `Filter::step`).
        let n = self.interval.len();
        let gyr_around = self.rest.gyr_around(n, n.max(2));
        let in_port = self.filter.in_port;
        let nis_before = self.filter.pivot_nis;
        let step = self.filter.step(gyr_around);
        let (sum, count) = self.filter.pivot_nis;
        let step_nis = if count > nis_before.1 {
            (sum - nis_before.0) / (count - nis_before.1) as f64
        } else {
            f64::NAN
        };
        match &mut self.phase {
            Phase::InitialRest => {
                if !step.rest {
                    self.phase = Phase::Calibrating {
                        started_s: self.filter_time_s - step.duration_s,
                        motion_s: step.duration_s,
                        pivoting_rad: step.lateral_rotation_rad,
                    };
                    self.filter.pivot_nis = (0.0, 0);
                }
            }
            Phase::Calibrating {
                started_s,
                motion_s,
                pivoting_rad,
            } => {
                if !step.rest {
                    *motion_s += step.duration_s;
                }
                *pivoting_rad += step.lateral_rotation_rad;
                let c = &settings.calibration;
                if (step.rest && *motion_s >= c.min_motion_s)
                    || self.filter_time_s - *started_s >= c.max_s
                {
                    self.judge(settings, status);
                }
            }
            Phase::Tracking => {
                self.watch_port(settings, &step);
                self.consistency
                    .push(step_nis, step.duration_s, &settings.consistency);
            }
        }
        out(StepRecord {
            samples: std::mem::take(&mut self.interval),
            gain: step.smoothing.map_or(Gain::None, Gain::Factors),
            correction: step.correction,
            shaft: line,
            tracking: true,
            duration_s: step.duration_s,
            in_port,
        });
    }

    /// Withdrawals and reinsertions (see `port.rs`), after each step while tracking.
    fn watch_port(&mut self, settings: &InstrumentSettings, step: &Step) {
        let f = &mut self.filter;
        let n = f.nominal;
        if self.port.is_in() {
            let u = n.world_from_sensor * n.shaft.dir;
            let depth_rate_m_s = u.dot(n.velocity_m_s);
            let rate_var: f64 = (0..3)
                .map(|i| {
                    (0..3)
                        .map(|j| u[i] * f.cov[V + i][V + j] * u[j])
                        .sum::<f64>()
                })
                .sum();
            let rate = (depth_rate_m_s, rate_var.max(0.0).sqrt());
            if PortState::withdrawn(step.below_min_depth_m, rate, &settings.port) {
                f.in_port = false;
                self.port = PortState::Out {
                    since_s: self.filter_time_s,
                    last_search_s: self.filter_time_s,
                    steps: Vec::new(),
                };
            }
            return;
        }
        let pose = StepPose {
            t_s: self.filter_time_s,
            world_from_sensor: n.world_from_sensor,
            position_m: n.position_m,
            shaft: n.shaft,
            lateral_rotation_rad: step.lateral_rotation_rad,
        };
        let sensor_to_tip_m = f.shaft().sensor_to_tip_m;
        let sd = |i: usize| {
            (0..3)
                .map(|k| f.cov[i + k][i + k])
                .fold(0.0, f64::max)
                .sqrt()
        };
        let scale = settings.port.drift_prior_scale;
        let prior = DriftPrior {
            velocity_sigma_m_s: scale * sd(V),
            acceleration_sigma_m_s2: scale * sd(BA),
        };
        let Some(fit) = self
            .port
            .push_out(pose, sensor_to_tip_m, &prior, &settings.port)
        else {
            return;
        };
        // What the fit calls the pivot, in the strapdown's coordinates, is its drift: the
        // port is taken to be the one it left (see `port.rs` for why another cannot be told).
        self.consistency.reset();
        f.anchor = Some(Anchor {
            position_error_m: fit.pivot_m,
            position_sigma_m: fit.pivot_sigma_m,
            velocity_error_m_s: fit.velocity_error_m_s,
            velocity_sigma_m_s: fit.velocity_sigma_m_s,
        });
        f.in_port = true;
        self.port = PortState::In;
    }

    /// Ends the calibration: judges the filter's estimate, then tracks with the depth
    /// range enforced.
    fn judge(&mut self, settings: &InstrumentSettings, status: &mut CalibrationStatus) {
        let Phase::Calibrating {
            started_s,
            pivoting_rad,
            ..
        } = self.phase
        else {
            return;
        };
        self.phase = Phase::Tracking;
        self.filter.enforce_depth_range = true;
        let (d, sigma) = self.filter.sensor_to_pivot_m();
        let (nis_sum, nis_count) = self.filter.pivot_nis;
        let mean_nis = if nis_count > 0 {
            nis_sum / nis_count as f64
        } else {
            f64::INFINITY
        };
        let shaft = self.filter.shaft();
        let depth_m = shaft.sensor_to_tip_m - d;
        let (min_m, max_m) = shaft.depth_range_m;
        let c = &settings.calibration;
        let sigma_m = sigma * mean_nis.max(1.0).sqrt();
        let axis = settings.geometry.shaft_axis;
        let misalignment_rad = self.filter.nominal.shaft.angle_from(shaft.axis);
        let result = if mean_nis.is_nan()
            || mean_nis > c.max_mean_nis
            || misalignment_rad > c.max_misalignment_rad
        {
            Err(CalibrationErrorKind::ShaftAxisMismatch {
                configured: axis,
                suggested: None,
                mean_nis,
            })
        } else if d < 0.0 && depth_m > max_m {
            Err(CalibrationErrorKind::ShaftAxisMismatch {
                configured: axis,
                suggested: Some(axis.reversed()),
                mean_nis,
            })
        } else if sigma_m > c.max_sigma_m {
            Err(CalibrationErrorKind::NotEnoughMotion {
                sigma_m,
                max_sigma_m: c.max_sigma_m,
                pivoting_rad,
            })
        } else if depth_m < min_m || depth_m > max_m {
            Err(CalibrationErrorKind::DepthOutOfRange {
                depth_m,
                min_m,
                max_m,
            })
        } else {
            Ok(Calibration {
                shaft_axis: axis,
                sensor_to_pivot_m: d,
                sensor_to_pivot_sigma_m: sigma_m,
                depth_m,
                shaft_offset_m: self.filter.nominal.shaft.offset_m,
                shaft_misalignment_rad: misalignment_rad,
                mean_nis,
                pivoting_rad,
                duration_s: self.filter_time_s - started_s,
                ended_at_s: self.filter_time_s,
                gyr_bias_rad_s: self.filter.nominal.gyr_bias_rad_s,
                gravity_m_s2: self.filter.gravity_m_s2,
            })
        };
        *status = match result {
            Ok(c) => CalibrationStatus::Calibrated(c),
            Err(e) => CalibrationStatus::Failed(e),
        };
    }
}

/// Everything the live tracker carries from one sample to the next.
#[derive(Debug, Clone, PartialEq)]
pub struct InstrumentState {
    core: Core,
    lag: FixedLag,
    output: OutputSmoother,
}

/// The live instrument tracker of one IMU.
#[derive(Debug, Clone, PartialEq)]
pub struct InstrumentTracker {
    settings: InstrumentSettings,
    state: InstrumentState,
}

/// Checks the settings' ranges.
pub(crate) fn validate(settings: &InstrumentSettings, dt_s: f64) -> Result<(), CalibrationError> {
    let bad = |what: &str| Err(CalibrationError::InvalidSettings(what.to_owned()));
    let g = &settings.geometry;
    let (lo, hi) = g.depth_range_m();
    if !(dt_s.is_finite() && (1e-5..=1.0).contains(&dt_s)) {
        return bad("the sample period must be between 10 µs and 1 s");
    }
    let windows = [
        settings.rest.window_s,
        settings.rest.initial_rest_s,
        settings.live_lag_s,
        settings.depth_smoothing_s,
        settings.orientation_smoothing_s,
        settings.rest_smoothing_s,
    ];
    if windows.iter().any(|w| !(w.is_finite() && *w <= 10.0)) {
        return bad("windows, lags and rest times must be at most 10 s");
    }
    if !(g.sensor_to_tip_m.is_finite() && g.sensor_to_tip_m > 0.0 && g.sensor_to_tip_m < 5.0) {
        return bad("sensor_to_tip_m must be between 0 and 5 m");
    }
    if !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && lo < hi && hi <= g.sensor_to_tip_m) {
        return bad("the depth range must satisfy 0 ≤ min_depth_m < max_depth_m ≤ sensor_to_tip_m");
    }
    let f = &settings.filter;
    if !(f.update_rate_hz.is_finite() && f.update_rate_hz >= 0.1) {
        return bad("update_rate_hz must be at least 0.1");
    }
    let positive = [
        f.pivot_position_sigma_m,
        f.pivot_velocity_sigma_m_s,
        f.zero_velocity_sigma_m_s,
        f.prior_depth_sigma_m,
        f.noise.acc_m_s2_sqrt_hz,
        f.noise.gyr_rad_s_sqrt_hz,
        settings.rest.window_s,
        settings.rest.initial_rest_s,
    ];
    if positive.iter().any(|x| !(x.is_finite() && *x > 0.0)) {
        return bad("noise levels, sigmas and the rest windows must be positive");
    }
    let non_negative = [
        f.shaft_offset_sigma_m,
        f.initial_tilt_sigma_rad,
        f.noise.acc_bias_walk_m_s2_sqrt_s,
        f.noise.gyr_bias_walk_rad_s_sqrt_s,
        f.noise.acc_bias_sigma_m_s2,
        settings.live_lag_s,
        settings.depth_smoothing_s,
        settings.orientation_smoothing_s,
        settings.rest_smoothing_s,
        settings.calibration.min_motion_s,
        settings.calibration.max_s,
        settings.calibration.max_sigma_m,
    ];
    if non_negative.iter().any(|x| !(x.is_finite() && *x >= 0.0)) {
        return bad("offsets, walks, the live lag and the calibration limits must not be negative");
    }
    Ok(())
}

impl InstrumentTracker {
    /// A tracker that has seen nothing; samples are nominally `nominal_dt_s` apart.
    pub fn new(settings: InstrumentSettings, nominal_dt_s: f64) -> Result<Self, CalibrationError> {
        validate(&settings, nominal_dt_s)?;
        Ok(Self {
            state: InstrumentState {
                core: Core::new(&settings, nominal_dt_s),
                lag: FixedLag::new(settings.live_lag_s),
                output: OutputSmoother::new(
                    settings.depth_smoothing_s,
                    settings.orientation_smoothing_s,
                    settings.rest_smoothing_s,
                    nominal_dt_s,
                ),
            },
            settings,
        })
    }

    /// A tracker continuing from a saved state, with the settings it was made with.
    pub fn from_state(settings: InstrumentSettings, state: InstrumentState) -> Self {
        Self { settings, state }
    }

    /// The state to save.
    pub fn state(&self) -> &InstrumentState {
        &self.state
    }

    /// The settings.
    pub fn settings(&self) -> &InstrumentSettings {
        &self.settings
    }

    /// Where the pivot calibration stands.
    pub fn calibration(&self) -> CalibrationStatus {
        self.state.core.status()
    }

    /// The filter's current estimates of the sensor's errors and of the shaft (the state
    /// of the filter, as of the newest sample out of the rest detector's delay line);
    /// `None` before the initial rest was found.
    pub fn estimates(&self) -> Option<Estimates> {
        self.state.core.estimates()
    }

    /// Processes one sample, taken `dt_s` after the previous one (a non-finite or
    /// non-positive `dt_s` means the nominal period); the poses that are now ready go to
    /// `on_pose`, in input order.
    pub fn push(&mut self, sample: &ImuSample, dt_s: f64, mut on_pose: impl FnMut(InstrumentPose)) {
        let InstrumentState { core, lag, output } = &mut self.state;
        let shaft = *core.shaft();
        let mut smooth = |pose| output.push(pose, &mut on_pose);
        core.push(&self.settings, sample, dt_s, &mut |record| {
            lag.push(record, &shaft, &mut smooth)
        });
    }

    /// The end of a recording: the poses of every sample still in the pipeline.
    pub fn finish(&mut self, mut on_pose: impl FnMut(InstrumentPose)) {
        let InstrumentState { core, lag, output } = &mut self.state;
        let shaft = *core.shaft();
        {
            let mut smooth = |pose| output.push(pose, &mut on_pose);
            core.finish(&self.settings, &mut |record| {
                lag.push(record, &shaft, &mut smooth)
            });
            lag.finish(&shaft, &mut smooth);
        }
        output.finish(&mut on_pose);
    }
}
