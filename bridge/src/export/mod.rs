//! Exports of a recording: CSV in SI units (one row per sample, a `device` column) that
//! MATLAB's `readtable` and pandas read as they are, and JSON of the session, the devices and
//! the summary. Both come from the raw stream through `core`: the decoder, each device's
//! sensor profile (from its Info) and [`StreamTracker`], the tracker the browser runs.

pub mod mcap;

use std::collections::BTreeMap;
use std::io::{self, BufRead as _, BufReader, Read, Write};

use laptrace_core::profile::SensorProfile;
use laptrace_core::protocol::{
    Decoder, DecoderStats, Event, Info, Message, ProfileId, Sample, DELIMITER,
};
use laptrace_core::stream::{DevicePose, StreamTracker};
use laptrace_core::summary::SessionSummary;
use serde::Serialize;

use crate::store::chunks::summarize_chunks;
use crate::store::{Session, SessionView};

/// The CSV header (docs/SESSIONS-API.md).
pub const CSV_HEADER: &str = "device,time_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,quat_w,quat_x,quat_y,quat_z,pos_x_mm,pos_y_mm,pos_z_mm";

/// Export formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// One row per sample, SI units.
    Csv,
    /// Session, devices, decoder counts and summary.
    Json,
    /// The recording as stored.
    Raw,
    /// MCAP for Foxglove and Rerun: raw IMU, tracked poses, metrics (`export_mcap`).
    Mcap,
}

impl Format {
    /// The file extension and content type of the format.
    pub fn extension_and_type(self) -> (&'static str, &'static str) {
        match self {
            Self::Csv => ("csv", "text/csv; charset=utf-8"),
            Self::Json => ("json", "application/json"),
            Self::Raw => ("ltraw", "application/octet-stream"),
            Self::Mcap => ("mcap", "application/octet-stream"),
        }
    }
}

/// Visits every sample of `raw` with its SI values and its tracked pose, in stream order.
///
/// The stream goes to a [`StreamTracker`] one frame at a time, so each decoded sample meets
/// the pose the tracker made of that same frame; a second decoder supplies the raw values,
/// converted with the profile the tracker uses (the device's latest Info, or the default).
/// `on_bytes` hears how far into `raw` it is, every [`PROGRESS_BYTES`] and at the end.
fn for_each_tracked(
    raw: impl Read,
    on_bytes: &mut dyn FnMut(usize),
    mut visit: impl FnMut(&Sample, &SensorProfile, &DevicePose),
) -> io::Result<()> {
    let mut tracker = StreamTracker::new();
    let mut decoder = Decoder::new();
    let mut profiles: BTreeMap<u8, SensorProfile> = BTreeMap::new();
    let mut ticker = Ticker::new(on_bytes);
    // Frame by frame from a buffered reader: a recording of any length in bounded memory.
    let mut reader = BufReader::with_capacity(1 << 16, raw);
    let mut frame = Vec::new();
    loop {
        frame.clear();
        if reader.read_until(DELIMITER, &mut frame)? == 0 {
            return Ok(());
        }
        let frame = frame.as_slice();
        ticker.add(frame.len());
        let mut sample = None;
        decoder.push(frame, |event| match event {
            Event::Message(Message::Info(info)) => {
                profiles.insert(info.device_id, SensorProfile::from_info(&info));
            }
            Event::Message(Message::Sample(s)) => sample = Some(s),
            _ => {}
        });
        let mut pose = None;
        tracker.push_bytes(frame, |p| pose = Some(p));
        if let (Some(sample), Some(pose)) = (sample, pose) {
            let profile = profiles.entry(sample.device_id).or_default();
            visit(&sample, profile, &pose);
        }
    }
}

/// Bytes of the recording between two calls of a progress callback.
pub const PROGRESS_BYTES: usize = 1 << 16;

/// Calls `on_bytes` with the bytes done since its last call, every [`PROGRESS_BYTES`] and
/// when dropped (so a progress bar ends at the recording's length).
pub(crate) struct Ticker<'a> {
    on_bytes: &'a mut dyn FnMut(usize),
    pending: usize,
}

impl<'a> Ticker<'a> {
    pub(crate) fn new(on_bytes: &'a mut dyn FnMut(usize)) -> Self {
        Self {
            on_bytes,
            pending: 0,
        }
    }

    pub(crate) fn add(&mut self, n: usize) {
        self.pending += n;
        if self.pending >= PROGRESS_BYTES {
            (self.on_bytes)(std::mem::take(&mut self.pending));
        }
    }
}

impl Drop for Ticker<'_> {
    fn drop(&mut self) {
        if self.pending > 0 {
            (self.on_bytes)(self.pending);
        }
    }
}

impl std::fmt::Debug for Ticker<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Ticker")
            .field("pending", &self.pending)
            .finish()
    }
}

/// Writes the CSV of the recording `raw` (a file, a slice) to `out`: `.` decimals, no BOM,
/// `\n` line ends, one row per sample; `time_s` is the device's own clock from its first
/// sample. Reads as it writes: memory does not grow with the recording.
pub fn write_csv(raw: impl Read, out: &mut impl Write) -> io::Result<()> {
    write_csv_with_progress(raw, out, &mut |_| {})
}

/// [`write_csv`], telling `on_bytes` how many bytes of `raw` are done as it goes.
pub fn write_csv_with_progress(
    raw: impl Read,
    out: &mut impl Write,
    on_bytes: &mut dyn FnMut(usize),
) -> io::Result<()> {
    writeln!(out, "{CSV_HEADER}")?;
    let mut result = Ok(());
    for_each_tracked(raw, on_bytes, |sample, profile, pose| {
        if result.is_err() {
            return;
        }
        let si = profile.to_si(&sample.raw);
        let q = pose.world_from_sensor;
        let p = pose.position_m * 1000.0;
        result = writeln!(
            out,
            "{},{:.6},{:.5},{:.5},{:.5},{:.6},{:.6},{:.6},{:.7},{:.7},{:.7},{:.7},{:.3},{:.3},{:.3}",
            sample.device_id,
            pose.t_s,
            si.acc_m_s2.x,
            si.acc_m_s2.y,
            si.acc_m_s2.z,
            si.gyr_rad_s.x,
            si.gyr_rad_s.y,
            si.gyr_rad_s.z,
            q.w,
            q.x,
            q.y,
            q.z,
            p.x,
            p.y,
            p.z,
        );
    })?;
    result?;
    out.flush()
}

/// The CSV of `raw`, in memory; `on_bytes` as in [`write_csv_with_progress`].
pub fn csv(raw: &[u8], on_bytes: &mut dyn FnMut(usize)) -> Vec<u8> {
    let mut out = Vec::with_capacity(raw.len() * 5);
    // Writing to a Vec cannot fail.
    let _ = write_csv_with_progress(raw, &mut out, on_bytes);
    out
}

/// A device's Info as the JSON export writes it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct InfoView {
    /// The device id in its frames.
    pub device_id: u8,
    /// `major.minor.patch`.
    pub firmware_version: String,
    /// Its sensor profile.
    pub profile: ProfileId,
    /// Samples per second it promises.
    pub sample_rate_hz: u16,
    /// ADC reference, millivolts.
    pub adc_ref_mv: u16,
    /// ADC resolution, bits.
    pub adc_bits: u8,
    /// Readings averaged per sample.
    pub oversampling: u8,
}

impl From<&Info> for InfoView {
    fn from(info: &Info) -> Self {
        let [major, minor, patch] = info.firmware_version;
        Self {
            device_id: info.device_id,
            firmware_version: format!("{major}.{minor}.{patch}"),
            profile: info.profile,
            sample_rate_hz: info.sample_rate_hz,
            adc_ref_mv: info.adc_ref_mv,
            adc_bits: info.adc_bits,
            oversampling: info.oversampling,
        }
    }
}

/// One of the bridge's `Mark` frames in the recording.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MarkView {
    /// The device (or source) it is about.
    pub device_id: u8,
    /// What happened (`RecordingStarted`, `DeviceGone`, …).
    pub kind: String,
    /// The bridge's clock, µs since the Unix epoch.
    pub host_time_us: u64,
}

/// How the export was made.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExportSettings {
    /// The tracker behind the CSV's poses.
    pub tracker: &'static str,
    /// Version of `laptrace-core`.
    pub core_version: &'static str,
    /// The CSV's header.
    pub csv_columns: &'static str,
    /// Length of the recording.
    pub raw_bytes: usize,
}

/// The JSON export: the session (with notes), the devices' Info as recorded, the marks, the
/// decoder's counts, the summary recomputed from the recording, and how it was computed.
/// Non-finite summary figures are written as `null`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct JsonExport {
    /// The session, notes included.
    pub session: SessionView,
    /// Each device's latest Info, by id.
    pub device_info: Vec<InfoView>,
    /// The bridge's marks, in order.
    pub marks: Vec<MarkView>,
    /// The decoder's counts.
    pub decoder: DecoderStats,
    /// The headline numbers.
    pub summary: SessionSummary,
    /// How it was made.
    pub settings: ExportSettings,
}

/// The JSON export of `session` recorded as `raw` (read in chunks, never held whole).
pub fn json(session: &Session, raw: impl Read, now_us: u64) -> io::Result<JsonExport> {
    let mut infos: BTreeMap<u8, Info> = BTreeMap::new();
    let mut marks = Vec::new();
    let mut decoder = Decoder::new();
    let (raw_bytes, summary) = summarize_chunks(raw, |chunk| {
        decoder.push(chunk, |event| match event {
            Event::Message(Message::Info(info)) => {
                infos.insert(info.device_id, info);
            }
            Event::Message(Message::Mark(mark)) => marks.push(MarkView {
                device_id: mark.device_id,
                kind: format!("{:?}", mark.kind),
                host_time_us: mark.host_time_us,
            }),
            _ => {}
        });
    })?;
    Ok(JsonExport {
        session: session.view(now_us, true),
        device_info: infos.values().map(InfoView::from).collect(),
        marks,
        decoder: decoder.stats(),
        summary,
        settings: ExportSettings {
            tracker: "laptrace_core::stream::StreamTracker (live tracker, default settings)",
            core_version: env!("CARGO_PKG_VERSION"),
            csv_columns: CSV_HEADER,
            raw_bytes: raw_bytes as usize,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::sim::{SimConfig, Simulator};

    #[test]
    fn one_row_per_sample_with_the_header_and_numbers_only() {
        let mut sim = Simulator::new(SimConfig::default());
        let mut raw = Vec::new();
        sim.encode_periods(500, None, &mut raw);
        raw.extend_from_slice(&[1, 2, 3, 0]); // garbage: skipped, not a row
        let text = String::from_utf8(csv(&raw, &mut |_| {})).unwrap();
        let mut lines = text.split('\n');
        assert_eq!(lines.next(), Some(CSV_HEADER));
        let rows: Vec<&str> = lines.filter(|l| !l.is_empty()).collect();
        assert_eq!(rows.len(), 500);
        for row in &rows {
            let fields: Vec<&str> = row.split(',').collect();
            assert_eq!(fields.len(), 15, "{row}");
            for f in fields {
                f.parse::<f64>().unwrap();
            }
        }
        assert!(rows[1].starts_with("0,0.001000,"), "{}", rows[1]);
        assert!(!text.contains('\r'));
        // The accelerometer reads about 1 g at the start (the instrument is still).
        let acc: Vec<f64> = rows[0]
            .split(',')
            .skip(2)
            .take(3)
            .map(|f| f.parse().unwrap())
            .collect();
        let g = acc.iter().map(|a| a * a).sum::<f64>().sqrt();
        assert!((g - 9.8).abs() < 1.0, "{g}");
    }
}
