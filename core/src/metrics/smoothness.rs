//! Smoothness of one movement: normalised jerk, log dimensionless jerk and spectral arc
//! length. All three are dimensionless, so movements of any size and length compare.

use glam::DVec3;

/// Normalised jerk of a movement, `√(½·∫|j|² dt · T⁵ / L²)` (`T` its duration, `L` its path
/// length): Teulings et al., "Parkinsonism reduces coordination of fingers, wrist, and arm
/// in fine motor control", Exp. Brain Res. 117, 1997; discussed by Hogan & Sternad,
/// "Sensitivity of smoothness measures to movement duration, amplitude, and arrests",
/// J. Motor Behavior 41(6), 2009. A minimum-jerk reach gives `√360 ≈ 18.97`.
pub(crate) fn normalized_jerk(jerk_sq_integral: f64, duration_s: f64, path_m: f64) -> f64 {
    if path_m <= 0.0 {
        return f64::NAN;
    }
    (0.5 * jerk_sq_integral * duration_s.powi(5) / (path_m * path_m)).sqrt()
}

/// Log dimensionless jerk, `−ln(T³/v_peak² · ∫|j|² dt)` (Balasubramanian, Melendez-Calderon
/// & Burdet, "A robust and sensitive metric for quantifying movement smoothness", IEEE
/// TBME 59(8), 2012; Balasubramanian et al., "On the analysis of movement smoothness",
/// J. NeuroEng. Rehabil. 12:112, 2015, the peak-speed form; Hogan & Sternad 2009). A
/// minimum-jerk reach gives `−ln(720/1.875²) = −ln 204.8 ≈ −5.32`; jerkier is more negative.
pub(crate) fn ldlj(jerk_sq_integral: f64, duration_s: f64, peak_speed_m_s: f64) -> f64 {
    if peak_speed_m_s <= 0.0 {
        return f64::NAN;
    }
    -(duration_s.powi(3) / (peak_speed_m_s * peak_speed_m_s) * jerk_sq_integral).ln()
}

/// Spectral arc length of a speed profile sampled at `rate_hz` (Balasubramanian et al.
/// 2012, 2015), as their reference code computes it (github.com/siva82kb/smoothness,
/// `sparc()`): zero-padded to `2^(⌈log₂ n⌉ + 4)` points, FFT magnitude normalised by its
/// maximum, kept up to 10 Hz and between the first and the last frequency where it is at
/// least 0.05, then `−Σ √((Δf / (f_last − f_first))² + ΔM²)`. Closer to −1 is smoother.
pub(crate) fn sparc(speed: &[f64], rate_hz: f64) -> f64 {
    const PAD_LEVEL: u32 = 4;
    const MAX_FREQ_HZ: f64 = 10.0;
    const AMPLITUDE_THRESHOLD: f64 = 0.05;
    if speed.len() < 2 {
        return f64::NAN;
    }
    let bits = usize::BITS - (speed.len() - 1).leading_zeros();
    let nfft = 1usize << (bits + PAD_LEVEL);
    let mut re = vec![0.0; nfft];
    let mut im = vec![0.0; nfft];
    re[..speed.len()].copy_from_slice(speed);
    fft(&mut re, &mut im);
    let df = rate_hz / nfft as f64;
    let keep = ((MAX_FREQ_HZ / df).floor() as usize + 1).min(nfft);
    let mag: Vec<f64> = (0..nfft).map(|k| re[k].hypot(im[k])).collect();
    let max = mag.iter().copied().fold(0.0, f64::max);
    if max.is_nan() || max <= 0.0 {
        return f64::NAN;
    }
    let sel: Vec<f64> = mag[..keep].iter().map(|m| m / max).collect();
    let (Some(first), Some(last)) = (
        sel.iter().position(|&m| m >= AMPLITUDE_THRESHOLD),
        sel.iter().rposition(|&m| m >= AMPLITUDE_THRESHOLD),
    ) else {
        return f64::NAN;
    };
    if last == first {
        return f64::NAN;
    }
    let span = (last - first) as f64;
    -sel[first..=last]
        .windows(2)
        .map(|w| ((1.0 / span).powi(2) + (w[1] - w[0]).powi(2)).sqrt())
        .sum::<f64>()
}

/// In-place radix-2 complex FFT (Cooley-Tukey, iterative); `re.len()` a power of two.
fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let angle = -std::f64::consts::TAU / len as f64;
        let (ws, wc) = angle.sin_cos();
        for start in (0..n).step_by(len) {
            let (mut cr, mut ci) = (1.0, 0.0);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * cr - im[b] * ci;
                let ti = re[b] * ci + im[b] * cr;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
                let next = cr * wc - ci * ws;
                ci = cr * ws + ci * wc;
                cr = next;
            }
        }
        len <<= 1;
    }
}

/// Central-difference derivative of a uniformly sampled series (one-sided at the ends).
pub(crate) fn derivative(x: &[DVec3], dt_s: f64) -> Vec<DVec3> {
    let n = x.len();
    if n < 2 {
        return vec![DVec3::ZERO; n];
    }
    (0..n)
        .map(|k| {
            let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
            (x[b] - x[a]) / ((b - a) as f64 * dt_s)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fft_of_a_cosine() {
        let n = 64;
        let mut re: Vec<f64> = (0..n)
            .map(|k| (std::f64::consts::TAU * 5.0 * k as f64 / n as f64).cos())
            .collect();
        let mut im = vec![0.0; n];
        fft(&mut re, &mut im);
        assert!((re[5] - 32.0).abs() < 1e-9 && (re[59] - 32.0).abs() < 1e-9);
        assert!(re[4].abs() < 1e-9 && im[5].abs() < 1e-9);
    }
}
