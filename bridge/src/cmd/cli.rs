//! The command line: `laptrace serve`, `laptrace export`, `laptrace process`, `laptrace calibrate` and `laptrace ports`.
//!
//! Flags are only what the user typed (no defaults here): [`crate::cmd::config`] merges them with
//! `laptrace.toml`, flags winning, and supplies the defaults.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use crate::export::Format;

/// LapTrace bridge: relays the instrument's frames to browsers, records sessions, serves the app.
#[derive(Debug, Parser)]
#[command(name = "laptrace", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Serve the web app, relay live data to every connected browser, record sessions.
    Serve(ServeArgs),
    /// Write a recorded session as CSV (SI units), JSON (session and summary), raw frames or
    /// MCAP (Foxglove, Rerun).
    Export(ExportArgs),
    /// List serial ports (name, USB VID:PID, manufacturer, product, serial number).
    Ports,
    /// Track a whole file (a BROAD-layout CSV or a recording) and write the poses as CSV.
    Process(crate::cmd::process::ProcessArgs),
    /// Calibrate an IMU (accelerometer and gyro scale, misalignment, bias) from a recording
    /// of the multi-position procedure, and write the calibration as JSON.
    Calibrate(crate::cmd::calibrate::CalibrateArgs),
    /// Skill metrics (path, depth, angular path, smoothness, idle time…) of a trajectory CSV
    /// from `laptrace process --instrument`.
    Metrics(crate::cmd::metrics::MetricsArgs),
}

/// Options of `laptrace serve`; each can also be set in `laptrace.toml` (same names).
#[derive(Debug, Clone, Default, Args)]
pub struct ServeArgs {
    /// Stream the simulated instrument at 1 kHz in real time.
    #[arg(long)]
    pub simulate: bool,

    /// With --simulate: the simulated instruments also do what trainees do, each pulled out
    /// of its port and put back in once a pass of the task (the left one first ~27 s after
    /// the script starts, out 4 s).
    #[arg(long)]
    pub simulate_trainee: bool,

    /// Serial port of an instrument (e.g. /dev/ttyACM0), or `auto` for every Arduino-like USB
    /// serial port (re-scanned every 2 s); repeat for several.
    #[arg(long = "port", value_name = "PATH|auto")]
    pub ports: Vec<PathBuf>,

    /// Baud rate of the serial ports [default: 500000]; 250000, 500000 and 1000000 are exact
    /// on a 16 MHz AVR.
    #[arg(long = "baud", value_name = "N")]
    pub baud_bd: Option<u32>,

    /// Address to listen on [default: 127.0.0.1:8080]; port 0 picks a free one. Other
    /// machines can connect only if this is not a loopback address, and then everything
    /// but the page and share links needs the lab token (docs/ACCESS.md).
    #[arg(long, value_name = "ADDR")]
    pub listen: Option<SocketAddr>,

    /// Record sessions into this folder (the session library, the raw recordings, the lab
    /// token). Without it nothing is recorded.
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,

    /// Configuration file [default: ./laptrace.toml if present, else DIR/laptrace.toml].
    #[arg(long, value_name = "PATH")]
    pub config: Option<PathBuf>,

    /// Serve the tracked instruments over OpenIGTLink on this port (18944 is the standard
    /// one; 0 picks a free one), at the address `--igtl-listen` names. Off unless given.
    #[arg(long, value_name = "PORT")]
    pub igtl_port: Option<u16>,

    /// The address OpenIGTLink listens on [default: 127.0.0.1]. OpenIGTLink has no
    /// authentication: give a network address (0.0.0.0, or one interface's) only where
    /// every machine that reaches it may read the poses, e.g. a navigation PC on its own
    /// cable.
    #[arg(long, value_name = "IP")]
    pub igtl_listen: Option<std::net::IpAddr>,

    /// Poses per second per instrument for OpenIGTLink and `/ws/poses` [default: 60], at
    /// most the sample rate.
    #[arg(long, value_name = "HZ")]
    pub igtl_rate_hz: Option<f64>,

    /// Track the instruments in the bridge (`/ws/poses`, `/api/tracking`) even without
    /// `--igtl-port`.
    #[arg(long)]
    pub track: bool,

    /// The sensor axis along the shaft towards the tip, every instrument without its own
    /// `[instrument.ID]` table in laptrace.toml: x, -x, y, -y, z, -z [default: x, the
    /// simulator's mounting].
    #[arg(long, value_name = "AXIS")]
    pub shaft_axis: Option<laptrace_core::instrument::ShaftAxis>,

    /// IMU to tip along the shaft, metres, likewise [default: 0.40, the simulator's].
    #[arg(long, value_name = "L")]
    pub sensor_to_tip_m: Option<f64>,

    /// A host name the lab opens the bridge by (a DNS name, a TLS proxy's name); repeat for
    /// several. The machine's own name, its addresses and localhost are always allowed;
    /// any other `Host` is refused (DNS rebinding).
    #[arg(long = "allow-host", value_name = "NAME")]
    pub allow_hosts: Vec<String>,

    /// Mark the sign-in cookie `Secure`: for a bridge behind a TLS proxy.
    #[arg(long)]
    pub secure_cookie: bool,

    /// Stop a recording that has run this many minutes (a session forgotten overnight)
    /// [default: 120]; 0: never.
    #[arg(long, value_name = "MIN")]
    pub longest_session_min: Option<u64>,

    /// Keep this much free space in DIR/sessions: a recording does not start below it, and
    /// one that runs is stopped, with the reason in the session [default: 256]; 0: only a
    /// failed write stops it.
    #[arg(long, value_name = "MB")]
    pub min_free_disk_mb: Option<u64>,

    /// Keep a deleted session this many days in the trash, restorable, before it is
    /// deleted for good [default: 30]; 0: deleting is for good at once.
    #[arg(long, value_name = "DAYS")]
    pub trash_days: Option<u64>,
}

/// Options of `laptrace export`.
#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// The session's id (or the first characters of it, if they are unique).
    #[arg(value_name = "SESSION")]
    pub session: String,

    /// What to write.
    #[arg(long, value_enum)]
    pub format: Format,

    /// The folder `laptrace serve --data-dir` records into [default: from laptrace.toml].
    #[arg(long, value_name = "DIR")]
    pub data_dir: Option<PathBuf>,

    /// Write here instead of to standard output: via FILE.tmp, renamed onto FILE once whole
    /// (an existing file is replaced only then).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,

    /// Configuration file [default: ./laptrace.toml if present].
    #[arg(long, value_name = "PATH")]
    pub config: Option<PathBuf>,
}
