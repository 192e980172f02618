//! The project's commands (cargo xtask pattern): `cargo xtask run`, `cargo xtask test`,
//! `cargo xtask bench`, `cargo xtask soak`.
//!
//! Each one first installs what it needs and can install here (the wasm32 target, the
//! pinned wasm-bindgen-cli, Debian packages when running as root, npm packages for the
//! browser tests), and otherwise says exactly what to install.

mod bench;
mod browser;
mod setup;
mod sh;
mod wasm;

use anyhow::{bail, Result};

const USAGE: &str = "\
usage: cargo xtask <command>

commands:
  run [-- SERVE-ARGS]   build the web app and start `laptrace serve --simulate`
                        (or with SERVE-ARGS, e.g. `-- --port /dev/ttyACM0`)
  test                  everything CI runs: fmt, clippy (native + wasm), the API docs
                        (cargo doc, warnings denied), cargo tests, shader validation,
                        browser tests in headless Chromium
  build-web             build the wasm app into web/dist/pkg only
  bench [--no-peers] [--no-criterion] [--no-instrument] [--no-metrics] [--no-wasm]
        [--no-overhead]
                        accuracy and throughput on the BROAD trials: LapTrace (live,
                        offline, the seed's method) and peers (VQF, Fusion, Madgwick,
                        Mahony) in one table; instrument mode on simulated tasks; the
                        live tracker natively and as wasm in headless Chromium; what
                        recording costs the bridge; then the tracker's per-sample cost
  soak [MINUTES]        the long versions of the hardening suite (default 10 minutes):
                        hostile clients while recording, and the proptest campaign over
                        every parser of outside bytes at 100 000 cases per property
";

fn main() -> std::process::ExitCode {
    match dispatch() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            // `{:#}` prints the cause chain on one line; no backtrace even with
            // RUST_BACKTRACE set (the failing command's own output says what went wrong).
            eprintln!("error: {err:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn dispatch() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(command) = args.first() else {
        print!("{USAGE}");
        return Ok(());
    };
    let rest = &args[1..];
    match command.as_str() {
        "run" => run(rest),
        "test" => test(),
        "bench" => bench::run(rest),
        "soak" => soak(rest),
        "build-web" => {
            setup::ensure_web_toolchain()?;
            wasm::build_web()
        }
        "-h" | "--help" | "help" => {
            print!("{USAGE}");
            Ok(())
        }
        other => bail!("unknown command `{other}`\n\n{USAGE}"),
    }
}

/// `cargo xtask run`: the main job.
fn run(args: &[String]) -> Result<()> {
    setup::ensure_web_toolchain()?;
    wasm::build_web()?;
    sh::cargo(&["build", "--locked", "--release", "-p", "laptrace-bridge"])?;
    let serve_args: Vec<&str> = match args.iter().position(|a| a == "--") {
        Some(i) => args[i + 1..].iter().map(String::as_str).collect(),
        None => args.iter().map(String::as_str).collect(),
    };
    let mut cmd = std::process::Command::new(sh::target_dir().join("release/laptrace"));
    cmd.arg("serve");
    if serve_args.is_empty() {
        cmd.arg("--simulate");
    } else {
        cmd.args(&serve_args);
    }
    sh::exec(cmd)
}

/// `cargo xtask soak [MINUTES]`: the hardening suite's long runs, each printing its figures
/// (bridge/README.md, Tests): `tests/hostile.rs` for MINUTES, then `tests/untrusted.rs` at
/// 100 000 cases per property. Release builds: what a lab runs.
fn soak(args: &[String]) -> Result<()> {
    let minutes: f64 = match args.first() {
        None => 10.0,
        Some(m) => m
            .parse()
            .ok()
            .filter(|m: &f64| *m > 0.0)
            .ok_or_else(|| anyhow::anyhow!("soak MINUTES: {m:?} is not a positive number"))?,
    };
    setup::ensure_system_packages()?;
    let run = |test: &str, var: &str, value: String| {
        let mut cmd = sh::cargo_command();
        cmd.args([
            "test",
            "--locked",
            "--release",
            "-p",
            "laptrace-bridge",
            "--test",
            test,
        ])
        .args(["--", "--nocapture"])
        .env(var, value);
        sh::exec(cmd)
    };
    sh::step("hostile clients while recording", || {
        run("hostile", "HOSTILE_SECONDS", format!("{}", minutes * 60.0))
    })?;
    sh::step("untrusted input, 100 000 cases per property", || {
        run("untrusted", "PROPTEST_CASES", "100000".to_owned())
    })
}

/// `cargo xtask test`: the whole suite, as CI runs it.
fn test() -> Result<()> {
    let started = std::time::Instant::now();
    setup::ensure_system_packages()?;
    setup::ensure_web_toolchain()?;
    setup::ensure_browser_test_deps()?;

    sh::step("format", || sh::cargo(&["fmt", "--all", "--check"]))?;
    sh::step("clippy (native)", || {
        sh::cargo(&[
            "clippy",
            "--locked",
            "--workspace",
            "--all-targets",
            "--",
            "-D",
            "warnings",
        ])
    })?;
    sh::step("clippy (wasm32)", || {
        sh::cargo(&[
            "clippy",
            "--locked",
            "-p",
            "laptrace-core",
            "-p",
            "laptrace-web",
            "--target",
            "wasm32-unknown-unknown",
            "--",
            "-D",
            "warnings",
        ])
    })?;
    sh::step("API docs (cargo doc, warnings denied)", docs)?;
    sh::step("web app (wasm)", wasm::build_web)?;
    // Built after the wasm app so that the binary embeds it.
    sh::step("cargo tests (includes WGSL validation with naga)", || {
        sh::cargo(&["test", "--locked", "--workspace"])
    })?;
    sh::step(
        "browser tests (headless Chromium, WebGPU and WebGL2)",
        browser::run_all,
    )?;
    println!(
        "\nall checks passed in {:.0} s",
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// The API reference, as `cargo doc` builds it, with rustdoc's warnings (broken intra-doc
/// links among them) denied: the native crates, then the web app for its own target.
fn docs() -> Result<()> {
    let doc = |args: &[&str]| {
        let mut cmd = sh::cargo_command();
        cmd.args(["doc", "--locked", "--no-deps"]).args(args);
        cmd.env("RUSTDOCFLAGS", "-D warnings");
        sh::exec(cmd)
    };
    doc(&[
        "-p",
        "laptrace-core",
        "-p",
        "laptrace-bridge",
        "-p",
        "xtask",
    ])?;
    doc(&["-p", "laptrace-web", "--target", "wasm32-unknown-unknown"])
}

#[cfg(test)]
mod tests {
    /// The value of `key = "…"` in a TOML file's text (the first such line).
    fn toml_string(text: &str, key: &str) -> Option<String> {
        text.lines()
            .filter(|line| !line.trim_start().starts_with('#'))
            .find_map(|line| {
                let (k, v) = line.split_once('=')?;
                (k.trim() == key).then(|| v.trim().trim_matches('"').to_owned())
            })
    }

    /// The pinned toolchain is the declared minimum: CI builds with exactly the release the
    /// workspace says it needs, so `rust-version` is checked by every build.
    #[test]
    fn the_pinned_toolchain_is_the_declared_rust_version() {
        let root = crate::sh::root();
        let read = |name: &str| std::fs::read_to_string(root.join(name)).unwrap();
        let channel = toml_string(&read("rust-toolchain.toml"), "channel").unwrap();
        let rust_version = toml_string(&read("Cargo.toml"), "rust-version").unwrap();
        assert!(
            channel.split('.').count() == 3
                && channel.chars().all(|c| c.is_ascii_digit() || c == '.'),
            "rust-toolchain.toml must pin a release (e.g. 1.95.0), not {channel:?}"
        );
        assert!(
            channel.starts_with(&format!("{rust_version}.")),
            "rust-toolchain.toml pins {channel} but Cargo.toml says rust-version = {rust_version}: keep them the same release"
        );
    }
}
