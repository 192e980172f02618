//! The gyroscope fit of Tedaldi, Pretto and Menegatti (ICRA 2014), eq. 11-16: the bias
//! from the initial still period; then, between consecutive still poses, the gyro
//! integrated over the motion must turn the previous pose's calibrated gravity direction
//! into the next one's: `ω_O = Tᵍ Kᵍ (ω_S + bᵍ)`, cost `Σₖ ‖u_a,k − u_g,k‖²`. Nine
//! unknowns: six misalignments (`Tᵍ` unit diagonal, all off-diagonal terms: it also turns
//! the gyro's axes onto the accelerometer's orthogonalised frame, so a separate gyro chip's
//! misalignment goes too) and three scales. The integration is the exact exponential map
//! per sample (zero-order hold of each sample's rate; [`crate::rotation::exp_rotation`]),
//! where the paper uses Runge-Kutta 4: at 100 Hz-1 kHz and the rates of a hand-held turn
//! the two differ by far less than the noise.

use glam::{DMat3, DQuat, DVec3};

use super::lm::{self, LmResult};
use super::{AccelerometerCalibration, GyroscopeCalibration};
use crate::profile::ImuSample;
use crate::rotation::{exp_rotation, renormalize};

/// The calibrated gravity direction of a still pose at its first (`at_end == false`) or
/// last sample: each sample's calibrated specific force turned into that sample's frame by
/// the gyro before averaging. A hand-held pose sways by a fraction of a degree; the plain
/// mean's direction belongs to no instant, and the difference would show in the gyro fit
/// as a scale error. The gyro's mean over the pose is removed first (not only the initial
/// bias): its drift since the initial still period would otherwise add the pose's whole
/// duration to the integration time, and the part of the sway that it also removes (the
/// pose's net rotation) cannot be told from that drift. The rotations are small, so the
/// gyro's own calibration errors do not matter here.
pub(crate) fn up_at(
    acc: &AccelerometerCalibration,
    pose: &[ImuSample],
    dt_s: f64,
    at_end: bool,
) -> DVec3 {
    let gyr_bias_rad_s = pose.iter().map(|s| s.gyr_rad_s).sum::<DVec3>() / pose.len().max(1) as f64;
    let mut q = DQuat::IDENTITY;
    let mut sum = DVec3::ZERO;
    if at_end {
        // sensor_i_from_end = exp(ω_i·dt) · sensor_{i+1}_from_end.
        for s in pose.iter().rev() {
            q = exp_rotation((s.gyr_rad_s - gyr_bias_rad_s) * dt_s) * q;
            sum += q.inverse() * acc.apply(s.acc_m_s2);
        }
    } else {
        // start_from_sensor_i, accumulated forwards.
        for s in pose {
            sum += q * acc.apply(s.acc_m_s2);
            q *= exp_rotation((s.gyr_rad_s - gyr_bias_rad_s) * dt_s);
        }
    }
    sum.normalize_or_zero()
}

/// The data between two consecutive still poses.
#[derive(Debug, Clone)]
pub(crate) struct Turn {
    /// Calibrated gravity (specific force) direction at the pose before, sensor frame.
    pub up_before: DVec3,
    /// … and at the pose after.
    pub up_after: DVec3,
    /// The gyro's samples in between, bias removed, rad/s.
    pub gyr_rad_s: Vec<DVec3>,
}

/// `sensor_before_from_sensor_after` integrated over the turn with `m` = `Tᵍ Kᵍ`.
fn integrate(m: &DMat3, turn: &Turn, dt_s: f64) -> DQuat {
    let mut q = DQuat::IDENTITY;
    for (i, &w) in turn.gyr_rad_s.iter().enumerate() {
        q *= exp_rotation(*m * w * dt_s);
        if i % 64 == 63 {
            q = renormalize(q);
        }
    }
    q.normalize()
}

/// The predicted direction after the turn minus the measured one.
fn residual(m: &DMat3, turn: &Turn, dt_s: f64) -> DVec3 {
    let q = integrate(m, turn, dt_s);
    q.inverse() * turn.up_before - turn.up_after
}

fn matrix(params: &[f64; 9]) -> DMat3 {
    GyroscopeCalibration::from_params(params, DVec3::ZERO).matrix()
}

/// Fits misalignment and scale (the bias is already removed from `turns`).
pub(crate) fn fit(turns: &[Turn], dt_s: f64) -> LmResult<9> {
    let x0 = GyroscopeCalibration::IDENTITY.params();
    lm::minimise(x0, &[1e-7; 9], 100, |p, out| {
        out.clear();
        let m = matrix(p);
        for t in turns {
            out.extend(residual(&m, t, dt_s).to_array());
        }
    })
}

/// `|u_a,k − u_g,k|` per turn (≈ the angle, radians).
pub(crate) fn direction_errors(params: &[f64; 9], turns: &[Turn], dt_s: f64) -> Vec<f64> {
    let m = matrix(params);
    turns
        .iter()
        .map(|t| residual(&m, t, dt_s).length())
        .collect()
}
