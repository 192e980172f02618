//! `--port PATH --baud N`: reads a serial port and publishes its bytes unchanged.
//!
//! A device that goes away (EOF when a pty's writer dies, EIO on a USB unplug) is reopened
//! every [`REOPEN_PERIOD`] until it comes back, so a replugged Arduino just resumes.

use std::fmt;
use std::io;
use std::path::{Path, PathBuf};
use std::time::Duration;

use tokio::io::AsyncReadExt;
use tokio_serial::{SerialPortBuilderExt, SerialStream};

use crate::relay::{Feed, Relay};

/// The firmware streams continuously; this long without a byte is logged as a stall.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(2);

/// How often a gone device is looked for again.
pub const REOPEN_PERIOD: Duration = Duration::from_millis(500);

/// Bytes asked for per read; at 500000 baud a read rarely returns more than a few hundred.
const READ_BUF_LEN: usize = 4096;

/// Why a port would not open, in the terms a user can act on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpenProblem {
    /// No device at that path.
    NotFound,
    /// The user may not open it.
    PermissionDenied,
    /// Another program holds it.
    Busy,
    /// Anything else (for example a path that is not a serial port).
    Other,
}

/// A port that would not open: names the port, the cause and what to do.
#[derive(Debug)]
pub struct OpenError {
    /// The port's path as given.
    pub path: PathBuf,
    /// The cause, classified.
    pub problem: OpenProblem,
    /// The operating system's words.
    pub detail: String,
}

impl OpenError {
    fn advice(&self) -> &'static str {
        match self.problem {
            OpenProblem::NotFound => "Run `laptrace ports` to see what is connected.",
            OpenProblem::PermissionDenied => {
                "Add yourself to the dialout group (`sudo usermod -aG dialout $USER`, then log out and in again)."
            }
            OpenProblem::Busy => {
                "Is the Arduino IDE's Serial Monitor or another laptrace holding it?"
            }
            OpenProblem::Other => {
                "Is it a serial port? Run `laptrace ports` to see what is connected."
            }
        }
    }
}

impl fmt::Display for OpenError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot open serial port {}: {}. {}",
            self.path.display(),
            self.detail,
            self.advice()
        )
    }
}

impl std::error::Error for OpenError {}

/// Opens `path` for exclusive reading at `baud_bd` (8N1, no flow control).
pub fn open(path: &Path, baud_bd: u32) -> Result<SerialStream, OpenError> {
    tokio_serial::new(path.to_string_lossy(), baud_bd)
        .open_native_async()
        .map_err(|e| OpenError {
            path: path.to_path_buf(),
            problem: classify(&e),
            detail: e.description,
        })
}

fn classify(e: &tokio_serial::Error) -> OpenProblem {
    match e.kind {
        tokio_serial::ErrorKind::Io(io::ErrorKind::NotFound) => OpenProblem::NotFound,
        tokio_serial::ErrorKind::Io(io::ErrorKind::PermissionDenied) => {
            OpenProblem::PermissionDenied
        }
        // serialport reports EBUSY and a held lock as NoDevice.
        tokio_serial::ErrorKind::NoDevice => OpenProblem::Busy,
        // ENODEV / ENXIO: the device node exists but nothing is behind it (mid-unplug).
        _ if e.description.starts_with("No such device") => OpenProblem::NotFound,
        _ => OpenProblem::Other,
    }
}

/// Name of a serial source in `/api/health`.
pub fn source_name(path: &Path) -> String {
    path.display().to_string()
}

/// Starts reading an already opened `port` on its own task.
pub fn spawn(
    relay: &Relay,
    path: PathBuf,
    baud_bd: u32,
    port: SerialStream,
) -> tokio::task::JoinHandle<()> {
    let feed = relay.add_source(source_name(&path));
    tokio::spawn(run(path, baud_bd, port, feed))
}

/// Reads `port` forever, reopening `path` whenever the device goes away.
pub async fn run(path: PathBuf, baud_bd: u32, mut port: SerialStream, mut feed: Feed) {
    let mut buf = vec![0u8; READ_BUF_LEN];
    loop {
        let gone_because = read_until_gone(&path, &mut port, &mut buf, &mut feed).await;
        drop(port);
        feed.device_gone();
        tracing::warn!(
            "{}: device gone ({gone_because}); reopening every {} ms until it is back",
            path.display(),
            REOPEN_PERIOD.as_millis()
        );
        port = reopen(&path, baud_bd).await;
        feed.device_back();
        tracing::info!("{}: device is back", path.display());
    }
}

/// Publishes everything read from `port` until it ends; returns why it ended.
async fn read_until_gone(
    path: &Path,
    port: &mut SerialStream,
    buf: &mut [u8],
    feed: &mut Feed,
) -> String {
    let mut stalled = false;
    loop {
        match tokio::time::timeout(STALL_TIMEOUT, port.read(buf)).await {
            Err(_elapsed) => {
                if !stalled {
                    stalled = true;
                    feed.stalled();
                    tracing::warn!(
                        "{}: no data for {} s (stalled); is the firmware running and the baud rate right?",
                        path.display(),
                        STALL_TIMEOUT.as_secs()
                    );
                }
            }
            Ok(Ok(0)) => return "end of file".to_owned(),
            Ok(Ok(n)) => {
                if stalled {
                    stalled = false;
                    tracing::info!("{}: data again after a stall", path.display());
                }
                feed.push(&buf[..n]);
            }
            Ok(Err(e)) => return e.to_string(),
        }
    }
}

/// Tries to open `path` every [`REOPEN_PERIOD`] until it opens; logs each new problem once.
async fn reopen(path: &Path, baud_bd: u32) -> SerialStream {
    let mut last_problem = None;
    loop {
        tokio::time::sleep(REOPEN_PERIOD).await;
        match open(path, baud_bd) {
            Ok(port) => return port,
            Err(e) => {
                // Not found is the normal state of an unplugged device: say nothing more.
                if last_problem != Some(e.problem) && e.problem != OpenProblem::NotFound {
                    tracing::warn!("{e}");
                }
                last_problem = Some(e.problem);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_port_and_the_remedy() {
        let message = |problem| {
            OpenError {
                path: PathBuf::from("/dev/ttyACM0"),
                problem,
                detail: "detail".into(),
            }
            .to_string()
        };
        // Root cannot be refused, so the integration tests cannot provoke this one.
        let denied = message(OpenProblem::PermissionDenied);
        assert!(denied.starts_with("cannot open serial port /dev/ttyACM0: detail. "));
        assert!(denied.contains("dialout group"), "{denied}");
        assert!(message(OpenProblem::Busy).contains("Serial Monitor"));
        assert!(message(OpenProblem::NotFound).contains("laptrace ports"));
    }
}
