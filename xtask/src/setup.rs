//! Installing what the commands need, when it is missing and can be installed here; saying
//! exactly what to install when it cannot.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Result};

use crate::sh;
use crate::wasm::WASM_BINDGEN_VERSION;

/// Debian packages of the test suite: the browser and its driver, a pty pair for serial
/// tests, and the AVR toolchain with simavr for the firmware.
const DEBIAN_PACKAGES: &[&str] = &[
    "chromium",
    "chromium-driver",
    "socat",
    "gcc-avr",
    "avr-libc",
    "simavr",
    "libsimavr-dev",
    "libelf-dev",
    "arduino-core-avr",
    "arduino-mk",
    "pkg-config",
];

fn is_root() -> bool {
    sh::output({
        let mut c = Command::new("id");
        c.arg("-u");
        c
    })
    .is_some_and(|uid| uid == "0")
}

fn dpkg_installed(package: &str) -> bool {
    Command::new("dpkg-query")
        .args(["-W", "-f=${Status}", package])
        .output()
        .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).contains("install ok installed"))
}

/// Installs the Debian packages that are missing (as root), or says how.
pub fn ensure_system_packages() -> Result<()> {
    let missing: Vec<&str> = DEBIAN_PACKAGES
        .iter()
        .copied()
        .filter(|p| !dpkg_installed(p))
        .collect();
    if missing.is_empty() {
        return Ok(());
    }
    let list = missing.join(" ");
    if !is_root() {
        bail!("missing Debian packages; install them with:\n  sudo apt-get update && sudo apt-get install -y {list}");
    }
    eprintln!("installing Debian packages: {list}");
    sh::exec({
        let mut c = Command::new("apt-get");
        c.args(["update", "-q"]);
        c
    })?;
    let mut c = Command::new("apt-get");
    c.env("DEBIAN_FRONTEND", "noninteractive")
        .args(["install", "-y", "-q", "--no-install-recommends"])
        .args(&missing);
    sh::exec(c)
}

/// Where the wasm-bindgen CLI is: cargo's bin directory first (where we install it).
pub fn wasm_bindgen_path() -> PathBuf {
    let cargo_home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")));
    match cargo_home.map(|h| h.join("bin/wasm-bindgen")) {
        Some(p) if p.exists() => p,
        _ => PathBuf::from("wasm-bindgen"),
    }
}

/// The wasm32 target and the wasm-bindgen CLI of the pinned version.
pub fn ensure_web_toolchain() -> Result<()> {
    let installed_targets = sh::output({
        let mut c = Command::new("rustup");
        c.current_dir(sh::root())
            .args(["target", "list", "--installed"]);
        c
    });
    match installed_targets {
        Some(list) if list.lines().any(|l| l == "wasm32-unknown-unknown") => {}
        Some(_) => sh::exec({
            let mut c = Command::new("rustup");
            c.current_dir(sh::root())
                .args(["target", "add", "wasm32-unknown-unknown"]);
            c
        })?,
        None => eprintln!(
            "note: rustup not found; make sure the wasm32-unknown-unknown target is installed"
        ),
    }
    let version = sh::output({
        let mut c = Command::new(wasm_bindgen_path());
        c.arg("--version");
        c
    });
    let wanted = format!("wasm-bindgen {WASM_BINDGEN_VERSION}");
    if version.as_deref() != Some(wanted.as_str()) {
        eprintln!(
            "installing wasm-bindgen-cli {WASM_BINDGEN_VERSION} (found: {}); takes a few minutes once",
            version.as_deref().unwrap_or("none")
        );
        // Not --locked: its lock file names a crate version the registry mirror lacks.
        sh::cargo(&[
            "install",
            "wasm-bindgen-cli",
            "--version",
            WASM_BINDGEN_VERSION,
        ])?;
    }
    Ok(())
}

/// playwright-core for the browser tests (it drives Debian's Chromium; no browser download).
pub fn ensure_browser_test_deps() -> Result<()> {
    let dir = sh::root().join("tests/browser");
    if dir
        .join("node_modules/playwright-core/package.json")
        .exists()
    {
        return Ok(());
    }
    npm(&dir, "install", "")
}

/// `npm SUBCOMMAND` in `dir`, quietly; says how to install npm when it is missing (`why`:
/// what needs it, in brackets, or empty).
fn npm(dir: &Path, subcommand: &str, why: &str) -> Result<()> {
    if sh::output({
        let mut c = Command::new("npm");
        c.arg("--version");
        c
    })
    .is_none()
    {
        bail!("npm is missing{why}: install Node.js 18 or newer (Debian: apt-get install -y nodejs npm)");
    }
    let mut c = Command::new("npm");
    c.current_dir(dir)
        .args([subcommand, "--no-audit", "--no-fund", "--loglevel=error"]);
    sh::exec(c)
}

/// npm's binaryen (`xtask/web-tools/package.json`, pinned with its lock file), installed
/// there when missing; returns its `wasm-opt` script (run with `node`). Debian's binaryen
/// 108 is not used: its `wasm-opt` writes modules that fail to load.
pub fn ensure_wasm_opt() -> Result<PathBuf> {
    let dir = sh::root().join("xtask/web-tools");
    let tool = dir.join("node_modules/binaryen/bin/wasm-opt");
    if tool.exists() {
        return Ok(tool);
    }
    npm(
        &dir,
        "ci",
        " (the web app's build needs binaryen's wasm-opt from npm)",
    )?;
    if !tool.exists() {
        bail!(
            "npm installed binaryen in {} but {} is missing",
            dir.display(),
            tool.display()
        );
    }
    Ok(tool)
}
