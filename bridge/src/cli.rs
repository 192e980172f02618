//! The command line: `laptrace serve` and `laptrace ports`.

use std::net::SocketAddr;
use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// LapTrace bridge: relays the instrument's frames to browsers and serves the app.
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
    /// Serve the web app and relay live data to every connected browser.
    Serve(ServeArgs),
    /// List serial ports (name, USB VID:PID, manufacturer, product, serial number).
    Ports,
}

/// Options of `laptrace serve`.
#[derive(Debug, Clone, Args)]
pub struct ServeArgs {
    /// Stream the simulated instrument at 1 kHz in real time.
    #[arg(long)]
    pub simulate: bool,

    /// Serial port of an instrument (e.g. /dev/ttyACM0); repeat for several.
    #[arg(long = "port", value_name = "PATH")]
    pub ports: Vec<PathBuf>,

    /// Baud rate of the serial ports; 250000, 500000 and 1000000 are exact on a 16 MHz AVR.
    #[arg(long = "baud", value_name = "N", default_value_t = 500_000)]
    pub baud_bd: u32,

    /// Address to listen on; port 0 picks a free one. Other machines can connect only if
    /// this is not a loopback address.
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:8080")]
    pub listen: SocketAddr,
}
