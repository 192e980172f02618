//! Resampling and the zero-phase low-pass applied before anything is differentiated.

/// Winter's correction for a dual-pass 2nd-order Butterworth: each pass is designed at
/// `cutoff / 0.802` so that the two passes together are 3 dB down at `cutoff`
/// (`C = (2^(1/2) − 1)^(1/4)`; D. A. Winter, "Biomechanics and Motor Control of Human
/// Movement", 4th ed., Wiley 2009, §3.4.4).
pub(crate) const DUAL_PASS_CORRECTION: f64 = 0.802;

/// A 2nd-order Butterworth low-pass section (bilinear transform with pre-warping).
#[derive(Debug, Clone, Copy)]
struct Biquad {
    b: [f64; 3],
    a: [f64; 2],
}

impl Biquad {
    fn butterworth_lowpass(cutoff_hz: f64, rate_hz: f64) -> Self {
        let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
        let sqrt2 = std::f64::consts::SQRT_2;
        let norm = 1.0 / (1.0 + sqrt2 * k + k * k);
        let b0 = k * k * norm;
        Self {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - sqrt2 * k + k * k) * norm],
        }
    }

    /// One causal pass, started in its steady state for the first value (unit DC gain), so a
    /// signal that starts away from zero gives no start-up transient.
    fn run(&self, x: &mut [f64]) {
        let Some(&first) = x.first() else { return };
        let (mut x1, mut x2, mut y1, mut y2) = (first, first, first, first);
        for v in x.iter_mut() {
            let x0 = *v;
            let y0 =
                self.b[0] * x0 + self.b[1] * x1 + self.b[2] * x2 - self.a[0] * y1 - self.a[1] * y2;
            x2 = x1;
            x1 = x0;
            y2 = y1;
            y1 = y0;
            *v = y0;
        }
    }
}

/// Zero-phase low-pass of a uniformly sampled signal: 2nd-order Butterworth run forwards
/// and backwards (4th-order magnitude, no lag), −3 dB at `cutoff_hz` after Winter's
/// correction. Both ends are padded with the signal's odd reflection (`2·x₀ − x_k`) over
/// three time constants, as `scipy.signal.filtfilt` does, so the ends do not droop.
pub(crate) fn filtfilt(signal: &[f64], cutoff_hz: f64, rate_hz: f64) -> Vec<f64> {
    let n = signal.len();
    if n < 2 || cutoff_hz <= 0.0 || cutoff_hz >= 0.5 * rate_hz * DUAL_PASS_CORRECTION {
        return signal.to_vec();
    }
    let section = Biquad::butterworth_lowpass(cutoff_hz / DUAL_PASS_CORRECTION, rate_hz);
    let pad = ((3.0 * rate_hz / cutoff_hz).ceil() as usize).min(n - 1);
    let (first, last) = (signal[0], signal[n - 1]);
    let mut x = Vec::with_capacity(n + 2 * pad);
    x.extend((1..=pad).rev().map(|k| 2.0 * first - signal[k]));
    x.extend_from_slice(signal);
    x.extend((1..=pad).map(|k| 2.0 * last - signal[n - 1 - k]));
    section.run(&mut x);
    x.reverse();
    section.run(&mut x);
    x.reverse();
    x[pad..pad + n].to_vec()
}

/// Linear interpolation of `values` (at increasing `times_s`) at `t_s`, clamped to the ends.
/// `hint` is the index to start searching from (the last answer), so a sweep is O(n).
pub(crate) fn interpolate(times_s: &[f64], values: &[f64], t_s: f64, hint: &mut usize) -> f64 {
    let n = times_s.len();
    if n == 1 || t_s <= times_s[0] {
        return values[0];
    }
    if t_s >= times_s[n - 1] {
        return values[n - 1];
    }
    let mut i = (*hint).min(n - 2);
    while i > 0 && times_s[i] > t_s {
        i -= 1;
    }
    while i + 2 < n && times_s[i + 1] <= t_s {
        i += 1;
    }
    *hint = i;
    let (t0, t1) = (times_s[i], times_s[i + 1]);
    let k = if t1 > t0 { (t_s - t0) / (t1 - t0) } else { 0.0 };
    values[i] + k * (values[i + 1] - values[i])
}

/// `values` (at `times_s`) on the uniform grid `t0_s + k·dt_s`, `k < count`.
pub(crate) fn resample(
    times_s: &[f64],
    values: &[f64],
    t0_s: f64,
    dt_s: f64,
    count: usize,
) -> Vec<f64> {
    let mut hint = 0;
    (0..count)
        .map(|k| interpolate(times_s, values, t0_s + k as f64 * dt_s, &mut hint))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_dc_and_slow_sines_and_halves_power_at_the_cutoff() {
        let rate = 1000.0;
        let n = 20_000;
        let gain = |f: f64| {
            let x: Vec<f64> = (0..n)
                .map(|k| 1.0 + (std::f64::consts::TAU * f * k as f64 / rate).sin())
                .collect();
            let y = filtfilt(&x, 6.0, rate);
            let mid = &y[5000..15_000];
            let mean = mid.iter().sum::<f64>() / mid.len() as f64;
            let amp = (mid.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / mid.len() as f64
                * 2.0)
                .sqrt();
            (mean, amp)
        };
        let (dc, slow) = gain(0.5);
        assert!((dc - 1.0).abs() < 1e-6);
        assert!((slow - 1.0).abs() < 1e-3, "{slow}");
        let (_, at_cutoff) = gain(6.0);
        assert!((at_cutoff - 0.5f64.sqrt()).abs() < 0.02, "{at_cutoff}");
        let (_, fast) = gain(30.0);
        assert!(fast < 0.01, "{fast}");
    }
}
