//! The browser tests: Node + playwright-core driving Debian's headless Chromium against the
//! real `laptrace` binary (which embeds the freshly built wasm app).

use std::process::Command;

use anyhow::{bail, Result};

use crate::sh;

/// The test scripts under `tests/browser`, run in this order (`bench.mjs`: the wasm build's
/// poses against the native build's, on a short input).
const SCRIPTS: &[&str] = &[
    "live.mjs",
    "replay.mjs",
    "instrument.mjs",
    "bench.mjs",
    "report.mjs",
];

/// Samples and runs of `bench.mjs` in the tests: enough for every phase of the simulated
/// task (rest, calibration, moves), quick in a debug build.
const CHECKSUM_SAMPLES: &str = "60000";

/// Runs every browser test script under `tests/browser`; screenshots land in
/// `target/browser-screenshots/`.
pub fn run_all() -> Result<()> {
    // `cargo test --workspace` has just built the binary with the embedded app.
    let bin = sh::target_dir().join("debug/laptrace");
    if !bin.exists() {
        bail!(
            "{} is missing: the cargo tests should have built it",
            bin.display()
        );
    }
    let screenshots = sh::target_dir().join("browser-screenshots");
    // The native build's poses (dev profile: Rust floats do not depend on the optimisation
    // level) for bench.mjs to compare the wasm build's with.
    let native = crate::bench::native_tracker_bench(&[], CHECKSUM_SAMPLES, "1")?;
    for script in SCRIPTS {
        let mut cmd = Command::new("node");
        cmd.current_dir(sh::root().join("tests/browser"))
            .arg(script)
            .env("LAPTRACE_BIN", &bin)
            .env("SCREENSHOT_DIR", &screenshots)
            .env("LAPTRACE_NATIVE_BENCH", &native)
            .env("BENCH_RUNS", "1")
            // A debug build's speed says nothing: only the checksums are compared here.
            .env("BENCH_NO_RATIO", "1");
        sh::exec(cmd)?;
    }
    eprintln!("screenshots: {}", screenshots.display());
    Ok(())
}
