//! A live stream of frames from any number of devices, tracked: what the browser's live view
//! (and later the bridge's headless summaries) run on the bytes of the WebSocket.

use std::collections::BTreeMap;

use glam::{DQuat, DVec3};

use crate::profile::SensorProfile;
use crate::protocol::{Decoder, DecoderStats, Event, Message, Sample};
use crate::tracker::{Tracker, TrackerSettings};

/// A gap in a device's timestamps longer than this restarts integration (velocity reset):
/// integrating across it would be fiction. Seconds.
const MAX_INTEGRATION_GAP_S: f64 = 0.1;

/// A tracked sample of one device.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DevicePose {
    /// Which IMU.
    pub device_id: u8,
    /// Device time since its first sample seen here, seconds (timestamp wrap unrolled).
    pub t_s: f64,
    /// Sensor position, world frame, metres.
    pub position_m: DVec3,
    /// `v_world = world_from_sensor * v_sensor`.
    pub world_from_sensor: DQuat,
    /// Whether the device was at rest.
    pub at_rest: bool,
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

#[derive(Debug, Clone)]
struct DeviceTrack {
    profile: SensorProfile,
    tracker: Tracker,
    last_t_us: Option<u32>,
    t_s: f64,
    nominal_dt_s: f64,
}

impl DeviceTrack {
    fn new(profile: SensorProfile, nominal_dt_s: f64) -> Self {
        Self {
            profile,
            tracker: Tracker::new(TrackerSettings::default()),
            last_t_us: None,
            t_s: 0.0,
            nominal_dt_s,
        }
    }

    fn track(&mut self, sample: &Sample) -> DevicePose {
        // The first sample defines t = 0; after it, the device clock's steps (wrapping
        // subtraction unrolls the 32-bit microsecond counter).
        let dt_s = match self.last_t_us {
            None => self.nominal_dt_s,
            Some(last) => {
                let dt_s = f64::from(sample.t_us.wrapping_sub(last)) * 1e-6;
                self.t_s += dt_s;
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
        let pose = self
            .tracker
            .update(&self.profile.to_si(&sample.raw), integration_dt_s);
        DevicePose {
            device_id: sample.device_id,
            t_s: self.t_s,
            position_m: pose.position_m,
            world_from_sensor: pose.world_from_sensor,
            at_rest: pose.at_rest,
        }
    }
}

/// A decoder plus one tracker per device id.
#[derive(Debug, Clone, Default)]
pub struct StreamTracker {
    decoder: Decoder,
    devices: BTreeMap<u8, DeviceTrack>,
    samples: u64,
}

/// Assumed until a device's Info message says otherwise, seconds.
const DEFAULT_DT_S: f64 = 1e-3;

impl StreamTracker {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds received bytes; every tracked sample is passed to `on_pose` in stream order.
    pub fn push_bytes(&mut self, bytes: &[u8], mut on_pose: impl FnMut(DevicePose)) {
        let Self {
            decoder,
            devices,
            samples,
        } = self;
        decoder.push(bytes, |event| match event {
            Event::Message(Message::Sample(sample)) => {
                *samples += 1;
                let track = devices
                    .entry(sample.device_id)
                    .or_insert_with(|| DeviceTrack::new(SensorProfile::default(), DEFAULT_DT_S));
                on_pose(track.track(&sample));
            }
            Event::Message(Message::Info(info)) => {
                let profile = SensorProfile::from_info(&info);
                let nominal_dt_s = if info.sample_rate_hz > 0 {
                    1.0 / f64::from(info.sample_rate_hz)
                } else {
                    DEFAULT_DT_S
                };
                let track = devices
                    .entry(info.device_id)
                    .or_insert_with(|| DeviceTrack::new(profile, nominal_dt_s));
                // A repeated Info (sent periodically) keeps the track; a changed one restarts it.
                if track.profile != profile || track.nominal_dt_s != nominal_dt_s {
                    *track = DeviceTrack::new(profile, nominal_dt_s);
                }
            }
            Event::Message(_) | Event::Gap { .. } => {}
        });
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
    use crate::protocol::encode;
    use crate::sim::{SimConfig, Simulator};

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
    }
}
