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
//!   them back segment by segment
//!   ([`instrument::process_offline`](laptrace_core::instrument::process_offline)), writing
//!   each pose as it comes: about 49 MB peak for an hour at 1 kHz (29 MB of it the steps sorted for the
//!   median, while reading), where holding the samples, the poses and the CSV text took
//!   1.06 GB. Free mode and live instrument mode still hold the samples and poses (not the
//!   CSV text).
//!
//! | file | its one job |
//! |---|---|
//! | `mod.rs` | [`run`] (`laptrace process` end to end), [`read_input`] (for `laptrace calibrate` too), the format from the file name |
//! | `samples.rs` | what the readers give: [`TimedSamples`], [`RecordingInfo`], [`Origin`] (a sample's line or index, for messages) |
//! | `broad.rs` | the BROAD CSV reader: [`read_broad`], [`read_broad_with`], columns by header name, `FILE:LINE: column` errors |
//! | `raw.rs` | the recording reader: [`read_raw`], [`read_raw_with`], one device's samples by its own profile |
//! | `time_step.rs` | the sample period and the gaps: [`time_step`], [`step_summary`], [`GapFinder`], their report on stderr |
//! | `sample_file.rs` | the samples on disk while processing: [`SampleFile`], [`TimesReader`], [`samples_path`] |
//! | `output.rs` | the CSV rows of free and instrument mode (live or offline), the pivot calibration's report |

mod broad;
mod output;
mod raw;
mod sample_file;
mod samples;
mod time_step;

use std::fs::File;
use std::io::Read;
use std::path::Path;

use anyhow::{bail, Context as _};
use laptrace_core::free::Settings;
use laptrace_core::profile::ImuSample;

pub use broad::{read_broad, read_broad_with, BROAD_COLUMNS};
pub use output::{FREE_HEADER, INSTRUMENT_COLUMNS};
pub use raw::{read_raw, read_raw_with};
pub use sample_file::{samples_path, SampleFile, TimesReader};
pub use samples::{Origin, RecordingInfo, TimedSamples};
pub use time_step::{step_summary, time_step, GapFinder, TimeStep};

use crate::cmd::process::{InputFormat, ProcessAlgorithm, ProcessArgs};
use crate::cmd::progress;
use crate::out_file::write_atomically_with;
use output::{free_csv, instrument_csv};
use time_step::report_time;

/// Runs `laptrace process`.
///
/// The samples go to a temporary file next to the output ([`SampleFile`]) as they are
/// read, so that instrument mode's offline pass, which reads them three times
/// ([`instrument::process_offline`](laptrace_core::instrument::process_offline)), holds
/// only one segment of them; the CSV is written as the poses come. Free mode and live instrument mode read the samples back into memory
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
