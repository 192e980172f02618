//! The browser tests: Node + playwright-core driving Debian's headless Chromium against the
//! real `laptrace` binary (which embeds the freshly built wasm app).

use std::process::Command;

use anyhow::{bail, Result};

use crate::sh;

/// The test scripts under `tests/browser`, run in this order.
const SCRIPTS: &[&str] = &["live.mjs", "replay.mjs"];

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
    for script in SCRIPTS {
        let mut cmd = Command::new("node");
        cmd.current_dir(sh::root().join("tests/browser"))
            .arg(script)
            .env("LAPTRACE_BIN", &bin)
            .env("SCREENSHOT_DIR", &screenshots);
        sh::exec(cmd)?;
    }
    eprintln!("screenshots: {}", screenshots.display());
    Ok(())
}
