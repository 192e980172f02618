//! Headline numbers of a recorded session, computed from its raw stream alone: what the
//! bridge stores in its session library when a recording closes (and what a browser would
//! compute from the same bytes, since it runs this same code).
//!
//! Pure: the recording's bytes in, numbers out. Runs [`StreamTracker`] (the live tracker)
//! over the whole stream, plus a second [`Decoder`] for the bridge's `Mark` frames, which the
//! tracker does not report.

use std::collections::BTreeMap;

use glam::DVec3;

use crate::protocol::{Decoder, Event, MarkKind, Message};
use crate::stream::StreamTracker;

/// Headline numbers of one recording. Every count covers all devices together.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SessionSummary {
    /// Samples decoded intact, all devices.
    pub samples: u64,
    /// Devices that sent at least one sample.
    pub devices: u32,
    /// Frames lost: CRC errors, malformed blocks, and samples missing from sequence gaps
    /// ([`crate::stream::StreamStats::frames_dropped`]).
    pub frames_dropped: u64,
    /// Interruptions: sequence gaps plus `DeviceGone` marks (unplugs, port errors, a
    /// recorder that fell behind).
    pub gaps: u64,
    /// Longest span of any device's own clock from its first to its last sample, seconds.
    pub duration_s: f64,
    /// Length of the tracked sensor path (live tracker, free mode), summed over devices,
    /// metres.
    pub path_length_m: f64,
}

/// Per device: the span of its clock and its path so far.
#[derive(Debug, Clone, Copy, Default)]
struct DevicePath {
    last_t_s: f64,
    last_position_m: Option<DVec3>,
    length_m: f64,
}

/// Summarises a recording (or any stream of PROTOCOL.md frames). Bad bytes are counted, never
/// fatal; an empty or garbage input gives a summary of zeros with its losses counted.
pub fn summarize(raw: &[u8]) -> SessionSummary {
    let mut summarizer = Summarizer::new();
    summarizer.push(raw);
    summarizer.finish()
}

/// [`summarize`] a piece at a time, for a recording read from disk in chunks (an hour of two
/// instruments is ~180 MB): any split of the bytes gives the same summary.
#[derive(Debug, Default)]
pub struct Summarizer {
    tracker: StreamTracker,
    paths: BTreeMap<u8, DevicePath>,
    marks: Decoder,
    marks_gone: u64,
}

impl Summarizer {
    /// Nothing seen yet.
    pub fn new() -> Self {
        Self::default()
    }

    /// The next bytes of the stream.
    pub fn push(&mut self, bytes: &[u8]) {
        let paths = &mut self.paths;
        self.tracker.push_bytes(bytes, |pose| {
            let path = paths.entry(pose.device_id).or_default();
            path.last_t_s = pose.t_s;
            if pose.position_m.is_finite() {
                if let Some(last) = path.last_position_m {
                    path.length_m += (pose.position_m - last).length();
                }
                path.last_position_m = Some(pose.position_m);
            }
        });
        let marks_gone = &mut self.marks_gone;
        self.marks.push(bytes, |event| {
            if let Event::Message(Message::Mark(mark)) = event {
                if mark.kind == MarkKind::DeviceGone {
                    *marks_gone += 1;
                }
            }
        });
    }

    /// The summary of everything pushed.
    pub fn finish(self) -> SessionSummary {
        let stats = self.tracker.stats();
        SessionSummary {
            samples: stats.samples,
            devices: self.paths.len() as u32,
            frames_dropped: stats.frames_dropped,
            gaps: stats.decoder.gaps + self.marks_gone,
            duration_s: self.paths.values().map(|p| p.last_t_s).fold(0.0, f64::max),
            path_length_m: self.paths.values().map(|p| p.length_m).sum(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::protocol::{encode, Mark};
    use crate::sim::{SimConfig, Simulator};

    fn recording(samples: usize, skip: Option<usize>, gone_at: Option<usize>) -> Vec<u8> {
        let mut sim = Simulator::new(SimConfig::default());
        let mut bytes = Vec::new();
        encode(&Message::Info(sim.info()), &mut bytes);
        for i in 0..samples {
            let s = sim.next_sample();
            if gone_at == Some(i) {
                let mark = |kind| {
                    Message::Mark(Mark {
                        device_id: 0,
                        kind,
                        host_time_us: 1_700_000_000_000_000,
                    })
                };
                encode(&mark(MarkKind::DeviceGone), &mut bytes);
                encode(&mark(MarkKind::DeviceBack), &mut bytes);
            }
            if skip != Some(i) {
                encode(&Message::Sample(s), &mut bytes);
            }
        }
        bytes
    }

    #[test]
    fn counts_samples_losses_and_time() {
        let bytes = recording(5000, Some(2500), Some(4000));
        let s = summarize(&bytes);
        assert_eq!(s.samples, 4999);
        assert_eq!(s.devices, 1);
        assert_eq!(s.frames_dropped, 1);
        assert_eq!(s.gaps, 2, "one sequence gap and one DeviceGone mark");
        assert!((s.duration_s - 4.999).abs() < 1e-9, "{}", s.duration_s);
        assert!(s.path_length_m.is_finite() && s.path_length_m >= 0.0);
    }

    #[test]
    fn a_torn_tail_costs_only_the_torn_frame() {
        let bytes = recording(1000, None, None);
        let whole = summarize(&bytes);
        let torn = summarize(&bytes[..bytes.len() - 7]);
        assert_eq!(torn.samples, whole.samples - 1);
        // A torn frame without its delimiter is still pending in the decoder: not counted.
        assert_eq!(torn.frames_dropped, 0);
    }

    #[test]
    fn any_split_of_the_bytes_gives_the_same_summary() {
        let bytes = recording(3000, Some(1000), Some(2000));
        let whole = summarize(&bytes);
        for chunk in [1, 7, 64, 4096] {
            let mut s = Summarizer::new();
            for piece in bytes.chunks(chunk) {
                s.push(piece);
            }
            assert_eq!(s.finish(), whole, "chunks of {chunk}");
        }
    }

    #[test]
    fn garbage_and_empty_input_give_zeros() {
        assert_eq!(summarize(&[]), SessionSummary::default());
        let s = summarize(&[0xAB; 1000]);
        assert_eq!((s.samples, s.devices), (0, 0));
        assert!(s.frames_dropped > 0);
    }
}
