//! A recorded session, tracked: the raw `.ltraw` stream fed through `core` once, kept as
//! one decimated path per device with times, so the replay can draw the whole path, find
//! the cursor's position at any time and colour the path up to it.
//!
//! The tracker that turns a recording into poses is chosen in one place,
//! [`ReplayTracker::for_recordings`]; see there.

use std::collections::BTreeMap;

use glam::DVec3;
use laptrace_core::stream::{DevicePose, StreamStats, StreamTracker};

use crate::path::PathPoint;

/// A point is kept once the tip has moved this far from the last kept one (m): finer than
/// a pixel at any sensible zoom, coarse enough that a long session stays a few 10 000
/// points. The live view keeps the same step.
pub const REPLAY_MIN_STEP_M: f64 = 0.0005;

/// Most points kept per device. A long session (or a long drift) would otherwise be
/// hundreds of thousands of points, drawn every frame; past this the step doubles until the
/// path fits, so the cost of a frame stays bounded whatever the recording's length. 60 000
/// points is 30 m of tip travel at the finest step.
pub const REPLAY_MAX_POINTS: usize = 60_000;

/// How a recording is tracked.
///
/// A recording is complete before it is replayed, so a batch (offline, smoothed) tracker
/// that looks ahead as well as back can do better than the live one. `core::fusion` is
/// gaining such a mode; when it lands, add a variant here and return it from
/// [`for_recordings`](Self::for_recordings) — nothing else in the web app needs to change.
#[derive(Debug, Clone)]
pub enum ReplayTracker {
    /// The live view's tracker, sample by sample, as the page saw the stream.
    Live(StreamTracker),
}

impl ReplayTracker {
    /// THE place where the replay's tracker is chosen.
    pub fn for_recordings() -> Self {
        Self::Live(StreamTracker::new())
    }

    /// Short name, for the page (`data-tracker`) and the console.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Live(_) => "live",
        }
    }

    /// Feeds the next bytes of the recording; poses come out in stream order (a batch
    /// tracker may hold them back until [`finish`](Self::finish)).
    pub fn push_bytes(&mut self, bytes: &[u8], on_pose: impl FnMut(DevicePose)) {
        match self {
            Self::Live(tracker) => tracker.push_bytes(bytes, on_pose),
        }
    }

    /// The end of the recording: a batch tracker gives its poses here.
    pub fn finish(&mut self, _on_pose: impl FnMut(DevicePose)) {
        match self {
            Self::Live(_) => {}
        }
    }

    pub fn stats(&self) -> StreamStats {
        match self {
            Self::Live(tracker) => tracker.stats(),
        }
    }
}

/// One device's path through a recording, decimated by distance, oldest first.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    points: Vec<PathPoint>,
    /// The newest pose, kept apart until [`Track::close`] so decimation can compare with it.
    latest: Option<PathPoint>,
    samples: u64,
    step_m: f64,
}

impl Track {
    fn push(&mut self, t_s: f64, position_m: DVec3) {
        self.samples += 1;
        if !t_s.is_finite() || !position_m.is_finite() {
            return;
        }
        let point = PathPoint { t_s, position_m };
        let far_enough = self.points.last().is_none_or(|last| {
            last.position_m.distance_squared(position_m) >= REPLAY_MIN_STEP_M.powi(2)
        });
        if far_enough {
            self.points.push(point);
        }
        self.latest = Some(point);
    }

    /// Appends the last pose so the path ends where the recording does, and thins the path
    /// to at most `max_points` (doubling the step each round; first and last point stay).
    fn close(&mut self, max_points: usize) {
        if let Some(latest) = self.latest.take() {
            if self.points.last() != Some(&latest) {
                self.points.push(latest);
            }
        }
        let mut step_m = REPLAY_MIN_STEP_M;
        while self.points.len() > max_points.max(2) {
            step_m *= 2.0;
            let last = self.points.pop();
            let mut kept: Option<DVec3> = None;
            self.points.retain(|p| {
                let keep = kept.is_none_or(|k| k.distance_squared(p.position_m) >= step_m * step_m);
                if keep {
                    kept = Some(p.position_m);
                }
                keep
            });
            self.points.extend(last);
        }
        self.step_m = step_m;
    }

    /// The distance between kept points this path was thinned to (m): at least
    /// [`REPLAY_MIN_STEP_M`], more for a path that would have had more than
    /// [`REPLAY_MAX_POINTS`].
    pub fn step_m(&self) -> f64 {
        self.step_m
    }

    /// The kept points, oldest first.
    pub fn points(&self) -> &[PathPoint] {
        &self.points
    }

    /// Samples of this device in the recording (including ones without a position yet).
    pub fn samples(&self) -> u64 {
        self.samples
    }

    pub fn start_s(&self) -> Option<f64> {
        self.points.first().map(|p| p.t_s)
    }

    pub fn end_s(&self) -> Option<f64> {
        self.points.last().map(|p| p.t_s)
    }

    /// How many points lie at or before `t_s`: the coloured part of the path is
    /// `points()[..count]`.
    pub fn count_until(&self, t_s: f64) -> usize {
        self.points.partition_point(|p| p.t_s <= t_s)
    }

    /// The position at `t_s`, interpolated between the kept points (they are at most one
    /// step apart, so the error is below [`Track::step_m`]); `None` before the first
    /// point. After the last one the tip stays where it ended.
    pub fn position_at(&self, t_s: f64) -> Option<DVec3> {
        let n = self.count_until(t_s);
        let before = *self.points.get(n.checked_sub(1)?)?;
        let Some(after) = self.points.get(n) else {
            return Some(before.position_m);
        };
        let span_s = after.t_s - before.t_s;
        let f = if span_s > 0.0 {
            ((t_s - before.t_s) / span_s).clamp(0.0, 1.0)
        } else {
            0.0
        };
        Some(before.position_m.lerp(after.position_m, f))
    }

    /// Axis-aligned bounds of the path, `(min, max)` in m.
    pub fn bounds_m(&self) -> Option<(DVec3, DVec3)> {
        self.points.iter().fold(None, |bounds, p| {
            let (lo, hi) = bounds.unwrap_or((p.position_m, p.position_m));
            Some((lo.min(p.position_m), hi.max(p.position_m)))
        })
    }
}

/// A whole recording, tracked.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Per device id.
    pub tracks: BTreeMap<u8, Track>,
    pub stats: StreamStats,
    /// Name of the tracker that made it ([`ReplayTracker::name`]).
    pub tracker: &'static str,
    /// One sample period (s), from the devices' own clocks.
    pub frame_s: f64,
}

impl Recording {
    /// Tracks a whole recording at once.
    pub fn from_bytes(bytes: &[u8]) -> Self {
        let mut builder = RecordingBuilder::new();
        builder.push(bytes);
        builder.finish()
    }

    /// The replay's time range: from the earliest point of any device to the latest (s).
    /// Devices share the time axis; each counts from its own first sample, and in a
    /// recording they all start with it.
    pub fn time_range_s(&self) -> Option<(f64, f64)> {
        self.tracks
            .values()
            .filter_map(|track| Some((track.start_s()?, track.end_s()?)))
            .reduce(|(a0, a1), (b0, b1)| (a0.min(b0), a1.max(b1)))
    }

    /// Length of the replay (s): 0 for a recording without positions.
    pub fn duration_s(&self) -> f64 {
        self.time_range_s().map_or(0.0, |(t0, t1)| t1 - t0)
    }

    /// Bounds of all paths, `(min, max)` in m.
    pub fn bounds_m(&self) -> Option<(DVec3, DVec3)> {
        self.tracks
            .values()
            .filter_map(Track::bounds_m)
            .reduce(|(a_lo, a_hi), (b_lo, b_hi)| (a_lo.min(b_lo), a_hi.max(b_hi)))
    }

    /// Points over all devices.
    pub fn point_count(&self) -> usize {
        self.tracks.values().map(|t| t.points.len()).sum()
    }
}

/// Feeds a recording through the tracker in pieces, so the page can show progress and
/// stay responsive while a long one is tracked.
#[derive(Debug)]
pub struct RecordingBuilder {
    /// Most points per device ([`REPLAY_MAX_POINTS`]).
    pub max_points: usize,
    tracker: ReplayTracker,
    tracks: BTreeMap<u8, Track>,
    /// Smallest positive step of each device's clock: its sample period.
    min_dt_s: f64,
    last_t_s: BTreeMap<u8, f64>,
}

impl Default for RecordingBuilder {
    fn default() -> Self {
        Self::new()
    }
}

impl RecordingBuilder {
    pub fn new() -> Self {
        Self {
            tracker: ReplayTracker::for_recordings(),
            tracks: BTreeMap::new(),
            min_dt_s: f64::INFINITY,
            max_points: REPLAY_MAX_POINTS,
            last_t_s: BTreeMap::new(),
        }
    }

    /// Feeds the next bytes of the recording.
    pub fn push(&mut self, bytes: &[u8]) {
        let Self {
            tracker,
            tracks,
            min_dt_s,
            last_t_s,
            ..
        } = self;
        tracker.push_bytes(bytes, |pose| {
            Self::take(tracks, min_dt_s, last_t_s, pose);
        });
    }

    fn take(
        tracks: &mut BTreeMap<u8, Track>,
        min_dt_s: &mut f64,
        last_t_s: &mut BTreeMap<u8, f64>,
        pose: DevicePose,
    ) {
        if let Some(last) = last_t_s.insert(pose.device_id, pose.t_s) {
            let dt_s = pose.t_s - last;
            if dt_s > 0.0 && dt_s < *min_dt_s {
                *min_dt_s = dt_s;
            }
        }
        tracks
            .entry(pose.device_id)
            .or_default()
            .push(pose.t_s, pose.position_m);
    }

    /// Samples tracked so far.
    pub fn samples(&self) -> u64 {
        self.tracker.stats().samples
    }

    /// Ends the recording.
    pub fn finish(mut self) -> Recording {
        let Self {
            tracker,
            tracks,
            min_dt_s,
            last_t_s,
            ..
        } = &mut self;
        tracker.finish(|pose| Self::take(tracks, min_dt_s, last_t_s, pose));
        for track in self.tracks.values_mut() {
            track.close(self.max_points);
        }
        Recording {
            stats: self.tracker.stats(),
            tracker: self.tracker.name(),
            frame_s: if self.min_dt_s.is_finite() {
                self.min_dt_s
            } else {
                1e-3
            },
            tracks: self.tracks,
        }
    }
}

#[cfg(test)]
mod tests {
    use laptrace_core::protocol::{encode, Mark, MarkKind, Message};
    use laptrace_core::sim::{SimConfig, Simulator};

    use super::*;

    /// `seconds` of a simulated device as a recording would hold it: a start mark, the
    /// device's Info once a second, its samples, a stop mark.
    fn simulated_recording(seconds: u32, devices: &[u8]) -> Vec<u8> {
        let mut sims: Vec<Simulator> = devices
            .iter()
            .map(|&device_id| {
                Simulator::new(SimConfig {
                    device_id,
                    seed: 1 + u64::from(device_id),
                    ..SimConfig::default()
                })
            })
            .collect();
        let mut bytes = Vec::new();
        let mark = |kind, out: &mut Vec<u8>| {
            encode(
                &Message::Mark(Mark {
                    device_id: 0,
                    kind,
                    host_time_us: 1_700_000_000_000_000,
                }),
                out,
            )
        };
        mark(MarkKind::RecordingStarted, &mut bytes);
        for i in 0..seconds * 1000 {
            for sim in &mut sims {
                if i % 1000 == 0 {
                    encode(&Message::Info(sim.info()), &mut bytes);
                }
                encode(&Message::Sample(sim.next_sample()), &mut bytes);
            }
        }
        mark(MarkKind::RecordingStopped, &mut bytes);
        bytes
    }

    #[test]
    fn a_recording_becomes_one_timed_path_per_device() {
        let bytes = simulated_recording(20, &[0, 3]);
        let recording = Recording::from_bytes(&bytes);
        assert_eq!(recording.tracker, "live");
        assert_eq!(recording.stats.samples, 40_000);
        assert_eq!(recording.stats.frames_dropped, 0);
        assert_eq!(recording.tracks.keys().copied().collect::<Vec<_>>(), [0, 3]);
        assert!(
            (recording.frame_s - 0.001).abs() < 1e-9,
            "{}",
            recording.frame_s
        );
        for track in recording.tracks.values() {
            assert_eq!(track.samples(), 20_000);
            let points = track.points();
            // How far the tip moves is the tracker's business (core's tests); here: a path
            // from the first sample to the last, in time order.
            assert!(!points.is_empty());
            assert_eq!(track.start_s(), Some(0.0));
            assert!(points.windows(2).all(|w| w[0].t_s <= w[1].t_s));
            assert!((track.end_s().unwrap() - 19.999).abs() < 1e-9);
        }
        let (t0, t1) = recording.time_range_s().unwrap();
        assert!(t0 >= 0.0 && t1 > 19.9);
        assert!(recording.duration_s() > 0.0);
        assert!(recording.bounds_m().is_some());
    }

    #[test]
    fn tracking_in_pieces_gives_the_same_recording() {
        let bytes = simulated_recording(3, &[0]);
        let whole = Recording::from_bytes(&bytes);
        let mut builder = RecordingBuilder::new();
        for piece in bytes.chunks(4093) {
            builder.push(piece);
        }
        assert_eq!(builder.samples(), 3000);
        assert_eq!(builder.finish(), whole);
    }

    #[test]
    fn a_torn_last_frame_is_dropped_not_misread() {
        let bytes = simulated_recording(2, &[0]);
        let torn = &bytes[..bytes.len() - 30];
        let recording = Recording::from_bytes(torn);
        assert!(recording.stats.samples >= 1998);
        assert!(recording.tracks[&0]
            .points()
            .iter()
            .all(|p| p.position_m.is_finite()));
    }

    #[test]
    fn garbage_gives_an_empty_recording() {
        let recording = Recording::from_bytes(b"not a recording at all");
        assert!(recording.tracks.is_empty());
        assert_eq!(recording.duration_s(), 0.0);
        assert_eq!(recording.time_range_s(), None);
        assert_eq!(recording.frame_s, 1e-3);
    }

    fn track(points: &[(f64, f64)]) -> Track {
        let mut track = Track::default();
        for &(t, x) in points {
            track.push(t, DVec3::new(x, 0.0, 0.0));
        }
        track.close(usize::MAX);
        track
    }

    #[test]
    fn decimation_keeps_the_last_pose() {
        // 0.1 mm per sample: a point every 5 samples, plus the last.
        let t = track(
            &(0..12)
                .map(|i| (i as f64, i as f64 * 1e-4))
                .collect::<Vec<_>>(),
        );
        let xs: Vec<f64> = t.points().iter().map(|p| p.t_s).collect();
        assert_eq!(xs, [0.0, 5.0, 10.0, 11.0]);
        assert_eq!(t.samples(), 12);
    }

    #[test]
    fn the_cursor_position_is_interpolated_between_points() {
        let t = track(&[(1.0, 0.0), (2.0, 0.01), (4.0, 0.03)]);
        assert_eq!(t.position_at(0.5), None, "before the path starts");
        assert_eq!(t.position_at(1.0), Some(DVec3::ZERO));
        assert!((t.position_at(1.5).unwrap().x - 0.005).abs() < 1e-12);
        assert!((t.position_at(3.0).unwrap().x - 0.02).abs() < 1e-12);
        assert_eq!(t.position_at(9.0), Some(DVec3::new(0.03, 0.0, 0.0)));
        assert_eq!(t.count_until(0.0), 0);
        assert_eq!(t.count_until(2.0), 2);
        assert_eq!(t.count_until(3.9), 2);
        assert_eq!(t.count_until(4.0), 3);
    }

    #[test]
    fn a_long_path_is_thinned_to_the_most_points() {
        // 20 000 samples 0.6 mm apart: 20 000 points at the finest step.
        let mut t = Track::default();
        for i in 0..20_000 {
            t.push(i as f64 * 1e-3, DVec3::new(i as f64 * 6e-4, 0.0, 0.0));
        }
        t.close(5_000);
        let points = t.points();
        assert!(points.len() <= 5_000, "{}", points.len());
        assert!(
            points.len() > 2_500,
            "thinned no more than needed: {}",
            points.len()
        );
        assert_eq!(t.step_m(), 8.0 * REPLAY_MIN_STEP_M);
        assert_eq!(points[0].t_s, 0.0);
        assert!(
            (points.last().unwrap().t_s - 19.999).abs() < 1e-9,
            "the last pose stays"
        );
        // The cursor is still within a step of the truth.
        let x = t.position_at(12.3456).unwrap().x;
        assert!((x - 12.3456 * 0.6).abs() < t.step_m(), "{x}");
    }

    #[test]
    fn non_finite_poses_are_counted_but_not_drawn() {
        let mut t = Track::default();
        t.push(0.0, DVec3::ZERO);
        t.push(0.001, DVec3::splat(f64::NAN));
        t.close(usize::MAX);
        assert_eq!(t.samples(), 2);
        assert_eq!(t.points().len(), 1);
    }
}
