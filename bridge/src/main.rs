//! `laptrace`: see `laptrace --help`.

use std::process::ExitCode;

use clap::Parser as _;
use laptrace_bridge::cmd::cli::{Cli, Command};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::prelude::*;

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The one place errors are reported: the message says what and what to do, so no
        // backtrace (which RUST_BACKTRACE would otherwise add to anyhow's Debug output).
        Err(e) => {
            eprintln!("Error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Ports => {
            print!("{}", laptrace_bridge::cmd::ports::list()?);
            Ok(())
        }
        Command::Export(args) => laptrace_bridge::cmd::export::run(&args),
        Command::Process(args) => laptrace_bridge::tracking::process::run(&args),
        Command::Calibrate(args) => laptrace_bridge::cmd::calibrate::run(&args),
        Command::Metrics(args) => laptrace_bridge::cmd::metrics::run(&args),
        Command::Serve(args) => {
            let config = laptrace_bridge::cmd::config::serve_config(args)?;
            tokio::runtime::Runtime::new()?.block_on(laptrace_bridge::cmd::serve::serve(config))
        }
    }
}

/// Logs go to stderr (stdout carries the URL line); `RUST_LOG=debug` or
/// `RUST_LOG=laptrace_bridge=debug` for more.
fn init_logging() {
    let filter = std::env::var("RUST_LOG")
        .ok()
        .and_then(|s| s.parse::<Targets>().ok())
        .unwrap_or_else(|| Targets::new().with_default(tracing::Level::INFO));
    tracing_subscriber::registry()
        .with(tracing_subscriber::fmt::layer().with_writer(std::io::stderr))
        .with(filter)
        .init();
}
