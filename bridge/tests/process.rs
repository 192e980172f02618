//! `laptrace process`, the real binary: a shared BROAD trial (tilt against its optical truth),
//! a simulated instrument recording (`.ltraw`, tip against the simulator's truth), and the
//! error paths (a message naming file, line and column; a non-zero exit; no output file).
//!
//! The BROAD trials are read from `$LAPTRACE_BROAD_DIR`, else `../shared/data/broad` next
//! to the repository (as `cargo xtask bench` does); CI has them, so their absence fails.

mod common;

use std::io::{BufRead as _, BufReader, Write as _};
use std::path::{Path, PathBuf};

use glam::{DQuat, DVec3};
use laptrace_core::accuracy;
use laptrace_core::instrument::bench::score_tips;
use laptrace_core::sim::{Instruments, SimConfig, Simulator};

use common::{
    process, process_instrument, read_rows, simulated_recording, temp_dir, FREE_HEADER,
    INSTRUMENT_HEADER,
};

/// The trial and its bounds: those of `core/tests/broad.rs` for the same trial (about 20 %
/// above what the trackers reached; `cargo xtask bench` measured live 0.37°, offline 0.25°
/// there), so a regression between the file and the tracker fails here too.
const TRIAL: &str = "14_undisturbed_slow_translation_with_breaks_B";
const TILT_LIVE_MAX_DEG: f64 = 0.44;
const TILT_OFFLINE_MAX_DEG: f64 = 0.30;

fn broad_dir() -> PathBuf {
    std::env::var_os("LAPTRACE_BROAD_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data/broad"))
}

fn quat(row: &[f64]) -> DQuat {
    DQuat::from_xyzw(row[2], row[3], row[4], row[1])
}

/// The trial's optical truth (`gt_q*`) and BROAD's motion flags (`motion_ranges`).
fn broad_truth(dir: &Path) -> (Vec<DQuat>, Vec<bool>) {
    let csv = dir.join(format!("{TRIAL}.csv.gz"));
    let file = std::fs::File::open(&csv).unwrap_or_else(|e| {
        panic!(
            "BROAD trial {} not readable ({e}): set LAPTRACE_BROAD_DIR to the folder with the shared trials",
            csv.display()
        )
    });
    let mut truth = Vec::new();
    for line in BufReader::new(flate2::read::GzDecoder::new(file))
        .lines()
        .skip(1)
    {
        let v: Vec<f64> = line
            .unwrap()
            .split(',')
            .map(|f| f.parse().unwrap())
            .collect();
        truth.push(DQuat::from_xyzw(v[8], v[9], v[10], v[7]));
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join(format!("{TRIAL}.json"))).unwrap())
            .unwrap();
    let mut motion = vec![false; truth.len()];
    for r in json["motion_ranges"].as_array().unwrap() {
        let (s, e) = (
            r[0].as_u64().unwrap() as usize,
            r[1].as_u64().unwrap() as usize,
        );
        motion[s.min(truth.len())..e.min(truth.len())].fill(true);
    }
    (truth, motion)
}

#[test]
fn broad_trial_tilt_within_the_bench_bounds() {
    let dir = broad_dir();
    let input = dir.join(format!("{TRIAL}.csv.gz"));
    // As core/tests/broad.rs: the shared trials are data next to the repository, not in it;
    // a clone elsewhere (or without them) says so and skips, it does not fail, unless
    // `LAPTRACE_REQUIRE_BROAD` is set (CI, where the data lies beside the clone).
    if !input.is_file() {
        assert!(
            std::env::var_os("LAPTRACE_REQUIRE_BROAD").is_none_or(|v| v.is_empty() || v == "0"),
            "BROAD trial {} not available and LAPTRACE_REQUIRE_BROAD is set",
            input.display()
        );
        eprintln!(
            "skipping: BROAD trial {} not available; set LAPTRACE_BROAD_DIR to the folder with the shared trials",
            input.display()
        );
        return;
    }
    let (truth, motion) = broad_truth(&dir);
    let tmp = temp_dir("broad");
    for (mode, max_deg) in [
        ("offline", TILT_OFFLINE_MAX_DEG),
        ("live", TILT_LIVE_MAX_DEG),
    ] {
        let out = tmp.join(format!("{mode}.csv"));
        let run = process(&input, &out, &["--mode", mode]);
        assert!(run.status.success());
        let rows = read_rows(&out, FREE_HEADER);
        assert_eq!(rows.len(), truth.len(), "one row per input sample");
        let quats: Vec<DQuat> = rows.iter().map(|r| quat(r)).collect();
        for (i, q) in quats.iter().enumerate() {
            assert!(
                (q.length() - 1.0).abs() < 1e-6,
                "row {i}: |q| = {}",
                q.length()
            );
        }
        assert!((rows[1][0] - 0.0035).abs() < 1e-9, "time_s from t_s");
        let tilt_deg = accuracy::orientation_errors(&quats, &truth, &motion)
            .tilt_rmse_rad
            .to_degrees();
        eprintln!("{TRIAL} through laptrace process --mode {mode}: tilt RMSE {tilt_deg:.3}°");
        assert!(
            tilt_deg < max_deg,
            "{mode}: tilt {tilt_deg:.3}° ≥ {max_deg}°"
        );
    }
    // The seed's method is far worse (its tilt error is tens of degrees): the flag works.
    let out = tmp.join("seed.csv");
    assert!(
        process(&input, &out, &["--algorithm", "seed", "--mode", "live"])
            .status
            .success()
    );
    let quats: Vec<DQuat> = read_rows(&out, FREE_HEADER)
        .iter()
        .map(|r| quat(r))
        .collect();
    let seed_deg = accuracy::orientation_errors(&quats, &truth, &motion)
        .tilt_rmse_rad
        .to_degrees();
    assert!(
        seed_deg > 10.0 * TILT_LIVE_MAX_DEG,
        "seed tilt {seed_deg:.2}°"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn simulated_instrument_recording_tip_against_truth() {
    // Seed 12: one of the held-out seeds (11-18), not used for tuning; the default task
    // (~40 s of peg transfer) on the seed's analog board at 1 kHz.
    let config = SimConfig {
        seed: 12,
        ..SimConfig::default()
    };
    let (bytes, truth, task_start) = simulated_recording(config);
    let tmp = temp_dir("instrument");
    let input = tmp.join("sim.ltraw");
    std::fs::write(&input, &bytes).unwrap();
    let l = format!("{}", config.geometry.sensor_to_tip_m);
    let out = tmp.join("tip.csv");
    let run = process_instrument(&input, &out, "x", &l, &[]);
    assert!(run.status.success());
    assert!(String::from_utf8_lossy(&run.stderr).contains("pivot calibration: sensor to pivot"));
    let rows = read_rows(&out, INSTRUMENT_HEADER);
    assert_eq!(rows.len(), truth.len(), "one row per input sample");
    assert!(
        (rows[1][0] - 1e-3).abs() < 1e-9,
        "time_s from the device clock"
    );
    let tips: Vec<DVec3> = rows.iter().map(|r| DVec3::new(r[8], r[9], r[10])).collect();
    let depths: Vec<f64> = rows.iter().map(|r| r[11]).collect();
    for r in &rows {
        assert!((quat(r).length() - 1.0).abs() < 1e-6);
        // The tip is the sensor plus the shaft: |tip − sensor| = L.
        let shaft = DVec3::new(r[8], r[9], r[10]) - DVec3::new(r[5], r[6], r[7]);
        assert!((shaft.length() - config.geometry.sensor_to_tip_m).abs() < 0.02);
    }
    let e = score_tips(&tips, Some(&depths), &truth, task_start);
    eprintln!(
        "simulated analog board, seed 12: tip RMSE {:.2} mm, depth RMSE {:.2} mm, path {:+.1} %",
        e.tip_rmse_m * 1e3,
        e.depth_rmse_m * 1e3,
        e.path_length_error * 100.0
    );
    // The analog board's offline targets (set for 5-minute tasks; this one is shorter).
    assert!(e.tip_rmse_m < 5e-3, "tip RMSE {:.2} mm", e.tip_rmse_m * 1e3);
    assert!(
        e.depth_rmse_m < 3e-3,
        "depth RMSE {:.2} mm",
        e.depth_rmse_m * 1e3
    );
    assert!(
        e.path_length_error.abs() < 0.03,
        "path {:+.1} %",
        e.path_length_error * 100.0
    );

    // The wrong shaft axis: the calibration says so and names the one that fits.
    let wrong = tmp.join("wrong.csv");
    let run = process_instrument(&input, &wrong, "y", &l, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(stderr.contains("sim.ltraw: instrument mode:"), "{stderr}");
    assert!(stderr.contains("use --shaft-axis x"), "{stderr}");
    assert!(!wrong.exists() && !tmp.join("wrong.csv.tmp").exists());
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn two_devices_need_a_device_id() {
    let mut sim = Simulator::new(SimConfig {
        instruments: Instruments::Two {
            pivot_spacing_m: 0.1,
        },
        ..SimConfig::default()
    });
    let mut bytes = Vec::new();
    sim.encode_periods(2000, None, &mut bytes);
    let tmp = temp_dir("two");
    let input = tmp.join("two.ltraw");
    std::fs::write(&input, &bytes).unwrap();
    let out = tmp.join("out.csv");
    let run = process(&input, &out, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        stderr.contains("several devices: 0 (2000 samples), 1 (2000 samples)"),
        "{stderr}"
    );
    assert!(stderr.contains("--device ID"), "{stderr}");
    assert!(!out.exists());
    let run = process(&input, &out, &["--device", "1", "--mode", "live"]);
    assert!(run.status.success());
    assert_eq!(read_rows(&out, FREE_HEADER).len(), 2000);
    let _ = std::fs::remove_dir_all(&tmp);
}

/// A small valid BROAD-layout CSV (2 s at 100 Hz, still), with `edit` applied to its lines.
fn small_csv(edit: impl Fn(usize, String) -> String) -> String {
    let mut text = String::new();
    let header = "t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z,gt_qw".to_owned();
    text.push_str(&edit(1, header));
    text.push('\n');
    for i in 0..200 {
        let line = format!(
            "{:.4},0.001,-0.002,0.0005,0.01,-0.02,9.81,NaN",
            i as f64 * 0.01
        );
        text.push_str(&edit(i + 2, line));
        text.push('\n');
    }
    text
}

/// Runs `laptrace process` on `content` written to `file_name`; asserts it failed with
/// `message` in its error and left no output behind.
fn fails_with(file_name: &str, content: &[u8], message: &str) {
    let tmp = temp_dir(&file_name.replace('.', "-"));
    let input = tmp.join(file_name);
    std::fs::write(&input, content).unwrap();
    let out = tmp.join("out.csv");
    let run = process(&input, &out, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success(), "{file_name}: succeeded");
    assert!(
        stderr.contains(&format!("{}{message}", input.display())),
        "{file_name}: expected `{}{message}` in:\n{stderr}",
        input.display()
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(!out.exists(), "{file_name}: an output file was left");
    assert!(
        !tmp.join("out.csv.tmp").exists(),
        "{file_name}: a temporary file was left"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(bytes).unwrap();
    gz.finish().unwrap()
}

#[test]
fn a_valid_small_csv_passes() {
    // The baseline of the error cases below: unedited, the same file is processed.
    let tmp = temp_dir("valid");
    let input = tmp.join("ok.csv.gz");
    std::fs::write(&input, gzip(small_csv(|_, l| l).as_bytes())).unwrap();
    let out = tmp.join("out.csv");
    assert!(process(&input, &out, &[]).status.success());
    assert_eq!(read_rows(&out, FREE_HEADER).len(), 200);
    let _ = std::fs::remove_dir_all(&tmp);
}

#[test]
fn malformed_inputs_name_file_line_and_column() {
    // The valid small CSV with line `n` edited.
    let at_line =
        |n: usize, edit: fn(String) -> String| small_csv(|k, l| if k == n { edit(l) } else { l });
    let cases = [
        (
            "trial.csv",
            at_line(57, |l| l.replace("-0.02", "abc")),
            ":57: column acc_y: `abc` is not a number",
        ),
        (
            "missing.csv",
            at_line(1, |l| l.replace("acc_y", "acc_q")),
            ":1: column acc_y: not in the header",
        ),
        (
            "short.csv",
            at_line(9, |l| l[..l.find(",9.81").unwrap()].to_owned()),
            ":9: column acc_z: missing",
        ),
        (
            "backwards.csv",
            at_line(30, |l| l.replacen("0.28", "0.20", 1)),
            ":30: column t_s: time 0.2 s is not after",
        ),
        (
            "few.csv",
            small_csv(|n, l| if n > 11 { String::new() } else { l }),
            ": 10 samples (0.10 s) are too few",
        ),
        ("empty.csv", String::new(), ": empty file"),
    ];
    for (file_name, text, message) in &cases {
        fails_with(file_name, text.as_bytes(), message);
    }

    // A gzip file cut short: the read error at the line it reached.
    let whole = gzip(small_csv(|_, l| l).as_bytes());
    let cut = &whole[..whole.len() * 2 / 3];
    let tmp = temp_dir("cut");
    let input = tmp.join("cut.csv.gz");
    std::fs::write(&input, cut).unwrap();
    let out = tmp.join("out.csv");
    let run = process(&input, &out, &[]);
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    let prefix = format!("{}:", input.display());
    let at = stderr.find(&prefix).expect("names the file");
    let rest = &stderr[at + prefix.len()..];
    let line: String = rest.chars().take_while(char::is_ascii_digit).collect();
    assert!(line.parse::<u32>().is_ok_and(|n| n > 1), "{stderr}");
    assert!(stderr.contains("truncated or corrupt"), "{stderr}");
    assert!(!out.exists() && !tmp.join("out.csv.tmp").exists());
    let _ = std::fs::remove_dir_all(&tmp);

    // A recording with no frames in it, and a name that says no format.
    fails_with("noise.ltraw", &[0x55; 1000], ": no samples in 1000 bytes");
    fails_with(
        "trial.txt",
        b"t_s\n",
        ": cannot tell the format from the name",
    );
}

#[test]
fn a_recording_that_ends_before_the_calibration_says_what_to_do() {
    // The first 2.5 s of a simulated task: its 3 s of rest cut short, no pivoting at all.
    // (Cut during the pivoting instead, the tracker judges what it has at the end: 0.8 s
    // of pivoting already calibrates to ±5 mm.)
    let mut sim = Simulator::new(SimConfig::default());
    let mut bytes = Vec::new();
    sim.encode_periods(2500, None, &mut bytes);
    let tmp = temp_dir("nocal");
    let input = tmp.join("short.ltraw");
    std::fs::write(&input, &bytes).unwrap();
    let out = tmp.join("out.csv");
    for mode in ["live", "offline"] {
        let run = process_instrument(&input, &out, "x", "0.4", &["--mode", mode]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success());
        assert!(
            stderr.contains(&format!(
                "{}: instrument mode: the recording ended",
                input.display()
            )),
            "{stderr}"
        );
        assert!(
            stderr.contains("pivot the instrument about its port"),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        assert!(!out.exists() && !tmp.join("out.csv.tmp").exists());
    }
    let _ = std::fs::remove_dir_all(&tmp);
}
