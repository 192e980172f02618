//! `laptrace calibrate`, the real binary, on a simulated calibration procedure written as a
//! real `.ltraw` recording; then `laptrace process --imu-calibration` with its JSON on the
//! same device's task, and the refusals (a poor pose set, another sensor's calibration).

mod common;

use glam::DVec3;
use laptrace_core::calibration::ImuCalibration;
use laptrace_core::instrument::bench::score_tips;
use laptrace_core::protocol::ProfileId;
use laptrace_core::sim::{
    CalibrationProcedure, ProcedureSettings, SensorModel, SimConfig, Simulator,
};

use common::{
    laptrace, process, process_instrument, read_rows, simulated_recording, temp_dir,
    INSTRUMENT_HEADER,
};

/// The procedure as the bridge records it: the device's Info (repeated every second, as
/// the firmware does), then every sample.
fn procedure_recording(config: &SimConfig, settings: &ProcedureSettings) -> Vec<u8> {
    let mut procedure = CalibrationProcedure::new(config, settings);
    let mut bytes = Vec::new();
    let periods = procedure.periods();
    procedure.encode_periods(periods, Some(1000), &mut bytes);
    bytes
}

#[test]
fn calibrates_a_recorded_procedure_and_process_applies_it() {
    // Seed 31: not used while tuning the fit.
    let config = SimConfig {
        seed: 31,
        ..SimConfig::default()
    };
    let tmp = temp_dir("ok");
    let input = tmp.join("procedure.ltraw");
    std::fs::write(
        &input,
        procedure_recording(&config, &ProcedureSettings::default()),
    )
    .unwrap();
    let cal_path = tmp.join("cal.json");
    let run = laptrace(&[
        "calibrate",
        input.to_str().unwrap(),
        "--out",
        cal_path.to_str().unwrap(),
        "--label",
        "left grasper",
    ]);
    assert!(run.status.success());
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("still poses") && stderr.contains("accelerometer residual"),
        "{stderr}"
    );
    assert!(!tmp.join("cal.json.tmp").exists());
    let cal: ImuCalibration =
        serde_json::from_str(&std::fs::read_to_string(&cal_path).unwrap()).unwrap();
    assert_eq!(cal.device.profile, ProfileId::SeedAnalog);
    assert_eq!(cal.device.device_id, Some(0));
    assert_eq!(cal.device.label, "left grasper");
    assert!(cal.poses_used >= 12, "{cal:?}");
    assert!(cal.residuals.acc_rms_m_s2 < 0.01, "{:?}", cal.residuals);
    // The drawn accelerometer scale is undone: every singular value of TᵃKᵃ·Sᵃ within
    // 0.3 % of 1 (the drawn errors are ~1 %), checked through its columns' lengths and
    // determinant.
    let truth = Simulator::new(config).sensor_errors(0);
    let m = cal.accelerometer.matrix() * truth.acc_sensitivity;
    for c in [m.x_axis, m.y_axis, m.z_axis] {
        assert!((c.length() - 1.0).abs() < 3e-3, "{m}");
    }
    assert!((m.determinant() - 1.0).abs() < 5e-3, "{m}");

    // The same device's task, recorded, tracked with the calibration.
    let (bytes, truth, task_start) = simulated_recording(config);
    let task = tmp.join("task.ltraw");
    std::fs::write(&task, &bytes).unwrap();
    let out = tmp.join("tip.csv");
    let l = format!("{}", config.geometry.sensor_to_tip_m);
    let run = process_instrument(
        &task,
        &out,
        "x",
        &l,
        &["--imu-calibration", cal_path.to_str().unwrap()],
    );
    assert!(run.status.success());
    let rows = read_rows(&out, INSTRUMENT_HEADER);
    assert_eq!(rows.len(), truth.len());
    let tips: Vec<DVec3> = rows.iter().map(|r| DVec3::new(r[8], r[9], r[10])).collect();
    let depths: Vec<f64> = rows.iter().map(|r| r[11]).collect();
    let e = score_tips(&tips, Some(&depths), &truth, task_start);
    eprintln!(
        "calibrated: tip RMSE {:.2} mm, depth RMSE {:.2} mm",
        e.tip_rmse_m * 1e3,
        e.depth_rmse_m * 1e3
    );
    // The analog board's offline targets.
    assert!(e.tip_rmse_m < 5e-3 && e.depth_rmse_m < 3e-3, "{e:?}");

    // Another sensor's recording: refused, no output.
    let mpu = SimConfig {
        sensor: SensorModel::Mpu6050,
        ..config
    };
    let mut bytes = Vec::new();
    let mut sim = Simulator::new(mpu);
    sim.encode_periods(12_000, None, &mut bytes);
    let other = tmp.join("mpu.ltraw");
    std::fs::write(&other, &bytes).unwrap();
    let refused = tmp.join("refused.csv");
    let run = process(
        &other,
        &refused,
        &["--imu-calibration", cal_path.to_str().unwrap()],
    );
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains("made for a SeedAnalog sensor") && stderr.contains("Mpu6050 samples"),
        "{stderr}"
    );
    assert!(!refused.exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn a_poor_procedure_is_refused_with_what_to_do() {
    let config = SimConfig {
        seed: 32,
        sensor: SensorModel::Mpu6050,
        ..SimConfig::default()
    };
    let tmp = temp_dir("poor");
    let input = tmp.join("four.ltraw");
    let settings = ProcedureSettings {
        poses: 4,
        ..ProcedureSettings::default()
    };
    std::fs::write(&input, procedure_recording(&config, &settings)).unwrap();
    let out = tmp.join("cal.json");
    let run = laptrace(&[
        "calibrate",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains("four.ltraw: IMU calibration: only"),
        "{stderr}"
    );
    assert!(
        stderr.contains("hold each of at least 12 orientations still"),
        "{stderr}"
    );
    assert!(!out.exists() && !tmp.join("cal.json.tmp").exists());
    let _ = std::fs::remove_dir_all(&tmp);
}
