//! Support for LapTrace's whole-system tests: build the firmware, the simavr harness and the
//! bridge; turn the simulator's ground truth into ADC voltages; run the simulated board.
//!
//! | module | job |
//! | --- | --- |
//! | [`build`] | checks the tools, builds sketches (arduino-mk), the harness (gcc), the bridge (cargo) |
//! | [`board`] | runs `tests/simavr/harness` and talks to its pty |
//! | [`analog`] | ground truth → per-period channel voltages, and the ADC codes they must give |
//! | [`mpu`] | known counts for the harness's MPU-6050 model, and the frames they must give |
//! | [`wire`] | decoding a captured stream and building commands |
//! | [`ws`] | a WebSocket client of the bridge that collects a whole run |
//!
//! A missing tool is a test failure that names the Debian package, never a skip: CI installs
//! them, and a test that quietly does nothing proves nothing.

pub mod analog;
pub mod board;
pub mod build;
pub mod mpu;
pub mod wire;
pub mod ws;

use std::path::PathBuf;

/// The repository root.
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ lies inside the repository")
        .to_path_buf()
}

/// Cargo's target directory, found from the running test binary
/// (`<target>/<profile>/deps/<test>`), so `CARGO_TARGET_DIR` is honoured.
pub fn target_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    exe.ancestors()
        .nth(3)
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"))
}

/// The Cargo profile directory the tests were built in (`debug` or `release`).
pub fn profile_dir_name() -> String {
    let exe = std::env::current_exe().expect("the test binary's path");
    exe.ancestors()
        .nth(2)
        .and_then(|p| p.file_name())
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "debug".to_owned())
}

/// A scratch folder of ours under the target directory (created).
pub fn out_dir(name: &str) -> PathBuf {
    let dir = target_dir().join("laptrace-system-tests").join(name);
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("creating {}: {e}", dir.display()));
    dir
}
