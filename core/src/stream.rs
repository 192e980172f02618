//! A live stream of frames from any number of devices, tracked: what the browser's live view
//! and the bridge's tracking service run on the bytes of the WebSocket.
//!
//! Each device is tracked in one of two modes ([`TrackingMode`]): free (the IMU alone:
//! orientation and a drifting position) or instrument (the shaft through a fixed port:
//! [`crate::instrument::InstrumentTracker`], tip in millimetres for minutes).
//!
//! ## Lag of instrument mode
//!
//! The instrument tracker smooths over a little of the future (half the rest detector's
//! window, [`InstrumentSettings::live_lag_s`], half the depth smoothing window), so its pose
//! of a sample comes out a fixed number of samples after that sample was pushed (≈ 1.4 s
//! with the defaults; [`StreamTracker::pending_samples`] says how many now). Poses are
//! still handed out in each device's stream order, and each carries the time of the sample
//! it belongs to (`t_s`), not the time it came out. Free mode has no lag.

use std::collections::{BTreeMap, VecDeque};

use glam::{DQuat, DVec3};

use crate::free::{Tracker, TrackerSettings};
use crate::instrument::{
    CalibrationError, CalibrationStatus, Estimates, InstrumentPose, InstrumentSettings,
    InstrumentTracker,
};
use crate::profile::{ImuSample, SensorProfile};
use crate::protocol::{Decoder, DecoderStats, Event, Message, Sample};

/// A gap in a device's timestamps longer than this restarts integration (velocity reset):
/// integrating across it would be fiction. Seconds.
const MAX_INTEGRATION_GAP_S: f64 = 0.1;

/// A gap longer than this, or the board's clock going backwards (the board restarted: its
/// clock counts from its boot), restarts the device's track: the orientation across it is
/// unknown, and a restarted IMU has new biases. An instrument track then looks for its
/// initial rest and calibrates again, as at the start. Seconds.
const RESTART_GAP_S: f64 = 1.0;

/// How a device is tracked.
// Set once per device and copied, never moved per sample: `Copy` matters more than size.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum TrackingMode {
    /// The IMU alone: orientation, and a position that drifts within seconds of motion.
    #[default]
    Free,
    /// The IMU on a laparoscopic instrument whose shaft passes through a fixed port.
    /// The settings are used as given (`InstrumentSettings::new(axis, length, profile)`
    /// gives the noise preset of a sensor profile).
    Instrument(InstrumentSettings),
}

/// What instrument mode adds to a pose. World frame: origin at that instrument's pivot
/// (its port), Z up, heading fixed when tracking started (no magnetometer).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstrumentFix {
    /// The instrument's tip, world (pivot) frame, metres.
    pub tip_m: DVec3,
    /// Length of shaft beyond the pivot (pivot to tip), metres.
    pub depth_m: f64,
    /// Where the pivot calibration stood when this pose came out (a pose of the last
    /// second of the calibration may already say `Calibrated`).
    pub calibration: CalibrationStatus,
    /// False for samples before the initial rest was found (their pose is meaningless:
    /// the tracker needs ~1 s of rest to start).
    pub tracking: bool,
    /// False while the instrument is out of its port (withdrawn): the tip is a free
    /// strapdown's guess, and metrics leave the sample out.
    pub in_port: bool,
}

/// A tracked sample of one device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DevicePose {
    /// Which IMU.
    pub device_id: u8,
    /// Device time of the sample this pose belongs to, since the device's first sample seen
    /// here (or since its track restarted), seconds (timestamp wrap unrolled).
    pub t_s: f64,
    /// Sensor position, world frame, metres (instrument mode: the pivot frame).
    pub position_m: DVec3,
    /// `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// Whether the device was at rest.
    pub at_rest: bool,
    /// Tip and depth, in instrument mode; `None` in free mode.
    pub instrument: Option<InstrumentFix>,
}

/// Counters for a status line.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct StreamStats {
    /// Samples decoded, all devices.
    pub samples: u64,
    /// Frames lost: CRC errors, malformed blocks and samples missing from sequence gaps.
    pub frames_dropped: u64,
    /// Devices seen.
    pub devices: usize,
    /// The decoder's own counters.
    pub decoder: DecoderStats,
}

// Lives in its device's track for the whole stream; never moved per sample.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone)]
enum Engine {
    Free(Tracker),
    Instrument {
        tracker: Box<InstrumentTracker>,
        /// Times of the samples pushed whose poses have not come out yet, oldest first.
        pending_t_s: VecDeque<f64>,
    },
}

impl Engine {
    fn new(mode: &TrackingMode, nominal_dt_s: f64) -> Result<Self, CalibrationError> {
        Ok(match mode {
            TrackingMode::Free => Engine::Free(Tracker::new(TrackerSettings::default())),
            TrackingMode::Instrument(settings) => Engine::Instrument {
                tracker: Box::new(InstrumentTracker::new(*settings, nominal_dt_s)?),
                pending_t_s: VecDeque::new(),
            },
        })
    }
}

#[derive(Debug, Clone)]
struct DeviceTrack {
    profile: SensorProfile,
    engine: Engine,
    last_t_us: Option<u32>,
    t_s: f64,
    nominal_dt_s: f64,
    /// Tracks restarted by a restarted board or a long gap.
    restarts: u32,
}

impl DeviceTrack {
    /// A fresh track; settings the instrument tracker refuses for this sample period fall
    /// back to free mode (with a period from an Info, they can only be out of range for
    /// rates above 100 kHz or below 1 Hz).
    fn new(profile: SensorProfile, nominal_dt_s: f64, mode: &TrackingMode) -> Self {
        let engine = Engine::new(mode, nominal_dt_s)
            .unwrap_or_else(|_| Engine::Free(Tracker::new(TrackerSettings::default())));
        Self {
            profile,
            engine,
            last_t_us: None,
            t_s: 0.0,
            nominal_dt_s,
            restarts: 0,
        }
    }

    /// A fresh engine in the same mode, after the old one's held-back poses came out (the
    /// clock runs on).
    fn restart(&mut self, device_id: u8, on_pose: &mut impl FnMut(DevicePose)) {
        let mode = match &mut self.engine {
            Engine::Free(_) => TrackingMode::Free,
            Engine::Instrument {
                tracker,
                pending_t_s,
                ..
            } => {
                let calibration = tracker.calibration();
                tracker.finish(|p| {
                    let t_s = pending_t_s.pop_front().unwrap_or(f64::NAN);
                    on_pose(instrument_pose(device_id, t_s, &p, calibration));
                });
                TrackingMode::Instrument(*tracker.settings())
            }
        };
        if let Ok(engine) = Engine::new(&mode, self.nominal_dt_s) {
            self.engine = engine;
        }
        self.restarts += 1;
    }

    fn track(&mut self, sample: &Sample, on_pose: &mut impl FnMut(DevicePose)) {
        // The first sample defines t = 0; after it, the device clock's steps (wrapping
        // subtraction unrolls the 32-bit microsecond counter).
        let dt_s = match self.last_t_us {
            None => self.nominal_dt_s,
            Some(last) => {
                let step_us = sample.t_us.wrapping_sub(last);
                // A step of more than half the counter's range (35 min) is the clock going
                // backwards: a restarted board. The time between is unknown; its clock's
                // reading now (the time since its boot) is the least it can have been.
                let restarted = step_us > u32::MAX / 2;
                let dt_s = if restarted {
                    f64::from(sample.t_us) * 1e-6
                } else {
                    f64::from(step_us) * 1e-6
                };
                self.t_s += dt_s;
                if restarted || dt_s > RESTART_GAP_S {
                    self.restart(sample.device_id, on_pose);
                }
                dt_s
            }
        };
        self.last_t_us = Some(sample.t_us);
        let integration_dt_s = if dt_s > 0.0 && dt_s <= MAX_INTEGRATION_GAP_S {
            dt_s
        } else {
            // After a long gap, continue from the last orientation but start the next
            // period afresh.
            self.nominal_dt_s
        };
        let si: ImuSample = self.profile.to_si(&sample.raw);
        let device_id = sample.device_id;
        match &mut self.engine {
            Engine::Free(tracker) => {
                let pose = tracker.update(&si, integration_dt_s);
                on_pose(DevicePose {
                    device_id,
                    t_s: self.t_s,
                    position_m: pose.position_m,
                    world_from_sensor: pose.world_from_sensor,
                    at_rest: pose.at_rest,
                    instrument: None,
                });
            }
            Engine::Instrument {
                tracker,
                pending_t_s,
            } => {
                pending_t_s.push_back(self.t_s);
                let calibration = tracker.calibration();
                let mut out = |p: InstrumentPose| {
                    // One pose per sample, in input order: the oldest pending time is its.
                    let t_s = pending_t_s.pop_front().unwrap_or(f64::NAN);
                    on_pose(instrument_pose(device_id, t_s, &p, calibration));
                };
                tracker.push(&si, integration_dt_s, &mut out);
            }
        }
    }
}

fn instrument_pose(
    device_id: u8,
    t_s: f64,
    p: &InstrumentPose,
    calibration: CalibrationStatus,
) -> DevicePose {
    DevicePose {
        device_id,
        t_s,
        position_m: p.sensor_position_m,
        world_from_sensor: p.world_from_sensor,
        at_rest: p.at_rest,
        instrument: Some(InstrumentFix {
            tip_m: p.tip_m,
            depth_m: p.depth_m,
            calibration,
            tracking: p.tracking,
            in_port: p.in_port,
        }),
    }
}

/// A decoder plus one tracker per device id.
#[derive(Debug, Clone, Default)]
pub struct StreamTracker {
    decoder: Decoder,
    devices: BTreeMap<u8, DeviceTrack>,
    /// Modes asked for, by device id (devices not listed are tracked free).
    modes: BTreeMap<u8, TrackingMode>,
    samples: u64,
}

/// Assumed until a device's Info message says otherwise, seconds.
const DEFAULT_DT_S: f64 = 1e-3;

impl StreamTracker {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Tracks `device_id` in `mode` from its next sample on, restarting its track (a new
    /// instrument track starts by looking for its initial rest, then calibrates). Also for
    /// a device not seen yet. Settings the instrument tracker refuses are an error, and
    /// nothing changes.
    pub fn set_mode(&mut self, device_id: u8, mode: TrackingMode) -> Result<(), CalibrationError> {
        let nominal_dt_s = self
            .devices
            .get(&device_id)
            .map_or(DEFAULT_DT_S, |t| t.nominal_dt_s);
        Engine::new(&mode, nominal_dt_s)?;
        if let Some(track) = self.devices.get_mut(&device_id) {
            *track = DeviceTrack::new(track.profile, nominal_dt_s, &mode);
        }
        self.modes.insert(device_id, mode);
        Ok(())
    }

    /// The mode `device_id` is tracked in.
    pub fn mode(&self, device_id: u8) -> TrackingMode {
        self.modes.get(&device_id).copied().unwrap_or_default()
    }

    /// Where `device_id`'s pivot calibration stands; `None` in free mode or if unseen.
    pub fn calibration(&self, device_id: u8) -> Option<CalibrationStatus> {
        match &self.devices.get(&device_id)?.engine {
            Engine::Instrument { tracker, .. } => Some(tracker.calibration()),
            Engine::Free(_) => None,
        }
    }

    /// What `device_id`'s instrument filter estimates now (not lagged like its poses: the
    /// sensor-to-pivot distance's uncertainty while the calibration converges, for one);
    /// `None` in free mode, if unseen, or before the filter has started.
    pub fn estimates(&self, device_id: u8) -> Option<Estimates> {
        match &self.devices.get(&device_id)?.engine {
            Engine::Instrument { tracker, .. } => tracker.estimates(),
            Engine::Free(_) => None,
        }
    }

    /// Device time of `device_id`'s newest sample pushed, seconds (on the poses' clock);
    /// `None` before its first sample (or its first since its track restarted).
    pub fn newest_t_s(&self, device_id: u8) -> Option<f64> {
        let track = self.devices.get(&device_id)?;
        track.last_t_us.map(|_| track.t_s)
    }

    /// Times `device_id`'s track restarted because its board restarted (its clock went
    /// backwards) or its stream stopped for more than a second: its instrument track then
    /// calibrates again.
    pub fn restarts(&self, device_id: u8) -> u32 {
        self.devices.get(&device_id).map_or(0, |t| t.restarts)
    }

    /// Samples of `device_id` pushed whose poses have not come out yet (instrument mode's
    /// lag, in samples; 0 in free mode).
    pub fn pending_samples(&self, device_id: u8) -> usize {
        match self.devices.get(&device_id).map(|t| &t.engine) {
            Some(Engine::Instrument { pending_t_s, .. }) => pending_t_s.len(),
            _ => 0,
        }
    }

    /// Feeds received bytes; every tracked sample is passed to `on_pose`, each device's in
    /// its stream order (instrument mode: later, see the module's docs).
    pub fn push_bytes(&mut self, bytes: &[u8], mut on_pose: impl FnMut(DevicePose)) {
        let Self {
            decoder,
            devices,
            modes,
            samples,
        } = self;
        decoder.push(bytes, |event| match event {
            Event::Message(Message::Sample(sample)) => {
                *samples += 1;
                let track = devices.entry(sample.device_id).or_insert_with(|| {
                    let mode = modes.get(&sample.device_id).copied().unwrap_or_default();
                    DeviceTrack::new(SensorProfile::default(), DEFAULT_DT_S, &mode)
                });
                track.track(&sample, &mut on_pose);
            }
            Event::Message(Message::Info(info)) => {
                let profile = SensorProfile::from_info(&info);
                let nominal_dt_s = if info.sample_rate_hz > 0 {
                    1.0 / f64::from(info.sample_rate_hz)
                } else {
                    DEFAULT_DT_S
                };
                let mode = modes.get(&info.device_id).copied().unwrap_or_default();
                let track = devices
                    .entry(info.device_id)
                    .or_insert_with(|| DeviceTrack::new(profile, nominal_dt_s, &mode));
                // A repeated Info (sent periodically) keeps the track; a changed one restarts it.
                if track.profile != profile || track.nominal_dt_s != nominal_dt_s {
                    *track = DeviceTrack::new(profile, nominal_dt_s, &mode);
                }
            }
            Event::Message(_) | Event::Gap { .. } => {}
        });
    }

    /// The end of a recording: the poses still held back by instrument-mode tracks (each
    /// device's in order, devices by id). The tracks then start over.
    pub fn finish(&mut self, mut on_pose: impl FnMut(DevicePose)) {
        for (&device_id, track) in &mut self.devices {
            if let Engine::Instrument {
                tracker,
                pending_t_s,
            } = &mut track.engine
            {
                let calibration = tracker.calibration();
                tracker.finish(|p| {
                    let t_s = pending_t_s.pop_front().unwrap_or(f64::NAN);
                    on_pose(instrument_pose(device_id, t_s, &p, calibration));
                });
            }
            let mode = self.modes.get(&device_id).copied().unwrap_or_default();
            *track = DeviceTrack::new(track.profile, track.nominal_dt_s, &mode);
        }
    }

    /// Counters so far.
    pub fn stats(&self) -> StreamStats {
        let decoder = self.decoder.stats();
        StreamStats {
            samples: self.samples,
            frames_dropped: decoder.crc_errors + decoder.malformed + decoder.samples_missing,
            devices: self.devices.len(),
            decoder,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::instrument::ShaftAxis;
    use crate::protocol::{encode, ProfileId};
    use crate::sim::{Instruments, SimConfig, Simulator, TaskSettings};

    #[test]
    fn tracks_a_simulated_stream_and_counts_losses() {
        let mut sim = Simulator::new(SimConfig::default());
        let mut bytes = Vec::new();
        encode(&Message::Info(sim.info()), &mut bytes);
        for i in 0..3000 {
            let s = sim.next_sample();
            if i != 1500 {
                encode(&Message::Sample(s), &mut bytes);
            }
        }
        let mut st = StreamTracker::new();
        let mut poses = Vec::new();
        for chunk in bytes.chunks(97) {
            st.push_bytes(chunk, |p| poses.push(p));
        }
        let stats = st.stats();
        assert_eq!(stats.samples, 2999);
        assert_eq!(stats.frames_dropped, 1);
        assert_eq!(stats.devices, 1);
        assert_eq!(poses.len(), 2999);
        let last = poses.last().unwrap();
        assert!((last.t_s - 2.999).abs() < 1e-9, "t = {}", last.t_s);
        assert!(last.position_m.is_finite());
        assert!(poses.iter().all(|p| p.instrument.is_none()));
        // Free mode has no instrument filter to ask.
        assert!(st.estimates(0).is_none() && st.estimates(7).is_none());
    }

    /// A board restarted mid-task (a brown-out, the reset button): 1.5 s without samples,
    /// then its clock and sequence numbers from zero again (its boot took 0.2 s) and its
    /// Info again. The track's clock runs on (no 71-minute jump from the counter's wrap), no
    /// sample loses its pose, and the instrument track starts again: it calibrates anew
    /// (the orientation across the gap and the restarted IMU's biases are unknown) and
    /// tracks again once that is over.
    #[test]
    fn a_restarted_board_restarts_its_track_and_its_clock_runs_on() {
        let rate_hz = 200.0;
        let config = SimConfig {
            sample_rate_hz: rate_hz,
            task: TaskSettings::lasting(90.0),
            ..SimConfig::default()
        };
        let mut sim = Simulator::new(config);
        let mut bytes = Vec::new();
        encode(&Message::Info(sim.info()), &mut bytes);
        let (reset_at, lost, boot_us) = (30 * 200, 300, 200_000u32);
        let mut sent = 0;
        for i in 0..80 * 200 {
            let mut s = sim.next_sample();
            if i == reset_at + lost {
                encode(&Message::Info(sim.info()), &mut bytes);
            }
            if (reset_at..reset_at + lost).contains(&i) {
                continue;
            }
            if i >= reset_at + lost {
                let k = (i - reset_at - lost) as u32;
                s.seq = k as u16;
                s.t_us = boot_us + k * 5000;
            }
            encode(&Message::Sample(s), &mut bytes);
            sent += 1;
        }
        let mut st = StreamTracker::new();
        st.set_mode(0, instrument_mode()).unwrap();
        let mut poses = Vec::new();
        st.push_bytes(&bytes, |p| poses.push(p));
        assert_eq!(st.restarts(0), 1);
        st.finish(|p| poses.push(p));
        assert_eq!(poses.len(), sent, "one pose per sample");
        let worst_step = poses
            .windows(2)
            .map(|w| w[1].t_s - w[0].t_s)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(
            (0.0..=0.21 + 1e-9).contains(&worst_step),
            "the clock steps by the boot time at most: {worst_step} s"
        );
        let fix = |p: &DevicePose| p.instrument.unwrap();
        let calibrated =
            |p: &DevicePose| matches!(fix(p).calibration, CalibrationStatus::Calibrated(_));
        let (before, after) = poses.split_at(reset_at);
        assert!(
            calibrated(&before[before.len() - 1]),
            "calibrated before the restart"
        );
        assert!(!fix(&after[0]).tracking, "a new track after the restart");
        // The task's own motion is not a pivot calibration's: here the new calibration ends
        // short of its precision (NotEnoughMotion) and the track goes on with what the
        // filter has, as the card then says.
        let again = after
            .iter()
            .position(|p| fix(p).tracking && fix(p).calibration != CalibrationStatus::Pending);
        assert!(again.is_some(), "tracking again after the restart");
    }

    /// Two simulated instruments (as `laptrace serve --simulate` streams them), 200 Hz to
    /// stay quick in debug builds, a task short enough for a test.
    fn two_instruments(rate_hz: f64, seconds: f64) -> (Simulator, Vec<u8>) {
        let config = SimConfig {
            sample_rate_hz: rate_hz,
            instruments: Instruments::BOX_TRAINER_PAIR,
            task: TaskSettings {
                task_s: seconds,
                ..TaskSettings::default()
            },
            ..SimConfig::default()
        };
        let mut sim = Simulator::new(config);
        let truth_sim = sim.clone();
        let mut bytes = Vec::new();
        sim.encode_periods((seconds * rate_hz) as usize, None, &mut bytes);
        (truth_sim, bytes)
    }

    fn instrument_mode() -> TrackingMode {
        TrackingMode::Instrument(InstrumentSettings::new(
            ShaftAxis::PosX,
            0.40,
            ProfileId::SeedAnalog,
        ))
    }

    #[test]
    fn instrument_mode_tracks_two_simulated_instruments_in_their_pivot_frames() {
        const RATE_HZ: f64 = 200.0;
        const SECONDS: f64 = 25.0;
        let (sim, bytes) = two_instruments(RATE_HZ, SECONDS);
        let mut st = StreamTracker::new();
        for id in [0, 1] {
            st.set_mode(id, instrument_mode()).unwrap();
            assert_eq!(st.mode(id), instrument_mode());
        }
        let mut poses: [Vec<DevicePose>; 2] = [Vec::new(), Vec::new()];
        for chunk in bytes.chunks(301) {
            st.push_bytes(chunk, |p| poses[usize::from(p.device_id)].push(p));
        }
        let periods = (SECONDS * RATE_HZ) as usize;
        for (id, poses) in poses.iter().enumerate() {
            let id8 = id as u8;
            // The filter's estimates now. In the task the distance to the pivot changes with
            // the insertion, so its σ is the depth's uncertainty (millimetres), not the
            // calibration's; the distance itself is the sensor-to-tip length less the depth.
            let e = st.estimates(id8).expect("instrument mode has estimates");
            let sigma_m = e.sensor_to_pivot_sigma_m;
            assert!(
                sigma_m > 0.0 && sigma_m < 0.02,
                "device {id}: σ {sigma_m} m"
            );
            let depth_m = 0.40 - e.sensor_to_pivot_m;
            assert!(
                (0.05..0.25).contains(&depth_m),
                "device {id}: depth {depth_m} m"
            );
            // The lag: the newest samples have not come out yet, and say so.
            let pending = st.pending_samples(id8);
            assert_eq!(poses.len() + pending, periods, "device {id}");
            let lag_s = pending as f64 / RATE_HZ;
            let newest = st.newest_t_s(id8).unwrap();
            assert!(
                (newest - (periods - 1) as f64 / RATE_HZ).abs() < 1e-6,
                "{newest}"
            );
            assert!((0.5..3.0).contains(&lag_s), "device {id}: lag {lag_s} s");
            // Stream order, each pose at its own sample's time.
            for (i, p) in poses.iter().enumerate() {
                assert!(
                    (p.t_s - i as f64 / RATE_HZ).abs() < 1e-6,
                    "{id}: {i} {}",
                    p.t_s
                );
            }
            assert!(
                matches!(st.calibration(id8), Some(CalibrationStatus::Calibrated(_))),
                "device {id}: {:?}",
                st.calibration(id8)
            );
            // After the calibration (rest 3 s, pivoting 6 s, rest 2 s): the tip in the
            // instrument's own pivot frame. Heading is unobservable, so compare what a
            // rotation about the vertical keeps: depth, height, horizontal distance.
            let mut sum_sq = [0.0f64; 3];
            let mut worst = [0.0f64; 3];
            let mut n = 0.0;
            for p in poses.iter().filter(|p| p.t_s > 12.0) {
                let fix = p.instrument.expect("instrument mode");
                assert!(fix.tracking);
                let truth = sim.truth_of(id, p.t_s);
                let tip_true_m = truth.tip_position_m - truth.pivot_m;
                let errors = [
                    fix.depth_m - truth.depth_m,
                    fix.tip_m.z - tip_true_m.z,
                    fix.tip_m.truncate().length() - tip_true_m.truncate().length(),
                ];
                for i in 0..3 {
                    sum_sq[i] += errors[i] * errors[i];
                    worst[i] = worst[i].max(errors[i].abs());
                }
                n += 1.0;
                // The tip is the shaft's length ahead of the sensor.
                let shaft_m = (fix.tip_m - p.position_m).length();
                assert!((shaft_m - 0.40).abs() < 0.02, "sensor to tip {shaft_m} m");
            }
            let rms = sum_sq.map(|s| (s / n).sqrt());
            eprintln!(
                "device {id}: RMS |depth|, |z|, |horizontal| errors {rms:?} m, worst {worst:?} m"
            );
            // This checks the wrapper: each device in its own pivot frame, poses matched
            // to their samples' times across the lag (a mistake in any is centimetres).
            // Accuracy against instrument mode's targets is core/tests/instrument.rs's job (5 min,
            // 1 kHz); here, 200 Hz and the first seconds after the calibration, measured
            // RMS 2.9-5.3 mm and worst 14 mm.
            assert!(
                rms.iter().all(|&e| e < 8e-3) && worst.iter().all(|&e| e < 20e-3),
                "device {id}: RMS {rms:?} m, worst {worst:?} m"
            );
        }
    }

    #[test]
    fn set_mode_restarts_only_that_device() {
        let (_, bytes) = two_instruments(200.0, 6.0);
        let (first, second) = bytes.split_at(bytes.len() / 2);
        let mut st = StreamTracker::new();
        st.set_mode(0, instrument_mode()).unwrap();
        let mut poses = Vec::new();
        st.push_bytes(first, |p| poses.push(p));
        assert!(poses
            .iter()
            .any(|p| p.device_id == 0 && p.instrument.is_some()));
        assert!(poses
            .iter()
            .all(|p| p.device_id == 1 && p.instrument.is_none()
                || p.device_id == 0 && p.instrument.is_some()));
        // Back to free: device 0's next poses start over at t = 0, device 1 goes on.
        st.set_mode(0, TrackingMode::Free).unwrap();
        assert_eq!(st.calibration(0), None);
        assert_eq!(st.pending_samples(0), 0);
        let last_t1 = poses.iter().rev().find(|p| p.device_id == 1).unwrap().t_s;
        let mut after = Vec::new();
        st.push_bytes(second, |p| after.push(p));
        let d0: Vec<_> = after.iter().filter(|p| p.device_id == 0).collect();
        let d1: Vec<_> = after.iter().filter(|p| p.device_id == 1).collect();
        assert!(d0.iter().all(|p| p.instrument.is_none()));
        assert_eq!(d0[0].t_s, 0.0);
        assert!((d1[0].t_s - last_t1 - 1.0 / 200.0).abs() < 1e-9);
        // Settings the tracker refuses change nothing.
        let mut bad = InstrumentSettings::default();
        bad.geometry.sensor_to_tip_m = -1.0;
        assert!(st.set_mode(1, TrackingMode::Instrument(bad)).is_err());
        assert_eq!(st.mode(1), TrackingMode::Free);
    }
}
