//! `laptrace ports`: the serial ports this machine has, to find the Arduino's path.

use std::fmt::Write as _;

use serialport::{SerialPortInfo, SerialPortType};

/// Lists the ports, sorted by name, as text for the terminal.
pub fn list() -> anyhow::Result<String> {
    // serialport (built without libudev) panics instead of failing when sysfs is absent,
    // as in some containers.
    if cfg!(target_os = "linux") && !std::path::Path::new("/sys/class/tty").is_dir() {
        anyhow::bail!("cannot list serial ports: /sys/class/tty is missing (is /sys mounted?)");
    }
    let mut ports = serialport::available_ports()
        .map_err(|e| anyhow::anyhow!("cannot list serial ports: {e}"))?;
    ports.sort_by(|a, b| a.port_name.cmp(&b.port_name));
    Ok(describe(&ports))
}

/// The listing's text, in the layout of serialport-rs's `list_ports` example.
pub fn describe(ports: &[SerialPortInfo]) -> String {
    let mut out = String::new();
    match ports.len() {
        0 => out.push_str("No ports found.\n"),
        1 => out.push_str("Found 1 port:\n"),
        n => writeln!(out, "Found {n} ports:").unwrap(),
    }
    for port in ports {
        writeln!(out, "  {}", port.port_name).unwrap();
        match &port.port_type {
            SerialPortType::UsbPort(usb) => {
                writeln!(out, "    Type: USB").unwrap();
                writeln!(out, "    VID:PID: {:04x}:{:04x}", usb.vid, usb.pid).unwrap();
                let or_none = |s: &Option<String>| s.clone().unwrap_or_else(|| "(none)".into());
                writeln!(out, "    Manufacturer: {}", or_none(&usb.manufacturer)).unwrap();
                writeln!(out, "    Product: {}", or_none(&usb.product)).unwrap();
                writeln!(out, "    Serial number: {}", or_none(&usb.serial_number)).unwrap();
            }
            SerialPortType::PciPort => writeln!(out, "    Type: PCI").unwrap(),
            SerialPortType::BluetoothPort => writeln!(out, "    Type: Bluetooth").unwrap(),
            SerialPortType::Unknown => writeln!(out, "    Type: unknown").unwrap(),
        }
    }
    out
}
