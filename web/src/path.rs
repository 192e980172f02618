//! The drawn path of one device: a bounded, decimated history of tip positions.
//!
//! At 1000 samples/s a session of minutes would be hundreds of thousands of points, most of
//! them closer together than a pixel. Keeping a point only once the tip has moved
//! `min_step_m` from the last kept one bounds the work per frame by distance travelled rather
//! than time, and the ring drops the oldest points once `capacity` is reached so memory stays
//! fixed however long the page stays open.
//!
//! A path can break ([`PathBuffer::interrupt`]): while an instrument is out of its port its
//! tip is not known, and the line must not join the point where it left to the one where it
//! came back. The points after a break start a new strip ([`PathBuffer::strip_starts`],
//! [`strip_ranges`]).

use std::collections::VecDeque;
use std::ops::Range;

use glam::DVec3;

/// One point of the path in the world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathPoint {
    pub t_s: f64,
    pub position_m: DVec3,
}

/// How dense and how long a path is kept.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PathSettings {
    /// A new point is kept once the tip is at least this far from the last kept one (m).
    pub min_step_m: f64,
    /// Most points kept; the oldest go first.
    pub capacity: usize,
}

impl Default for PathSettings {
    /// 0.5 mm steps, 20 000 points: 10 m of tip travel, several minutes of box-trainer work.
    fn default() -> Self {
        Self {
            min_step_m: 0.0005,
            capacity: 20_000,
        }
    }
}

/// The strips of a path of `len` points that breaks before each of `starts` (ascending
/// indices; those outside `1..len` are ignored): index ranges, back to back, covering
/// `0..len` (one empty range for an empty path).
pub fn strip_ranges(len: usize, starts: impl IntoIterator<Item = usize>) -> Vec<Range<usize>> {
    let mut ranges = Vec::new();
    let mut from = 0;
    for start in starts {
        if start > from && start < len {
            ranges.push(from..start);
            from = start;
        }
    }
    ranges.push(from..len);
    ranges
}

/// Length of the polyline through `points`, strip by strip (nothing across a break), m.
pub fn strips_length_m(points: &[PathPoint], starts: impl IntoIterator<Item = usize>) -> f64 {
    strip_ranges(points.len(), starts)
        .into_iter()
        .flat_map(|strip| points[strip].windows(2))
        .map(|w| w[0].position_m.distance(w[1].position_m))
        .sum()
}

/// Decimated ring of path points plus the newest pose, which is always drawn so the line
/// reaches the marker even when the tip moved less than one step.
#[derive(Clone, Debug)]
pub struct PathBuffer {
    settings: PathSettings,
    kept: VecDeque<PathPoint>,
    latest: Option<PathPoint>,
    /// Points ever kept (the ring's dropped ones included): the number of the next one.
    kept_total: u64,
    /// The kept points that start a strip after a break, by number (see `kept_total`),
    /// oldest first; the oldest kept point is never among them.
    breaks: VecDeque<u64>,
    /// The next point starts a new strip.
    broken: bool,
}

impl PathBuffer {
    pub fn new(settings: PathSettings) -> Self {
        Self {
            settings,
            kept: VecDeque::with_capacity(settings.capacity.min(4096)),
            latest: None,
            kept_total: 0,
            breaks: VecDeque::new(),
            broken: false,
        }
    }

    /// Adds a pose. Non-finite positions (a diverged estimate) are ignored: one NaN would
    /// blank the whole line strip and the camera framing.
    pub fn push(&mut self, t_s: f64, position_m: DVec3) {
        if !position_m.is_finite() || !t_s.is_finite() {
            return;
        }
        let point = PathPoint { t_s, position_m };
        self.latest = Some(point);
        if std::mem::take(&mut self.broken) {
            // The first point after a break starts the new strip, however close it is.
            if !self.kept.is_empty() {
                self.breaks.push_back(self.kept_total);
            }
            self.keep(point);
            return;
        }
        let far_enough = self.kept.back().is_none_or(|last| {
            last.position_m.distance_squared(position_m) >= self.settings.min_step_m.powi(2)
        });
        if far_enough {
            self.keep(point);
        }
    }

    fn keep(&mut self, point: PathPoint) {
        if self.kept.len() == self.settings.capacity.max(1) {
            self.kept.pop_front();
            // A break before the new oldest point is now the path's start.
            let oldest = self.kept_total - self.kept.len() as u64;
            while self.breaks.front().is_some_and(|&b| b <= oldest) {
                self.breaks.pop_front();
            }
        }
        self.kept.push_back(point);
        self.kept_total += 1;
    }

    /// The tip is not known for a while (an instrument out of its port): the path ends at
    /// the newest pose, and the next one pushed starts a new strip instead of a line
    /// across the gap. Nothing to break before the first pose.
    pub fn interrupt(&mut self) {
        let Some(latest) = self.latest else {
            return;
        };
        if self.kept.back() != Some(&latest) {
            self.keep(latest);
        }
        self.broken = true;
    }

    /// Where [`points`](Self::points) breaks: the index of each point that starts a new
    /// strip, ascending (never 0). See [`strip_ranges`].
    pub fn strip_starts(&self) -> impl Iterator<Item = usize> + '_ {
        let oldest = self.kept_total - self.kept.len() as u64;
        self.breaks.iter().map(move |&b| (b - oldest) as usize)
    }

    /// Length of the drawn path, strip by strip: the gaps between strips do not count (m).
    pub fn length_m(&self) -> f64 {
        let points: Vec<PathPoint> = self.points().collect();
        strips_length_m(&points, self.strip_starts())
    }

    /// The newest pose received.
    pub fn latest(&self) -> Option<PathPoint> {
        self.latest
    }

    /// Points to draw, oldest first: the kept ones, then the newest pose if it is not kept.
    pub fn points(&self) -> impl Iterator<Item = PathPoint> + '_ {
        let tail = self
            .latest
            .filter(|latest| self.kept.back() != Some(latest));
        self.kept.iter().copied().chain(tail)
    }

    /// Number of points [`points`](Self::points) yields.
    pub fn len(&self) -> usize {
        self.points().count()
    }

    pub fn is_empty(&self) -> bool {
        self.latest.is_none()
    }

    /// Time from the oldest drawn point to the newest (s).
    pub fn time_span_s(&self) -> f64 {
        match (self.kept.front(), self.latest) {
            (Some(first), Some(latest)) => latest.t_s - first.t_s,
            _ => 0.0,
        }
    }

    /// Axis-aligned bounds of the drawn points, `(min, max)` in m.
    pub fn bounds_m(&self) -> Option<(DVec3, DVec3)> {
        self.points().fold(None, |bounds, p| {
            let (lo, hi) = bounds.unwrap_or((p.position_m, p.position_m));
            Some((lo.min(p.position_m), hi.max(p.position_m)))
        })
    }
}

impl Default for PathBuffer {
    fn default() -> Self {
        Self::new(PathSettings::default())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn along_x(buffer: &mut PathBuffer, n: usize, step_m: f64) {
        for i in 0..n {
            buffer.push(i as f64 * 0.001, DVec3::new(i as f64 * step_m, 0.0, 0.0));
        }
    }

    #[test]
    fn keeps_points_a_step_apart_and_always_the_latest() {
        let mut path = PathBuffer::new(PathSettings {
            min_step_m: 0.001,
            capacity: 100,
        });
        // 0.1 mm per sample: one point kept every 10 samples.
        along_x(&mut path, 95, 0.0001);
        let points: Vec<PathPoint> = path.points().collect();
        assert_eq!(points.len(), 11);
        assert_eq!(points[0].position_m.x, 0.0);
        assert!((points[1].position_m.x - 0.001).abs() < 1e-12);
        assert_eq!(points.last().copied(), path.latest());
        assert!((path.latest().unwrap().position_m.x - 0.0094).abs() < 1e-12);
    }

    #[test]
    fn a_tip_at_rest_adds_nothing() {
        let mut path = PathBuffer::default();
        for i in 0..10_000 {
            path.push(i as f64 * 0.001, DVec3::new(0.01, 0.02, 0.03));
        }
        // The one kept point, then the newest pose at the same place.
        assert_eq!(path.len(), 2);
        assert!(path
            .points()
            .all(|p| p.position_m == DVec3::new(0.01, 0.02, 0.03)));
        assert!((path.time_span_s() - 9.999).abs() < 1e-9);
    }

    #[test]
    fn ring_drops_the_oldest_at_capacity() {
        let mut path = PathBuffer::new(PathSettings {
            min_step_m: 0.001,
            capacity: 5,
        });
        along_x(&mut path, 8, 0.01);
        let xs: Vec<f64> = path.points().map(|p| p.position_m.x).collect();
        assert_eq!(xs.len(), 5);
        assert!((xs[0] - 0.03).abs() < 1e-12);
        assert!((xs[4] - 0.07).abs() < 1e-12);
        assert!((path.time_span_s() - 0.004).abs() < 1e-12);
    }

    #[test]
    fn non_finite_poses_are_ignored() {
        let mut path = PathBuffer::default();
        path.push(0.0, DVec3::new(0.0, 0.0, 0.0));
        path.push(0.001, DVec3::new(f64::NAN, 0.0, 0.0));
        path.push(f64::INFINITY, DVec3::ONE);
        assert_eq!(path.len(), 1);
        assert_eq!(path.latest().unwrap().t_s, 0.0);
    }

    #[test]
    fn bounds_cover_kept_points_and_latest() {
        let mut path = PathBuffer::default();
        assert_eq!(path.bounds_m(), None);
        path.push(0.0, DVec3::new(0.1, -0.2, 0.0));
        path.push(1.0, DVec3::new(-0.1, 0.3, 0.05));
        path.push(2.0, DVec3::new(-0.1, 0.3, 0.0501));
        let (lo, hi) = path.bounds_m().unwrap();
        assert_eq!(lo, DVec3::new(-0.1, -0.2, 0.0));
        assert_eq!(hi, DVec3::new(0.1, 0.3, 0.0501));
    }

    #[test]
    fn empty_path() {
        let path = PathBuffer::default();
        assert!(path.is_empty());
        assert_eq!(path.len(), 0);
        assert_eq!(path.time_span_s(), 0.0);
    }

    #[test]
    fn an_interruption_breaks_the_strip_and_its_gap_adds_no_length() {
        let mut path = PathBuffer::new(PathSettings {
            min_step_m: 0.001,
            capacity: 100,
        });
        // 10 mm in, 2 mm steps; then out of the port (nothing pushed, the tip unknown);
        // back in 0.5 m away, 10 mm more.
        for i in 0..=5 {
            path.push(i as f64, DVec3::new(i as f64 * 0.002, 0.0, 0.0));
        }
        path.interrupt();
        path.interrupt();
        for i in 0..=5 {
            path.push(
                10.0 + i as f64,
                DVec3::new(0.5 + i as f64 * 0.002, 0.0, 0.0),
            );
        }
        assert_eq!(path.len(), 12);
        assert_eq!(path.strip_starts().collect::<Vec<_>>(), [6]);
        assert_eq!(strip_ranges(path.len(), path.strip_starts()), [0..6, 6..12]);
        assert!(
            (path.length_m() - 0.02).abs() < 1e-12,
            "{}",
            path.length_m()
        );
    }

    #[test]
    fn a_strip_ends_at_the_last_pose_before_the_break_and_restarts_at_the_first_after() {
        let mut path = PathBuffer::new(PathSettings {
            min_step_m: 0.001,
            capacity: 100,
        });
        // 0.1 mm per sample: 0 and 1 mm kept, 1.4 mm only the latest.
        along_x(&mut path, 15, 0.0001);
        path.interrupt();
        // Back where it left: still a new strip.
        path.push(1.0, DVec3::new(0.0014, 0.0, 0.0));
        path.push(1.001, DVec3::new(0.0015, 0.0, 0.0));
        let xs: Vec<f64> = path.points().map(|p| p.position_m.x * 1e4).collect();
        assert_eq!(xs.len(), 5, "{xs:?}");
        assert!((xs[2] - 14.0).abs() < 1e-9 && (xs[3] - 14.0).abs() < 1e-9);
        assert_eq!(path.strip_starts().collect::<Vec<_>>(), [3]);
        assert!((path.length_m() - 0.0015).abs() < 1e-12);
        // No break before the first pose.
        let mut fresh = PathBuffer::default();
        fresh.interrupt();
        fresh.push(0.0, DVec3::ZERO);
        assert_eq!(fresh.strip_starts().count(), 0);
    }

    #[test]
    fn breaks_leave_with_the_points_the_ring_drops() {
        let mut path = PathBuffer::new(PathSettings {
            min_step_m: 0.001,
            capacity: 4,
        });
        along_x(&mut path, 3, 0.01);
        path.interrupt();
        along_x(&mut path, 3, 0.01);
        // Kept: 0, 1, 2 cm | 0, 1, 2 cm: the ring holds the last four, the break at 1.
        assert_eq!(path.strip_starts().collect::<Vec<_>>(), [1]);
        path.push(1.0, DVec3::new(0.03, 0.0, 0.0));
        path.push(1.1, DVec3::new(0.04, 0.0, 0.0));
        // The break's point is the oldest now: one strip.
        assert_eq!(path.strip_starts().count(), 0);
        assert!((path.length_m() - 0.03).abs() < 1e-12);
    }

    #[test]
    fn strip_ranges_cover_the_path() {
        // One strip: the whole path (an empty one for an empty path).
        let one = |len| std::iter::once(0..len).collect::<Vec<_>>();
        assert_eq!(strip_ranges(0, []), one(0));
        assert_eq!(strip_ranges(5, []), one(5));
        assert_eq!(strip_ranges(5, [0, 2, 2, 4, 5, 9]), [0..2, 2..4, 4..5]);
    }
}
