//! Path length with a noise floor: the tip's and the depth's path on the filtered working
//! grid, counted only in steps larger than what the input's own white noise moves the
//! filtered signal.
//!
//! Why: white position noise adds path, because `E|d + e| > |d|` for a true step `d` and a
//! noise step `e`. The overestimation is largest where the true steps are small, in holds
//! and idle periods (Ranacher, Brunauer, Trutschnig, Van der Spek & Reich, "Why GPS makes
//! distances bigger than they are", Int. J. Geogr. Inf. Sci. 30(2), 2016). The low-pass
//! before the metrics removes most of the noise, not the part inside its pass band: 1 mm
//! per axis at 1 kHz still wanders the 5 Hz-filtered tip by ~0.1 mm at ~5 Hz, ~4 mm/s of
//! path while the instrument is held still, +20 % on a task of long holds.
//!
//! The method:
//!
//! 1. The white-noise level of each channel is estimated from the input at its own rate,
//!    from second-order differences (the pseudo-residuals of Gasser, Sroka &
//!    Jennen-Steinmetz, "Residual variance and residual pattern in nonlinear regression",
//!    Biometrika 73(3), 1986: `(x₋ − 2x + x₊)/√6` has the noise's variance and almost none
//!    of a smooth signal's), with the median absolute value scaled by 1.4826 as the robust
//!    standard deviation (Hampel, "The influence curve and its role in robust estimation",
//!    J. Am. Stat. Assoc. 69, 1974), so that fast movements, a minority of the samples, do
//!    not count as noise. For the tip, the median is of the 3-D difference's length (over
//!    χ₃'s median), so that the estimate does not change with the heading.
//! 2. That noise's standard deviation after the zero-phase low-pass is `σ·√Σh²`, `h` the
//!    filter's impulse response at the input's rate (computed, not approximated). Its
//!    value is set by the noise's density in the pass band, so it is the same for the same
//!    physical noise at 100 Hz or 1 kHz.
//! 3. The path is summed over the filtered grid with a radial-distance rule: a point counts
//!    once it lies further than the floor `δ` from the last counted point (the
//!    radial-distance polyline simplification; Shi & Cheung, "Performance evaluation of
//!    line simplification algorithms for vector generalization", Cartogr. J. 43(1), 2006).
//!    For the tip, `δ` is [`super::MetricSettings::path_noise_floor`] standard deviations
//!    of the difference of two filtered-noise points (`√2·σ_filtered` per axis; the
//!    distance is then χ-distributed with 3 degrees of freedom, and the default 3 is
//!    exceeded by noise alone with probability 2.9 %). Filtered noise rarely moves that far,
//!    so a hold adds little path, while a real movement keeps its length less at most `δ`
//!    at its end (and `δ²/(24 r)` per unit length on a curve of radius `r`). On input
//!    without white noise `δ` is (nearly) 0 and the path is the plain polyline `Σ|Δ|`.
//!
//! The depth path uses the same rule in one dimension on the depth channel, its floor set
//! to the same probability of noise exceeding it ([`matched_scalar_floor`]: 2.18 standard
//! deviations for 3), so that the two paths reject noise alike.

use glam::DVec3;

use super::filter;

/// Standard deviation per unit of a normal distribution's median absolute deviation.
const MAD_TO_SIGMA: f64 = 1.4826;

/// Median of a χ variable with 3 degrees of freedom (`√` of χ²₃'s median 2.365 974): the
/// median length of a 3-D vector of unit normal components.
const CHI3_MEDIAN: f64 = 1.538_172;

/// Robust standard deviation of the white noise in `x` (uniformly sampled), from
/// second-order differences; 0 with fewer than three samples.
pub(crate) fn white_noise_sigma(x: &[f64]) -> f64 {
    if x.len() < 3 {
        return 0.0;
    }
    let mut residuals: Vec<f64> = x
        .windows(3)
        .map(|w| ((w[0] - 2.0 * w[1] + w[2]) / 6f64.sqrt()).abs())
        .collect();
    let mid = residuals.len() / 2;
    let (_, median, _) = residuals.select_nth_unstable_by(mid, f64::total_cmp);
    MAD_TO_SIGMA * *median
}

/// Adds the squared second-order difference of `x` at each inner sample to `acc` (sized
/// on the first call): summed over the three axes of the tip, the squared length of its
/// 3-D second difference.
pub(crate) fn add_squared_second_differences(x: &[f64], acc: &mut Vec<f64>) {
    let n = x.len().saturating_sub(2);
    acc.resize(n, 0.0);
    for (a, w) in acc.iter_mut().zip(x.windows(3)) {
        *a += (w[0] - 2.0 * w[1] + w[2]).powi(2);
    }
}

/// [`white_noise_sigma`] per axis of a 3-D signal from its squared second differences
/// ([`add_squared_second_differences`] over the axes), from the median length (so it
/// does not change when the signal is rotated); 0 if empty.
pub(crate) fn white_noise_sigma_3d(mut squared: Vec<f64>) -> f64 {
    if squared.is_empty() {
        return 0.0;
    }
    let mid = squared.len() / 2;
    let (_, median, _) = squared.select_nth_unstable_by(mid, f64::total_cmp);
    (*median / 6.0).sqrt() / CHI3_MEDIAN
}

/// `√Σh²` of [`filter::filtfilt`]'s impulse response at `rate_hz`: the standard deviation
/// of unit white noise after the filter.
pub(crate) fn filtered_noise_gain(cutoff_hz: f64, rate_hz: f64) -> f64 {
    // The response has decayed to nothing within twelve time constants either side.
    let half = (12.0 * rate_hz / cutoff_hz).ceil() as usize;
    let mut impulse = vec![0.0; 2 * half + 1];
    impulse[half] = 1.0;
    filter::filtfilt(&impulse, cutoff_hz, rate_hz)
        .iter()
        .map(|h| h * h)
        .sum::<f64>()
        .sqrt()
}

/// Probability that a χ variable with 3 degrees of freedom exceeds `k`:
/// `erfc(k/√2) + √(2/π)·k·e^(−k²/2)` (the Maxwell distribution's tail; Johnson, Kotz &
/// Balakrishnan, "Continuous Univariate Distributions", vol. 1, 2nd ed., 1994, §18.3).
fn chi3_tail(k: f64) -> f64 {
    libm::erfc(k / std::f64::consts::SQRT_2)
        + (2.0 / std::f64::consts::PI).sqrt() * k * libm::exp(-0.5 * k * k)
}

/// The one-dimensional floor, in standard deviations, that normal noise exceeds (in
/// absolute value) as often as 3-D noise exceeds `k` (by bisection on `erfc(x/√2)`).
pub(crate) fn matched_scalar_floor(k: f64) -> f64 {
    if k <= 0.0 {
        return 0.0;
    }
    let p = chi3_tail(k);
    let (mut lo, mut hi) = (0.0, k);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if libm::erfc(mid / std::f64::consts::SQRT_2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Path of `points` counting a point once it lies further than `floor_m` from the last
/// counted one (the plain polyline for `floor_m` = 0).
pub(crate) fn tip_path(points: &[DVec3], floor_m: f64) -> f64 {
    let Some(&first) = points.first() else {
        return 0.0;
    };
    let (mut anchor, mut total) = (first, 0.0);
    for &p in points {
        let step = (p - anchor).length();
        if step > floor_m {
            total += step;
            anchor = p;
        }
    }
    total
}

/// [`tip_path`] in one dimension.
pub(crate) fn scalar_path(values: &[f64], floor: f64) -> f64 {
    let Some(&first) = values.first() else {
        return 0.0;
    };
    let (mut anchor, mut total) = (first, 0.0);
    for &v in values {
        let step = (v - anchor).abs();
        if step > floor {
            total += step;
            anchor = v;
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Rng;

    #[test]
    fn noise_estimate_ignores_a_smooth_signal_and_finds_white_noise() {
        let rate = 1000.0;
        let mut rng = Rng::new(5);
        let smooth: Vec<f64> = (0..20_000)
            .map(|k| 0.05 * (std::f64::consts::TAU * 0.7 * k as f64 / rate).sin())
            .collect();
        // A 5 cm, 0.7 Hz sine reads as under 1 µm of noise.
        assert!(white_noise_sigma(&smooth) < 1e-6);
        let noisy: Vec<f64> = smooth.iter().map(|v| v + 1e-3 * rng.normal()).collect();
        let s = white_noise_sigma(&noisy);
        assert!((s / 1e-3 - 1.0).abs() < 0.03, "{s}");
        let mut squared = Vec::new();
        for _ in 0..3 {
            let axis: Vec<f64> = smooth.iter().map(|v| v + 1e-3 * rng.normal()).collect();
            add_squared_second_differences(&axis, &mut squared);
        }
        let s = white_noise_sigma_3d(squared);
        assert!((s / 1e-3 - 1.0).abs() < 0.03, "{s}");
    }

    #[test]
    fn filtered_noise_gain_matches_white_noise_through_the_filter() {
        let rate = 500.0;
        let mut rng = Rng::new(6);
        let x: Vec<f64> = (0..200_000).map(|_| rng.normal()).collect();
        let y = filter::filtfilt(&x, 5.0, rate);
        let sd = (y.iter().map(|v| v * v).sum::<f64>() / y.len() as f64).sqrt();
        let gain = filtered_noise_gain(5.0, rate);
        assert!((sd / gain - 1.0).abs() < 0.03, "{sd} vs {gain}");
        // The same noise density at another rate: the same filtered level.
        let ratio = filtered_noise_gain(5.0, 1000.0) * 1000f64.sqrt()
            / (filtered_noise_gain(5.0, 100.0) * 100f64.sqrt());
        assert!((ratio - 1.0).abs() < 0.02, "{ratio}");
    }

    #[test]
    fn the_scalar_floor_matches_the_tail_of_the_3d_floor() {
        assert!((chi3_tail(3.0) - 0.029_29).abs() < 1e-4);
        assert!((matched_scalar_floor(3.0) - 2.1795).abs() < 1e-3);
        assert_eq!(matched_scalar_floor(0.0), 0.0);
    }

    #[test]
    fn the_floor_drops_wander_and_keeps_a_straight_move() {
        let line: Vec<DVec3> = (0..=100).map(|k| DVec3::X * (k as f64 * 1e-3)).collect();
        assert!((tip_path(&line, 0.0) - 0.1).abs() < 1e-12);
        assert!((tip_path(&line, 0.5e-3) - 0.1).abs() < 1e-12);
        let wander: Vec<DVec3> = (0..1000)
            .map(|k| DVec3::Y * (2e-4 * (k as f64 * 0.3).sin()))
            .collect();
        assert!(tip_path(&wander, 0.0) > 0.03);
        assert_eq!(tip_path(&wander, 0.5e-3), 0.0);
        assert_eq!(scalar_path(&[0.0, 1.0, 1.2, 0.9, 3.0], 0.5), 3.0);
    }
}
