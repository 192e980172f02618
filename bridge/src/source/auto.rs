//! `--port auto`: every USB serial port whose vendor is Arduino-like, looked for every
//! [`SCAN_PERIOD`]; each port found gets its own reader (which then reopens it by itself
//! after an unplug, like any `--port PATH`).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::time::Duration;

use serialport::{SerialPortInfo, SerialPortType};

use crate::relay::Relay;
use crate::source::serial::{self, OpenProblem};

/// How often the ports are listed again.
pub const SCAN_PERIOD: Duration = Duration::from_secs(2);

/// USB vendor ids of Arduino boards and of the USB-serial chips on their clones.
pub const ARDUINO_LIKE_VIDS: [(u16, &str); 5] = [
    (0x2341, "Arduino"),
    (0x2a03, "Arduino.org"),
    (0x1a86, "QinHeng CH340"),
    (0x0403, "FTDI"),
    (0x10c4, "Silicon Labs CP210x"),
];

/// Whether `port` is a USB serial port of an Arduino-like vendor.
pub fn is_arduino_like(port: &SerialPortInfo) -> bool {
    match &port.port_type {
        SerialPortType::UsbPort(usb) => ARDUINO_LIKE_VIDS.iter().any(|(vid, _)| *vid == usb.vid),
        _ => false,
    }
}

/// The Arduino-like ports present now, sorted (none where ports cannot be listed).
pub fn arduino_ports() -> Vec<PathBuf> {
    // serialport (without libudev) panics instead of failing when sysfs is absent.
    if cfg!(target_os = "linux") && !Path::new("/sys/class/tty").is_dir() {
        return Vec::new();
    }
    let mut ports: Vec<PathBuf> = serialport::available_ports()
        .unwrap_or_default()
        .into_iter()
        .filter(is_arduino_like)
        .map(|p| PathBuf::from(p.port_name))
        .collect();
    ports.sort();
    ports
}

fn canonical(path: &Path) -> PathBuf {
    path.canonicalize().unwrap_or_else(|_| path.to_path_buf())
}

/// Scans forever, starting a reader for each new Arduino-like port; `taken` are the ports
/// already read through `--port PATH`.
pub fn spawn(relay: &Relay, baud_bd: u32, taken: &[PathBuf]) -> tokio::task::JoinHandle<()> {
    let relay = relay.clone();
    let mut known: BTreeSet<PathBuf> = taken.iter().map(|p| canonical(p)).collect();
    tokio::spawn(async move {
        let mut told: BTreeMap<PathBuf, OpenProblem> = BTreeMap::new();
        let mut said_none = false;
        loop {
            let found = tokio::task::spawn_blocking(arduino_ports)
                .await
                .unwrap_or_default();
            if found.is_empty() && !said_none {
                said_none = true;
                tracing::info!(
                    "--port auto: no Arduino-like USB serial port yet; looking every {} s",
                    SCAN_PERIOD.as_secs()
                );
            }
            for path in found {
                if known.contains(&canonical(&path)) {
                    continue;
                }
                match serial::open(&path, baud_bd) {
                    Ok(port) => {
                        tracing::info!(
                            "--port auto: found {}, open at {baud_bd} baud",
                            path.display()
                        );
                        known.insert(canonical(&path));
                        told.remove(&path);
                        serial::spawn(&relay, path, baud_bd, port);
                    }
                    Err(e) => {
                        // Say each problem of a port once, not every scan.
                        if told.get(&path) != Some(&e.problem) {
                            tracing::warn!("--port auto: {e}");
                            told.insert(path, e.problem);
                        }
                    }
                }
            }
            tokio::time::sleep(SCAN_PERIOD).await;
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serialport::UsbPortInfo;

    fn usb(vid: u16) -> SerialPortInfo {
        SerialPortInfo {
            port_name: "/dev/ttyUSB0".into(),
            port_type: SerialPortType::UsbPort(UsbPortInfo {
                vid,
                pid: 0x0043,
                serial_number: None,
                manufacturer: None,
                product: None,
            }),
        }
    }

    #[test]
    fn arduino_vendors_and_usb_serial_chips_only() {
        for vid in [0x2341, 0x2a03, 0x1a86, 0x0403, 0x10c4] {
            assert!(is_arduino_like(&usb(vid)), "{vid:04x}");
        }
        assert!(!is_arduino_like(&usb(0x046d)));
        let pci = SerialPortInfo {
            port_name: "/dev/ttyS0".into(),
            port_type: SerialPortType::PciPort,
        };
        assert!(!is_arduino_like(&pci));
    }
}
