//! The `laptrace` commands: the command line's flags, `laptrace.toml`, and one module per
//! subcommand that is more than a call into the library.

pub mod calibrate;
pub mod cli;
pub mod config;
pub mod export;
pub mod metrics;
pub mod ports;
pub mod process;
pub mod progress;
pub mod serve;
