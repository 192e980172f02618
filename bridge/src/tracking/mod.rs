//! The bridge's own tracker: core's [`StreamTracker`] in instrument mode, natively, on the
//! live stream, for the OpenIGTLink server and `GET /ws/poses`.
//!
//! ```text
//! relay broadcast ──(lossy receiver)──▶ tracking thread: decode, StreamTracker per device
//!     ──▶ latest pose per device  +  broadcast of poses decimated to --igtl-rate-hz
//!         ──▶ OpenIGTLink clients, /ws/poses clients (each its own lossy receiver)
//! ```
//!
//! - **Lossy, never in the way.** The tracker is one more receiver of the relay's broadcast,
//!   not a tap like the recorder: a source never waits for it. If it falls behind (the
//!   broadcast holds seconds of chunks, so only a stalled machine does), it skips ahead,
//!   logs it, counts it (`/api/tracking`: `lagged_chunks`) and restarts every track, which
//!   then needs the initial rest and the pivot calibration again; a pose across a hole
//!   would be fiction. It runs on its own OS thread, so its work never holds up the async
//!   runtime that serves the relay and the browsers.
//! - **Lag.** Instrument mode smooths over ~1.4 s of the future (see
//!   `laptrace_core::stream`): a pose leaves this service about that long after its sample
//!   arrived. Each pose carries its sample's device time (`t_s`) and the host time that
//!   sample was taken at (`host_time_s`, what OpenIGTLink's timestamp carries), so a client
//!   can line it up with other data.
//! - **Host time of a sample.** Device time plus an offset per device, the least
//!   `arrival − device time` seen (the chunk that arrived with the least delay), creeping
//!   up slowly so the device's and the host's clocks may drift apart by the usual ppm.

pub mod igtl;
pub mod process;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use glam::{DQuat, DVec3};
use laptrace_core::instrument::{CalibrationStatus, InstrumentSettings, ShaftAxis};
use laptrace_core::protocol::{Decoder, Event, Message, ProfileId};
use laptrace_core::stream::{DevicePose, StreamTracker, TrackingMode};
use tokio::sync::broadcast::{self, error::RecvError};

use crate::relay::Relay;

/// Default of `--igtl-rate-hz`: a display's refresh rate, what 3D Slicer redraws at.
pub const DEFAULT_RATE_HZ: f64 = 60.0;

/// Poses a slow subscriber may fall behind before it skips ahead (seconds at 60 Hz × 2).
const POSES_CHANNEL_CAPACITY: usize = 1024;

/// Poses let out by one relay chunk further back than this from its newest are a backlog,
/// not published (a chunk spans ~10 ms of samples), seconds.
const MAX_BURST_S: f64 = 0.05;

/// How fast the host-time offset may creep up per second of device time (100 ppm: far
/// more than a crystal drifts, far less than the jitter of a chunk's arrival).
const OFFSET_CREEP_PER_S: f64 = 1e-4;

/// One instrument's mounting.
#[derive(Debug, Clone, PartialEq)]
pub struct InstrumentConfig {
    /// The sensor axis that points along the shaft towards the tip.
    pub shaft_axis: ShaftAxis,
    /// IMU to tip along the shaft, metres.
    pub sensor_to_tip_m: f64,
    /// Prefix of its OpenIGTLink device names (`<name>TipToPivot`); `None`: `Left` for
    /// device 0, `Right` for device 1, `Dev<id>` for others.
    pub name: Option<String>,
}

impl InstrumentConfig {
    /// As core's instrument geometry (the rest at its defaults): what a session's device
    /// set-up falls back on where it says nothing.
    pub fn geometry(&self) -> laptrace_core::instrument::Geometry {
        laptrace_core::instrument::Geometry {
            shaft_axis: self.shaft_axis,
            sensor_to_tip_m: self.sensor_to_tip_m,
            ..laptrace_core::instrument::Geometry::default()
        }
    }
}

impl Default for InstrumentConfig {
    /// The simulator's instrument: the IMU's x axis along the shaft, 0.40 m to the tip.
    fn default() -> Self {
        let g = laptrace_core::instrument::Geometry::default();
        Self {
            shaft_axis: g.shaft_axis,
            sensor_to_tip_m: g.sensor_to_tip_m,
            name: None,
        }
    }
}

/// What the tracking service runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingConfig {
    /// For devices without their own entry.
    pub default: InstrumentConfig,
    /// By device id.
    pub devices: BTreeMap<u8, InstrumentConfig>,
    /// Poses published per second per device (OpenIGTLink, `/ws/poses`).
    pub rate_hz: f64,
}

impl Default for TrackingConfig {
    fn default() -> Self {
        Self {
            default: InstrumentConfig::default(),
            devices: BTreeMap::new(),
            rate_hz: DEFAULT_RATE_HZ,
        }
    }
}

impl TrackingConfig {
    /// The mounting of `device_id`.
    pub fn instrument(&self, device_id: u8) -> &InstrumentConfig {
        self.devices.get(&device_id).unwrap_or(&self.default)
    }

    /// The name prefix of `device_id` (`Left`, `Right`, `Dev7`).
    pub fn name(&self, device_id: u8) -> String {
        match (&self.instrument(device_id).name, device_id) {
            (Some(name), _) => name.clone(),
            (None, 0) => "Left".to_owned(),
            (None, 1) => "Right".to_owned(),
            (None, id) => format!("Dev{id}"),
        }
    }
}

/// Where a device's pivot calibration stands, in short.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Calibration {
    /// Initial rest or pivoting not over yet.
    Pending,
    /// Done: sensor-to-pivot distance and its standard deviation, metres.
    Calibrated {
        /// Metres.
        sensor_to_pivot_m: f64,
        /// Metres.
        sigma_m: f64,
    },
    /// Over and not good enough (tracking goes on with what the filter has).
    Failed,
}

impl Calibration {
    fn of(status: CalibrationStatus) -> Self {
        match status {
            CalibrationStatus::Pending => Self::Pending,
            CalibrationStatus::Calibrated(c) => Self::Calibrated {
                sensor_to_pivot_m: c.sensor_to_pivot_m,
                sigma_m: c.sensor_to_pivot_sigma_m,
            },
            CalibrationStatus::Failed(_) => Self::Failed,
        }
    }

    /// `pending`, `calibrated`, `failed`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Pending => "pending",
            Self::Calibrated { .. } => "calibrated",
            Self::Failed => "failed",
        }
    }
}

/// One instrument's pose as the service publishes it. Frame: that instrument's pivot
/// (origin at its port, Z up, heading fixed when its track started).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackedPose {
    /// Which IMU.
    pub device_id: u8,
    /// Device time of the sample, seconds since its track started.
    pub t_s: f64,
    /// Host (Unix) time the sample was taken at, seconds.
    pub host_time_s: f64,
    /// The tip, pivot frame, metres.
    pub tip_m: DVec3,
    /// The IMU, pivot frame, metres.
    pub sensor_m: DVec3,
    /// Pivot to tip along the shaft, metres.
    pub depth_m: f64,
    /// `v_pivot = pivot_from_sensor * v_sensor`.
    pub pivot_from_sensor: DQuat,
    /// Whether the instrument was at rest.
    pub at_rest: bool,
    /// False while the instrument is out of its port: the tip is a free strapdown's guess.
    pub in_port: bool,
    /// How far behind the newest sample this pose came out (the tracker's smoothing lag),
    /// seconds of device time.
    pub lag_s: f64,
    /// The pivot calibration, as of when the pose came out.
    pub calibration: Calibration,
    /// When the relay chunk that let this pose out reached the tracker (for latency).
    pub released_at: Instant,
}

/// Counters for `/api/tracking`.
#[derive(Debug, Default)]
pub struct TrackingStats {
    /// Relay chunks tracked.
    pub chunks: AtomicU64,
    /// Relay chunks skipped because the tracker fell behind.
    pub lagged_chunks: AtomicU64,
    /// Poses tracked (all, before decimation).
    pub poses: AtomicU64,
    /// Poses published (after decimation).
    pub published: AtomicU64,
}

/// Handle to the running service; cheap to clone.
#[derive(Clone, Debug)]
pub struct Tracking {
    config: Arc<TrackingConfig>,
    poses: broadcast::Sender<TrackedPose>,
    latest: Arc<Mutex<BTreeMap<u8, TrackedPose>>>,
    stats: Arc<TrackingStats>,
}

impl Tracking {
    /// Starts tracking everything the relay publishes from now on, on its own thread.
    pub fn spawn(relay: &Relay, config: TrackingConfig) -> std::io::Result<Self> {
        let (poses, _) = broadcast::channel(POSES_CHANNEL_CAPACITY);
        let tracking = Self {
            config: Arc::new(config),
            poses,
            latest: Arc::default(),
            stats: Arc::default(),
        };
        let rx = relay.subscribe();
        let worker = Worker::new(tracking.clone());
        std::thread::Builder::new()
            .name("laptrace-tracking".into())
            .spawn(move || worker.run(rx))?;
        Ok(tracking)
    }

    /// The settings.
    pub fn config(&self) -> &TrackingConfig {
        &self.config
    }

    /// Every pose published from now on (lossy: a receiver that falls behind skips).
    pub fn subscribe(&self) -> broadcast::Receiver<TrackedPose> {
        self.poses.subscribe()
    }

    /// The latest published pose of every device.
    pub fn latest(&self) -> Vec<TrackedPose> {
        self.lock_latest().values().copied().collect()
    }

    /// Counters.
    pub fn stats(&self) -> &TrackingStats {
        &self.stats
    }

    fn lock_latest(&self) -> MutexGuard<'_, BTreeMap<u8, TrackedPose>> {
        // Never held across a panic-prone call; a poisoned one still holds valid data.
        self.latest.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Per-device state of the worker.
#[derive(Debug, Default)]
struct DeviceClock {
    profile: Option<ProfileId>,
    /// Host (Unix) time − device time, seconds.
    offset_s: Option<f64>,
    /// Device time of the newest sample when the offset was last updated, seconds.
    offset_at_t_s: f64,
    /// Device time at or after which the next pose is published.
    next_publish_t_s: f64,
}

impl DeviceClock {
    /// The newest sample (device time `newest_t_s`) arrived at `arrived_unix_s`.
    fn update(&mut self, newest_t_s: f64, arrived_unix_s: f64) {
        let candidate_s = arrived_unix_s - newest_t_s;
        self.offset_s = Some(match self.offset_s {
            // A restarted track (its clock starts over) starts the offset over too.
            Some(offset_s) if newest_t_s >= self.offset_at_t_s => {
                let creep_s = OFFSET_CREEP_PER_S * (newest_t_s - self.offset_at_t_s);
                candidate_s.min(offset_s + creep_s)
            }
            _ => candidate_s,
        });
        self.offset_at_t_s = newest_t_s;
    }
}

#[derive(Debug)]
struct Worker {
    tracking: Tracking,
    decoder: Decoder,
    tracker: StreamTracker,
    devices: BTreeMap<u8, DeviceClock>,
    period_s: f64,
}

/// Host (Unix) time now, seconds.
pub(crate) fn unix_now_s() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl Worker {
    fn new(tracking: Tracking) -> Self {
        let rate_hz = tracking.config.rate_hz;
        Self {
            tracking,
            decoder: Decoder::new(),
            tracker: StreamTracker::new(),
            devices: BTreeMap::new(),
            period_s: if rate_hz > 0.0 { 1.0 / rate_hz } else { 0.0 },
        }
    }

    fn run(mut self, mut rx: broadcast::Receiver<bytes::Bytes>) {
        loop {
            match rx.blocking_recv() {
                Ok(chunk) => self.chunk(&chunk, Instant::now(), unix_now_s()),
                Err(RecvError::Lagged(n)) => {
                    tracing::warn!(
                        "tracking fell behind the relay by {n} chunks; restarting every instrument's track"
                    );
                    self.tracking
                        .stats
                        .lagged_chunks
                        .fetch_add(n, Ordering::Relaxed);
                    self.restart();
                }
                Err(RecvError::Closed) => return,
            }
        }
    }

    fn restart(&mut self) {
        self.decoder = Decoder::new();
        self.tracker = StreamTracker::new();
        let ids: Vec<(u8, Option<ProfileId>)> = self
            .devices
            .iter()
            .map(|(&id, d)| (id, d.profile))
            .collect();
        for (id, profile) in ids {
            self.configure(id, profile);
        }
        self.tracking.lock_latest().clear();
    }

    /// Puts `device_id` in instrument mode with the noise preset of `profile` (its track
    /// starts over).
    fn configure(&mut self, device_id: u8, profile: Option<ProfileId>) {
        let i = self.tracking.config.instrument(device_id);
        let mode = TrackingMode::Instrument(InstrumentSettings::new(
            i.shaft_axis,
            i.sensor_to_tip_m,
            profile.unwrap_or(ProfileId::Unknown),
        ));
        if let Err(e) = self.tracker.set_mode(device_id, mode) {
            // The settings are checked at start-up; only odd sample rates get here.
            tracing::warn!("device {device_id}: instrument mode refused: {e}");
        }
        self.devices.insert(
            device_id,
            DeviceClock {
                profile,
                ..DeviceClock::default()
            },
        );
    }

    fn chunk(&mut self, chunk: &[u8], released_at: Instant, arrived_unix_s: f64) {
        self.tracking.stats.chunks.fetch_add(1, Ordering::Relaxed);
        // Learn the devices (and their profiles) before the tracker sees the chunk, so a
        // device's first samples are already tracked in instrument mode.
        let mut new: Vec<(u8, Option<ProfileId>)> = Vec::new();
        let mut sampled: Vec<u8> = Vec::new();
        let devices = &self.devices;
        self.decoder.push(chunk, |event| match event {
            Event::Message(Message::Info(info)) => {
                let known = devices.get(&info.device_id).and_then(|d| d.profile);
                if known != Some(info.profile) {
                    new.retain(|n| n.0 != info.device_id);
                    new.push((info.device_id, Some(info.profile)));
                }
            }
            Event::Message(Message::Sample(s)) => {
                if !sampled.contains(&s.device_id) {
                    sampled.push(s.device_id);
                }
                if !devices.contains_key(&s.device_id) && !new.iter().any(|n| n.0 == s.device_id) {
                    new.push((s.device_id, None));
                }
            }
            _ => {}
        });
        for (id, profile) in new {
            self.configure(id, profile);
        }
        let mut out: Vec<DevicePose> = Vec::new();
        self.tracker.push_bytes(chunk, |p| out.push(p));
        for id in sampled {
            if let (Some(clock), Some(newest_t_s)) =
                (self.devices.get_mut(&id), self.tracker.newest_t_s(id))
            {
                clock.update(newest_t_s, arrived_unix_s);
            }
        }
        self.publish(out, released_at);
    }

    /// Publishes the poses due at the configured rate (by device time, so the rate is the
    /// stream's, whatever the chunking).
    fn publish(&mut self, poses: Vec<DevicePose>, released_at: Instant) {
        let stats = &self.tracking.stats;
        stats.poses.fetch_add(poses.len() as u64, Ordering::Relaxed);
        let mut latest: BTreeMap<u8, TrackedPose> = BTreeMap::new();
        // A burst of poses let out at once (the initial rest's whole block, when it is
        // found) is published from its newest end only: clients get the live stream at
        // the configured rate, not a fast replay of the last second.
        let mut newest_t_s: BTreeMap<u8, f64> = BTreeMap::new();
        for p in &poses {
            newest_t_s.insert(p.device_id, p.t_s);
        }
        for p in poses {
            if p.t_s < newest_t_s[&p.device_id] - MAX_BURST_S {
                continue;
            }
            // Poses before the initial rest was found are meaningless (the origin).
            let Some(fix) = p.instrument.filter(|f| f.tracking) else {
                continue;
            };
            let Some(clock) = self.devices.get_mut(&p.device_id) else {
                continue;
            };
            let (Some(offset_s), true) = (clock.offset_s, p.t_s + 1e-9 >= clock.next_publish_t_s)
            else {
                continue;
            };
            clock.next_publish_t_s = if clock.next_publish_t_s + self.period_s < p.t_s {
                p.t_s + self.period_s
            } else {
                clock.next_publish_t_s + self.period_s
            };
            let lag_s = self
                .tracker
                .newest_t_s(p.device_id)
                .map_or(0.0, |newest| newest - p.t_s);
            let pose = TrackedPose {
                lag_s,
                device_id: p.device_id,
                t_s: p.t_s,
                host_time_s: p.t_s + offset_s,
                tip_m: fix.tip_m,
                sensor_m: p.position_m,
                depth_m: fix.depth_m,
                pivot_from_sensor: p.world_from_sensor,
                at_rest: p.at_rest,
                in_port: fix.in_port,
                calibration: Calibration::of(fix.calibration),
                released_at,
            };
            stats.published.fetch_add(1, Ordering::Relaxed);
            // An error only means that no client is subscribed now.
            let _ = self.tracking.poses.send(pose);
            latest.insert(p.device_id, pose);
        }
        if !latest.is_empty() {
            self.tracking.lock_latest().extend(latest);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn host_time_offset_takes_the_least_delayed_chunk_and_creeps_slowly() {
        let mut c = DeviceClock::default();
        // Arrivals 5 ms, 2 ms, 9 ms after the samples were taken (host = device + 1000 s).
        c.update(0.010, 1000.015);
        assert!((c.offset_s.unwrap() - 1000.005).abs() < 1e-9);
        c.update(0.020, 1000.022);
        assert!((c.offset_s.unwrap() - 1000.002).abs() < 1e-9);
        c.update(0.030, 1000.039);
        // Later chunks do not pull it up (only the creep: 100 ppm of 10 ms).
        assert!((c.offset_s.unwrap() - 1000.002).abs() < 2e-6);
        // A device clock running 50 ppm slow is followed within the creep.
        for i in 1..=1000 {
            let t = 0.030 + f64::from(i);
            c.update(t, 1000.002 + t * (1.0 + 50e-6) + 0.001);
        }
        let drifted = 1000.002 + 1000.03 * 50e-6;
        assert!(
            (c.offset_s.unwrap() - drifted).abs() < 2e-3,
            "{:?}",
            c.offset_s
        );
        // A restarted track (its clock back at 0) starts over.
        c.update(0.001, 2000.0);
        assert!((c.offset_s.unwrap() - 1999.999).abs() < 1e-9);
    }

    #[test]
    fn names_follow_the_hands_then_the_configuration() {
        let mut config = TrackingConfig::default();
        assert_eq!(
            (config.name(0), config.name(1), config.name(9)),
            ("Left".to_owned(), "Right".to_owned(), "Dev9".to_owned())
        );
        config.devices.insert(
            1,
            InstrumentConfig {
                name: Some("Hook".to_owned()),
                ..InstrumentConfig::default()
            },
        );
        assert_eq!(config.name(1), "Hook");
        assert_eq!(config.instrument(0).sensor_to_tip_m, 0.40);
    }
}
