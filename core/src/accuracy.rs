//! Scoring an orientation and position estimate against ground truth, the way the BROAD
//! benchmark does (Laidig, Caruso, Cereatti & Seel, "BROAD—A Benchmark for Robust Inertial
//! Orientation Estimation", Data 6(7):72, 2021, §4, and its `example_code/broad_utils.py`).
//!
//! Pure math, no I/O: the benchmark binary and the tests read the files and call this.
//!
//! With `q_err = q_est ⊗ conj(q_true)` (the error expressed in the world frame):
//! total = 2·acos(|w|), heading = |wrap(2·atan2(z, w))|, inclination (tilt) =
//! 2·acos(√(w² + z²)). A 6D estimate (no magnetometer) has an arbitrary heading, so first the
//! one constant rotation about world Z that minimises the heading RMSE is removed; tilt does
//! not depend on it.

use glam::{DQuat, DVec3};

/// `q_est ⊗ conj(q_true)`: the rotation that takes the true world-frame attitude to the
/// estimated one, in the world frame (BROAD `calculateErrorQuatEarth`).
pub fn error_in_world(world_from_sensor_est: DQuat, world_from_sensor_true: DQuat) -> DQuat {
    (world_from_sensor_est * world_from_sensor_true.conjugate()).normalize()
}

/// Inclination (tilt) part of a world-frame error quaternion, radians:
/// 2·acos(√(w² + z²)) (BROAD `calculateInclinationError`). Independent of heading.
pub fn tilt_rad(q_err: DQuat) -> f64 {
    // 2·acos(√(w² + z²)) computed as the equal 2·atan2(√(x² + y²), √(w² + z²)) (unit q),
    // which keeps its precision near zero.
    2.0 * (q_err.x * q_err.x + q_err.y * q_err.y)
        .sqrt()
        .atan2((q_err.w * q_err.w + q_err.z * q_err.z).sqrt())
}

/// Signed heading part of a world-frame error quaternion, radians in (−π, π]:
/// wrap(2·atan2(z, w)). Its magnitude is BROAD's `calculateHeadingError`.
pub fn heading_rad(q_err: DQuat) -> f64 {
    wrap_pi(2.0 * q_err.z.atan2(q_err.w))
}

/// Total error angle of a world-frame error quaternion, radians: 2·acos(|w|)
/// (BROAD `calculateTotalError`), computed as the equal 2·atan2(|(x, y, z)|, |w|).
pub fn total_rad(q_err: DQuat) -> f64 {
    2.0 * q_err.xyz().length().atan2(q_err.w.abs())
}

/// Wraps an angle to (−π, π].
pub fn wrap_pi(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let a = (angle_rad + PI).rem_euclid(TAU) - PI;
    if a <= -PI {
        a + TAU
    } else {
        a
    }
}

/// The constant heading offset `c` (radians) minimising the RMS of `wrap(h_i − c)` over the
/// signed heading errors `h_i`: a coarse grid over the circle (the minimum of a wrapped
/// cost need not be near the circular mean when errors are large), refined by the
/// fixed-point iteration `c ← c + mean(wrap(h_i − c))`, whose fixed points are exactly the
/// stationary points of the cost.
pub fn best_heading_offset_rad(heading_errors_rad: &[f64]) -> f64 {
    if heading_errors_rad.is_empty() {
        return 0.0;
    }
    let cost = |c: f64| -> f64 {
        heading_errors_rad
            .iter()
            .map(|h| wrap_pi(h - c).powi(2))
            .sum::<f64>()
    };
    const GRID: usize = 72;
    // Decimate the samples for the grid search: it only has to find the right basin.
    let stride = (heading_errors_rad.len() / 4000).max(1);
    let coarse_cost = |c: f64| -> f64 {
        heading_errors_rad
            .iter()
            .step_by(stride)
            .map(|h| wrap_pi(h - c).powi(2))
            .sum::<f64>()
    };
    let mut best_c = 0.0;
    let mut best_cost = f64::INFINITY;
    for k in 0..GRID {
        let c = -std::f64::consts::PI + std::f64::consts::TAU * (k as f64) / GRID as f64;
        let v = coarse_cost(c);
        if v < best_cost {
            best_cost = v;
            best_c = c;
        }
    }
    let n = heading_errors_rad.len() as f64;
    let mut c = best_c;
    for _ in 0..100 {
        let step = heading_errors_rad
            .iter()
            .map(|h| wrap_pi(h - c))
            .sum::<f64>()
            / n;
        c = wrap_pi(c + step);
        if step.abs() < 1e-12 {
            break;
        }
    }
    // The fixed point from the best grid cell, unless the grid point itself is better.
    if cost(c) <= cost(best_c) {
        c
    } else {
        best_c
    }
}

/// Orientation errors of one trial, radians (RMS over the scored samples).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationErrors {
    /// Inclination RMSE, radians.
    pub tilt_rmse_rad: f64,
    /// Heading RMSE after removing the constant offset, radians.
    pub heading_rmse_rad: f64,
    /// Total RMSE after removing the constant offset, radians.
    pub total_rmse_rad: f64,
    /// The removed heading offset: `Rz(heading_offset_rad) ⊗ q_true ≈ q_est`, radians.
    pub heading_offset_rad: f64,
    /// Number of samples scored.
    pub samples: usize,
}

/// BROAD errors of a 6D estimate over the samples where `scored[i]` is true and the truth is
/// finite (NaN marks occluded markers). `est`, `truth` and `scored` have one entry per sample.
pub fn orientation_errors(est: &[DQuat], truth: &[DQuat], scored: &[bool]) -> OrientationErrors {
    assert_eq!(est.len(), truth.len());
    assert_eq!(est.len(), scored.len());
    let errors: Vec<DQuat> = est
        .iter()
        .zip(truth)
        .zip(scored)
        .filter(|((_, t), &s)| s && t.is_finite())
        .map(|((e, t), _)| error_in_world(*e, *t))
        .collect();
    let headings: Vec<f64> = errors.iter().map(|q| heading_rad(*q)).collect();
    let offset = best_heading_offset_rad(&headings);
    // Rz(−offset) ⊗ q_err removes the offset from the heading and leaves the tilt alone.
    let undo = DQuat::from_rotation_z(-offset);
    let n = errors.len().max(1) as f64;
    let rms = |sum_sq: f64| (sum_sq / n).sqrt();
    let tilt = rms(errors.iter().map(|q| tilt_rad(*q).powi(2)).sum());
    let heading = rms(headings.iter().map(|h| wrap_pi(h - offset).powi(2)).sum());
    let total = rms(errors.iter().map(|q| total_rad(undo * *q).powi(2)).sum());
    OrientationErrors {
        tilt_rmse_rad: tilt,
        heading_rmse_rad: heading,
        total_rmse_rad: total,
        heading_offset_rad: offset,
        samples: errors.len(),
    }
}

/// RMS distance between an estimated and a true path, metres, over the samples where
/// `scored[i]` is true and the truth is finite. Both paths are first moved to start at their
/// own first finite sample, and the estimate is rotated by `heading_offset_rad` about world Z
/// (the offset [`orientation_errors`] found), since a 6D tracker's world heading is arbitrary.
pub fn position_rmse_m(
    est_m: &[DVec3],
    truth_m: &[DVec3],
    scored: &[bool],
    heading_offset_rad: f64,
) -> f64 {
    assert_eq!(est_m.len(), truth_m.len());
    assert_eq!(est_m.len(), scored.len());
    let Some(first) = (0..truth_m.len()).find(|&i| truth_m[i].is_finite() && est_m[i].is_finite())
    else {
        return f64::NAN;
    };
    let undo = DQuat::from_rotation_z(-heading_offset_rad);
    let (e0, t0) = (est_m[first], truth_m[first]);
    let mut sum_sq = 0.0;
    let mut n = 0usize;
    for i in first..est_m.len() {
        if !scored[i] || !truth_m[i].is_finite() {
            continue;
        }
        sum_sq += (undo * (est_m[i] - e0) - (truth_m[i] - t0)).length_squared();
        n += 1;
    }
    (sum_sq / n.max(1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tilt_and_heading_split_a_rotation() {
        let tilt = DQuat::from_rotation_x(0.1);
        let heading = DQuat::from_rotation_z(0.3);
        let q = heading * tilt;
        assert!((tilt_rad(q) - 0.1).abs() < 1e-12);
        assert!((heading_rad(q) - 0.3).abs() < 1e-12);
        // The other order has the same parts.
        let q = tilt * heading;
        assert!((tilt_rad(q) - 0.1).abs() < 1e-12);
        assert!((heading_rad(q) - 0.3).abs() < 1e-12);
        assert!(
            (heading_rad(-q) - 0.3).abs() < 1e-12,
            "sign of q does not matter"
        );
    }

    #[test]
    fn a_constant_heading_offset_is_removed() {
        let n = 1000;
        let truth: Vec<DQuat> = (0..n)
            .map(|i| DQuat::from_euler(glam::EulerRot::ZYX, i as f64 * 0.01, 0.3, -0.2))
            .collect();
        let offset = DQuat::from_rotation_z(2.5);
        let est: Vec<DQuat> = truth.iter().map(|t| offset * *t).collect();
        let e = orientation_errors(&est, &truth, &vec![true; n]);
        assert!(e.tilt_rmse_rad < 1e-9 && e.total_rmse_rad < 1e-6, "{e:?}");
        assert!((e.heading_offset_rad - 2.5).abs() < 1e-9);
        // A tilt error shows up as tilt and total, not heading.
        let tilted: Vec<DQuat> = est
            .iter()
            .map(|q| DQuat::from_rotation_y(0.01) * *q)
            .collect();
        let e = orientation_errors(&tilted, &truth, &vec![true; n]);
        assert!((e.tilt_rmse_rad - 0.01).abs() < 1e-9, "{e:?}");
        assert!((e.total_rmse_rad - 0.01).abs() < 1e-6, "{e:?}");
    }

    #[test]
    fn nan_truth_and_unscored_samples_are_skipped() {
        let truth = vec![DQuat::IDENTITY, DQuat::from_xyzw(f64::NAN, 0.0, 0.0, 1.0)];
        let est = vec![DQuat::IDENTITY, DQuat::from_rotation_x(1.0)];
        let e = orientation_errors(&est, &truth, &[true, true]);
        assert_eq!(e.samples, 1);
        assert!(e.tilt_rmse_rad < 1e-12);
    }

    #[test]
    fn position_is_compared_from_the_start_and_after_the_heading_offset() {
        let truth = vec![DVec3::new(1.0, 2.0, 3.0), DVec3::new(2.0, 2.0, 3.0)];
        // The estimate starts at 0 and its world is turned by 90° about Z.
        let est = vec![DVec3::ZERO, DVec3::new(0.0, 1.0, 0.0)];
        let rmse = position_rmse_m(&est, &truth, &[true, true], std::f64::consts::FRAC_PI_2);
        assert!(rmse < 1e-12, "{rmse}");
    }

    #[test]
    fn wrap_is_half_open() {
        use std::f64::consts::PI;
        assert!((wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(-PI) - PI).abs() < 1e-12);
        assert!((wrap_pi(0.5) - 0.5).abs() < 1e-15);
    }
}
