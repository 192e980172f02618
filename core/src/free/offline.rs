//! The offline tracker for recordings: the live filter's model run forward with 15 error
//! states (attitude, gyro bias, velocity, position, accelerometer bias), then a
//! Rauch-Tung-Striebel smoother backwards over its Kalman steps (Rauch, Tung & Striebel,
//! "Maximum likelihood estimates of linear dynamic systems", AIAA J. 3(8), 1965; in
//! error-state form as in Solà 2017 §7 with the correction of each step carried back).
//! Every sample then gets the smoothed correction, interpolated linearly between steps.
//!
//! What the smoother adds over the live filter: every motion is bracketed by rests on both
//! sides, so the zero-velocity updates after a motion correct the tilt, gyro bias and
//! velocity during it; the gyro bias between two rests is interpolated instead of carried
//! forward; and rests are detected acausally (a rest starts where the sensor became still,
//! not `min_duration_s` later).

// Index loops read like the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use glam::DVec3;

use super::ins::{self, InsSettings, StepRecord};
use super::live::{LiveFilter, LiveSettings};
use super::position::{smooth_positions, PositionSettings};
use super::Output;
use crate::linalg::{self, Mat};
use crate::profile::ImuSample;
use crate::rotation::exp_rotation;

/// Number of error states of the smoother.
pub const N: usize = 12;

/// Settings of the offline tracker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfflineSettings {
    /// The filter run forward (its `ins` noise model and rest thresholds).
    pub forward: LiveSettings,
    /// Mark a rest from where the sensor became still, not from where the detector's
    /// minimum duration was reached.
    pub backdate_rests: bool,
    /// Run the backward pass (false: forward filter only, for comparison).
    pub smooth: bool,
    /// The position smoother run on the smoothed orientation.
    pub position: PositionSettings,
}

impl Default for OfflineSettings {
    fn default() -> Self {
        Self {
            forward: LiveSettings {
                ins: InsSettings {
                    // The smoother interpolates the bias between the rests on both sides of
                    // a motion; a stiffer bias model (a quarter of VQF's forgetting rate,
                    // tuned) keeps the interpolation from following unmodelled
                    // rotation-dependent gyro errors into the heading. The live filter has
                    // no rest ahead of it and needs its bias to follow them.
                    gyr_bias_walk_rad_s_sqrt_s: 0.0025f64.to_radians(),
                    ..InsSettings::default()
                },
                ..LiveSettings::default()
            },
            backdate_rests: true,
            smooth: true,
            position: PositionSettings::default(),
        }
    }
}

/// Rest flags of a whole recording: the live detector's, with each rest extended back to
/// where its stillness began when `backdate`.
pub fn rest_flags(
    samples: &[ImuSample],
    dt_s: f64,
    settings: &LiveSettings,
    backdate: bool,
) -> Vec<bool> {
    let mut f = LiveFilter::<9>::new(*settings);
    let mut flags: Vec<bool> = samples.iter().map(|s| f.update(s, dt_s).at_rest).collect();
    if backdate {
        let back = (settings.rest.min_duration_s / dt_s).round() as usize;
        let mut i = 1;
        while i < flags.len() {
            if flags[i] && !flags[i - 1] {
                for flag in &mut flags[i.saturating_sub(back)..i] {
                    *flag = true;
                }
            }
            i += 1;
        }
    }
    flags
}

/// One recorded Kalman step: the sample index it ran at and what it did.
struct Step {
    sample: usize,
    record: Box<StepRecord<N>>,
}

/// Smooths a whole recording (constant sample period `dt_s`).
pub fn smooth(samples: &[ImuSample], dt_s: f64, settings: &OfflineSettings) -> Vec<Output> {
    let rest = rest_flags(samples, dt_s, &settings.forward, settings.backdate_rests);

    // Forward pass, recording every step.
    let mut filter = LiveFilter::<N>::new(settings.forward);
    let mut out = Vec::with_capacity(samples.len());
    let mut velocity = Vec::with_capacity(samples.len());
    let mut steps: Vec<Step> = Vec::new();
    let mut start: Option<(usize, Mat<N>)> = None;
    for (i, s) in samples.iter().enumerate() {
        let mut record = None;
        let o = filter.update_with(
            s,
            dt_s,
            Some(rest[i]),
            Some(&mut |r| record = Some(Box::new(r))),
        );
        let nominal = &filter.state().ins.nominal;
        if o.started && start.is_none() {
            start = Some((i, filter.state().ins.cov));
        }
        if let Some(record) = record {
            steps.push(Step { sample: i, record });
        }
        out.push(Output {
            world_from_sensor: nominal.world_from_sensor,
            position_m: nominal.position_m,
            at_rest: rest[i],
        });
        velocity.push(nominal.velocity_m_s);
    }
    let Some((start_sample, start_cov)) = start else {
        return out;
    };
    if !settings.smooth {
        return out;
    }
    // Before the start-up rest ended there is no estimate: use the first one.
    let first = out[start_sample];
    for o in &mut out[..start_sample] {
        o.world_from_sensor = first.world_from_sensor;
        o.position_m = first.position_m;
    }

    // Backward pass. `smoothed[k]` is the smoothed error state at step k relative to the
    // forward filter's state after that step; the start counts as step "−1" with the
    // initial covariance and no correction.
    let k_last = steps.len();
    let mut smoothed = vec![[0.0; N]; k_last + 1];
    // Index 0 = the start, index k+1 = step k.
    let p_post = |k: usize| -> &Mat<N> {
        if k == 0 {
            &start_cov
        } else {
            &steps[k - 1].record.p_post
        }
    };
    for k in (0..k_last).rev() {
        // Between node k (the start or step k−1) and node k+1 (step k).
        let next = &steps[k].record;
        let Some(p_pred_inv) = linalg::spd_inverse(&next.p_pred) else {
            continue;
        };
        // C = P⁺_k Φᵀ (P⁻_{k+1})⁻¹
        let c = linalg::mul(&linalg::mul_transpose(p_post(k), &next.phi), &p_pred_inv);
        let mut target = smoothed[k + 1];
        for (t, d) in target.iter_mut().zip(&next.correction) {
            *t += d;
        }
        let mut s = [0.0; N];
        for (i, si) in s.iter_mut().enumerate() {
            *si = (0..N).map(|j| c[i][j] * target[j]).sum();
        }
        smoothed[k] = s;
    }

    // Apply, interpolating between nodes.
    let apply = |o: &mut Output, v: &mut DVec3, c: &[f64; N]| {
        let d = |i: usize| DVec3::new(c[i], c[i + 1], c[i + 2]);
        o.world_from_sensor = (exp_rotation(d(ins::TH)) * o.world_from_sensor).normalize();
        o.position_m += d(ins::P);
        *v += d(ins::V);
    };
    let mut node_sample = start_sample;
    for k in 0..k_last {
        let end = steps[k].sample;
        let from = smoothed[k];
        let mut to = smoothed[k + 1];
        for (t, d) in to.iter_mut().zip(&steps[k].record.correction) {
            *t += d;
        }
        let span = (end - node_sample) as f64;
        for j in (node_sample + 1)..end {
            let f = (j - node_sample) as f64 / span;
            let mut c = [0.0; N];
            for i in 0..N {
                c[i] = (1.0 - f) * from[i] + f * to[i];
            }
            apply(&mut out[j], &mut velocity[j], &c);
        }
        apply(&mut out[end], &mut velocity[end], &smoothed[k + 1]);
        node_sample = end;
    }
    let c0 = smoothed[0];
    for j in 0..=start_sample {
        apply(&mut out[j], &mut velocity[j], &c0);
    }

    // Position: a second smoother on the smoothed orientation, without the velocity prior
    // (which keeps tilt right but would shrink the path). Gravity as read at the rests.
    let (sum, count) = samples
        .iter()
        .zip(&rest)
        .filter(|(_, &r)| r)
        .fold((0.0, 0usize), |(s, c), (x, _)| {
            (s + x.acc_m_s2.length(), c + 1)
        });
    let gravity_m_s2 = if count > 0 {
        sum / count as f64
    } else {
        filter.state().ins.nominal.gravity_m_s2
    };
    let quats: Vec<_> = out.iter().map(|o| o.world_from_sensor).collect();
    let positions = smooth_positions(
        samples,
        dt_s,
        &quats,
        &rest,
        gravity_m_s2,
        &settings.position,
    );
    for (o, p) in out.iter_mut().zip(positions) {
        o.position_m = p;
    }
    out
}
