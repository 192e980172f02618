//! A recording of the bridge (`.ltraw`, PROTOCOL.md frames of raw counts): one device's
//! samples, converted with its own sensor profile from its Info message.

use std::collections::BTreeMap;
use std::io::Read;

use anyhow::bail;
use laptrace_core::profile::{ImuSample, SensorProfile};
use laptrace_core::protocol::{Decoder, Event, Message, ProfileId};

use super::samples::{Origin, RecordingInfo, TimedSamples};

/// What is known of one device in a recording.
#[derive(Debug, Default)]
struct DeviceSamples {
    samples: u64,
    /// Device clock unwrapped (it wraps at 2³² µs) of its first and latest sample,
    /// microseconds.
    first_t_us: u64,
    last_t_us: u64,
    profile: Option<ProfileId>,
    lost: u64,
}

/// Reads a recording (PROTOCOL.md frames): one device's samples, converted with the
/// profile of its latest Info (the reference profile before any). With several devices,
/// `device` must say which.
pub fn read_raw(bytes: &[u8], name: &str, device: Option<u8>) -> anyhow::Result<TimedSamples> {
    let (mut samples, mut times_s) = (Vec::new(), Vec::new());
    let info = read_raw_with(bytes, name, device, |t_s, s| {
        times_s.push(t_s);
        samples.push(s);
        Ok(())
    })?;
    Ok(TimedSamples::of(samples, times_s, info))
}

/// [`read_raw`] from a reader (read in blocks, never whole), handing each of the chosen
/// device's samples and its time (seconds from its first sample) to `on_sample` instead of
/// keeping it. The chosen device is `device`, or without it the first device with samples
/// (an error at the end if another one had samples too: then `device` must say which).
pub fn read_raw_with(
    mut input: impl Read,
    name: &str,
    device: Option<u8>,
    mut on_sample: impl FnMut(f64, ImuSample) -> anyhow::Result<()>,
) -> anyhow::Result<RecordingInfo> {
    let mut decoder = Decoder::new();
    let mut profiles: BTreeMap<u8, SensorProfile> = BTreeMap::new();
    let mut devices: BTreeMap<u8, DeviceSamples> = BTreeMap::new();
    let mut chosen = device;
    // The first sample whose time is not after the previous one's: (index, its t_us).
    let mut backwards: Option<(u64, u64)> = None;
    let mut failed: Option<anyhow::Error> = None;
    let mut total_bytes = 0u64;
    let mut block = vec![0u8; 1 << 16];
    loop {
        let got = match input.read(&mut block) {
            Ok(0) => break,
            Ok(got) => got,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            Err(e) => bail!("cannot read {name}: {e}"),
        };
        total_bytes += got as u64;
        decoder.push(&block[..got], |event| match event {
            Event::Message(Message::Info(info)) => {
                profiles.insert(info.device_id, SensorProfile::from_info(&info));
                devices.entry(info.device_id).or_default().profile = Some(info.profile);
            }
            Event::Message(Message::Sample(s)) => {
                let profile = profiles.entry(s.device_id).or_default();
                let d = devices.entry(s.device_id).or_default();
                let t_us = if d.samples == 0 {
                    d.first_t_us = u64::from(s.t_us);
                    d.first_t_us
                } else {
                    d.last_t_us + u64::from(s.t_us.wrapping_sub(d.last_t_us as u32))
                };
                let previous_t_us = d.last_t_us;
                d.last_t_us = t_us;
                let index = d.samples;
                d.samples += 1;
                if *chosen.get_or_insert(s.device_id) != s.device_id || failed.is_some() {
                    return;
                }
                if index > 0 && backwards.is_none() && t_us <= previous_t_us {
                    backwards = Some((index, t_us));
                }
                let t_s = (t_us - d.first_t_us) as f64 * 1e-6;
                if let Err(e) = on_sample(t_s, profile.to_si(&s.raw)) {
                    failed = Some(e);
                }
            }
            Event::Gap {
                device_id, missing, ..
            } => devices.entry(device_id).or_default().lost += u64::from(missing),
            _ => {}
        });
        if let Some(e) = failed {
            return Err(e);
        }
    }
    let stats = decoder.stats();
    if stats.crc_errors + stats.malformed > 0 {
        eprintln!(
            "warning: {name}: {} frames with CRC errors and {} malformed blocks skipped ({} bytes)",
            stats.crc_errors, stats.malformed, stats.bytes_discarded
        );
    }
    devices.retain(|_, d| d.samples > 0);
    let listing = || {
        devices
            .iter()
            .map(|(id, d)| format!("{id} ({} samples)", d.samples))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let id = match (device, devices.len()) {
        (_, 0) => bail!(
            "{name}: no samples in {total_bytes} bytes ({} intact frames): is this a LapTrace recording (.ltraw)?",
            stats.frames_ok
        ),
        (Some(id), _) if devices.contains_key(&id) => id,
        (Some(id), _) => bail!("{name}: no samples of device {id}; the recording has devices {}", listing()),
        (None, 1) => *devices.keys().next().unwrap_or(&0),
        (None, _) => bail!(
            "{name}: the recording has several devices: {}; choose one with --device ID (each is \
             its own instrument and output file)",
            listing()
        ),
    };
    if let Some((index, t_us)) = backwards {
        bail!(
            "{name}: device {id}, sample {index}: its time stamp {t_us} µs is not after the previous one's \
             (the device restarted?)"
        );
    }
    let d = devices.remove(&id).unwrap_or_default();
    Ok(RecordingInfo {
        origin: Origin::Index,
        profile: d.profile,
        device_id: Some(id),
        samples_lost: d.lost,
    })
}
