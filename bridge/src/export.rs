//! Exports of a recording: CSV in SI units (one row per sample, a `device` column) that
//! MATLAB's `readtable` and pandas read as they are, and JSON of the session, the devices and
//! the summary. Both come from the raw stream through `core`: the decoder, each device's
//! sensor profile (from its Info) and [`StreamTracker`], the tracker the browser runs.

use std::collections::BTreeMap;
use std::io::{self, Write};

use laptrace_core::profile::SensorProfile;
use laptrace_core::protocol::{Decoder, Event, Info, Message, Sample, DELIMITER};
use laptrace_core::stream::{DevicePose, StreamTracker};
use laptrace_core::summary::summarize;
use serde_json::{json, Value};

use crate::library::{summary_json, Session};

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
fn for_each_tracked(raw: &[u8], mut visit: impl FnMut(&Sample, &SensorProfile, &DevicePose)) {
    let mut tracker = StreamTracker::new();
    let mut decoder = Decoder::new();
    let mut profiles: BTreeMap<u8, SensorProfile> = BTreeMap::new();
    for frame in raw.split_inclusive(|&b| b == DELIMITER) {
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

/// Writes the CSV of `raw` to `out`: `.` decimals, no BOM, `\n` line ends, one row per
/// sample; `time_s` is the device's own clock from its first sample.
pub fn write_csv(raw: &[u8], out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "{CSV_HEADER}")?;
    let mut result = Ok(());
    for_each_tracked(raw, |sample, profile, pose| {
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
    });
    result?;
    out.flush()
}

/// The CSV of `raw`, in memory.
pub fn csv(raw: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(raw.len() * 5);
    // Writing to a Vec cannot fail.
    let _ = write_csv(raw, &mut out);
    out
}

fn info_json(info: &Info) -> Value {
    let [major, minor, patch] = info.firmware_version;
    json!({
        "device_id": info.device_id,
        "firmware_version": format!("{major}.{minor}.{patch}"),
        "profile": info.profile,
        "sample_rate_hz": info.sample_rate_hz,
        "adc_ref_mv": info.adc_ref_mv,
        "adc_bits": info.adc_bits,
        "oversampling": info.oversampling,
    })
}

/// The JSON export: the session (with notes), the devices' Info as recorded, the decoder's
/// counts, the summary recomputed from `raw`, and how it was computed.
pub fn json(session: &Session, raw: &[u8], now_us: u64) -> Value {
    let mut infos: BTreeMap<u8, Info> = BTreeMap::new();
    let mut marks = Vec::new();
    let mut decoder = Decoder::new();
    decoder.push(raw, |event| match event {
        Event::Message(Message::Info(info)) => {
            infos.insert(info.device_id, info);
        }
        Event::Message(Message::Mark(mark)) => marks.push(json!({
            "device_id": mark.device_id,
            "kind": format!("{:?}", mark.kind),
            "host_time_us": mark.host_time_us,
        })),
        _ => {}
    });
    let stats = decoder.stats();
    json!({
        "session": session.to_json(now_us, true),
        "device_info": infos.values().map(info_json).collect::<Vec<_>>(),
        "marks": marks,
        "decoder": {
            "frames_ok": stats.frames_ok,
            "crc_errors": stats.crc_errors,
            "malformed": stats.malformed,
            "bytes_discarded": stats.bytes_discarded,
            "gaps": stats.gaps,
            "samples_missing": stats.samples_missing,
            "seq_resets": stats.seq_resets,
        },
        "summary": summary_json(summarize(raw)),
        "settings": {
            "tracker": "laptrace_core::stream::StreamTracker (live tracker, default settings)",
            "core_version": env!("CARGO_PKG_VERSION"),
            "csv_columns": CSV_HEADER,
            "raw_bytes": raw.len(),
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
        let text = String::from_utf8(csv(&raw)).unwrap();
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
