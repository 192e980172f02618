//! `cargo xtask bench`: accuracy and throughput of LapTrace's trackers and their peers on the
//! BROAD trials, in one table.
//!
//! 1. Makes a Python virtual environment under `target/bench-venv` with the peers from PyPI
//!    (`vqf`, `imufusion`, `ahrs`, `numpy`), unless it already has them.
//! 2. Runs the peers on every trial (`xtask/peers/run_peers.py`): their quaternions and the
//!    time spent in their update calls go to `target/bench/peers/`.
//! 3. Runs LapTrace (live, offline, and the seed's method) natively and scores everything with
//!    the same Rust code (`core/benches/broad.rs`, BROAD's error definitions), printing the
//!    table.
//! 4. Prints instrument mode's table on simulated training tasks (tip, depth and
//!    path-length errors per sensor model, for task lengths 1, 2, 5, 10 min at 1 kHz and
//!    rates 100, 250, 500, 1000 Hz at 5 min, live and offline, free mode beside it; the
//!    numbers come from `laptrace_core::instrument::bench`, printed by
//!    `core/examples/instrument_bench.rs`), unless `--no-instrument`. 2.5-5 min here (two
//!    cores shared with other builds).
//!    Then the worst-case bench (worst and 90th percentile over the 32 held-out
//!    seeds 1000-1031, 5-minute tasks at 1 kHz, analog oversampled and single reads and
//!    MPU-6050, today's sensor error model and the datasheet-wide one, with how many seeds
//!    meet the targets), unless `--no-worst-case`. ~10 min on two idle cores.
//!    Then the same over the motions that stress a tracker (`TaskSettings::stress_cases`:
//!    10 minutes without a rest, the fastest moves, 20 s holds), the analog board
//!    (oversampled) on today's error model and the MPU-6050 on today's and the
//!    datasheet-wide one (~75 min on two idle cores), unless `--no-stress`.
//!    The 30- and 60-minute sessions take hours and are left to a run by hand
//!    (`instrument_bench --worst-case --tasks session_30min,session_60min`).
//!    Then the IMU calibration's worth: each held-out seed's datasheet-wide device does
//!    the simulated calibration procedure and its task is tracked with and without it
//!    (`core/examples/calibration_bench.rs`), unless `--no-calibration`.
//!    Then what trainees do: withdrawal and reinsertion (same port, other port), a knock
//!    that clips the accelerometer, a bumped port, a slipped IMU and `Episode::trainee_set`'s
//!    mix, per sensor, live and offline, worst and 90th percentile over 16 held-out seeds
//!    (5000-5015, 180-s tasks) of the errors after each episode against the same seed
//!    without it, and how well withdrawals are flagged (`core/examples/trainee_bench.rs`),
//!    unless `--no-trainee`. 23 min on two cores shared with other builds
//!    (about 19 CPU-minutes).
//! 5. Prints the skill metrics' tables (each metric on tracker output against the
//!    same metric on the truth, 1 mm of noise on the truth, and expert-versus-novice
//!    separation as effect size and AUC on held-out simulated subjects; printed by
//!    `core/examples/metrics_bench.rs`), unless `--no-metrics`. ~2 min here.
//!    Then path length and depth path before and after the noise floor, worst and 90th
//!    percentile over the 32 held-out seeds: 1 mm of white noise on the truth per task and
//!    rate (100-1000 Hz), and the tracker's output offline and live per sensor
//!    (`core/examples/path_length_bench.rs`), unless `--no-path-length`. A few minutes (its
//!    noise table took 6.5 min on two cores shared with four builds).
//! 6. Measures the live tracker natively (`web/examples/bench.rs`) and as wasm in headless
//!    Chromium (`tests/browser/bench.mjs`) on the same simulated input, and prints the
//!    wasm throughput as a fraction of native and whether the poses are identical
//!    (`laptrace_web::bench`), unless `--no-wasm`. Builds the web app first; ~1.2 min.
//! 7. Measures what recording costs the bridge: its CPU and the live view's latency with and
//!    without a session recording (`bridge/benches/overhead.rs`), unless `--no-overhead`.
//! 8. Runs the criterion benchmark of the live tracker's per-sample cost
//!    (`core/benches/tracker.rs`), unless `--no-criterion`.
//!
//! The trials are read from `$LAPTRACE_BROAD_DIR`, else `../shared/data/broad` next to the
//! repository.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};

use crate::{setup, sh, wasm};

const PEER_PACKAGES: &[&str] = &["vqf", "imufusion", "ahrs", "numpy"];

/// Where the BROAD trials are.
fn broad_dir() -> PathBuf {
    std::env::var_os("LAPTRACE_BROAD_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| sh::root().join("../shared/data/broad"))
}

/// The virtual environment's Python, created and filled if needed.
fn ensure_venv() -> Result<PathBuf> {
    let venv = sh::target_dir().join("bench-venv");
    let python = venv.join("bin/python");
    if !python.exists() {
        let mut cmd = Command::new("python3");
        cmd.args(["-m", "venv"]).arg(&venv);
        sh::exec(cmd).context(
            "could not create the benchmark's Python environment: install python3 and its venv \
             module (Debian: apt-get install python3-venv)",
        )?;
    }
    let mut check = Command::new(&python);
    check.args(["-c", "import vqf, imufusion, ahrs, numpy"]);
    if sh::output(check).is_none() {
        let mut cmd = Command::new(&python);
        cmd.args(["-m", "pip", "install", "--quiet"])
            .args(PEER_PACKAGES);
        sh::exec(cmd).with_context(|| {
            format!(
                "could not install the peers ({}) into {}: check network access to PyPI",
                PEER_PACKAGES.join(", "),
                venv.display()
            )
        })?;
    }
    Ok(python)
}

/// Samples and runs of the native-versus-wasm measurement: 1 M samples (~0.1-0.3 s) per
/// run, the best of 15 counting (the machine may be shared: the best run is the one least
/// disturbed).
const WASM_BENCH_SAMPLES: &str = "1000000";
const WASM_BENCH_RUNS: &str = "15";

/// The native bench's JSON line (`web/examples/bench.rs`), built with `cargo_args` (e.g.
/// `--release`).
pub fn native_tracker_bench(cargo_args: &[&str], samples: &str, runs: &str) -> Result<String> {
    let mut cmd = sh::cargo_command();
    cmd.args(["run", "--locked", "-q"]).args(cargo_args).args([
        "-p",
        "laptrace-web",
        "--example",
        "bench",
        "--",
        samples,
        runs,
    ]);
    let shown = format!("{cmd:?}");
    eprintln!("$ {shown}");
    let out = cmd
        .output()
        .with_context(|| format!("could not start {shown}"))?;
    if !out.status.success() {
        bail!(
            "{shown} failed ({}): {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let line = String::from_utf8_lossy(&out.stdout).trim().to_string();
    eprintln!("native: {line}");
    Ok(line)
}

/// The live tracker natively and as wasm in headless Chromium, same input, same run.
/// Native is measured before and after the browser and its better result counts, so a
/// load that came and went during one of them does not decide the ratio.
fn native_versus_wasm() -> Result<()> {
    setup::ensure_web_toolchain()?;
    setup::ensure_browser_test_deps()?;
    wasm::build_web()?;
    let bench = || native_tracker_bench(&["--release"], WASM_BENCH_SAMPLES, WASM_BENCH_RUNS);
    let before = bench()?;
    // The browser checks the checksum against native's and prints its own result.
    let mut cmd = Command::new("node");
    cmd.current_dir(sh::root().join("tests/browser"))
        .arg("bench.mjs")
        .env("LAPTRACE_NATIVE_BENCH", &before)
        .env("BENCH_RUNS", WASM_BENCH_RUNS)
        .env("BENCH_NO_RATIO", "1");
    let shown = format!("{cmd:?}");
    eprintln!("$ {shown}");
    let out = cmd
        .output()
        .with_context(|| format!("could not start {shown}"))?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    print!("{stdout}");
    eprint!("{}", String::from_utf8_lossy(&out.stderr));
    if !out.status.success() {
        bail!("{shown} failed ({})", out.status);
    }
    let after = bench()?;
    let rate_of = |key: &str, json: &str| -> f64 {
        json.split(&format!("\"{key}\":"))
            .nth(1)
            .and_then(|rest| rest.split([',', '}']).next())
            .and_then(|x| x.parse().ok())
            .unwrap_or(0.0)
    };
    let wasm_json = stdout
        .lines()
        .find_map(|l| l.strip_prefix("wasm-bench "))
        .unwrap_or("");
    let best = |key: &str| rate_of(key, &before).max(rate_of(key, &after));
    let (wasm, native) = (rate_of("samples_per_s", wasm_json), best("samples_per_s"));
    let (wasm_instrument, native_instrument) = (
        rate_of("instrument_samples_per_s", wasm_json),
        best("instrument_samples_per_s"),
    );
    let instrument = if stdout
        .contains("ok - wasm and native give identical poses in instrument mode")
        && !stdout.contains("not ok - wasm and native give identical poses in instrument mode")
    {
        "identical too"
    } else {
        "not bit-identical (see the failed check above)"
    };
    println!(
        "\nlive tracker, {WASM_BENCH_SAMPLES} simulated samples, best of {WASM_BENCH_RUNS} runs: \
         native {:.2} M samples/s (the better of before and after the browser), wasm in headless \
         Chromium {:.2} M samples/s: wasm at {:.0} % of native; free-mode poses identical \
         (checksum), instrument mode {instrument}",
        native / 1e6,
        wasm / 1e6,
        100.0 * wasm / native
    );
    println!(
        "instrument-mode live tracker (a replay's cost), the first minute of the samples, one \
         run each: native {:.1} k samples/s ({:.1} µs/sample), wasm {:.1} k samples/s ({:.1} µs/sample): \
         wasm at {:.0} % of native",
        native_instrument / 1e3,
        1e6 / native_instrument.max(1e-9),
        wasm_instrument / 1e3,
        1e6 / wasm_instrument.max(1e-9),
        100.0 * wasm_instrument / native_instrument.max(1e-9)
    );
    Ok(())
}

/// `cargo xtask bench [--no-peers] [--no-criterion] [--no-instrument] [--no-worst-case]
/// [--no-stress] [--no-calibration] [--no-trainee] [--no-metrics] [--no-path-length]
/// [--no-wasm] [--no-overhead] [-- ARGS for core/benches/broad.rs]`.
pub fn run(args: &[String]) -> Result<()> {
    let mut peers = true;
    let mut criterion = true;
    let mut instrument = true;
    let mut worst_case = true;
    let mut stress = true;
    let mut calibration = true;
    let mut trainee = true;
    let mut metrics = true;
    let mut path_length = true;
    let mut wasm_bench = true;
    let mut overhead = true;
    let mut extra: Vec<String> = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--no-peers" => peers = false,
            "--no-criterion" => criterion = false,
            "--no-instrument" => instrument = false,
            "--no-worst-case" => worst_case = false,
            "--no-stress" => stress = false,
            "--no-calibration" => calibration = false,
            "--no-trainee" => trainee = false,
            "--no-metrics" => metrics = false,
            "--no-path-length" => path_length = false,
            "--no-wasm" => wasm_bench = false,
            "--no-overhead" => overhead = false,
            "--" => extra.extend(it.by_ref().cloned()),
            other => bail!("unknown `cargo xtask bench` argument `{other}`"),
        }
    }
    let broad = broad_dir();
    if !broad.is_dir() {
        bail!(
            "no BROAD trials at {}: set LAPTRACE_BROAD_DIR to the folder with the \
             <trial>.csv.gz and <trial>.json files",
            broad.display()
        );
    }
    let broad = broad
        .canonicalize()
        .with_context(|| format!("cannot resolve {}", broad.display()))?;
    let peers_out = sh::target_dir().join("bench/peers");
    if peers {
        sh::step("peers (Python: vqf, imufusion, ahrs)", || {
            let python = ensure_venv()?;
            if peers_out.exists() {
                std::fs::remove_dir_all(&peers_out)
                    .with_context(|| format!("cannot clear {}", peers_out.display()))?;
            }
            std::fs::create_dir_all(&peers_out)
                .with_context(|| format!("cannot create {}", peers_out.display()))?;
            let mut cmd = Command::new(python);
            cmd.arg(sh::root().join("xtask/peers/run_peers.py"))
                .arg(&broad)
                .arg(&peers_out);
            sh::exec(cmd)
        })?;
    }
    sh::step("LapTrace on BROAD, and the table", || {
        let mut cmd = core_bench("broad");
        cmd.arg("--");
        if peers {
            cmd.arg("--peers").arg(&peers_out);
        }
        cmd.args(&extra);
        cmd.env("LAPTRACE_BROAD_DIR", &broad);
        sh::exec(cmd)
    })?;
    // core's simulator benches: release builds of its examples.
    let core_example = |name: &str, args: &[&str]| {
        let mut all = vec![
            "run",
            "--locked",
            "--release",
            "-q",
            "-p",
            "laptrace-core",
            "--example",
            name,
        ];
        if !args.is_empty() {
            all.push("--");
            all.extend_from_slice(args);
        }
        sh::cargo(&all)
    };
    if instrument {
        sh::step("instrument mode on simulated training tasks", || {
            core_example("instrument_bench", &[])
        })?;
    }
    if worst_case {
        sh::step(
            "instrument mode, worst case over held-out seeds and both sensor error models",
            || core_example("instrument_bench", &["--worst-case"]),
        )?;
    }
    if stress {
        sh::step(
            "instrument mode, worst case over held-out seeds on the stress motions",
            || {
                let tasks = "no_rests_10min,fastest_moves,long_holds";
                // Uncalibrated, a datasheet-wide analog board rarely starts (its zero-g
                // offsets look like a wrong profile), so it runs on today's error model.
                for (models, sensors) in [("today", "analog"), ("today,wide", "mpu")] {
                    core_example(
                        "instrument_bench",
                        &[
                            "--worst-case",
                            "--tasks",
                            tasks,
                            "--models",
                            models,
                            "--sensors",
                            sensors,
                        ],
                    )?;
                }
                Ok(())
            },
        )?;
    }
    if calibration {
        sh::step(
            "IMU calibration: held-out datasheet-wide devices tracked with and without it",
            || core_example("calibration_bench", &["32", "1000", "wide"]),
        )?;
    }
    if trainee {
        sh::step(
            "trainee episodes: withdrawals, knocks, bumps, slips over held-out seeds",
            || core_example("trainee_bench", &[]),
        )?;
    }
    if metrics {
        sh::step("skill metrics: accuracy and separation", || {
            core_example("metrics_bench", &[])
        })?;
    }
    if path_length {
        sh::step(
            "path length and depth path: the noise floor, worst case over held-out seeds",
            || core_example("path_length_bench", &[]),
        )?;
    }
    if wasm_bench {
        sh::step(
            "live tracker natively and as wasm in headless Chromium",
            native_versus_wasm,
        )?;
    }
    if overhead {
        sh::step(
            "bridge: what recording costs (CPU, live-view latency)",
            || {
                sh::cargo(&[
                    "bench",
                    "--locked",
                    "-q",
                    "-p",
                    "laptrace-bridge",
                    "--bench",
                    "overhead",
                ])
            },
        )?;
    }
    if criterion {
        sh::step("live tracker per-sample cost (criterion)", || {
            let mut cmd = core_bench("tracker");
            cmd.env("LAPTRACE_BROAD_DIR", &broad);
            sh::exec(cmd)
        })?;
    }
    Ok(())
}

/// `cargo bench` of one of core's benches (`core/benches/NAME.rs`).
fn core_bench(name: &str) -> std::process::Command {
    let mut cmd = sh::cargo_command();
    cmd.args([
        "bench",
        "--locked",
        "-q",
        "-p",
        "laptrace-core",
        "--bench",
        name,
    ]);
    cmd
}
