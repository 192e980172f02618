//! `laptrace calibrate`: a recording of the multi-position IMU calibration procedure
//! ([`laptrace_core::calibration`]: Tedaldi, Pretto and Menegatti, ICRA 2014) in, the
//! device's calibration out as JSON, for `laptrace process --imu-calibration`.
//!
//! The input is read as `laptrace process` reads it ([`crate::tracking::process::read_input`]); the
//! sample period is the median step of the time stamps. The JSON is written to `OUT.tmp` and
//! renamed, so a failure leaves no partial file.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context as _};
use clap::Args;
use laptrace_core::calibration::{
    self, DeviceIdentity, ImuCalibration, ImuCalibrationSettings, FORMAT_VERSION,
};
use laptrace_core::protocol::ProfileId;

use crate::cmd::process::InputFormat;
use crate::out_file::write_atomically;
use crate::tracking::process::{format_from_extension, read_input, time_step};

/// Options of `laptrace calibrate`.
#[derive(Debug, Clone, Args)]
#[command(after_help = "\
The procedure: put the sensor down on a table and leave it alone for the first 10 s
(--initial-still-s); then pick it up and hold it still in at least 12 orientations spread
over the sphere (each sensor axis pointing up and down at least once), 2-4 s each, turning
it smoothly (1-3 s) between them. Record it with `laptrace serve --data-dir`.

Prints the residuals and the number of poses on stderr; writes the calibration as JSON to
--out (via OUT.tmp, renamed when complete), or to standard output without --out.")]
pub struct CalibrateArgs {
    /// The recording of the procedure (`.ltraw`), or a BROAD-layout CSV in SI units.
    #[arg(value_name = "RECORDING")]
    pub input: PathBuf,

    /// In a recording with several devices, the one to calibrate (its device id).
    #[arg(long, value_name = "ID")]
    pub device: Option<u8>,

    /// Input format [default: from the extension: .csv/.csv.gz → broad, .ltraw → raw].
    #[arg(long, value_enum)]
    pub format: Option<InputFormat>,

    /// Write the calibration here (JSON) [default: standard output].
    #[arg(long, value_name = "CAL.json")]
    pub out: Option<PathBuf>,

    /// Free text stored with the calibration (which instrument, board serial, date).
    #[arg(long, value_name = "TEXT", default_value = "")]
    pub label: String,

    /// Local gravity, m/s² [default: standard gravity, 9.80665].
    #[arg(long, value_name = "G")]
    pub gravity_m_s2: Option<f64>,

    /// Length of the initial still period, seconds [default: 10].
    #[arg(long, value_name = "S")]
    pub initial_still_s: Option<f64>,
}

/// Runs `laptrace calibrate`.
pub fn run(args: &CalibrateArgs) -> anyhow::Result<()> {
    let name = args.input.display().to_string();
    let format = match args.format {
        Some(f) => f,
        None => format_from_extension(&args.input)?,
    };
    let rec = read_input(&args.input, format, args.device)?;
    let step = time_step(&rec.times_s);
    if !(step.median_s.is_finite() && step.median_s > 0.0) {
        bail!("{name}: fewer than two samples: record the whole procedure");
    }
    if !step.gaps.is_empty() || rec.samples_lost > 0 {
        eprintln!(
            "warning: {name}: {} gaps in the time stamps and {} samples lost: a gap inside a turn \
             shows as a gyro residual",
            step.gaps.len(),
            rec.samples_lost
        );
    }
    let mut settings = ImuCalibrationSettings::default();
    if let Some(g) = args.gravity_m_s2 {
        settings.gravity_m_s2 = g;
    }
    if let Some(s) = args.initial_still_s {
        settings.initial_still_s = s;
    }
    let device = DeviceIdentity {
        profile: rec.profile.unwrap_or(ProfileId::Unknown),
        device_id: rec.device_id,
        label: args.label.clone(),
    };
    let fitting =
        crate::cmd::progress::spinner(&format!("calibrating from {} samples", rec.samples.len()));
    let cal = calibration::calibrate(&rec.samples, step.median_s, &settings, device)
        .map_err(|e| anyhow!("{name}: IMU calibration: {e}"))?;
    fitting.finish_and_clear();
    let r = &cal.residuals;
    eprintln!(
        "{name}: {} still poses ({} distinct orientations, detector threshold {}× the initial \
         variance); accelerometer residual {:.4} m/s² RMS (max {:.4}), gyro residual {:.3}° RMS \
         (max {:.3}°)",
        cal.poses_used,
        cal.distinct_orientations,
        cal.threshold_multiplier,
        r.acc_rms_m_s2,
        r.acc_max_m_s2,
        r.gyr_rms_rad.to_degrees(),
        r.gyr_max_rad.to_degrees()
    );
    let a = &cal.accelerometer;
    let g = &cal.gyroscope;
    eprintln!(
        "accelerometer: scale {:.4} {:.4} {:.4}, bias {:+.4} {:+.4} {:+.4} m/s²; gyro: scale {:.4} \
         {:.4} {:.4}, bias {:+.3} {:+.3} {:+.3} °/s",
        a.scale[0],
        a.scale[1],
        a.scale[2],
        -a.bias_m_s2[0],
        -a.bias_m_s2[1],
        -a.bias_m_s2[2],
        g.scale[0],
        g.scale[1],
        g.scale[2],
        -g.bias_rad_s[0].to_degrees(),
        -g.bias_rad_s[1].to_degrees(),
        -g.bias_rad_s[2].to_degrees()
    );
    let mut json = serde_json::to_string_pretty(&cal).context("cannot encode the calibration")?;
    json.push('\n');
    match &args.out {
        Some(out) => {
            write_atomically(out, json.as_bytes())?;
            eprintln!("wrote {}", out.display());
        }
        None => print!("{json}"),
    }
    Ok(())
}

/// Reads a calibration file of `laptrace calibrate`.
pub fn read_calibration(path: &Path) -> anyhow::Result<ImuCalibration> {
    let name = path.display();
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {name}"))?;
    let version = serde_json::from_str::<serde_json::Value>(&text)
        .with_context(|| format!("{name}: not JSON"))?
        .get("format_version")
        .and_then(serde_json::Value::as_u64);
    if version != Some(u64::from(FORMAT_VERSION)) {
        bail!(
            "{name}: calibration format version {version:?}, this build reads {FORMAT_VERSION}: \
             calibrate again with this build (`laptrace calibrate`)"
        );
    }
    serde_json::from_str(&text)
        .with_context(|| format!("{name}: not a calibration of `laptrace calibrate`"))
}

/// Refuses a calibration made for another sensor profile than the recording's; warns when
/// it was made for another device id.
pub fn check_calibration_fits(
    cal: &ImuCalibration,
    cal_path: &Path,
    profile: Option<ProfileId>,
    device_id: Option<u8>,
    name: &str,
) -> anyhow::Result<()> {
    let profile = profile.unwrap_or(ProfileId::Unknown);
    if cal.device.profile != profile {
        bail!(
            "{}: the calibration was made for a {:?} sensor, but {name} holds {:?} samples: use \
             the calibration of this device (or calibrate it: `laptrace calibrate`)",
            cal_path.display(),
            cal.device.profile,
            profile
        );
    }
    if let (Some(made_for), Some(here)) = (cal.device.device_id, device_id) {
        if made_for != here {
            eprintln!(
                "warning: {}: made for device {made_for}, applied to device {here} of {name}",
                cal_path.display()
            );
        }
    }
    Ok(())
}
