//! A Python virtual environment with the independent readers the tests check our formats
//! with: `pyigtl` (OpenIGTLink) and `mcap` (MCAP), from PyPI, in `target/py-venv`.
//!
//! Made on first use (`python3 -m venv`, then `pip install`); later runs only check the
//! imports. Shared by the test binaries that need it (a lock directory keeps two from
//! installing at once). Without network access to PyPI the install fails and the test
//! fails with what to install by hand; it never skips.

#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// What the tests import.
pub const PACKAGES: &[&str] = &["pyigtl", "mcap"];

/// `target/` of the workspace (or `CARGO_TARGET_DIR`).
fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../target"))
}

/// The venv's `python`, with [`PACKAGES`] importable.
pub fn python() -> PathBuf {
    let venv = target_dir().join("py-venv");
    let python = venv.join("bin/python");
    let imports = "import pyigtl, mcap, numpy";
    let importable = |python: &Path| {
        Command::new(python)
            .args(["-c", imports])
            .output()
            .is_ok_and(|o| o.status.success())
    };
    if importable(&python) {
        return python;
    }
    // One installer at a time, across test binaries.
    let lock = target_dir().join("py-venv.lock");
    let deadline = Instant::now() + Duration::from_secs(600);
    while std::fs::create_dir(&lock).is_err() {
        if importable(&python) {
            return python;
        }
        assert!(
            Instant::now() < deadline,
            "{} stayed locked for 10 minutes; delete it if no test is installing",
            lock.display()
        );
        std::thread::sleep(Duration::from_millis(500));
    }
    let result = install(&venv, &python);
    let _ = std::fs::remove_dir(&lock);
    if let Err(why) = result {
        panic!(
            "{why}\nThese tests read our output with independent Python packages. Install them by hand:\n  python3 -m venv {venv}\n  {venv}/bin/pip install {packages}\n(Debian: apt-get install python3-venv; pip needs network access to PyPI)",
            venv = venv.display(),
            packages = PACKAGES.join(" ")
        );
    }
    assert!(importable(&python), "{imports} fails in {}", venv.display());
    python
}

fn install(venv: &Path, python: &Path) -> Result<(), String> {
    if !python.exists() {
        let out = Command::new("python3")
            .args(["-m", "venv"])
            .arg(venv)
            .output()
            .map_err(|e| format!("cannot run python3: {e}"))?;
        if !out.status.success() {
            return Err(format!(
                "python3 -m venv {} failed: {}",
                venv.display(),
                String::from_utf8_lossy(&out.stderr)
            ));
        }
    }
    let out = Command::new(python)
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
        ])
        .args(PACKAGES)
        .output()
        .map_err(|e| format!("cannot run pip: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "pip install {} failed:\n{}",
            PACKAGES.join(" "),
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    Ok(())
}

/// `bridge/tests/py/NAME`.
pub fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/py")
        .join(name)
}
