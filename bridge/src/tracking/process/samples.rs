//! What the readers give: the samples in SI units with their times, and what a reader
//! learnt of where they came from.

use laptrace_core::profile::ImuSample;
use laptrace_core::protocol::ProfileId;

/// Samples in SI units with their times, ready for a tracker.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedSamples {
    /// Sensor frame, SI units.
    pub samples: Vec<ImuSample>,
    /// Time of each sample, seconds (BROAD: `t_s`; a recording: the device's clock from
    /// its first sample).
    pub times_s: Vec<f64>,
    /// Where each sample came from, for messages: "line 17" or "sample 17".
    pub origin: Origin,
    /// The sensor hardware, when the input says (a recording's Info).
    pub profile: Option<ProfileId>,
    /// The device id, for a recording.
    pub device_id: Option<u8>,
    /// Samples lost according to the devices' sequence numbers (recordings only).
    pub samples_lost: u64,
}

/// How to name an input sample in a message.
#[derive(Debug, Clone, PartialEq)]
pub enum Origin {
    /// CSV: the line numbers of the samples, as runs of consecutive lines: `(index of the
    /// run's first sample, its line)`, one run per stretch without blank lines (a line per
    /// sample would be 8 bytes a sample, 29 MB an hour at 1 kHz).
    Lines(Vec<(usize, u64)>),
    /// A recording: the sample's index.
    Index,
}

impl Origin {
    /// The line of sample `index` (CSV input).
    pub fn line(&self, index: usize) -> Option<u64> {
        let Origin::Lines(runs) = self else {
            return None;
        };
        let run = runs
            .partition_point(|&(first, _)| first <= index)
            .checked_sub(1)?;
        let (first, line) = runs[run];
        Some(line + (index - first) as u64)
    }

    pub(super) fn name(&self, index: usize) -> String {
        match self {
            Origin::Lines(_) => format!("line {}", self.line(index).unwrap_or(0)),
            Origin::Index => format!("sample {index}"),
        }
    }
}

/// What a reader learnt about a recording besides its samples.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    /// Where each sample came from, for messages.
    pub origin: Origin,
    /// The sensor hardware, when the input says (a recording's Info).
    pub profile: Option<ProfileId>,
    /// The device id, for a recording.
    pub device_id: Option<u8>,
    /// Samples lost according to the devices' sequence numbers (recordings only).
    pub samples_lost: u64,
}

impl TimedSamples {
    pub(super) fn of(samples: Vec<ImuSample>, times_s: Vec<f64>, info: RecordingInfo) -> Self {
        Self {
            samples,
            times_s,
            origin: info.origin,
            profile: info.profile,
            device_id: info.device_id,
            samples_lost: info.samples_lost,
        }
    }
}
