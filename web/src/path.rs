//! The drawn path of one device: a bounded, decimated history of tip positions.
//!
//! At 1000 samples/s a session of minutes would be hundreds of thousands of points, most of
//! them closer together than a pixel. Keeping a point only once the tip has moved
//! `min_step_m` from the last kept one bounds the work per frame by distance travelled rather
//! than time, and the ring drops the oldest points once `capacity` is reached so memory stays
//! fixed however long the page stays open.

use std::collections::VecDeque;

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

/// Decimated ring of path points plus the newest pose, which is always drawn so the line
/// reaches the marker even when the tip moved less than one step.
#[derive(Clone, Debug)]
pub struct PathBuffer {
    settings: PathSettings,
    kept: VecDeque<PathPoint>,
    latest: Option<PathPoint>,
}

impl PathBuffer {
    pub fn new(settings: PathSettings) -> Self {
        Self {
            settings,
            kept: VecDeque::with_capacity(settings.capacity.min(4096)),
            latest: None,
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
        let far_enough = self.kept.back().is_none_or(|last| {
            last.position_m.distance_squared(position_m) >= self.settings.min_step_m.powi(2)
        });
        if far_enough {
            if self.kept.len() == self.settings.capacity.max(1) {
                self.kept.pop_front();
            }
            self.kept.push_back(point);
        }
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
}
