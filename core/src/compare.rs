//! Time-aligned comparison of two tip paths (a trainee's against an expert's): dynamic time
//! warping after removing the heading that a 6-axis IMU cannot know.
//!
//! Two executions of the same task differ in pace: the trainee pauses, hesitates, redoes a
//! move. Dynamic time warping (Sakoe & Chiba 1978, "Dynamic programming algorithm
//! optimization for spoken word recognition", IEEE Trans. ASSP 26(1)) pairs every point of
//! one path with the point of the other it corresponds to, monotonically in time, so the
//! paths can be replayed side by side in step and compared point by point. The comparison
//! also removes the one rotation about the vertical through the pivot that best superposes
//! the paths: each instrument's heading is arbitrary without a magnetometer (see
//! [`crate::instrument`]), so two sessions' worlds differ by an unknown heading.
//!
//! Paths are first resampled to [`CompareSettings::rate_hz`] (hand motion has little above
//! a few hertz), or more coarsely where the longer path would pass
//! [`CompareSettings::max_points`], and the warping path is kept within a Sakoe-Chiba band
//! of [`CompareSettings::band_fraction`] of the longer path, which forbids pairing the start
//! of one execution with the end of the other. Only the band's cells are stored, so time and
//! memory are `O(n·band)`, bounded whatever the sessions' lengths: at most 2 million cells
//! (24 MB) per warping, where an hour-long session at 5 Hz was an 18 000 × 15 000 grid
//! (3.2 GB; `examples/compare_bench.rs`). The heading search tries its headings on paths of
//! [`CompareSettings::coarse_points`] and refines only the best at full resolution.

use glam::{DQuat, DVec3};

/// How two paths are compared.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CompareSettings {
    /// Resampling rate before warping, Hz.
    pub rate_hz: f64,
    /// Half-width of the Sakoe-Chiba band, as a fraction of the longer resampled path (at
    /// least the two lengths' difference, so an alignment always exists).
    pub band_fraction: f64,
    /// Headings tried before refining, evenly spaced over a full turn.
    pub heading_steps: usize,
    /// Most points of a resampled path: a longer session is resampled more coarsely (an
    /// hour at 2000 points is one every 1.8 s; the distance, measured to the path between
    /// samples, moves by < 10 % from 20 to 60 minutes in `examples/compare_bench.rs`).
    pub max_points: usize,
    /// Points of the paths the headings are tried on (the refinement runs at full
    /// resolution).
    pub coarse_points: usize,
}

impl Default for CompareSettings {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            band_fraction: 0.25,
            heading_steps: 24,
            max_points: 2000,
            coarse_points: 300,
        }
    }
}

/// A timed path: the tip in its instrument's pivot frame (world Z up), metres.
#[derive(Debug, Clone, Copy)]
pub struct TimedPath<'a> {
    /// Sample times, seconds, increasing.
    pub time_s: &'a [f64],
    /// Tip positions, metres.
    pub tip_m: &'a [DVec3],
}

impl<'a> TimedPath<'a> {
    /// The path of the tip positions `tip_m` at the times `time_s`.
    pub fn new(time_s: &'a [f64], tip_m: &'a [DVec3]) -> Self {
        Self { time_s, tip_m }
    }
}

/// The result of [`align`].
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// The rotation about world Z applied to the second path (`b`), radians.
    pub heading_rad: f64,
    /// Mean distance, over the warping path's pairs, from each paired point of `a` to the
    /// path of `b` around its partner (the segments either side), metres: the aligned
    /// distance metric (`dtw_distance_m`).
    pub distance_m: f64,
    /// The warping path: pairs of times `(t_a, t_b)`, seconds, both non-decreasing, from the
    /// two starts to the two ends. A synchronised replay shows `b` at `t_b` while `a` is at `t_a`.
    pub pairs_s: Vec<(f64, f64)>,
}

/// Why two paths cannot be compared.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CompareError {
    /// A path has fewer than two samples, or times and positions differ in length.
    TooShort,
    /// Times are not increasing or a value is not finite, at this sample.
    BadSample(usize),
}

impl std::fmt::Display for CompareError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::TooShort => write!(f, "a path needs at least two samples with times"),
            Self::BadSample(i) => {
                write!(f, "sample {i}: times must increase and positions be finite")
            }
        }
    }
}

impl std::error::Error for CompareError {}

/// Resamples a path at `rate_hz` by linear interpolation, from its first to its last time.
fn resample(path: TimedPath<'_>, rate_hz: f64) -> Result<(Vec<f64>, Vec<DVec3>), CompareError> {
    let (t, p) = (path.time_s, path.tip_m);
    if t.len() < 2 || t.len() != p.len() {
        return Err(CompareError::TooShort);
    }
    for i in 0..t.len() {
        if !t[i].is_finite() || !p[i].is_finite() || (i > 0 && t[i] <= t[i - 1]) {
            return Err(CompareError::BadSample(i));
        }
    }
    let n = (((t[t.len() - 1] - t[0]) * rate_hz).floor() as usize + 1).max(2);
    let mut times = Vec::with_capacity(n);
    let mut points = Vec::with_capacity(n);
    let mut k = 0;
    for j in 0..n {
        let tj = (t[0] + j as f64 / rate_hz).min(t[t.len() - 1]);
        while k + 2 < t.len() && t[k + 1] < tj {
            k += 1;
        }
        let w = ((tj - t[k]) / (t[k + 1] - t[k])).clamp(0.0, 1.0);
        times.push(tj);
        points.push(p[k].lerp(p[k + 1], w));
    }
    Ok((times, points))
}

/// The cells of a Sakoe-Chiba band over an `n × m` grid, row by row: row `i` holds the
/// columns `lo[i]..hi[i]`, stored from `start[i]`. The cell `(i, j)` is in the band when
/// `|i·m/n − j| ≤ band` (the band follows the diagonal of a non-square grid).
struct Band {
    lo: Vec<usize>,
    hi: Vec<usize>,
    start: Vec<usize>,
    cells: usize,
}

impl Band {
    fn new(n: usize, m: usize, band: usize) -> Self {
        let in_band =
            |i: usize, j: usize| (i as f64 * m as f64 / n as f64 - j as f64).abs() <= band as f64;
        let (mut lo, mut hi, mut start) = (Vec::new(), Vec::new(), Vec::new());
        let mut cells = 0;
        for i in 0..n {
            // Near the exact bounds, then settled by the test itself (no rounding doubt).
            let centre = i as f64 * m as f64 / n as f64;
            let mut l = ((centre - band as f64).ceil().max(0.0) as usize).min(m);
            while l > 0 && in_band(i, l - 1) {
                l -= 1;
            }
            while l < m && !in_band(i, l) {
                l += 1;
            }
            let mut h = l;
            while h < m && in_band(i, h) {
                h += 1;
            }
            lo.push(l);
            hi.push(h);
            start.push(cells);
            cells += h - l;
        }
        Self {
            lo,
            hi,
            start,
            cells,
        }
    }

    /// Where the cell `(i, j)` is stored, if it is in the band.
    fn index(&self, i: usize, j: usize) -> Option<usize> {
        (self.lo[i] <= j && j < self.hi[i]).then(|| self.start[i] + j - self.lo[i])
    }
}

/// DTW over `a` and `b` (already resampled) within a band; returns the mean pair distance
/// and the index pairs. Cost: Euclidean distance; steps (1,0), (0,1), (1,1) (the symmetric
/// form without slope weights). Only the band is stored: 12 bytes a cell.
fn dtw(a: &[DVec3], b: &[DVec3], band: usize) -> (f64, Vec<(usize, usize)>) {
    let (n, m) = (a.len(), b.len());
    let band = band.max(n.abs_diff(m)).max(1);
    let cells = Band::new(n, m, band);
    let mut cost = vec![f64::INFINITY; cells.cells];
    // Number of pairs on the best path to each cell, for the mean.
    let mut steps = vec![0u32; cells.cells];
    let at = |cost: &[f64], steps: &[u32], i: usize, j: usize| {
        cells
            .index(i, j)
            .map_or((f64::INFINITY, 0), |k| (cost[k], steps[k]))
    };
    for (i, ai) in a.iter().enumerate() {
        let (lo, hi) = (cells.lo[i], cells.hi[i]);
        for (j, bj) in b.iter().enumerate().take(hi).skip(lo) {
            let d = ai.distance(*bj);
            let idx = cells.start[i] + j - cells.lo[i];
            if i == 0 && j == 0 {
                cost[idx] = d;
                steps[idx] = 1;
                continue;
            }
            // The original order of the three, so that ties break as they always did.
            let mut best = (f64::INFINITY, 0);
            for (di, dj) in [(1, 0), (0, 1), (1, 1)] {
                if i >= di && j >= dj {
                    let (c, s) = at(&cost, &steps, i - di, j - dj);
                    best = min_cell(best, c, s);
                }
            }
            cost[idx] = best.0 + d;
            steps[idx] = best.1 + 1;
        }
    }
    let pairs = trace_back(n, m, |i, j| at(&cost, &steps, i, j).0);
    let (total, count) = at(&cost, &steps, n - 1, m - 1);
    (total / f64::from(count.max(1)), pairs)
}

/// The warping path, traced back from `(n − 1, m − 1)` to `(0, 0)` through the cheapest of
/// the diagonal, upper and left neighbours (ties to the first, in that order), as index
/// pairs from the start. One trace for the banded grid and the full-grid reference the
/// tests check it against, so that both break ties alike.
fn trace_back(n: usize, m: usize, cost: impl Fn(usize, usize) -> f64) -> Vec<(usize, usize)> {
    let mut pairs = vec![(n - 1, m - 1)];
    let (mut i, mut j) = (n - 1, m - 1);
    while i > 0 || j > 0 {
        let mut next = (i, j);
        let mut best = f64::INFINITY;
        let mut consider = |ii: usize, jj: usize| {
            let c = cost(ii, jj);
            if c < best {
                best = c;
                next = (ii, jj);
            }
        };
        if i > 0 && j > 0 {
            consider(i - 1, j - 1);
        }
        if i > 0 {
            consider(i - 1, j);
        }
        if j > 0 {
            consider(i, j - 1);
        }
        (i, j) = next;
        pairs.push(next);
    }
    pairs.reverse();
    pairs
}

fn min_cell(best: (f64, u32), cost: f64, steps: u32) -> (f64, u32) {
    if cost < best.0 {
        (cost, steps)
    } else {
        best
    }
}

/// The point of the polyline `b` nearest to `p` on the two segments around vertex `j`:
/// pairs of resampled points are up to half a sample apart in phase, which would bias the
/// heading; the segments are the path between the samples.
fn nearest_on_path(b: &[DVec3], j: usize, p: DVec3) -> DVec3 {
    let mut best = b[j];
    for (s, e) in [(j.wrapping_sub(1), j), (j, j + 1)] {
        if s >= b.len() || e >= b.len() {
            continue;
        }
        let d = b[e] - b[s];
        let w = if d.length_squared() > 0.0 {
            ((p - b[s]).dot(d) / d.length_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let q = b[s] + d * w;
        if q.distance_squared(p) < best.distance_squared(p) {
            best = q;
        }
    }
    best
}

/// The rotation about Z that best superposes the paired points of `b` onto `a` (least
/// squares: the 2-D Procrustes angle, Umeyama 1991, IEEE TPAMI 13(4)), radians. Heights do
/// not depend on it.
fn best_heading_rad(a: &[DVec3], b: &[DVec3], pairs: &[(usize, usize)]) -> f64 {
    let (mut cross, mut dot) = (0.0, 0.0);
    for &(i, j) in pairs {
        let (p, q) = (a[i], nearest_on_path(b, j, a[i]));
        cross += q.x * p.y - q.y * p.x;
        dot += q.x * p.x + q.y * p.y;
    }
    cross.atan2(dot)
}

fn rotated(points: &[DVec3], heading_rad: f64) -> Vec<DVec3> {
    let r = DQuat::from_rotation_z(heading_rad);
    points.iter().map(|p| r * *p).collect()
}

/// The resampling rate at most `rate_hz` that gives a path of `span_s` at most `max_points`.
fn capped_rate_hz(rate_hz: f64, max_points: usize, span_s: f64) -> f64 {
    let cap = (max_points.max(2) - 1) as f64 / span_s;
    if cap.is_finite() && cap > 0.0 {
        rate_hz.min(cap)
    } else {
        rate_hz
    }
}

/// First to last time of a path, seconds (0 for fewer than two samples).
fn span_s(path: TimedPath<'_>) -> f64 {
    match (path.time_s.first(), path.time_s.last()) {
        (Some(first), Some(last)) => last - first,
        _ => 0.0,
    }
}

/// The best of `steps` headings evenly spaced over a turn: (distance, heading, pairs).
fn scan_headings(a: &[DVec3], b: &[DVec3], band: usize, steps: usize) -> Warped {
    let mut best = (f64::INFINITY, 0.0, Vec::new());
    for k in 0..steps {
        let heading_rad = std::f64::consts::TAU * k as f64 / steps as f64;
        let (d, pairs) = dtw(a, &rotated(b, heading_rad), band);
        if d < best.0 {
            best = (d, heading_rad, pairs);
        }
    }
    best
}

/// A warping at a heading: (mean pair distance, heading, index pairs).
type Warped = (f64, f64, Vec<(usize, usize)>);

/// Aligns path `b` (e.g. the expert's) to path `a` (the trainee's) in heading and in time.
///
/// The heading is found by trying [`CompareSettings::heading_steps`] headings (on paths of
/// [`CompareSettings::coarse_points`] where the paths are longer), then alternating
/// Procrustes and DTW from the best at full resolution until the pairs stop changing (at
/// most a few rounds).
pub fn align(
    a: TimedPath<'_>,
    b: TimedPath<'_>,
    settings: &CompareSettings,
) -> Result<Alignment, CompareError> {
    let longest_s = span_s(a).max(span_s(b));
    let rate_hz = capped_rate_hz(settings.rate_hz, settings.max_points, longest_s);
    let (ta, pa) = resample(a, rate_hz)?;
    let (tb, pb) = resample(b, rate_hz)?;
    let band_for = |n: usize, m: usize| (settings.band_fraction * n.max(m) as f64).ceil() as usize;
    let band = band_for(pa.len(), pb.len());
    let steps = settings.heading_steps.max(1);
    let coarse_hz = capped_rate_hz(rate_hz, settings.coarse_points, longest_s);
    let mut best = if coarse_hz < rate_hz {
        let (_, ca) = resample(a, coarse_hz)?;
        let (_, cb) = resample(b, coarse_hz)?;
        let heading_rad = scan_headings(&ca, &cb, band_for(ca.len(), cb.len()), steps).1;
        let (d, pairs) = dtw(&pa, &rotated(&pb, heading_rad), band);
        (d, heading_rad, pairs)
    } else {
        scan_headings(&pa, &pb, band, steps)
    };
    for _ in 0..5 {
        let heading_rad = best.1 + best_heading_rad(&pa, &rotated(&pb, best.1), &best.2);
        let (d, pairs) = dtw(&pa, &rotated(&pb, heading_rad), band);
        if d >= best.0 {
            break;
        }
        let unchanged = pairs == best.2;
        best = (d, heading_rad, pairs);
        if unchanged {
            break;
        }
    }
    let (_, heading_rad, pairs) = best;
    // The distance reported: each paired point of `a` to the path of `b` between its
    // samples, not to the sample itself, so that it does not grow as the resampling of a
    // long session coarsens (half a sample's spacing of phase between two samplings of the
    // same curve would otherwise read as distance).
    let pb = rotated(&pb, heading_rad);
    let distance_m = pairs
        .iter()
        .map(|&(i, j)| pa[i].distance(nearest_on_path(&pb, j, pa[i])))
        .sum::<f64>()
        / pairs.len().max(1) as f64;
    Ok(Alignment {
        heading_rad: heading_rad.rem_euclid(std::f64::consts::TAU),
        distance_m,
        pairs_s: pairs.into_iter().map(|(i, j)| (ta[i], tb[j])).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planar figure-of-eight-ish path at depth, with time warped by `warp`.
    fn path(n: usize, duration_s: f64, warp: impl Fn(f64) -> f64) -> (Vec<f64>, Vec<DVec3>) {
        let t: Vec<f64> = (0..n)
            .map(|i| duration_s * i as f64 / (n - 1) as f64)
            .collect();
        let p = t
            .iter()
            .map(|&ti| {
                let u = warp(ti / duration_s) * std::f64::consts::TAU;
                DVec3::new(
                    0.05 * u.sin(),
                    0.03 * (2.0 * u).sin(),
                    -0.1 + 0.01 * u.cos(),
                )
            })
            .collect();
        (t, p)
    }

    #[test]
    fn the_same_path_slower_and_turned_aligns_to_zero_distance() {
        let (ta, pa) = path(3000, 30.0, |x| x);
        // The expert: 20 s instead of 30, a non-uniform pace, and 70° of heading.
        let (tb, pb) = path(2000, 20.0, |x| x * x * (3.0 - 2.0 * x));
        let pb = rotated(&pb, -70f64.to_radians());
        let a = TimedPath::new(&ta, &pa);
        let b = TimedPath::new(&tb, &pb);
        let al = align(a, b, &CompareSettings::default()).unwrap();
        assert!(
            (al.heading_rad.to_degrees() - 70.0).abs() < 1.0,
            "{}",
            al.heading_rad.to_degrees()
        );
        assert!(al.distance_m < 2e-3, "{}", al.distance_m);
        // Without time warping, point by point, the same paths are centimetres apart.
        let plain: f64 = (0..100)
            .map(|k| {
                let x = k as f64 / 99.0;
                let ia = (x * 2999.0) as usize;
                let ib = (x * 1999.0) as usize;
                pa[ia].distance(rotated(&[pb[ib]], al.heading_rad)[0])
            })
            .sum::<f64>()
            / 100.0;
        assert!(plain > 5.0 * al.distance_m.max(1e-3), "plain {plain}");
        // The pairs run from start to end, monotonically.
        assert_eq!(al.pairs_s.first(), Some(&(0.0, 0.0)));
        let last = al.pairs_s.last().unwrap();
        assert!(
            (last.0 - 30.0).abs() < 0.21 && (last.1 - 20.0).abs() < 0.21,
            "{last:?}"
        );
        assert!(al
            .pairs_s
            .windows(2)
            .all(|w| w[1].0 >= w[0].0 && w[1].1 >= w[0].1));
    }

    #[test]
    fn a_different_path_stays_apart() {
        let (ta, pa) = path(600, 30.0, |x| x);
        let tb = ta.clone();
        let pb: Vec<DVec3> = pa
            .iter()
            .map(|p| *p + DVec3::new(0.0, 0.0, -0.02))
            .collect();
        let al = align(
            TimedPath::new(&ta, &pa),
            TimedPath::new(&tb, &pb),
            &CompareSettings::default(),
        )
        .unwrap();
        // 2 cm deeper everywhere: no heading or warping removes a vertical offset.
        assert!((al.distance_m - 0.02).abs() < 1e-3, "{}", al.distance_m);
    }

    #[test]
    fn bad_paths_are_errors() {
        let t = [0.0, 1.0, 1.0];
        let p = [DVec3::ZERO; 3];
        let ok_t = [0.0, 1.0];
        let ok_p = [DVec3::ZERO; 2];
        let s = CompareSettings::default();
        let ok = TimedPath::new(&ok_t, &ok_p);
        assert_eq!(
            align(TimedPath::new(&t, &p), ok, &s),
            Err(CompareError::BadSample(2))
        );
        assert_eq!(
            align(ok, TimedPath::new(&t[..1], &p[..1]), &s),
            Err(CompareError::TooShort)
        );
    }

    /// The full-grid DTW the banded one replaced: the reference it must equal.
    fn dtw_full(a: &[DVec3], b: &[DVec3], band: usize) -> (f64, Vec<(usize, usize)>) {
        let (n, m) = (a.len(), b.len());
        let band = band.max(n.abs_diff(m)).max(1);
        let in_band =
            |i: usize, j: usize| (i as f64 * m as f64 / n as f64 - j as f64).abs() <= band as f64;
        let mut cost = vec![f64::INFINITY; n * m];
        let mut steps = vec![0u32; n * m];
        for (i, ai) in a.iter().enumerate() {
            for (j, bj) in b.iter().enumerate() {
                if !in_band(i, j) {
                    continue;
                }
                let d = ai.distance(*bj);
                let idx = i * m + j;
                if i == 0 && j == 0 {
                    cost[idx] = d;
                    steps[idx] = 1;
                    continue;
                }
                let mut best = (f64::INFINITY, 0);
                if i > 0 {
                    best = min_cell(best, cost[idx - m], steps[idx - m]);
                }
                if j > 0 {
                    best = min_cell(best, cost[idx - 1], steps[idx - 1]);
                }
                if i > 0 && j > 0 {
                    best = min_cell(best, cost[idx - m - 1], steps[idx - m - 1]);
                }
                cost[idx] = best.0 + d;
                steps[idx] = best.1 + 1;
            }
        }
        let pairs = trace_back(n, m, |i, j| cost[i * m + j]);
        let last = (n - 1) * m + (m - 1);
        (cost[last] / f64::from(steps[last].max(1)), pairs)
    }

    #[test]
    fn the_banded_warping_equals_the_full_grid() {
        // Paths of unequal lengths and paces, bands from the narrowest to wider than both.
        // xorshift64 (Marsaglia 2003): a random walk with no dependency.
        let mut state = 0x9E37_79B9_7F4A_7C15_u64;
        let mut step = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for (n, m, band) in [
            (2, 2, 1),
            (5, 17, 1),
            (40, 31, 3),
            (120, 80, 30),
            (64, 64, 100),
            (300, 211, 75),
        ] {
            let mut walk = |len: usize| {
                let mut p = DVec3::ZERO;
                (0..len)
                    .map(|_| {
                        p += DVec3::new(step(), step(), step()) * 1e-3;
                        p
                    })
                    .collect::<Vec<_>>()
            };
            let (a, b) = (walk(n), walk(m));
            let (d_band, pairs_band) = dtw(&a, &b, band);
            let (d_full, pairs_full) = dtw_full(&a, &b, band);
            assert_eq!(pairs_band, pairs_full, "{n}×{m}, band {band}");
            assert!(
                (d_band - d_full).abs() <= 1e-15 * d_full.abs().max(1.0),
                "{d_band} {d_full}"
            );
        }
    }

    #[test]
    fn an_hour_is_warped_on_a_capped_band() {
        // An hour against 50 minutes at the default 5 Hz would be 18 001 × 15 001 cells.
        let s = CompareSettings::default();
        let rate_hz = capped_rate_hz(s.rate_hz, s.max_points, 3600.0);
        let (ta, pa) = path(36_001, 3600.0, |x| x);
        let (_, pb) = path(30_001, 3000.0, |x| x * x * (3.0 - 2.0 * x));
        let tb: Vec<f64> = (0..pb.len()).map(|i| i as f64 * 0.1).collect();
        let (ra, rb) = (
            resample(TimedPath::new(&ta, &pa), rate_hz).unwrap().1,
            resample(TimedPath::new(&tb, &pb), rate_hz).unwrap().1,
        );
        assert!(
            ra.len() <= s.max_points && ra.len() >= s.max_points - 1,
            "{}",
            ra.len()
        );
        let band = (s.band_fraction * ra.len() as f64).ceil() as usize;
        let cells = Band::new(ra.len(), rb.len(), band.max(ra.len() - rb.len())).cells;
        assert!(cells <= 2_100_000, "{cells} cells (12 bytes each)");
        let al = align(TimedPath::new(&ta, &pa), TimedPath::new(&tb, &pb), &s).unwrap();
        assert!(
            al.distance_m < 3e-3,
            "the same figure at another pace: {}",
            al.distance_m
        );
        assert!(
            al.heading_rad
                .to_degrees()
                .min(360.0 - al.heading_rad.to_degrees())
                < 2.0
        );
    }
}
