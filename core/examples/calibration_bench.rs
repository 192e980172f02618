//! Instrument-mode tracking with and without the multi-position IMU calibration
//! (`laptrace_core::calibration`), on the simulator, for both sensors: each seed's device
//! does the hand-held calibration procedure (`sim::CalibrationProcedure`), the fit is made,
//! then the same device's 5-minute task is tracked with every sample corrected and the
//! filter's priors shrunk (`SensorNoise::calibrated`), against the uncorrected samples with
//! the default priors. Prints a markdown table (mean and worst over the seeds).
//!
//! ```sh
//! cargo run --release -p laptrace-core --example calibration_bench [-- SEEDS [FIRST_SEED [MODEL]]]
//! cargo run --release -p laptrace-core --example calibration_bench -- 32 1000 wide   # held-out, datasheet-wide
//! ```
//!
//! `MODEL`: `today` (the simulator's default error model) or `wide` (every error term uniform
//! over its datasheet range, `instrument::bench::ErrorModel::DatasheetWide`). A run that fails
//! (calibration refused, or tracking refused to start) is listed and counted, never averaged.

// A program, not the library: it reads its arguments, files and clocks (core/clippy.toml
// keeps those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use laptrace_core::calibration::{calibrate, DeviceIdentity, ImuCalibrationSettings};
use laptrace_core::instrument::bench::{
    score, settings_for, sim_config_with, simulate, BenchCase, ErrorModel, TipErrors,
};
use laptrace_core::instrument::process_batch;
use laptrace_core::profile::{ImuSample, SensorProfile};
use laptrace_core::sim::{AnalogReads, CalibrationProcedure, ProcedureSettings, SensorModel};
use laptrace_core::Pass;

#[path = "common/parallel.rs"]
mod parallel;
use parallel::{default_threads, parallel};

#[derive(Debug, Clone, Copy)]
struct SeedResult {
    sensor: SensorModel,
    seed: u64,
    /// [uncalibrated, calibrated] × [offline, live]; `None`: tracking failed.
    runs: [[Option<TipErrors>; 2]; 2],
    acc_residual_m_s2: f64,
    gyr_residual_deg: f64,
}

fn one(sensor: SensorModel, seed: u64, model: ErrorModel) -> Result<SeedResult, String> {
    let case = BenchCase {
        sensor,
        analog_reads: AnalogReads::Firmware,
        rate_hz: 1000.0,
        task_s: 300.0,
        seed,
    };
    let config = sim_config_with(&case, model);
    let mut procedure = CalibrationProcedure::new(&config, &ProcedureSettings::default());
    let info = procedure.info();
    let profile = SensorProfile::from_info(&info);
    let dt_s = 1.0 / f64::from(info.sample_rate_hz);
    let samples: Vec<ImuSample> = (0..procedure.periods())
        .map(|_| profile.to_si(&procedure.next_sample().raw))
        .collect();
    let device = DeviceIdentity {
        profile: info.profile,
        device_id: Some(info.device_id),
        label: format!("simulated seed {seed}"),
    };
    let cal = calibrate(&samples, dt_s, &ImuCalibrationSettings::default(), device)
        .map_err(|e| format!("{sensor:?} seed {seed}: calibration failed: {e}"))?;
    let rec = simulate(&config);
    let settings = settings_for(&case, rec.sensor_to_tip_m);
    let corrected: Vec<ImuSample> = rec.samples.iter().map(|s| cal.apply(s)).collect();
    let cal_settings = settings.with_imu_calibration(&cal);
    let mut runs = [[None; 2]; 2];
    for (c, (samples, settings)) in [(&rec.samples, &settings), (&corrected, &cal_settings)]
        .into_iter()
        .enumerate()
    {
        for (m, mode) in [Pass::Offline, Pass::Live].into_iter().enumerate() {
            runs[c][m] = process_batch(samples, rec.dt_s, settings, mode)
                .ok()
                .map(|o| score(&o.samples, &rec));
        }
    }
    Ok(SeedResult {
        sensor,
        seed,
        runs,
        acc_residual_m_s2: cal.residuals.acc_rms_m_s2,
        gyr_residual_deg: cal.residuals.gyr_rms_rad.to_degrees(),
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let seeds: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(16);
    let first: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3000);
    let model = match args.get(3).map(String::as_str) {
        None | Some("today") => ErrorModel::Today,
        Some("wide") => ErrorModel::DatasheetWide,
        Some(other) => {
            eprintln!("unknown error model {other:?}: use today or wide");
            std::process::exit(2);
        }
    };
    let jobs: Vec<(SensorModel, u64)> = [SensorModel::SeedAnalog, SensorModel::Mpu6050]
        .into_iter()
        .flat_map(|s| (first..first + seeds).map(move |seed| (s, seed)))
        .collect();
    let results = parallel(&jobs, default_threads(4), |&(sensor, seed)| {
        let r = one(sensor, seed, model);
        if let Err(e) = &r {
            eprintln!("{e}");
        }
        r
    });
    let ok: Vec<SeedResult> = results
        .iter()
        .filter_map(|r| r.as_ref().ok().copied())
        .collect();
    println!(
        "Instrument mode, 5-min peg transfer at 1 kHz, seeds {first}..{}, error model {model:?}: uncalibrated vs IMU-calibrated (samples corrected, priors shrunk). Mean / worst over the runs that tracked (the 'tracking ok' column counts the others); mm, path length error in %.\n",
        first + seeds - 1
    );
    println!("| sensor | mode | input | calibrations ok | tracking ok | tip RMSE mean / worst | depth RMSE mean / worst | path err mean / worst |abs| |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for sensor in [SensorModel::SeedAnalog, SensorModel::Mpu6050] {
        let rows: Vec<&SeedResult> = ok.iter().filter(|r| r.sensor == sensor).collect();
        let cal_fail = results
            .iter()
            .filter(|r| matches!(r, Err(e) if e.starts_with(&format!("{sensor:?} "))))
            .count();
        for (m, mode) in ["offline", "live"].into_iter().enumerate() {
            for (c, label) in ["uncalibrated", "calibrated"].into_iter().enumerate() {
                let runs: Vec<TipErrors> = rows.iter().filter_map(|r| r.runs[c][m]).collect();
                let stat = |f: &dyn Fn(&TipErrors) -> f64| {
                    let v: Vec<f64> = runs.iter().map(f).collect();
                    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
                    let worst = v.iter().copied().fold(0.0, f64::max);
                    (mean, worst)
                };
                let tip = stat(&|e| e.tip_rmse_m * 1e3);
                let depth = stat(&|e| e.depth_rmse_m * 1e3);
                let path = stat(&|e| e.path_length_error.abs() * 100.0);
                println!(
                    "| {sensor:?} | {mode} | {label} | {}/{} | {}/{} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} |",
                    rows.len(),
                    rows.len() + cal_fail,
                    runs.len(),
                    rows.len(),
                    tip.0,
                    tip.1,
                    depth.0,
                    depth.1,
                    path.0,
                    path.1
                );
            }
        }
    }
    println!(
        "\nPer seed (offline tip RMSE mm, uncalibrated → calibrated; calibration residuals):\n"
    );
    let mut sorted = ok.clone();
    sorted.sort_by_key(|r| (r.sensor == SensorModel::Mpu6050, r.seed));
    for r in sorted {
        let f = |e: Option<TipErrors>| {
            e.map_or("failed".to_string(), |e| {
                format!("{:.2}", e.tip_rmse_m * 1e3)
            })
        };
        println!(
            "- {:?} seed {}: {} → {} (live {} → {}); acc {:.4} m/s², gyro {:.3}°",
            r.sensor,
            r.seed,
            f(r.runs[0][0]),
            f(r.runs[1][0]),
            f(r.runs[0][1]),
            f(r.runs[1][1]),
            r.acc_residual_m_s2,
            r.gyr_residual_deg
        );
    }
}
