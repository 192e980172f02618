//! Rotation helpers both modes' filters and smoothers share (and the IMU calibration's gyro
//! fit): the exact exponential map, cheap enough to run on every sample, its inverse, the
//! rotation matrix of a unit quaternion and the cross-product matrix.

use glam::{DMat3, DQuat, DVec3};

/// Half angles below this use the Taylor series of cos and sin(x)/x (terms up to x⁸, so the
/// truncation error is below x¹⁰/10! ≈ 3e-17 here: exact in f64); above it, `sin`/`cos`.
const SERIES_MAX_HALF_ANGLE_RAD: f64 = 0.1;

/// `exp(rotation_vector / 2)` as a unit quaternion: the rotation by `|v|` radians about
/// `v / |v|` (Solà, "Quaternion kinematics for the error-state Kalman filter", 2017,
/// eq. 101). Exact, not a first-order approximation; for the small angles of one sample
/// period it avoids `sin`/`cos` by their (exact in f64) series.
#[inline]
pub fn exp_rotation(rotation_vector_rad: DVec3) -> DQuat {
    let angle2 = rotation_vector_rad.length_squared();
    let half2 = 0.25 * angle2;
    let (c, s_over_half) = if half2 < SERIES_MAX_HALF_ANGLE_RAD * SERIES_MAX_HALF_ANGLE_RAD {
        // Horner form with reciprocals (multiplications, not divisions, on the hot path).
        let x2 = half2;
        let c = 1.0
            - x2 * (1.0 / 2.0)
                * (1.0 - x2 * (1.0 / 12.0) * (1.0 - x2 * (1.0 / 30.0) * (1.0 - x2 * (1.0 / 56.0))));
        let s = 1.0
            - x2 * (1.0 / 6.0)
                * (1.0 - x2 * (1.0 / 20.0) * (1.0 - x2 * (1.0 / 42.0) * (1.0 - x2 * (1.0 / 72.0))));
        (c, s)
    } else {
        let half = half2.sqrt();
        // libm, not std: the same bits natively and in wasm.
        (libm::cos(half), libm::sin(half) / half)
    };
    // sin(|v|/2) · v/|v| = (sin(h)/h) · v/2.
    let xyz = rotation_vector_rad * (0.5 * s_over_half);
    DQuat::from_xyzw(xyz.x, xyz.y, xyz.z, c)
}

/// The rotation vector of a unit quaternion (the logarithmic map, the inverse of
/// [`exp_rotation`]; Solà 2017, eq. 105): `2·atan2(|v|, w) · v/|v|`, taking the shorter
/// way round (`w ≥ 0`). libm's `atan2`, so native and wasm agree to the bit.
pub fn log_rotation(q: DQuat) -> DVec3 {
    let q = if q.w < 0.0 { -q } else { q };
    let v = DVec3::new(q.x, q.y, q.z);
    let n = v.length();
    if n < 1e-12 {
        // atan2(n, w)/n → 1/w for small n.
        v * (2.0 / q.w)
    } else {
        v * (2.0 * libm::atan2(n, q.w) / n)
    }
}

/// Renormalises a quaternion that is already unit to within rounding: one Newton step of
/// 1/√(|q|²), without a square root. Exact to second order in the deviation, which per
/// sample is ~1e-16.
#[inline]
pub fn renormalize(q: DQuat) -> DQuat {
    let n2 = q.length_squared();
    q * (1.5 - 0.5 * n2)
}

/// Rotation matrix of a unit quaternion: `R(q) v = q ⊗ v ⊗ q*`.
#[inline]
pub fn rotation_matrix(q: DQuat) -> DMat3 {
    DMat3::from_quat(q)
}

/// Cross-product matrix: `skew(a) b = a × b`.
#[inline]
pub fn skew(a: DVec3) -> DMat3 {
    DMat3::from_cols(
        DVec3::new(0.0, a.z, -a.y),
        DVec3::new(-a.z, 0.0, a.x),
        DVec3::new(a.y, -a.x, 0.0),
    )
}

/// Orientation whose tilt makes `acc_m_s2` (sensor frame) point up (world +Z), with the
/// smallest rotation, i.e. a heading chosen arbitrarily but deterministically.
pub fn level_from_acc(acc_m_s2: DVec3) -> DQuat {
    let n = acc_m_s2.length();
    if n > 0.0 && n.is_finite() {
        DQuat::from_rotation_arc(acc_m_s2 / n, DVec3::Z)
    } else {
        DQuat::IDENTITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_inverts_exp() {
        for v in [
            DVec3::new(1e-13, 0.0, 0.0),
            DVec3::new(0.01, -0.02, 0.005),
            DVec3::new(0.3, -0.2, 0.1),
            DVec3::new(2.0, 1.0, -0.5),
        ] {
            let back = log_rotation(exp_rotation(v));
            assert!((back - v).length() < 1e-12, "{v} → {back}");
            // The same rotation with the other sign of q.
            assert!((log_rotation(-exp_rotation(v)) - v).length() < 1e-12);
            assert!((back - exp_rotation(v).to_scaled_axis()).length() < 1e-12);
        }
    }

    #[test]
    fn exp_matches_axis_angle_on_both_branches() {
        for v in [
            DVec3::new(1e-9, 0.0, 0.0),
            DVec3::new(0.01, -0.02, 0.005),
            DVec3::new(0.15, 0.05, -0.1),
            DVec3::new(0.199, 0.0, 0.0),
            DVec3::new(0.3, -0.2, 0.1),
            DVec3::new(2.0, 1.0, -3.0),
        ] {
            let a = exp_rotation(v);
            let b = DQuat::from_scaled_axis(v);
            assert!((a - b).length() < 1e-15, "{v:?}: {a:?} vs {b:?}");
        }
        assert_eq!(exp_rotation(DVec3::ZERO), DQuat::IDENTITY);
    }

    #[test]
    fn skew_is_the_cross_product() {
        let a = DVec3::new(0.3, -1.0, 2.0);
        let b = DVec3::new(-0.7, 0.2, 0.9);
        assert!((skew(a) * b - a.cross(b)).length() < 1e-15);
    }

    #[test]
    fn level_points_acc_up() {
        let acc = DVec3::new(1.0, -2.0, 9.0);
        let q = level_from_acc(acc);
        assert!((q * acc.normalize() - DVec3::Z).length() < 1e-12);
    }
}
