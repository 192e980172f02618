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
//! 4. Runs the criterion benchmark of the live tracker's per-sample cost
//!    (`core/benches/tracker.rs`), unless `--no-criterion`.
//!
//! The trials are read from `$LAPTRACE_BROAD_DIR`, else `../shared/data/broad` next to the
//! repository.

use std::path::PathBuf;
use std::process::Command;

use anyhow::{bail, Context, Result};

use crate::sh;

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

/// `cargo xtask bench [--no-peers] [--no-criterion] [-- ARGS for core/benches/broad.rs]`.
pub fn run(args: &[String]) -> Result<()> {
    let mut peers = true;
    let mut criterion = true;
    let mut extra: Vec<String> = Vec::new();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--no-peers" => peers = false,
            "--no-criterion" => criterion = false,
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
        let mut cmd = sh::cargo_command();
        cmd.args([
            "bench",
            "-q",
            "-p",
            "laptrace-core",
            "--bench",
            "broad",
            "--",
        ]);
        if peers {
            cmd.arg("--peers").arg(&peers_out);
        }
        cmd.args(&extra);
        cmd.env("LAPTRACE_BROAD_DIR", &broad);
        sh::exec(cmd)
    })?;
    if criterion {
        sh::step("live tracker per-sample cost (criterion)", || {
            let mut cmd = sh::cargo_command();
            cmd.args(["bench", "-q", "-p", "laptrace-core", "--bench", "tracker"]);
            cmd.env("LAPTRACE_BROAD_DIR", &broad);
            sh::exec(cmd)
        })?;
    }
    Ok(())
}
