//! A recorded session, tracked: the raw `.ltraw` stream fed through `core` once, kept as
//! one decimated path per device with times, so the replay can draw the whole path, find
//! the cursor's position at any time and colour the path up to it.
//!
//! The tracker that turns a recording into poses is chosen in one place,
//! [`ReplayTracker::for_recordings`]; see there.

use std::collections::BTreeMap;

use glam::DVec3;
use laptrace_core::instrument::{CalibrationError, CalibrationStatus};
use laptrace_core::stream::{DevicePose, InstrumentFix, StreamStats, StreamTracker, TrackingMode};

use crate::instrument::{tip_is_known, DeviceModes, DeviceSettings, SettingsBook};
use crate::path::{strip_ranges, strips_length_m, PathPoint};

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
/// that looks ahead as well as back can do better than the live one. `core::free` is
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

    /// Tracks `device_id` in `mode` from its next sample on.
    pub fn set_mode(&mut self, device_id: u8, mode: TrackingMode) -> Result<(), CalibrationError> {
        match self {
            Self::Live(tracker) => tracker.set_mode(device_id, mode),
        }
    }

    /// Feeds the next bytes of the recording; poses come out in stream order (a batch
    /// tracker may hold them back until [`finish`](Self::finish)).
    pub fn push_bytes(&mut self, bytes: &[u8], on_pose: impl FnMut(DevicePose)) {
        match self {
            Self::Live(tracker) => tracker.push_bytes(bytes, on_pose),
        }
    }

    /// The end of the recording: poses still held back (instrument mode's lag, a batch
    /// tracker's whole output) come out here.
    pub fn finish(&mut self, on_pose: impl FnMut(DevicePose)) {
        match self {
            Self::Live(tracker) => tracker.finish(on_pose),
        }
    }

    pub fn stats(&self) -> StreamStats {
        match self {
            Self::Live(tracker) => tracker.stats(),
        }
    }
}

/// One device's path through a recording, decimated by distance, oldest first. It breaks
/// where the tip was not known for a while (an instrument out of its port): the points
/// after such a gap start a new strip ([`Track::strip_starts`]), so the line does not join
/// the exit to the reinsertion.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Track {
    points: Vec<PathPoint>,
    /// Indices of the points that start a strip after a break, ascending, never 0.
    strip_starts: Vec<usize>,
    /// The next point pushed starts a new strip.
    broken: bool,
    /// The newest pose, kept apart until [`Track::close`] so decimation can compare with it.
    latest: Option<PathPoint>,
    samples: u64,
    step_m: f64,
}

impl Track {
    /// A path of points already as sparse as they should be drawn (an expert's overlay, at
    /// most a few thousand points), oldest first; non-finite points are left out.
    pub fn from_points(points: impl IntoIterator<Item = PathPoint>) -> Self {
        let mut samples = 0;
        let points = points
            .into_iter()
            .inspect(|_| samples += 1)
            .filter(|p| p.t_s.is_finite() && p.position_m.is_finite())
            .collect();
        Self {
            points,
            samples,
            ..Self::default()
        }
    }

    pub(crate) fn push(&mut self, t_s: f64, position_m: DVec3) {
        self.samples += 1;
        if !t_s.is_finite() || !position_m.is_finite() {
            return;
        }
        let point = PathPoint { t_s, position_m };
        let far_enough = self.points.last().is_none_or(|last| {
            last.position_m.distance_squared(position_m) >= REPLAY_MIN_STEP_M.powi(2)
        });
        if std::mem::take(&mut self.broken) {
            // The first point after a break starts the new strip, however close it is.
            self.strip_starts.push(self.points.len());
            self.points.push(point);
        } else if far_enough {
            self.points.push(point);
        }
        self.latest = Some(point);
    }

    /// A sample whose tip is not known (out of the port): counted, not drawn, and the path
    /// ends at the pose before it; the next point pushed starts a new strip. Nothing to
    /// break before the first pose.
    pub(crate) fn interrupt(&mut self) {
        self.samples += 1;
        if let Some(latest) = self.latest.take() {
            if self.points.last() != Some(&latest) {
                self.points.push(latest);
            }
            self.broken = true;
        }
    }

    /// Appends the last pose so the path ends where the recording does, and thins the path
    /// to at most `max_points` (doubling the step each round; first and last point stay).
    pub(crate) fn close(&mut self, max_points: usize) {
        if let Some(latest) = self.latest.take() {
            if self.points.last() != Some(&latest) {
                self.points.push(latest);
            }
        }
        self.broken = false;
        let mut step_m = REPLAY_MIN_STEP_M;
        // Past 10 km every strip is down to its ends: more doubling cannot thin a path of
        // that many breaks.
        while self.points.len() > max_points.max(2) && step_m < 1e4 {
            step_m *= 2.0;
            // Strip by strip: each keeps its first and last point, and no step is measured
            // across a break.
            let strips = strip_ranges(self.points.len(), self.strip_starts.iter().copied());
            let mut points = Vec::with_capacity(self.points.len());
            self.strip_starts.clear();
            for strip in strips {
                let (first, last) = (strip.start, strip.end - 1);
                if first > 0 {
                    self.strip_starts.push(points.len());
                }
                let mut kept: Option<DVec3> = None;
                for (i, p) in self.points[strip].iter().enumerate() {
                    let i = first + i;
                    let keep = i == last
                        || kept.is_none_or(|k| k.distance_squared(p.position_m) >= step_m * step_m);
                    if keep {
                        kept = Some(p.position_m);
                        points.push(*p);
                    }
                }
            }
            self.points = points;
        }
        self.step_m = step_m;
    }

    /// Where [`points`](Self::points) breaks: the index of each point that starts a new
    /// strip after a gap, ascending (never 0). See [`crate::path::strip_ranges`].
    pub fn strip_starts(&self) -> &[usize] {
        &self.strip_starts
    }

    /// Whether the point at `index` starts a strip after a gap.
    pub fn starts_strip(&self, index: usize) -> bool {
        self.strip_starts.binary_search(&index).is_ok()
    }

    /// Length of the drawn path, strip by strip: the gaps (out of the port) do not count
    /// (m).
    pub fn length_m(&self) -> f64 {
        strips_length_m(&self.points, self.strip_starts.iter().copied())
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
    /// point, and in a gap between strips (the tip was not known). After the last one the
    /// tip stays where it ended.
    pub fn position_at(&self, t_s: f64) -> Option<DVec3> {
        let n = self.count_until(t_s);
        let before = *self.points.get(n.checked_sub(1)?)?;
        let Some(after) = self.points.get(n) else {
            return Some(before.position_m);
        };
        if self.starts_strip(n) {
            return (t_s <= before.t_s).then_some(before.position_m);
        }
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

/// The instrument readings of one device are kept this often (device time, s): the shaft
/// and the depth at the cursor need no more, and a long session stays small.
pub const FIX_STEP_S: f64 = 0.02;

/// One instrument reading of a replay, in scene coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FixPoint {
    pub t_s: f64,
    /// The tip, scene frame (m).
    pub tip_m: DVec3,
    /// The IMU on the handle, scene frame (m): the shaft's outer end.
    pub outer_m: DVec3,
    /// Pivot to tip (m).
    pub depth_m: f64,
    /// False before the tracker found its initial rest.
    pub tracking: bool,
    /// False while the instrument was out of its port (the tip a free strapdown's guess).
    pub in_port: bool,
    /// Index into [`InstrumentTrack::statuses`].
    status: u32,
}

impl FixPoint {
    /// This reading as the tracker's pose carried it, with its calibration state (from
    /// [`InstrumentTrack::at`]), for what the readout and the tip marker decide; its tip
    /// is in the scene frame.
    pub fn instrument_fix(&self, calibration: CalibrationStatus) -> InstrumentFix {
        InstrumentFix {
            tip_m: self.tip_m,
            depth_m: self.depth_m,
            calibration,
            tracking: self.tracking,
            in_port: self.in_port,
        }
    }
}

/// One device's instrument readings through a recording (instrument mode only).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct InstrumentTrack {
    fixes: Vec<FixPoint>,
    /// The calibration's states in order (it changes a few times per recording).
    statuses: Vec<CalibrationStatus>,
    /// The newest reading, until [`InstrumentTrack::close`].
    latest: Option<FixPoint>,
}

impl InstrumentTrack {
    fn push(&mut self, t_s: f64, fix: &InstrumentFix, tip_m: DVec3, outer_m: DVec3) {
        if !t_s.is_finite() {
            return;
        }
        if self.statuses.last() != Some(&fix.calibration) {
            self.statuses.push(fix.calibration);
        }
        let status = (self.statuses.len() - 1) as u32;
        let point = FixPoint {
            t_s,
            tip_m,
            outer_m,
            depth_m: fix.depth_m,
            tracking: fix.tracking,
            in_port: fix.in_port,
            status,
        };
        let keep = self.fixes.last().is_none_or(|last| {
            t_s - last.t_s >= FIX_STEP_S
                || last.tracking != point.tracking
                || last.in_port != point.in_port
                || last.status != status
        });
        if keep {
            self.fixes.push(point);
        }
        self.latest = Some(point);
    }

    /// Appends the last reading, so the track ends where the recording does.
    fn close(&mut self) {
        if let Some(latest) = self.latest.take() {
            if self.fixes.last() != Some(&latest) {
                self.fixes.push(latest);
            }
        }
    }

    /// The readings kept, oldest first.
    pub fn fixes(&self) -> &[FixPoint] {
        &self.fixes
    }

    /// The newest reading at or before `t_s`, with its calibration state.
    pub fn at(&self, t_s: f64) -> Option<(FixPoint, CalibrationStatus)> {
        let n = self.fixes.partition_point(|f| f.t_s <= t_s);
        let fix = *self.fixes.get(n.checked_sub(1)?)?;
        Some((fix, self.statuses[fix.status as usize]))
    }
}

/// A whole recording, tracked.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Recording {
    /// Per device id: the drawn path (the tip in instrument mode, the IMU in free mode), in
    /// scene coordinates.
    pub tracks: BTreeMap<u8, Track>,
    /// Per device id in instrument mode: shaft and depth over time.
    pub instruments: BTreeMap<u8, InstrumentTrack>,
    /// The settings each device was tracked with.
    pub settings: BTreeMap<u8, DeviceSettings>,
    pub stats: StreamStats,
    /// Name of the tracker that made it ([`ReplayTracker::name`]).
    pub tracker: &'static str,
    /// One sample period (s), from the devices' own clocks.
    pub frame_s: f64,
}

impl Recording {
    /// Tracks a whole recording at once, every device with the settings `book` gives it.
    pub fn from_bytes(bytes: &[u8], book: SettingsBook) -> Self {
        let mut builder = RecordingBuilder::new(book);
        builder.push(bytes);
        builder.finish()
    }

    /// The replay's time range: from the earliest point of any device to the latest (s).
    /// Devices share the time axis; each counts from its own first sample, and in a
    /// recording they all start with it.
    /// An instrument's readings count too: its path starts only once it is calibrated,
    /// and the replay still begins with the recording.
    pub fn time_range_s(&self) -> Option<(f64, f64)> {
        let readings = self.instruments.values().filter_map(|i| {
            let fixes = i.fixes();
            Some((fixes.first()?.t_s, fixes.last()?.t_s))
        });
        self.tracks
            .values()
            .filter_map(|track| Some((track.start_s()?, track.end_s()?)))
            .chain(readings)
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
    book: SettingsBook,
    modes: DeviceModes,
    tracks: BTreeMap<u8, Track>,
    instruments: BTreeMap<u8, InstrumentTrack>,
    /// Smallest positive step of each device's clock: its sample period.
    min_dt_s: f64,
    last_t_s: BTreeMap<u8, f64>,
}

impl Default for RecordingBuilder {
    fn default() -> Self {
        Self::new(SettingsBook::default())
    }
}

impl RecordingBuilder {
    /// Every device is tracked with the settings `book` gives it.
    pub fn new(book: SettingsBook) -> Self {
        Self {
            tracker: ReplayTracker::for_recordings(),
            book,
            modes: DeviceModes::new(),
            tracks: BTreeMap::new(),
            instruments: BTreeMap::new(),
            min_dt_s: f64::INFINITY,
            max_points: REPLAY_MAX_POINTS,
            last_t_s: BTreeMap::new(),
        }
    }

    /// Feeds the next bytes of the recording.
    pub fn push(&mut self, bytes: &[u8]) {
        for (device_id, mode) in self.modes.before_push(bytes, &self.book) {
            if self.tracker.set_mode(device_id, mode).is_err() {
                // Settings this device's rate cannot take: its path in free mode rather
                // than none.
                let _ = self.tracker.set_mode(device_id, TrackingMode::Free);
            }
        }
        let (tracker, mut sink) = self.tracker_and_sink();
        tracker.push_bytes(bytes, |pose| sink.take(pose));
    }

    /// The tracker and, borrowed apart from it, the [`Sink`] its poses go to: what both
    /// [`RecordingBuilder::push`] and [`RecordingBuilder::finish`] feed.
    fn tracker_and_sink(&mut self) -> (&mut ReplayTracker, Sink<'_>) {
        (
            &mut self.tracker,
            Sink {
                modes: &self.modes,
                tracks: &mut self.tracks,
                instruments: &mut self.instruments,
                min_dt_s: &mut self.min_dt_s,
                last_t_s: &mut self.last_t_s,
            },
        )
    }

    /// Samples tracked so far.
    pub fn samples(&self) -> u64 {
        self.tracker.stats().samples
    }

    /// Ends the recording.
    pub fn finish(mut self) -> Recording {
        let (tracker, mut sink) = self.tracker_and_sink();
        tracker.finish(|pose| sink.take(pose));
        for track in self.tracks.values_mut() {
            track.close(self.max_points);
        }
        for track in self.instruments.values_mut() {
            track.close();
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
            instruments: self.instruments,
            settings: self.modes.devices().collect(),
        }
    }
}

/// Where a [`RecordingBuilder`]'s poses go.
struct Sink<'a> {
    modes: &'a DeviceModes,
    tracks: &'a mut BTreeMap<u8, Track>,
    instruments: &'a mut BTreeMap<u8, InstrumentTrack>,
    min_dt_s: &'a mut f64,
    last_t_s: &'a mut BTreeMap<u8, f64>,
}

impl Sink<'_> {
    fn take(&mut self, pose: DevicePose) {
        let id = pose.device_id;
        if let Some(last) = self.last_t_s.insert(id, pose.t_s) {
            let dt_s = pose.t_s - last;
            if dt_s > 0.0 && dt_s < *self.min_dt_s {
                *self.min_dt_s = dt_s;
            }
        }
        let settings = self
            .modes
            .settings(id)
            .unwrap_or_else(|| DeviceSettings::default_for(id));
        let track = self.tracks.entry(id).or_default();
        match &pose.instrument {
            Some(fix) => {
                let tip_m = settings.to_scene(fix.tip_m);
                if tip_is_known(fix) {
                    track.push(pose.t_s, tip_m);
                } else {
                    // Before the calibration is over, or out of the port, the tip is not
                    // known: counted, not drawn (the shaft is, from the readings), and the
                    // path breaks rather than join the exit to the reinsertion.
                    track.interrupt();
                }
                self.instruments.entry(id).or_default().push(
                    pose.t_s,
                    fix,
                    tip_m,
                    settings.to_scene(pose.position_m),
                );
            }
            None => track.push(pose.t_s, settings.to_scene(pose.position_m)),
        }
    }
}

#[cfg(test)]
mod tests {
    use laptrace_core::protocol::{encode, Mark, MarkKind, Message};
    use laptrace_core::sim::{SimConfig, Simulator};

    use super::*;
    use crate::instrument::ModeChoice;

    /// Every device in free mode (what these tests check does not need the instrument).
    fn free() -> SettingsBook {
        SettingsBook::with_default_mode(ModeChoice::Free)
    }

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
        let recording = Recording::from_bytes(&bytes, free());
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
        let whole = Recording::from_bytes(&bytes, free());
        let mut builder = RecordingBuilder::new(free());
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
        let recording = Recording::from_bytes(torn, free());
        assert!(recording.stats.samples >= 1998);
        assert!(recording.tracks[&0]
            .points()
            .iter()
            .all(|p| p.position_m.is_finite()));
    }

    #[test]
    fn garbage_gives_an_empty_recording() {
        let recording = Recording::from_bytes(b"not a recording at all", free());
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

    #[test]
    fn out_of_the_port_the_path_breaks_and_its_length_leaves_the_gap_out() {
        // 10 mm along x in 1 mm steps, 50 samples out of the port, 10 mm along y 0.3 m away.
        let mut t = Track::default();
        for i in 0..=10 {
            t.push(i as f64 * 0.1, DVec3::new(i as f64 * 0.001, 0.0, 0.0));
        }
        for _ in 0..50 {
            t.interrupt();
        }
        for i in 0..=10 {
            t.push(5.0 + i as f64 * 0.1, DVec3::new(0.3, i as f64 * 0.001, 0.0));
        }
        t.close(usize::MAX);
        assert_eq!(t.samples(), 72);
        assert_eq!(t.points().len(), 22);
        assert_eq!(t.strip_starts(), [11]);
        assert!((t.length_m() - 0.02).abs() < 1e-12, "{}", t.length_m());
        // In the gap the tip is not known; either side it is as before.
        assert_eq!(t.position_at(3.0), None);
        assert_eq!(t.position_at(1.0), Some(DVec3::new(0.01, 0.0, 0.0)));
        let back = t.position_at(5.05).unwrap();
        assert!((back - DVec3::new(0.3, 0.0005, 0.0)).length() < 1e-12);
        // Thinned, it still breaks there: each strip keeps its ends.
        let mut thin = t.clone();
        thin.close(8);
        assert!(thin.points().len() <= 8, "{}", thin.points().len());
        let &[s] = thin.strip_starts() else {
            panic!("{:?}", thin.strip_starts());
        };
        assert_eq!((thin.points()[s - 1].t_s, thin.points()[s].t_s), (1.0, 5.0));
        assert!((thin.length_m() - 0.02).abs() < 1e-9, "{}", thin.length_m());
    }

    #[test]
    fn a_replay_leaves_the_poses_out_of_the_port_off_the_path() {
        use laptrace_core::instrument::CalibrationErrorKind;
        // Tracking with what the filter has (a failed calibration): the tip is known.
        let calibration = CalibrationStatus::Failed(CalibrationErrorKind::NotEnoughMotion {
            sigma_m: 0.012,
            max_sigma_m: 0.003,
            pivoting_rad: 0.1,
        });
        let modes = DeviceModes::new();
        let (mut tracks, mut instruments) = (BTreeMap::new(), BTreeMap::new());
        let (mut min_dt_s, mut last_t_s) = (f64::INFINITY, BTreeMap::new());
        let mut sink = Sink {
            modes: &modes,
            tracks: &mut tracks,
            instruments: &mut instruments,
            min_dt_s: &mut min_dt_s,
            last_t_s: &mut last_t_s,
        };
        let pose = |i: usize, tip_m: DVec3, in_port: bool| DevicePose {
            device_id: 0,
            t_s: i as f64 * 0.01,
            position_m: DVec3::new(0.0, 0.0, 0.3),
            world_from_sensor: glam::DQuat::IDENTITY,
            at_rest: false,
            instrument: Some(InstrumentFix {
                tip_m,
                depth_m: 0.1,
                calibration,
                tracking: true,
                in_port,
            }),
        };
        // 1 mm per sample in the port, then out (the strapdown's guess runs off by metres),
        // then back in.
        for i in 0..100 {
            let (tip_m, in_port) = match i {
                0..40 => (DVec3::new(i as f64 * 1e-3, 0.0, -0.1), true),
                40..60 => (DVec3::new(0.0, i as f64 * 0.1, 0.5), false),
                _ => (DVec3::new(0.05, (i - 60) as f64 * 1e-3, -0.1), true),
            };
            sink.take(pose(i, tip_m, in_port));
        }
        let track = tracks.get_mut(&0).unwrap();
        track.close(usize::MAX);
        assert_eq!(track.samples(), 100);
        assert_eq!(track.strip_starts().len(), 1);
        // 39 mm before, 39 mm after: nothing of the span out, nor the jump across it.
        assert!(
            (track.length_m() - 0.078).abs() < 1e-9,
            "{}",
            track.length_m()
        );
        let settings = DeviceSettings::default_for(0);
        let port = settings.to_scene(DVec3::ZERO);
        assert!(track
            .points()
            .iter()
            .all(|p| (p.position_m - port).length() < 0.2));
        // The readings say when it was out, and so does the card built from them.
        let instrument = instruments.get_mut(&0).unwrap();
        instrument.close();
        let (out, status) = instrument.at(0.5).unwrap();
        assert!(!out.in_port);
        assert!(!out.instrument_fix(status).in_port);
        assert!(!tip_is_known(&out.instrument_fix(status)));
        let (back, status) = instrument.at(0.605).unwrap();
        assert!(back.in_port && tip_is_known(&back.instrument_fix(status)));
        let (before, _) = instrument.at(0.395).unwrap();
        assert!(before.in_port);
    }

    #[test]
    fn two_simulated_instruments_replay_as_tips_through_their_ports() {
        use laptrace_core::sim::{Instruments, TaskSettings};
        const RATE_HZ: f64 = 200.0;
        let mut sim = Simulator::new(SimConfig {
            sample_rate_hz: RATE_HZ,
            instruments: Instruments::BOX_TRAINER_PAIR,
            task: TaskSettings::lasting(20.0),
            ..SimConfig::default()
        });
        let truth = sim.clone();
        let mut bytes = Vec::new();
        let periods = (25.0 * RATE_HZ) as usize;
        sim.encode_periods(periods, Some(200), &mut bytes);
        let mut builder = RecordingBuilder::new(SettingsBook::default());
        for piece in bytes.chunks(4093) {
            builder.push(piece);
        }
        let recording = builder.finish();
        assert_eq!(
            recording.instruments.keys().copied().collect::<Vec<_>>(),
            [0, 1]
        );
        assert_eq!(recording.time_range_s().unwrap().0, 0.0);
        for id in [0u8, 1] {
            let settings = recording.settings[&id];
            assert_eq!(settings, DeviceSettings::default_for(id));
            let port = settings.to_scene(DVec3::ZERO);
            let instrument = &recording.instruments[&id];
            let track = &recording.tracks[&id];
            // Every pose came out (the lag is flushed at the end).
            assert_eq!(track.samples() as usize, periods, "device {id}");
            // The replay starts with the recording, not with the first drawn point.
            assert!(
                track.start_s().unwrap() > 5.0,
                "device {id}: drawn before calibrating"
            );
            let (first, status) = instrument.at(0.0).unwrap();
            assert_eq!((first.t_s, status), (0.0, CalibrationStatus::Pending));
            let (last, status) = instrument.at(f64::INFINITY).unwrap();
            assert!((last.t_s - (periods - 1) as f64 / RATE_HZ).abs() < 1e-6);
            assert!(
                matches!(status, CalibrationStatus::Calibrated(_)),
                "device {id}: {status:?}"
            );
            // Fixes are kept every step, not every sample.
            let n = instrument.fixes().len();
            assert!(n > 1000 && n < 1400, "device {id}: {n} readings");
            // The tip is drawn through this device's port, at the simulator's depth.
            let mut worst_mm: f64 = 0.0;
            for fix in instrument
                .fixes()
                .iter()
                .filter(|f| f.tracking && f.t_s > 15.0)
            {
                let truth = truth.truth_of(usize::from(id), fix.t_s);
                assert!(((fix.tip_m - port).length() - fix.depth_m).abs() < 2e-3);
                worst_mm = worst_mm.max((fix.depth_m - truth.depth_m).abs() * 1e3);
                // The shaft's outer end lies behind the port, on the line from the tip.
                let inward = (fix.tip_m - port).normalize();
                let outward = (fix.outer_m - port).normalize();
                assert!(inward.dot(outward) < -0.99, "device {id} at {} s", fix.t_s);
            }
            assert!(
                worst_mm < 15.0,
                "device {id}: depth off by up to {worst_mm:.1} mm"
            );
            assert!(track
                .points()
                .iter()
                .all(|p| (p.position_m - port).length() < 0.4));
        }
    }
}
