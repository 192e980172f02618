//! The long commands' progress bars: drawn on a terminal (a real pseudo-terminal from
//! util-linux's `script`), absent when standard error is a pipe or `CI` is set, and never
//! a change to what the command writes.

mod common;

use std::process::{Command, Stdio};

use common::{on_terminal, simulated_recording, temp_dir};
use laptrace_core::sim::SimConfig;

#[test]
fn progress_is_drawn_on_a_terminal_only() {
    let config = SimConfig {
        seed: 3,
        ..SimConfig::default()
    };
    let (bytes, _, _) = simulated_recording(config);
    let tmp = temp_dir("progress");
    let input = tmp.join("sim.ltraw");
    std::fs::write(&input, &bytes).unwrap();
    let l = config.geometry.sensor_to_tip_m.to_string();
    let args = |out: &str| {
        vec![
            "process".to_owned(),
            input.display().to_string(),
            "--out".to_owned(),
            tmp.join(out).display().to_string(),
            "--instrument".to_owned(),
            "--shaft-axis".to_owned(),
            "x".to_owned(),
            "--sensor-to-tip-m".to_owned(),
            l.clone(),
        ]
    };

    // Standard error a pipe (CI unset): the command's own lines, no bar, no escape codes.
    let piped = Command::new(env!("CARGO_BIN_EXE_laptrace"))
        .args(args("piped.csv"))
        .env_remove("CI")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&piped.stderr);
    eprintln!("piped stderr:\n{stderr}");
    assert!(piped.status.success(), "{stderr}");
    assert!(
        stderr.contains("pivot calibration: sensor to pivot"),
        "{stderr}"
    );
    assert!(
        !stderr.contains('\u{1b}'),
        "escape codes on a pipe: {stderr:?}"
    );
    assert!(
        !stderr.contains('\r'),
        "carriage returns on a pipe: {stderr:?}"
    );
    assert!(!stderr.contains("tracking ("), "a bar on a pipe: {stderr}");

    // On a terminal: the bar is drawn (and cleared), the output is the same file.
    let args_tty = args("tty.csv");
    let shown = on_terminal(
        &args_tty.iter().map(String::as_str).collect::<Vec<_>>(),
        false,
    );
    let screen = String::from_utf8_lossy(&shown.stdout);
    assert!(shown.status.success(), "{screen}");
    assert!(
        screen.contains("tracking (instrument mode, offline: 3 sweeps)")
            && screen.contains("samples"),
        "no progress bar on a terminal: {screen:?}"
    );
    assert!(screen.contains('\u{1b}'), "{screen:?}");
    assert!(
        screen.contains("pivot calibration: sensor to pivot"),
        "{screen}"
    );
    assert_eq!(
        std::fs::read(tmp.join("piped.csv")).unwrap(),
        std::fs::read(tmp.join("tty.csv")).unwrap(),
        "the bar changed the output"
    );

    // On a terminal with CI set: quiet again.
    let args_ci = args("ci.csv");
    let ci = on_terminal(
        &args_ci.iter().map(String::as_str).collect::<Vec<_>>(),
        true,
    );
    let screen = String::from_utf8_lossy(&ci.stdout);
    assert!(ci.status.success(), "{screen}");
    assert!(
        screen.contains("pivot calibration: sensor to pivot"),
        "{screen}"
    );
    assert!(
        !screen.contains("tracking ("),
        "a bar with CI set: {screen:?}"
    );
    assert!(
        !screen.contains('\u{1b}'),
        "escape codes with CI set: {screen:?}"
    );
    let _ = std::fs::remove_dir_all(&tmp);
}
