//! Free-mode position for recordings: a second error-state smoother, run on the smoothed
//! orientation, that only has to make the path consistent with the rests.
//!
//! Free-mode position is hypersensitive to everything the orientation smoother cannot see:
//! a tilt error of 0.01° is 1.7 mm/s² of horizontal acceleration, 0.5 m after 25 s; an
//! accelerometer scale error of 0.2 % between axes reads as a vertical acceleration that
//! changes with orientation. So this smoother estimates exactly those, as an error state over
//! the epochs of [`super::ins`] (same epoch sums, same Kalman-step cadence):
//!
//! | index | block | meaning |
//! | --- | --- | --- |
//! | 0..3 | δv | velocity, m/s, world |
//! | 3..6 | δp | position, m, world |
//! | 6..9 | δθ | residual attitude error, rad, world (random walk) |
//! | 9..12 | δb_a | accelerometer bias, m/s², sensor frame (constant) |
//! | 12..15 | δk_a | accelerometer scale-factor error, sensor axes (constant) |
//!
//! with f_true = f − b_a − diag(f)·k_a, so δv̇ = −`[f_w]×` δθ − R (δb_a + diag(f) δk_a).
//! Zero-velocity updates at every rest are the only measurements; the smoother is a
//! Rauch-Tung-Striebel pass over the epochs (as in [`super::offline`]). A linear velocity
//! de-drift between rests is the special case of one constant world-frame acceleration
//! error per motion; here the error follows the orientation (bias and scale are sensor-frame
//! constants seen through the changing attitude) and the residual tilt is a random walk.

// Index loops read like the matrix algebra they implement.
#![allow(clippy::needless_range_loop)]

use glam::{DMat3, DQuat, DVec3};

use crate::linalg::{self, set_block, Mat};
use crate::profile::ImuSample;
use crate::rotation::{exp_rotation, skew};

const N: usize = 15;
const V: usize = 0;
const P: usize = 3;
const TH: usize = 6;
const BA: usize = 9;
const KA: usize = 12;

/// Noise model of the position smoother.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionSettings {
    /// Kalman step period, seconds.
    pub kf_period_s: f64,
    /// White acceleration noise, m/s²/√Hz: accelerometer noise and fast orientation errors.
    pub acc_noise_m_s2_sqrt_hz: f64,
    /// Random walk of the residual attitude error, rad/√s.
    pub tilt_walk_rad_sqrt_s: f64,
    /// Prior uncertainty of the residual attitude error, rad.
    pub tilt_initial_rad: f64,
    /// Prior uncertainty of the accelerometer bias, m/s².
    pub acc_bias_initial_m_s2: f64,
    /// Prior uncertainty of the accelerometer scale-factor errors (relative).
    pub acc_scale_initial: f64,
    /// Noise density of the zero-velocity update at rest, m/s·√s.
    pub zupt_m_s_sqrt_s: f64,
    /// Noise density of the pseudo-measurement p ≈ start in motion, m·√s (0: off; tuned):
    /// a hand-held instrument stays in its workspace (a box trainer is ~0.3 m across), which
    /// bounds the drift of a path that nothing else observes between rests. It pulls long
    /// excursions towards the start, so paths come out somewhat shorter.
    pub position_prior_m_sqrt_s: f64,
}

impl Default for PositionSettings {
    fn default() -> Self {
        Self {
            kf_period_s: 0.1,
            acc_noise_m_s2_sqrt_hz: 0.01,
            tilt_walk_rad_sqrt_s: 0.01f64.to_radians(),
            tilt_initial_rad: 0.1f64.to_radians(),
            acc_bias_initial_m_s2: 0.05,
            acc_scale_initial: 0.005,
            zupt_m_s_sqrt_s: 0.002,
            position_prior_m_sqrt_s: 0.3,
        }
    }
}

/// Per-epoch sums of the inputs.
#[derive(Debug, Clone, Copy, Default)]
struct Sums {
    t_s: f64,
    /// ∫ f_w dt and ∫ (t_end − t) f_w dt.
    f1: DVec3,
    f2: DVec3,
    /// ∫ R dt and ∫ (t_end − t) R dt.
    r1: DMat3,
    r2: DMat3,
    /// ∫ R diag(f) dt and ∫ (t_end − t) R diag(f) dt.
    rf1: DMat3,
    rf2: DMat3,
}

struct Node {
    sample: usize,
    phi: Mat<N>,
    p_pred: Mat<N>,
    p_post: Mat<N>,
    correction: [f64; N],
}

/// Smoothed positions (world frame, metres, starting at zero) of a recording, given its
/// smoothed orientation and rest flags. `gravity_m_s2` is the gravity magnitude as this
/// accelerometer reads it at rest.
pub fn smooth_positions(
    samples: &[ImuSample],
    dt_s: f64,
    world_from_sensor: &[DQuat],
    rest: &[bool],
    gravity_m_s2: f64,
    settings: &PositionSettings,
) -> Vec<DVec3> {
    let n = samples.len();
    let mut pos = vec![DVec3::ZERO; n];
    let mut vel = vec![DVec3::ZERO; n];
    if n == 0 {
        return pos;
    }
    // Nominal state: integrated with the parameters as estimated so far.
    let mut v = DVec3::ZERO;
    let mut p = DVec3::ZERO;
    let mut tilt = DQuat::IDENTITY;
    let mut bias = DVec3::ZERO;
    let mut scale = DVec3::ZERO;
    let mut cov = linalg::zeros::<N>();
    for i in 0..3 {
        cov[TH + i][TH + i] = settings.tilt_initial_rad.powi(2);
        cov[BA + i][BA + i] = settings.acc_bias_initial_m_s2.powi(2);
        cov[KA + i][KA + i] = settings.acc_scale_initial.powi(2);
    }
    let start_cov = cov;
    let mut sums = Sums::default();
    let mut epoch_rest = true;
    let mut nodes: Vec<Node> = Vec::new();
    let gravity = DVec3::new(0.0, 0.0, gravity_m_s2);
    for i in 0..n {
        // Mid-period attitude, as in the strapdown integration of `ins`.
        let q_prev = world_from_sensor[i.saturating_sub(1)];
        let q_mid = tilt * q_prev.slerp(world_from_sensor[i], 0.5);
        let r = DMat3::from_quat(q_mid);
        let f = samples[i].acc_m_s2;
        let f_corr = f - bias - f * scale;
        let f_w = r * f_corr;
        let a = f_w - gravity;
        // Sums before the step (the weights (t_end − t) are added up at the end via t).
        let dt = dt_s;
        let rf = r * DMat3::from_diagonal(f);
        // Running integrals over the epoch: with τ = time already in the epoch after this
        // sample, ∫(t_end − t) g dt = t_end ∫g − ∫t g; keep ∫g and ∫t g.
        sums.t_s += dt;
        sums.f1 += f_w * dt;
        sums.f2 += f_w * (sums.t_s * dt);
        sums.r1 += r * dt;
        sums.r2 += r * (sums.t_s * dt);
        sums.rf1 += rf * dt;
        sums.rf2 += rf * (sums.t_s * dt);
        p += (v + 0.5 * dt * a) * dt;
        v += a * dt;
        epoch_rest &= rest[i];
        pos[i] = p;
        vel[i] = v;
        if sums.t_s >= settings.kf_period_s || i + 1 == n {
            let t = sums.t_s;
            let tail = |first: DVec3, weighted: DVec3| first * t - weighted;
            let tail_m = |first: DMat3, weighted: DMat3| first * t - weighted;
            let mut phi = linalg::identity::<N>();
            set_block(&mut phi, V, TH, &-skew(sums.f1));
            set_block(&mut phi, V, BA, &-sums.r1);
            set_block(&mut phi, V, KA, &-sums.rf1);
            set_block(&mut phi, P, V, &(DMat3::IDENTITY * t));
            set_block(&mut phi, P, TH, &-skew(tail(sums.f1, sums.f2)));
            set_block(&mut phi, P, BA, &-tail_m(sums.r1, sums.r2));
            set_block(&mut phi, P, KA, &-tail_m(sums.rf1, sums.rf2));
            let mut pp = linalg::congruence(&phi, &cov);
            let qa = settings.acc_noise_m_s2_sqrt_hz.powi(2) * t;
            let qt = settings.tilt_walk_rad_sqrt_s.powi(2) * t;
            for k in 0..3 {
                pp[V + k][V + k] += qa;
                pp[P + k][P + k] += qa * t * t / 3.0;
                pp[P + k][V + k] += qa * t / 2.0;
                pp[V + k][P + k] += qa * t / 2.0;
                pp[TH + k][TH + k] += qt;
            }
            let p_pred = pp;
            let mut dx = [0.0; N];
            if epoch_rest {
                let r_v = settings.zupt_m_s_sqrt_s.powi(2) / t;
                for k in 0..3 {
                    let d = linalg::scalar_update(&mut pp, V + k, -v[k] - dx[V + k], r_v);
                    for (x, dd) in dx.iter_mut().zip(d) {
                        *x += dd;
                    }
                }
            }
            if !epoch_rest && settings.position_prior_m_sqrt_s > 0.0 {
                let r_p = settings.position_prior_m_sqrt_s.powi(2) / t;
                for k in 0..3 {
                    let d = linalg::scalar_update(&mut pp, P + k, -p[k] - dx[P + k], r_p);
                    for (x, dd) in dx.iter_mut().zip(d) {
                        *x += dd;
                    }
                }
            }
            linalg::symmetrize(&mut pp);
            cov = pp;
            // Inject.
            let d = |k: usize| DVec3::new(dx[k], dx[k + 1], dx[k + 2]);
            v += d(V);
            p += d(P);
            tilt = (exp_rotation(d(TH)) * tilt).normalize();
            bias += d(BA);
            scale += d(KA);
            pos[i] = p;
            vel[i] = v;
            nodes.push(Node {
                sample: i,
                phi,
                p_pred,
                p_post: cov,
                correction: dx,
            });
            sums = Sums::default();
            epoch_rest = true;
        }
    }

    // Backward pass (see `offline::smooth` for the error-state bookkeeping).
    let k_last = nodes.len();
    let mut smoothed = vec![[0.0; N]; k_last + 1];
    for k in (0..k_last).rev() {
        let next = &nodes[k];
        let prev_post = if k == 0 {
            &start_cov
        } else {
            &nodes[k - 1].p_post
        };
        let Some(inv) = linalg::spd_inverse(&next.p_pred) else {
            continue;
        };
        let c = linalg::mul(&linalg::mul_transpose(prev_post, &next.phi), &inv);
        let mut target = smoothed[k + 1];
        for (t, d) in target.iter_mut().zip(&next.correction) {
            *t += d;
        }
        for (i, s) in smoothed[k].iter_mut().enumerate() {
            *s = (0..N).map(|j| c[i][j] * target[j]).sum();
        }
    }
    let mut node_sample: Option<usize> = None;
    for k in 0..k_last {
        let end = nodes[k].sample;
        let from = smoothed[k];
        let mut to = smoothed[k + 1];
        for (t, d) in to.iter_mut().zip(&nodes[k].correction) {
            *t += d;
        }
        let first = node_sample.map_or(0, |s| s + 1);
        let origin = node_sample.map_or(0.0, |s| s as f64);
        let span = end as f64 - origin + if node_sample.is_none() { 1.0 } else { 0.0 };
        for j in first..end {
            let f = (j as f64 - origin + if node_sample.is_none() { 1.0 } else { 0.0 }) / span;
            pos[j] += DVec3::new(
                (1.0 - f) * from[P] + f * to[P],
                (1.0 - f) * from[P + 1] + f * to[P + 1],
                (1.0 - f) * from[P + 2] + f * to[P + 2],
            );
        }
        let s = &smoothed[k + 1];
        pos[end] += DVec3::new(s[P], s[P + 1], s[P + 2]);
        node_sample = Some(end);
    }
    let _ = vel;
    pos
}
