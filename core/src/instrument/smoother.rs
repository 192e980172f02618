//! Rauch-Tung-Striebel smoothing of the instrument filter (Rauch, Tung & Striebel,
//! "Maximum likelihood estimates of linear dynamic systems", AIAA J. 3(8), 1965; in the
//! error-state form of Särkkä, "Bayesian Filtering and Smoothing", 2013, §8.2 eqs.
//! 8.6-8.7, with the nominal trajectory as the linearisation point).
//!
//! Per filter step `k` the filter hands over a [`StepRecord`]: the nominal pose of every
//! sample of the interval ending at `k` (propagated from the posterior at `k − 1`), the
//! gain `Gₖ₋₁ = P⁺ₖ₋₁·Φₖᵀ·(P⁻ₖ)⁻¹` and the correction `Δₖ` applied at `k`. With `eₖ` the
//! smoothed error relative to the posterior at `k` (zero at the newest step), the smoothed
//! error relative to the prior at `k` is `eₖ + Δₖ`, and one step back
//!
//! ```text
//! eₖ₋₁ = Gₖ₋₁ · (eₖ + Δₖ)
//! ```
//!
//! (the RTS mean recursion; the prior's own error is zero by the error-state reset).
//! Inside an interval the error is interpolated linearly from `eₖ₋₁` (its start) to
//! `eₖ + Δₖ` (its end), so the output has no steps at the updates.
//!
//! - **Fixed lag** ([`FixedLag`], live): the recursion over the last `lag` seconds of
//!   records at every step, emitting the oldest (Moore, "Discrete-time fixed-lag
//!   smoothing algorithms", Automatica 9(2), 1973, computed here by re-running the RTS
//!   mean recursion over the window, which with the stored gains costs one matrix-vector
//!   product per record).
//! - **Fixed interval** (offline): the recursion over the whole recording, the records
//!   regenerated chunk by chunk from checkpoints of the filter (see `batch.rs`), so memory
//!   stays bounded for recordings of any length.

use std::collections::VecDeque;

use glam::{DQuat, DVec3};

use super::filter::{Cov, ErrVec, Shaft, ShaftLine, SmootherFactors, DIR, N, OFF, P, TH};
use super::tracker::InstrumentPose;
use crate::linalg;
use crate::rotation::{exp_rotation, log_rotation};

/// The nominal pose of one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleRecord {
    /// Index of the sample in the input.
    pub index: u64,
    /// `world_from_sensor`.
    pub world_from_sensor: DQuat,
    /// Sensor position, world frame, metres.
    pub position_m: DVec3,
    /// Whether it was judged at rest.
    pub at_rest: bool,
}

/// One filter step, as the smoother needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct StepRecord {
    /// The samples of the interval.
    pub samples: Vec<SampleRecord>,
    /// How the smoothed error passes back through this step.
    pub gain: Gain,
    /// `Δₖ`.
    pub correction: ErrVec,
    /// The shaft line the samples were computed with.
    pub shaft: ShaftLine,
    /// Whether the filter was running (false: the samples before an initial rest was
    /// found; their pose is meaningless).
    pub tracking: bool,
    /// The interval's length, seconds.
    pub duration_s: f64,
    /// Whether the shaft was in its port.
    pub in_port: bool,
}

/// `Gₖ₋₁` of a step, in the form at hand.
#[derive(Debug, Clone, PartialEq)]
pub enum Gain {
    /// Nothing before this step is smoothed through it (samples before the filter
    /// started, or a covariance that was not positive definite).
    None,
    /// `G = I`: the step is the same pose as the one before (the initial rest's block).
    Identity,
    /// The factors, applied on demand (one solve per use: the offline smoother uses each
    /// step once).
    Factors(Box<SmootherFactors>),
    /// The matrix itself (the fixed-lag smoother uses each step many times).
    Matrix(Box<Cov>),
}

impl Gain {
    /// `G · e`.
    pub fn apply(&self, e: &ErrVec) -> ErrVec {
        match self {
            Gain::None => [0.0; N],
            Gain::Identity => *e,
            Gain::Factors(f) => {
                linalg::mul_vec(&f.posterior_phi_t, &linalg::solve(&f.prior_cholesky, e))
            }
            Gain::Matrix(g) => linalg::mul_vec(g, e),
        }
    }

    /// The matrix form (for repeated use).
    pub fn into_matrix(self) -> Self {
        match self {
            Gain::Factors(f) => Gain::Matrix(Box::new(linalg::mul_inverse(
                &f.posterior_phi_t,
                &f.prior_cholesky,
            ))),
            other => other,
        }
    }
}

/// Adds `b` to `a`.
fn add(a: &ErrVec, b: &ErrVec) -> ErrVec {
    std::array::from_fn(|i| a[i] + b[i])
}

impl StepRecord {
    /// One step of the backward recursion: from `e` (smoothed error relative to this
    /// step's posterior) to the previous step's, and the error at this interval's end.
    pub fn back(&self, e: &ErrVec) -> (ErrVec, ErrVec) {
        let at_end = add(e, &self.correction);
        let previous = self.gain.apply(&at_end);
        (previous, at_end)
    }

    /// Emits the samples with the smoothed error interpolated from `start` to `end`.
    pub fn emit(
        &self,
        shaft: &Shaft,
        start: &ErrVec,
        end: &ErrVec,
        out: &mut impl FnMut(InstrumentPose),
    ) {
        let (start, end) = if self.tracking {
            (start, end)
        } else {
            (&[0.0; N], &[0.0; N])
        };
        let n = self.samples.len() as f64;
        for (j, s) in self.samples.iter().enumerate() {
            let tau = (j + 1) as f64 / n;
            let e = |i: usize| (1.0 - tau) * start[i] + tau * end[i];
            let dth = DVec3::new(e(TH), e(TH + 1), e(TH + 2));
            let dp = DVec3::new(e(P), e(P + 1), e(P + 2));
            let q = (exp_rotation(dth) * s.world_from_sensor).normalize();
            let p = s.position_m + dp;
            let line = self
                .shaft
                .corrected([e(OFF), e(OFF + 1)], [e(DIR), e(DIR + 1)]);
            out(InstrumentPose {
                index: s.index,
                world_from_sensor: q,
                tip_m: shaft.tip_m(q, p, &line),
                depth_m: shaft.depth_m(q, p, &line),
                sensor_position_m: p,
                at_rest: s.at_rest,
                tracking: self.tracking,
                in_port: self.in_port,
            });
        }
    }
}

/// The live output: a fixed-lag smoother over the last `lag_s` seconds of filter steps.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedLag {
    records: VecDeque<StepRecord>,
    buffered_s: f64,
    lag_s: f64,
}

impl FixedLag {
    /// A smoother that delays its output by `lag_s` (0: the filter's estimate itself).
    pub fn new(lag_s: f64) -> Self {
        Self {
            records: VecDeque::new(),
            buffered_s: 0.0,
            lag_s: lag_s.max(0.0),
        }
    }

    /// Adds a step; emits the records that are now `lag_s` old.
    pub fn push(
        &mut self,
        mut record: StepRecord,
        shaft: &Shaft,
        out: &mut impl FnMut(InstrumentPose),
    ) {
        if self.lag_s > 0.0 {
            record.gain = std::mem::replace(&mut record.gain, Gain::None).into_matrix();
        }
        self.buffered_s += record.duration_s;
        self.records.push_back(record);
        while let Some(oldest) = self.records.front() {
            if self.buffered_s - oldest.duration_s < self.lag_s - 1e-9 {
                break;
            }
            self.emit_oldest(shaft, out);
        }
    }

    fn emit_oldest(&mut self, shaft: &Shaft, out: &mut impl FnMut(InstrumentPose)) {
        let mut e = [0.0; N];
        for r in self.records.iter().skip(1).rev() {
            e = r.back(&e).0;
        }
        if let Some(oldest) = self.records.pop_front() {
            let (start, end) = oldest.back(&e);
            oldest.emit(shaft, &start, &end, out);
            self.buffered_s -= oldest.duration_s;
        }
    }

    /// Emits everything (the end of a recording).
    pub fn finish(&mut self, shaft: &Shaft, out: &mut impl FnMut(InstrumentPose)) {
        let mut errors = Vec::with_capacity(self.records.len());
        let mut e = [0.0; N];
        for r in self.records.iter().rev() {
            let (start, end) = r.back(&e);
            errors.push((start, end));
            e = start;
        }
        for (r, (start, end)) in self.records.iter().zip(errors.iter().rev()) {
            r.emit(shaft, start, end, out);
        }
        self.records.clear();
        self.buffered_s = 0.0;
    }
}

/// Weights of a Hann window over `2·half + 1` samples (Blackman & Tukey, "The measurement
/// of power spectra", 1958): `w(k) = cos²(π·k / (2·half + 2))` for `k = −half..=half`.
fn hann(half: usize) -> Vec<f64> {
    let n = 2.0 * half as f64 + 2.0;
    (0..=2 * half)
        .map(|i| {
            let k = i as f64 - half as f64;
            libm::cos(std::f64::consts::PI * k / n).powi(2)
        })
        .collect()
}

/// The last stage: centred Hann-window averages over the output of the depth (wide: the
/// insertion depth of a hand-held instrument changes over hundreds of milliseconds, while
/// each filter correction shifts it in steps) and of the orientation (narrow: above ~25 Hz
/// there is no instrument motion, only gyro and quantisation noise, which would otherwise
/// add to the tip's path length). Physiological tremor (8-12 Hz) passes the orientation
/// window nearly unchanged; it barely moves the depth. Delays by half the wider window.
#[derive(Debug, Clone, PartialEq)]
pub struct OutputSmoother {
    depth_weights: Vec<f64>,
    rotation_weights: Vec<f64>,
    /// Uniform weights over the rest window.
    rest_weights: Vec<f64>,
    /// Hann weights over the rest window: for where the shaft crosses the port.
    crossing_weights: Vec<f64>,
    half: usize,
    buffer: VecDeque<Buffered>,
    /// Poses in `buffer` not emitted yet.
    pending: usize,
}

/// A pose in the smoother's window, with what every window it falls in reads of it
/// computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Buffered {
    pose: InstrumentPose,
    /// Where the shaft crosses the pivot's depth, world frame, metres.
    crossing_m: DVec3,
}

impl Buffered {
    fn new(pose: InstrumentPose) -> Self {
        let u = (pose.tip_m - pose.sensor_position_m).normalize_or_zero();
        Self {
            pose,
            crossing_m: pose.tip_m - pose.depth_m * u,
        }
    }
}

/// The poses in the window of `weights` centred on `buffer[i]` with their weights, in
/// order: those tracked (and at rest, with `rest_only`).
fn window<'a>(
    buffer: &'a VecDeque<Buffered>,
    weights: &'a [f64],
    i: usize,
    rest_only: bool,
) -> impl Iterator<Item = (f64, &'a Buffered)> + 'a {
    let half = weights.len() / 2;
    let first = i.saturating_sub(half);
    let end = (i + half + 1).min(buffer.len());
    weights[half - (i - first)..]
        .iter()
        .zip(buffer.range(first..end))
        .filter(move |(_, b)| b.pose.tracking && b.pose.in_port && (!rest_only || b.pose.at_rest))
        .map(|(&w, b)| (w, b))
}

impl OutputSmoother {
    /// Windows of `depth_s`, `rotation_s` and `rest_s` (total widths, seconds) at samples
    /// `dt_s` apart; 0 turns one off.
    pub fn new(depth_s: f64, rotation_s: f64, rest_s: f64, dt_s: f64) -> Self {
        let half = |w: f64| ((w / dt_s / 2.0).round().max(0.0) as usize).min(100_000);
        let (hd, hr, hs) = (half(depth_s), half(rotation_s), half(rest_s));
        Self {
            depth_weights: hann(hd),
            rotation_weights: hann(hr),
            rest_weights: vec![1.0; 2 * hs + 1],
            crossing_weights: hann(hs),
            half: hd.max(hr).max(hs),
            buffer: VecDeque::new(),
            pending: 0,
        }
    }

    fn smoothed(&self, i: usize) -> InstrumentPose {
        let c = self.buffer[i].pose;
        // Out of the port there is no pivot to smooth about: the strapdown's pose as it is.
        if !c.tracking || !c.in_port {
            return c;
        }
        let buffer = &self.buffer;
        // At a rest the instrument does not move at all: the mean over the rest's samples
        // near this one (an estimate that jitters there only adds path length).
        let at_rest = c.at_rest;
        let (depth_weights, rotation_weights) = if at_rest {
            (&self.rest_weights, &self.rest_weights)
        } else {
            (&self.depth_weights, &self.rotation_weights)
        };
        // Depth, and where the shaft crosses the pivot's depth: the pivot plus the filter's
        // lateral wander of the shaft there, which is noise about a fixed port.
        let (mut wsum, mut depth) = (0.0, 0.0);
        for (w, b) in window(buffer, depth_weights, i, at_rest) {
            wsum += w;
            depth += w * b.pose.depth_m;
        }
        let depth = depth / wsum;
        let crossing_weights = if at_rest {
            &self.rest_weights
        } else {
            &self.crossing_weights
        };
        let (mut wsum, mut crossing) = (0.0, DVec3::ZERO);
        for (w, b) in window(buffer, crossing_weights, i, at_rest) {
            wsum += w;
            crossing += w * b.crossing_m;
        }
        let crossing = crossing / wsum;
        let inv = c.world_from_sensor.inverse();
        let (mut wsum, mut rot) = (0.0, DVec3::ZERO);
        for (w, b) in window(buffer, rotation_weights, i, at_rest) {
            wsum += w;
            rot += w * log_rotation(inv * b.pose.world_from_sensor);
        }
        let q = (c.world_from_sensor * exp_rotation(rot / wsum)).normalize();
        // Sensor → tip in the world, turned with the orientation, from the crossing.
        let turn = q * inv;
        let sensor_to_tip = turn * (c.tip_m - c.sensor_position_m);
        let tip = crossing + depth * sensor_to_tip.normalize_or_zero();
        InstrumentPose {
            world_from_sensor: q,
            tip_m: tip,
            depth_m: depth,
            sensor_position_m: tip - sensor_to_tip,
            ..c
        }
    }

    /// Adds a pose (in order); emits the one half a window back.
    pub fn push(&mut self, pose: InstrumentPose, out: &mut impl FnMut(InstrumentPose)) {
        self.buffer.push_back(Buffered::new(pose));
        self.pending += 1;
        if self.pending > self.half {
            let i = self.buffer.len() - self.pending;
            out(self.smoothed(i));
            self.pending -= 1;
            while self.buffer.len() > 2 * self.half + 1 {
                self.buffer.pop_front();
            }
        }
    }

    /// Emits what is left.
    pub fn finish(&mut self, out: &mut impl FnMut(InstrumentPose)) {
        while self.pending > 0 {
            let i = self.buffer.len() - self.pending;
            out(self.smoothed(i));
            self.pending -= 1;
        }
        self.buffer.clear();
    }
}
