//! `laptrace process`: a whole recording through the tracker, one CSV row per sample.
//!
//! Input is either a CSV in the layout of the BROAD trials (`../shared/data/broad/`, SI
//! units, plain or gzip) or a recording of the bridge (`.ltraw`, a PROTOCOL.md stream of raw
//! counts, converted with each device's own sensor profile from its Info message). Free mode
//! runs [`laptrace_core::free::process_batch`], instrument mode
//! [`laptrace_core::instrument::process_batch`]: the same code the live view and the replay
//! run, so a processed file and the browser agree.
//!
//! Why it is built the way it is:
//!
//! - **One sample period.** The batch trackers take one `dt_s` (their filters and rest
//!   detectors are tuned in seconds, not samples). We use the median step of the time
//!   stamps: it is the nominal rate even when a few samples were lost, where the mean would
//!   be pulled off by every gap. Gaps (steps over 1.5× the median, or lost sequence
//!   numbers in a recording) are reported on stderr, never silently bridged: the tracker
//!   treats the samples either side as consecutive.
//! - **Errors say where.** A malformed CSV is reported as `FILE:LINE: column NAME: …`
//!   (the line as an editor counts it, the header being line 1), so it can be fixed; a
//!   failed pivot calibration reports the tracker's own reason and what to do about it.
//!   Nothing panics on bad input.
//! - **No partial output.** The CSV is written to `OUT.tmp` as the poses come and renamed
//!   onto `OUT` (atomic on one file system) only when complete, so a failure at any point
//!   (bad input, full disk, Ctrl-C) leaves no half-written `OUT` that a later analysis
//!   could mistake for a whole one.
//! - **Bounded memory**. The samples go to a temporary file as they are read
//!   ([`SampleFile`], f64, so nothing is rounded) and instrument mode's offline pass reads
//!   them back segment by segment ([`instrument::process_offline`]), writing each pose as it
//!   comes: about 49 MB peak for an hour at 1 kHz (29 MB of it the steps sorted for the
//!   median, while reading), where holding the samples, the poses and the CSV text took
//!   1.06 GB. Free mode and live instrument mode still hold the samples and poses (not the
//!   CSV text).

use std::collections::BTreeMap;
use std::ffi::OsString;
use std::fmt::Write as _;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context as _};
use glam::DVec3;
use laptrace_core::free::{self, Algorithm, Settings};
use laptrace_core::instrument::{self, InstrumentSettings};
use laptrace_core::profile::{ImuSample, SensorProfile};
use laptrace_core::protocol::{Decoder, Event, Message, ProfileId};
use laptrace_core::Pass;

use crate::cmd::process::{InputFormat, ProcessAlgorithm, ProcessArgs, SensorKind};
use crate::cmd::progress;
use crate::out_file::write_atomically_with;

/// The output header of free mode.
pub const FREE_HEADER: &str = "time_s,quat_w,quat_x,quat_y,quat_z,pos_x_m,pos_y_m,pos_z_m";
/// The columns instrument mode adds after [`FREE_HEADER`].
pub const INSTRUMENT_COLUMNS: &str = "tip_x_m,tip_y_m,tip_z_m,depth_m";
/// The BROAD columns read; every other column is ignored.
pub const BROAD_COLUMNS: [&str; 7] = ["t_s", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z"];

/// A step this many times the median is a gap.
const GAP_FACTOR: f64 = 1.5;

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

    fn name(&self, index: usize) -> String {
        match self {
            Origin::Lines(_) => format!("line {}", self.line(index).unwrap_or(0)),
            Origin::Index => format!("sample {index}"),
        }
    }
}

/// The sample period the trackers are given and what the time stamps said about it.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeStep {
    /// The median step, seconds.
    pub median_s: f64,
    /// Smallest and largest step, seconds.
    pub min_s: f64,
    /// Largest step, seconds.
    pub max_s: f64,
    /// Steps over `GAP_FACTOR` × the median: `(index of the sample after it, step)`.
    pub gaps: Vec<(usize, f64)>,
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

/// Runs `laptrace process`.
///
/// The samples go to a temporary file next to the output ([`SampleFile`]) as they are
/// read, so that instrument mode's offline pass, which reads them three times
/// ([`instrument::process_offline`]), holds only one segment of them; the CSV is written
/// as the poses come. Free mode and live instrument mode read the samples back into memory
/// (their batch trackers take a slice).
pub fn run(args: &ProcessArgs) -> anyhow::Result<()> {
    let name = args.input.display().to_string();
    let format = match args.format {
        Some(f) => f,
        None => format_from_extension(&args.input)?,
    };
    if args.algorithm == ProcessAlgorithm::Seed && args.instrument {
        bail!("--algorithm seed has no instrument mode: leave out --instrument, or use --algorithm laptrace");
    }
    let imu_calibration = match &args.imu_calibration {
        Some(path) => Some((path, crate::cmd::calibrate::read_calibration(path)?)),
        None => None,
    };
    // Each sample corrected as it is read, so that every tracker sees calibrated samples.
    let correct = |s: ImuSample| imu_calibration.as_ref().map_or(s, |(_, cal)| cal.apply(&s));
    let file = File::open(&args.input).with_context(|| format!("cannot open {name}"))?;
    let reading = progress::bytes(
        file.metadata().map_or(0, |m| m.len()),
        &format!("reading {name}"),
    );
    let file = reading.wrap_read(file);
    let mut store = SampleFile::create(&samples_path(&args.out))?;
    let info = match format {
        InputFormat::Broad => {
            if args.device.is_some() {
                bail!("--device is for recordings (--format raw); a BROAD CSV holds one IMU");
            }
            read_broad_with(file, &name, |t_s, s| store.push(t_s, correct(s)))?
        }
        InputFormat::Raw => read_raw_with(file, &name, args.device, |t_s, s| {
            store.push(t_s, correct(s))
        })?,
    };
    store.finish()?;
    reading.finish_and_clear();
    if let Some((path, cal)) = &imu_calibration {
        crate::cmd::calibrate::check_calibration_fits(
            cal,
            path,
            info.profile,
            info.device_id,
            &name,
        )?;
    }
    let n = store.len();
    // The steps sorted for the median, then the times once more from the file for the gaps.
    let mut step = step_summary(std::mem::take(&mut store.steps_s));
    let mut gaps = GapFinder::new(step.median_s);
    store.read_with(0..n, |t_s, _| gaps.push(t_s))?;
    step.gaps = gaps.gaps;
    report_time(&name, n, store.last_time_s, &info, &step);
    let min_samples = min_samples(step.median_s);
    if n < min_samples {
        bail!(
            "{name}: {} samples ({:.2} s) are too few: the tracker needs at least {min_samples} \
             ({:.1} s of rest at the start)",
            n,
            n as f64 * step.median_s,
            Settings::default().live.initial_rest_s
        );
    }
    let imu_calibration = imu_calibration.as_ref().map(|(_, cal)| cal);
    write_atomically_with(&args.out, |w| {
        if args.instrument {
            instrument_csv(args, &mut store, &info, &step, &name, imu_calibration, w)
        } else {
            free_csv(args, &mut store, &step, w)
        }
    })?;
    eprintln!(
        "wrote {} rows ({} mode, {}) to {}",
        n,
        if args.instrument {
            "instrument"
        } else {
            "free"
        },
        args.mode,
        args.out.display()
    );
    Ok(())
}

/// Reads `input` as `format` (one device of a recording: `device`, needed when it has
/// several). What `laptrace process` and `laptrace calibrate` read.
pub fn read_input(
    input: &Path,
    format: InputFormat,
    device: Option<u8>,
) -> anyhow::Result<TimedSamples> {
    let name = input.display().to_string();
    if format == InputFormat::Broad && device.is_some() {
        bail!("--device is for recordings (--format raw); a BROAD CSV holds one IMU");
    }
    let file = File::open(input).with_context(|| format!("cannot open {name}"))?;
    let reading = progress::bytes(
        file.metadata().map_or(0, |m| m.len()),
        &format!("reading {name}"),
    );
    let mut file = reading.wrap_read(file);
    let samples = match format {
        InputFormat::Broad => read_broad(file, &name)?,
        InputFormat::Raw => {
            let mut bytes = Vec::new();
            file.read_to_end(&mut bytes)
                .with_context(|| format!("cannot read {name}"))?;
            read_raw(&bytes, &name, device)?
        }
    };
    reading.finish_and_clear();
    Ok(samples)
}

/// The format from the file name: `.csv`, `.csv.gz` → BROAD, `.ltraw` → raw.
pub fn format_from_extension(path: &Path) -> anyhow::Result<InputFormat> {
    let file = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    if file.ends_with(".csv") || file.ends_with(".csv.gz") {
        Ok(InputFormat::Broad)
    } else if file.ends_with(".ltraw") {
        Ok(InputFormat::Raw)
    } else {
        bail!(
            "{}: cannot tell the format from the name (.csv, .csv.gz or .ltraw): give --format broad or --format raw",
            path.display()
        )
    }
}

/// At least the free-mode tracker's start-up rest, and two samples (one step).
fn min_samples(dt_s: f64) -> usize {
    let rest_s = Settings::default().live.initial_rest_s;
    ((rest_s / dt_s).ceil() as usize).max(2)
}

/// Reads a BROAD-layout CSV (plain or gzip, told apart by the gzip magic bytes): the
/// columns of [`BROAD_COLUMNS`] found by their header names, every other column ignored.
/// `name` is the file's name in messages.
pub fn read_broad(input: impl Read, name: &str) -> anyhow::Result<TimedSamples> {
    let (mut samples, mut times_s) = (Vec::new(), Vec::new());
    let info = read_broad_with(input, name, |t_s, s| {
        times_s.push(t_s);
        samples.push(s);
        Ok(())
    })?;
    Ok(TimedSamples::of(samples, times_s, info))
}

/// [`read_broad`], handing each sample and its time to `on_sample` instead of keeping it.
pub fn read_broad_with(
    input: impl Read,
    name: &str,
    on_sample: impl FnMut(f64, ImuSample) -> anyhow::Result<()>,
) -> anyhow::Result<RecordingInfo> {
    let mut buffered = BufReader::with_capacity(1 << 16, input);
    let magic = buffered
        .fill_buf()
        .with_context(|| format!("cannot read {name}"))?;
    let gzip = magic.starts_with(&[0x1f, 0x8b]);
    let reader: Box<dyn BufRead> = if gzip {
        Box::new(BufReader::with_capacity(
            1 << 16,
            flate2::bufread::MultiGzDecoder::new(buffered),
        ))
    } else {
        Box::new(buffered)
    };
    parse_broad(reader, name, gzip, on_sample)
}

fn parse_broad(
    reader: impl BufRead,
    name: &str,
    gzip: bool,
    mut on_sample: impl FnMut(f64, ImuSample) -> anyhow::Result<()>,
) -> anyhow::Result<RecordingInfo> {
    let mut columns: Option<[usize; 7]> = None;
    let mut width = 0;
    let mut previous_t_s: Option<f64> = None;
    let mut runs: Vec<(usize, u64)> = Vec::new();
    let mut count = 0usize;
    let mut previous_line = 0u64;
    let mut line_no = 0u64;
    for line in reader.lines() {
        line_no += 1;
        let line = line.map_err(|e| {
            let hint = if gzip {
                " (the gzip stream is truncated or corrupt)"
            } else if e.kind() == std::io::ErrorKind::InvalidData {
                " (not UTF-8 text: is this a CSV?)"
            } else {
                ""
            };
            anyhow!("{name}:{line_no}: cannot read: {e}{hint}")
        })?;
        let line = line.strip_suffix('\r').unwrap_or(&line);
        if line.trim().is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(cols) = columns else {
            columns = Some(header_columns(&fields, name, line_no)?);
            width = fields.len();
            continue;
        };
        let mut v = [0.0f64; 7];
        for (k, &c) in cols.iter().enumerate() {
            let column = BROAD_COLUMNS[k];
            let field = fields.get(c).ok_or_else(|| {
                anyhow!(
                    "{name}:{line_no}: column {column}: missing ({} fields, the header has {width})",
                    fields.len()
                )
            })?;
            let x: f64 = field.parse().map_err(|_| {
                anyhow!("{name}:{line_no}: column {column}: `{field}` is not a number")
            })?;
            if !x.is_finite() {
                bail!("{name}:{line_no}: column {column}: `{field}` is not a finite number");
            }
            v[k] = x;
        }
        if let Some(prev) = previous_t_s {
            if v[0] <= prev {
                bail!(
                    "{name}:{line_no}: column t_s: time {} s is not after the previous row's {prev} s \
                     (the rows must be in time order, without repeats)",
                    v[0]
                );
            }
        }
        previous_t_s = Some(v[0]);
        if count == 0 || line_no != previous_line + 1 {
            runs.push((count, line_no));
        }
        previous_line = line_no;
        count += 1;
        on_sample(
            v[0],
            ImuSample {
                gyr_rad_s: DVec3::new(v[1], v[2], v[3]),
                acc_m_s2: DVec3::new(v[4], v[5], v[6]),
            },
        )?;
    }
    if columns.is_none() {
        bail!(
            "{name}: empty file: expected a header line naming {}",
            BROAD_COLUMNS.join(",")
        );
    }
    Ok(RecordingInfo {
        origin: Origin::Lines(runs),
        profile: None,
        device_id: None,
        samples_lost: 0,
    })
}

/// Where each of [`BROAD_COLUMNS`] is in the header.
fn header_columns(fields: &[&str], name: &str, line_no: u64) -> anyhow::Result<[usize; 7]> {
    let mut cols = [0usize; 7];
    for (k, column) in BROAD_COLUMNS.iter().enumerate() {
        let found: Vec<usize> = fields
            .iter()
            .enumerate()
            .filter(|(_, f)| f.trim_start_matches('\u{feff}') == *column)
            .map(|(i, _)| i)
            .collect();
        match found.as_slice() {
            [i] => cols[k] = *i,
            [] => bail!(
                "{name}:{line_no}: column {column}: not in the header (need {}; the header has {})",
                BROAD_COLUMNS.join(","),
                fields.join(",")
            ),
            _ => bail!(
                "{name}:{line_no}: column {column}: appears {} times in the header",
                found.len()
            ),
        }
    }
    Ok(cols)
}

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

impl TimedSamples {
    fn of(samples: Vec<ImuSample>, times_s: Vec<f64>, info: RecordingInfo) -> Self {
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

/// The median step of `times_s` and the gaps.
pub fn time_step(times_s: &[f64]) -> TimeStep {
    let mut step = step_summary(times_s.windows(2).map(|w| w[1] - w[0]).collect());
    let mut gaps = GapFinder::new(step.median_s);
    for &t_s in times_s {
        gaps.push(t_s);
    }
    step.gaps = gaps.gaps;
    step
}

/// [`TimeStep`] without its gaps, from the steps between consecutive samples (sorted here,
/// in place; a caller that cannot keep the times finds the gaps with a [`GapFinder`]).
pub fn step_summary(mut steps_s: Vec<f64>) -> TimeStep {
    let mut step = TimeStep {
        median_s: f64::NAN,
        min_s: f64::NAN,
        max_s: f64::NAN,
        gaps: Vec::new(),
    };
    if !steps_s.is_empty() {
        steps_s.sort_by(f64::total_cmp);
        step.median_s = steps_s[steps_s.len() / 2];
        step.min_s = steps_s[0];
        step.max_s = steps_s[steps_s.len() - 1];
    }
    step
}

/// The gaps of [`TimeStep`], from the times one at a time.
#[derive(Debug, Clone, PartialEq)]
pub struct GapFinder {
    median_s: f64,
    previous_t_s: Option<f64>,
    next: usize,
    /// `(index of the sample after the gap, step)`.
    pub gaps: Vec<(usize, f64)>,
}

impl GapFinder {
    /// Gaps are steps over `GAP_FACTOR` × `median_s`.
    pub fn new(median_s: f64) -> Self {
        Self {
            median_s,
            previous_t_s: None,
            next: 0,
            gaps: Vec::new(),
        }
    }

    /// The next sample's time.
    pub fn push(&mut self, t_s: f64) {
        if let Some(p) = self.previous_t_s {
            let step = t_s - p;
            if step > GAP_FACTOR * self.median_s {
                self.gaps.push((self.next, step));
            }
        }
        self.previous_t_s = Some(t_s);
        self.next += 1;
    }
}

/// Says on stderr what rate the trackers assume and where the time stamps disagree.
fn report_time(name: &str, n: usize, last_time_s: f64, info: &RecordingInfo, step: &TimeStep) {
    if n < 2 {
        return;
    }
    eprintln!(
        "{name}: {} samples over {:.3} s; sample period {:.6} s (median step; {:.1} Hz), steps {:.6}-{:.6} s",
        n,
        last_time_s,
        step.median_s,
        1.0 / step.median_s,
        step.min_s,
        step.max_s
    );
    if !step.gaps.is_empty() {
        let (i, worst) = step
            .gaps
            .iter()
            .copied()
            .fold((0, 0.0), |a, g| if g.1 > a.1 { g } else { a });
        eprintln!(
            "warning: {name}: {} gaps in the time stamps (steps over {GAP_FACTOR}× the median), the \
             largest {worst:.6} s before {}; the tracker treats the samples either side as consecutive",
            step.gaps.len(),
            info.origin.name(i)
        );
    }
    if info.samples_lost > 0 {
        eprintln!(
            "warning: {name}: {} samples lost (sequence gaps in the recording)",
            info.samples_lost
        );
    }
}

/// Bytes of one sample in a [`SampleFile`]: its time, then gyro and accelerometer xyz,
/// f64 little-endian.
const RECORD_BYTES: usize = 7 * 8;

/// A recording's samples and times in a temporary file, in full f64 precision (so what is
/// read back is bit-identical to what was read), for the sweeps of the offline pass
/// without the recording in memory (48 + 8 bytes a sample: 200 MB an hour at 1 kHz, on
/// disk; the page cache may hold it, but that is not the process's memory and the system
/// can drop it).
///
/// The file is `OUT.samples.tmp` beside the output (the output's folder is writable, and
/// a temporary folder may be a RAM disk). It is removed as soon as it is open on Unix (it
/// then vanishes with the process whatever happens), else when this is dropped.
#[derive(Debug)]
pub struct SampleFile {
    file: File,
    path: PathBuf,
    removed: bool,
    writer: Option<BufWriter<File>>,
    len: usize,
    /// Steps between consecutive times, seconds (for [`step_summary`]; taken out
    /// once reading is done).
    pub steps_s: Vec<f64>,
    /// The latest time, seconds.
    pub last_time_s: f64,
    /// Bytes of one read, reused.
    bytes: Vec<u8>,
}

impl SampleFile {
    /// An empty file at `path` (replacing one left there).
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .with_context(|| {
                format!(
                    "cannot create {} (the samples, while processing)",
                    path.display()
                )
            })?;
        let removed = cfg!(unix) && std::fs::remove_file(path).is_ok();
        let writer = file
            .try_clone()
            .with_context(|| format!("cannot write {}", path.display()))?;
        Ok(Self {
            file,
            path: path.to_owned(),
            removed,
            writer: Some(BufWriter::with_capacity(1 << 16, writer)),
            len: 0,
            steps_s: Vec::new(),
            last_time_s: f64::NAN,
            bytes: Vec::new(),
        })
    }

    /// Appends a sample.
    pub fn push(&mut self, t_s: f64, s: ImuSample) -> anyhow::Result<()> {
        let w = self.writer.as_mut().ok_or_else(|| {
            anyhow!(
                "internal error: {} is already complete",
                self.path.display()
            )
        })?;
        let mut record = [0u8; RECORD_BYTES];
        let values = [
            t_s,
            s.gyr_rad_s.x,
            s.gyr_rad_s.y,
            s.gyr_rad_s.z,
            s.acc_m_s2.x,
            s.acc_m_s2.y,
            s.acc_m_s2.z,
        ];
        for (chunk, v) in record.chunks_exact_mut(8).zip(values) {
            chunk.copy_from_slice(&v.to_le_bytes());
        }
        w.write_all(&record)
            .with_context(|| format!("cannot write {}", self.path.display()))?;
        if self.len > 0 {
            self.steps_s.push(t_s - self.last_time_s);
        }
        self.last_time_s = t_s;
        self.len += 1;
        Ok(())
    }

    /// Ends the writing: what was pushed can now be read.
    pub fn finish(&mut self) -> anyhow::Result<()> {
        if let Some(w) = self.writer.take() {
            w.into_inner()
                .map_err(|e| e.into_error())
                .with_context(|| format!("cannot write {}", self.path.display()))?;
        }
        Ok(())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Calls `on_record(t_s, sample)` for the samples of `range`, in order.
    pub fn read_with(
        &mut self,
        range: std::ops::Range<usize>,
        on_record: impl FnMut(f64, ImuSample),
    ) -> anyhow::Result<()> {
        if range.end > self.len || self.writer.is_some() {
            bail!(
                "internal error: samples {range:?} of {} not readable",
                self.len
            );
        }
        read_records(
            &mut self.file,
            &self.path,
            range,
            &mut self.bytes,
            on_record,
        )
    }

    /// A second reader of the times alone, in blocks (the CSV's `time_s` while the offline
    /// pass reads the samples).
    pub fn times_reader(&self) -> anyhow::Result<TimesReader> {
        Ok(TimesReader {
            file: self
                .file
                .try_clone()
                .with_context(|| format!("cannot read {}", self.path.display()))?,
            path: self.path.clone(),
            len: self.len,
            first: 0,
            times_s: Vec::new(),
            bytes: Vec::new(),
        })
    }

    /// Everything, in memory (for the trackers that take a slice).
    pub fn read_all(&mut self) -> anyhow::Result<(Vec<ImuSample>, Vec<f64>)> {
        let (mut samples, mut times_s) =
            (Vec::with_capacity(self.len), Vec::with_capacity(self.len));
        self.read_with(0..self.len, |t, s| {
            times_s.push(t);
            samples.push(s);
        })?;
        Ok((samples, times_s))
    }
}

/// Records `range` of `file`, read in blocks (the range may be a whole recording).
fn read_records(
    file: &mut File,
    path: &Path,
    range: std::ops::Range<usize>,
    bytes: &mut Vec<u8>,
    mut on_record: impl FnMut(f64, ImuSample),
) -> anyhow::Result<()> {
    use std::io::{Seek as _, SeekFrom};
    const BLOCK: usize = 4096;
    let context = || {
        format!(
            "cannot read {} (the samples, while processing)",
            path.display()
        )
    };
    let mut start = range.start;
    while start < range.end {
        let end = (start + BLOCK).min(range.end);
        bytes.resize((end - start) * RECORD_BYTES, 0);
        // Cloned handles share one offset: seek before every read.
        file.seek(SeekFrom::Start((start * RECORD_BYTES) as u64))
            .with_context(context)?;
        file.read_exact(bytes).with_context(context)?;
        for record in bytes.chunks_exact(RECORD_BYTES) {
            let v = |i: usize| {
                let mut b = [0u8; 8];
                b.copy_from_slice(&record[8 * i..8 * i + 8]);
                f64::from_le_bytes(b)
            };
            on_record(
                v(0),
                ImuSample {
                    gyr_rad_s: DVec3::new(v(1), v(2), v(3)),
                    acc_m_s2: DVec3::new(v(4), v(5), v(6)),
                },
            );
        }
        start = end;
    }
    Ok(())
}

/// The times of a [`SampleFile`], read a block at a time.
#[derive(Debug)]
pub struct TimesReader {
    file: File,
    path: PathBuf,
    len: usize,
    /// Index of `times_s[0]`.
    first: usize,
    times_s: Vec<f64>,
    bytes: Vec<u8>,
}

impl TimesReader {
    /// The time of sample `index`, seconds (cheap when the indices come in order).
    pub fn time_of(&mut self, index: usize) -> anyhow::Result<f64> {
        if !(self.first..self.first + self.times_s.len()).contains(&index) {
            if index >= self.len {
                bail!("internal error: the time of sample {index} of {}", self.len);
            }
            self.first = index;
            self.times_s.clear();
            let end = (index + 4096).min(self.len);
            let times_s = &mut self.times_s;
            read_records(
                &mut self.file,
                &self.path,
                index..end,
                &mut self.bytes,
                |t, _| times_s.push(t),
            )?;
        }
        Ok(self.times_s[index - self.first])
    }
}

impl Drop for SampleFile {
    fn drop(&mut self) {
        if !self.removed {
            self.writer = None;
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

impl instrument::SampleSource for SampleFile {
    type Error = anyhow::Error;

    fn len(&self) -> usize {
        self.len
    }

    fn read(
        &mut self,
        range: std::ops::Range<usize>,
        out: &mut Vec<ImuSample>,
    ) -> anyhow::Result<()> {
        out.clear();
        self.read_with(range, |_, s| out.push(s))
    }
}

/// Where `laptrace process` keeps the samples while it works: `OUT.samples.tmp`.
pub fn samples_path(out: &Path) -> PathBuf {
    let mut name: OsString = out.file_name().map(OsString::from).unwrap_or_default();
    name.push(".samples.tmp");
    out.with_file_name(name)
}

fn free_csv(
    args: &ProcessArgs,
    store: &mut SampleFile,
    step: &TimeStep,
    w: &mut dyn Write,
) -> anyhow::Result<()> {
    let algorithm = match args.algorithm {
        ProcessAlgorithm::Laptrace => Algorithm::LapTrace,
        ProcessAlgorithm::Seed => Algorithm::Seed,
    };
    let (samples, times_s) = store.read_all()?;
    let tracking = progress::spinner(&format!("tracking {} samples (free mode)", samples.len()));
    let out = free::process_batch(
        &samples,
        step.median_s,
        args.mode,
        algorithm,
        &Settings::default(),
    );
    tracking.finish_and_clear();
    drop(samples);
    let mut row = String::with_capacity(200);
    writeln!(w, "{FREE_HEADER}")?;
    for (t_s, o) in times_s.iter().zip(&out) {
        row.clear();
        pose_columns(&mut row, *t_s, o.world_from_sensor, o.position_m);
        row.push('\n');
        w.write_all(row.as_bytes())?;
    }
    Ok(())
}

/// One instrument-mode CSV row.
fn instrument_row(row: &mut String, t_s: f64, p: &instrument::InstrumentPose) {
    row.clear();
    pose_columns(row, t_s, p.world_from_sensor, p.sensor_position_m);
    let _ = writeln!(
        row,
        ",{:.6},{:.6},{:.6},{:.6}",
        p.tip_m.x, p.tip_m.y, p.tip_m.z, p.depth_m
    );
}

fn instrument_csv(
    args: &ProcessArgs,
    store: &mut SampleFile,
    info: &RecordingInfo,
    step: &TimeStep,
    name: &str,
    imu_calibration: Option<&laptrace_core::calibration::ImuCalibration>,
    w: &mut dyn Write,
) -> anyhow::Result<()> {
    let (Some(axis), Some(sensor_to_tip_m)) = (args.shaft_axis, args.sensor_to_tip_m) else {
        bail!("--instrument needs --shaft-axis AXIS and --sensor-to-tip-m L");
    };
    let profile = match args.sensor {
        Some(SensorKind::Analog) => ProfileId::SeedAnalog,
        Some(SensorKind::Mpu6050) => ProfileId::Mpu6050,
        None => info.profile.unwrap_or(ProfileId::SeedAnalog),
    };
    let mut settings = InstrumentSettings::new(axis, sensor_to_tip_m, profile);
    if let Some(cal) = imu_calibration {
        // The samples are corrected: the filter's scale and misalignment priors shrink.
        settings = settings.with_imu_calibration(cal);
    }
    // Core's message says what to change; on the command line, which flag that is.
    let explain = |e: instrument::CalibrationError| {
        let at = match &e {
            instrument::CalibrationError::NonFiniteSample { index } => {
                format!(" ({})", info.origin.name(*index))
            }
            instrument::CalibrationError::Failed(
                instrument::CalibrationErrorKind::ShaftAxisMismatch {
                    suggested: Some(axis),
                    ..
                },
            ) => format!(" (use --shaft-axis {axis})"),
            _ => String::new(),
        };
        anyhow!("{name}: instrument mode: {e}{at}")
    };
    let header = format!("{FREE_HEADER},{INSTRUMENT_COLUMNS}");
    let mut row = String::with_capacity(250);
    let n = store.len();
    let calibration = match args.mode {
        Pass::Live => {
            let (samples, times_s) = store.read_all()?;
            let tracking =
                progress::spinner(&format!("tracking {n} samples (instrument mode, live)"));
            let out = instrument::process_batch(&samples, step.median_s, &settings, Pass::Live)
                .map_err(explain)?;
            tracking.finish_and_clear();
            drop(samples);
            if out.samples.len() != n {
                bail!(
                    "internal error: {} poses for {n} samples",
                    out.samples.len()
                );
            }
            writeln!(w, "{header}")?;
            for (t_s, p) in times_s.iter().zip(&out.samples) {
                instrument_row(&mut row, *t_s, p);
                w.write_all(row.as_bytes())?;
            }
            out.calibration
        }
        Pass::Offline => {
            // The poses come in order, the times from the file in blocks beside them.
            let mut times = store.times_reader()?;
            writeln!(w, "{header}")?;
            // The offline pass reads the samples three times (forward, backward, forward).
            let tracking = progress::items(
                3 * n as u64,
                "tracking (instrument mode, offline: 3 sweeps)",
                "samples",
            );
            let mut source = progress::Ticking::new(store, tracking.clone());
            let calibration = instrument::process_offline(
                &mut source,
                step.median_s,
                &settings,
                instrument::default_segment_samples(n, step.median_s),
                |p| {
                    let t_s = times.time_of(p.index as usize)?;
                    instrument_row(&mut row, t_s, &p);
                    w.write_all(row.as_bytes())?;
                    Ok(())
                },
            )
            .map_err(|e| match e {
                instrument::StreamError::Tracker(e) => explain(e),
                instrument::StreamError::Io(e) => e,
            })?;
            tracking.finish_and_clear();
            calibration
        }
    };
    let c = &calibration;
    eprintln!(
        "pivot calibration: sensor to pivot {:.1} ± {:.1} mm, depth {:.1} mm, shaft {:.1}° off axis {}, \
         mean NIS {:.2}, {:.0}° of pivoting over {:.1} s (ended at {:.1} s)",
        c.sensor_to_pivot_m * 1e3,
        c.sensor_to_pivot_sigma_m * 1e3,
        c.depth_m * 1e3,
        c.shaft_misalignment_rad.to_degrees(),
        c.shaft_axis,
        c.mean_nis,
        c.pivoting_rad.to_degrees(),
        c.duration_s,
        c.ended_at_s
    );
    Ok(())
}

/// `time_s` (µs), the quaternion (1e-9, far below any tracker's error) and a position (µm).
fn pose_columns(csv: &mut String, t_s: f64, q: glam::DQuat, p_m: DVec3) {
    // Scalar first, w ≥ 0 (q and −q are the same rotation).
    let q = if q.w < 0.0 { -q } else { q };
    let _ = write!(
        csv,
        "{t_s:.6},{:.9},{:.9},{:.9},{:.9},{:.6},{:.6},{:.6}",
        q.w, q.x, q.y, q.z, p_m.x, p_m.y, p_m.z
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn header_by_name_and_errors_name_line_and_column() {
        let csv = "x,acc_x,acc_y,acc_z,t_s,gyr_x,gyr_y,gyr_z\n\
                   9,0,0,9.8,0.000,0,0,0\n\
                   9,0,0,9.8,0.010,0.1,0,0\n";
        let rec = read_broad(csv.as_bytes(), "a.csv").unwrap();
        assert_eq!(rec.samples.len(), 2);
        assert_eq!(rec.samples[1].gyr_rad_s.x, 0.1);
        assert_eq!(rec.samples[0].acc_m_s2.z, 9.8);
        assert_eq!(rec.times_s, vec![0.0, 0.01]);

        let bad =
            "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0,0,0,0,0,0,9.8\n0.01,0,0,0,0,abc,9.8\n";
        let e = read_broad(bad.as_bytes(), "t.csv").unwrap_err().to_string();
        assert_eq!(e, "t.csv:3: column acc_y: `abc` is not a number");

        let back =
            "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0.02,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n";
        let e = read_broad(back.as_bytes(), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("t.csv:3: column t_s:"), "{e}");

        let missing = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_z\n";
        let e = read_broad(missing.as_bytes(), "t.csv")
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("t.csv:1: column acc_y: not in the header"),
            "{e}"
        );
    }

    #[test]
    fn median_step_and_gaps() {
        let t = [0.0, 0.01, 0.02, 0.05, 0.06, 0.07];
        let s = time_step(&t);
        assert!((s.median_s - 0.01).abs() < 1e-12);
        assert_eq!(s.gaps.len(), 1);
        assert_eq!(s.gaps[0].0, 3);
    }

    #[test]
    fn lines_of_samples_after_blank_lines() {
        let csv = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n0,0,0,0,0,0,9.8\n\n\n0.01,0,0,0,0,0,9.8\n0.02,0,0,0,0,0,9.8\n";
        let rec = read_broad(csv.as_bytes(), "a.csv").unwrap();
        let lines: Vec<Option<u64>> = (0..3).map(|i| rec.origin.line(i)).collect();
        assert_eq!(lines, vec![Some(2), Some(5), Some(6)]);
        assert_eq!(rec.origin.name(2), "line 6");
    }

    #[test]
    fn sample_file_gives_back_what_was_pushed_and_leaves_nothing() {
        let dir = std::env::temp_dir().join(format!("laptrace-samplefile-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("out.csv.samples.tmp");
        let sample = |i: usize| ImuSample {
            gyr_rad_s: DVec3::new(i as f64 * 0.1, -1.0 / 3.0, 1e-300),
            acc_m_s2: DVec3::new(9.81, i as f64, std::f64::consts::PI),
        };
        let n = 10_000;
        {
            let mut f = SampleFile::create(&path).unwrap();
            for i in 0..n {
                f.push(i as f64 * 1e-3, sample(i)).unwrap();
            }
            f.finish().unwrap();
            assert_eq!(f.len(), n);
            assert_eq!(f.steps_s.len(), n - 1);
            let mut times = f.times_reader().unwrap();
            let mut out = Vec::new();
            use laptrace_core::instrument::SampleSource as _;
            f.read(5000..9000, &mut out).unwrap();
            assert_eq!(out.len(), 4000);
            assert!(out.iter().enumerate().all(|(k, s)| *s == sample(5000 + k)));
            // The times reader seeks for itself, whatever the other handle read last.
            assert_eq!(times.time_of(4097).unwrap(), 4097.0 * 1e-3);
            f.read(0..3, &mut out).unwrap();
            assert_eq!(times.time_of(4098).unwrap(), 4098.0 * 1e-3);
            assert_eq!(out, vec![sample(0), sample(1), sample(2)]);
            assert!(f.read(n - 1..n + 1, &mut out).is_err());
        }
        assert!(!path.exists());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
