//! `laptrace.toml`: the same settings as `laptrace serve`'s flags, for a lab PC that runs the
//! bridge as a service. Flags win over the file; the file wins over the defaults.
//!
//! ```toml
//! listen = "0.0.0.0:8080"
//! data-dir = "/var/lib/laptrace"
//! port = ["auto"]          # or "/dev/ttyACM0", or a list
//! baud = 500000
//! simulate = false
//! simulate-trainee = false # with simulate: withdrawals from the ports, as trainees do
//! igtl-port = 18944        # OpenIGTLink server (off without it)
//! igtl-listen = "127.0.0.1"  # its address: loopback unless a network must reach it
//! igtl-rate-hz = 60
//! track = false            # track in the bridge without OpenIGTLink (/ws/poses)
//! shaft-axis = "x"         # every instrument without its own table
//! sensor-to-tip-m = 0.40
//! allow-host = ["laptrace.hospital.example"]  # names the lab opens it by (Host allowlist)
//! secure-cookie = false    # true behind a TLS proxy: the sign-in cookie is then `Secure`
//!
//! [instrument.0]           # device id 0
//! name = "Left"            # OpenIGTLink names: LeftTipToPivot, LeftShaftToPivot
//! shaft-axis = "x"
//! sensor-to-tip-m = 0.40
//! ```
//!
//! Relative paths in the file are relative to the file's folder.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context as _};
use laptrace_core::instrument::ShaftAxis;
use serde::Deserialize;

use crate::cmd::cli::{ExportArgs, ServeArgs};
use crate::store::sessions::DEFAULT_TRASH_KEEP;
use crate::store::RecordingLimits;
use crate::tracking::{InstrumentConfig, TrackingConfig};

/// Name of the configuration file looked for by default.
pub const CONFIG_FILE: &str = "laptrace.toml";

/// Default `--baud`.
pub const DEFAULT_BAUD_BD: u32 = 500_000;

/// One string or a list of them (`port = "auto"` or `port = ["/dev/ttyACM0", "auto"]`).
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(untagged)]
enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

/// The file's keys: the flags' names.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    simulate: Option<bool>,
    #[serde(rename = "simulate-trainee", alias = "simulate_trainee")]
    simulate_trainee: Option<bool>,
    port: Option<OneOrMany>,
    baud: Option<u32>,
    listen: Option<String>,
    #[serde(rename = "data-dir", alias = "data_dir")]
    data_dir: Option<PathBuf>,
    #[serde(rename = "igtl-port")]
    igtl_port: Option<u16>,
    #[serde(rename = "igtl-listen")]
    igtl_listen: Option<std::net::IpAddr>,
    #[serde(rename = "igtl-rate-hz")]
    igtl_rate_hz: Option<f64>,
    track: Option<bool>,
    #[serde(rename = "shaft-axis")]
    shaft_axis: Option<String>,
    #[serde(rename = "sensor-to-tip-m")]
    sensor_to_tip_m: Option<f64>,
    /// `[instrument.ID]` tables, by device id as text.
    instrument: Option<BTreeMap<String, FileInstrument>>,
    #[serde(rename = "allow-host")]
    allow_host: Option<OneOrMany>,
    #[serde(rename = "secure-cookie")]
    secure_cookie: Option<bool>,
    #[serde(rename = "longest-session-min")]
    longest_session_min: Option<u64>,
    #[serde(rename = "min-free-disk-mb")]
    min_free_disk_mb: Option<u64>,
    #[serde(rename = "trash-days")]
    trash_days: Option<u64>,
}

/// An `[instrument.ID]` table.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileInstrument {
    name: Option<String>,
    #[serde(rename = "shaft-axis")]
    shaft_axis: Option<String>,
    #[serde(rename = "sensor-to-tip-m")]
    sensor_to_tip_m: Option<f64>,
}

/// A serial source to read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum PortSpec {
    /// Every Arduino-like USB serial port, now and later.
    Auto,
    /// This path.
    Path(PathBuf),
}

impl PortSpec {
    fn from_path(path: PathBuf) -> Self {
        if path.as_os_str() == "auto" {
            Self::Auto
        } else {
            Self::Path(path)
        }
    }
}

/// What `laptrace serve` runs with, every default filled in.
#[derive(Debug, Clone, PartialEq)]
pub struct ServeConfig {
    /// Stream the simulator.
    pub simulate: bool,
    /// The simulator's instruments also withdraw from their ports (with `simulate`).
    pub simulate_trainee: bool,
    /// Serial sources.
    pub ports: Vec<PortSpec>,
    /// Baud rate of every port.
    pub baud_bd: u32,
    /// Where to listen.
    pub listen: SocketAddr,
    /// Where to record, if anywhere.
    pub data_dir: Option<PathBuf>,
    /// The configuration file that was read, if any.
    pub config_file: Option<PathBuf>,
    /// The OpenIGTLink server's address (`--igtl-listen`, loopback by default, and
    /// `--igtl-port`), if asked for.
    pub igtl: Option<SocketAddr>,
    /// Run the tracking service (implied by `igtl`).
    pub track: bool,
    /// The instruments and the publishing rate.
    pub tracking: TrackingConfig,
    /// Host names the bridge answers for besides its own name, addresses and `localhost`.
    pub allow_hosts: Vec<String>,
    /// Mark the sign-in cookie `Secure` (the bridge is behind a TLS proxy).
    pub secure_cookie: bool,
    /// When a recording may not start, and when one is stopped.
    pub limits: RecordingLimits,
    /// How long a deleted session stays in the trash.
    pub trash_keep: Duration,
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            simulate: false,
            simulate_trainee: false,
            ports: Vec::new(),
            baud_bd: DEFAULT_BAUD_BD,
            listen: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: None,
            config_file: None,
            igtl: None,
            track: false,
            tracking: TrackingConfig::default(),
            allow_hosts: Vec::new(),
            secure_cookie: false,
            limits: RecordingLimits::default(),
            trash_keep: DEFAULT_TRASH_KEEP,
        }
    }
}

/// The file to read: `--config PATH` (which must exist), else `./laptrace.toml`, else
/// `DIR/laptrace.toml` for the `--data-dir` flag's DIR; `None` if none exists.
fn find(config: Option<&Path>, data_dir: Option<&Path>) -> anyhow::Result<Option<PathBuf>> {
    if let Some(path) = config {
        if !path.is_file() {
            bail!(
                "config file {} does not exist; check the --config path",
                path.display()
            );
        }
        return Ok(Some(path.to_path_buf()));
    }
    let local = PathBuf::from(CONFIG_FILE);
    if local.is_file() {
        return Ok(Some(local));
    }
    Ok(data_dir
        .map(|dir| dir.join(CONFIG_FILE))
        .filter(|p| p.is_file()))
}

fn load(path: &Path) -> anyhow::Result<FileConfig> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("cannot read config file {}", path.display()))?;
    toml::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "config file {}: {}\nIts keys are those of `laptrace serve --help`: simulate, simulate-trainee, port, baud, listen, data-dir, igtl-port, igtl-listen, igtl-rate-hz, track, shaft-axis, sensor-to-tip-m, allow-host, secure-cookie, longest-session-min, min-free-disk-mb, trash-days, and [instrument.ID] tables (name, shaft-axis, sensor-to-tip-m)",
            path.display(),
            e.to_string().trim_end()
        )
    })
}

fn relative_to(file: &Path, path: PathBuf) -> PathBuf {
    if path.is_absolute() {
        return path;
    }
    match file.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => dir.join(path),
        _ => path,
    }
}

/// Merges `args` over the configuration file over the defaults.
pub fn serve_config(args: ServeArgs) -> anyhow::Result<ServeConfig> {
    let config_file = find(args.config.as_deref(), args.data_dir.as_deref())?;
    let file = match &config_file {
        Some(path) => load(path)?,
        None => FileConfig::default(),
    };
    let in_file = |p: PathBuf| match &config_file {
        Some(f) => relative_to(f, p),
        None => p,
    };
    let defaults = ServeConfig::default();
    let file_listen = match &file.listen {
        Some(text) => Some(text.parse::<SocketAddr>().map_err(|_| {
            anyhow::anyhow!(
                "config file {}: listen = {text:?} is not an address like \"0.0.0.0:8080\"",
                config_file.as_deref().unwrap_or(Path::new("?")).display()
            )
        })?),
        None => None,
    };
    let file_name = config_file
        .as_deref()
        .unwrap_or(Path::new("?"))
        .display()
        .to_string();
    let tracking = tracking_config(&args, &file, &file_name)?;
    let limits = recording_limits(&args, &file);
    let trash_keep = args
        .trash_days
        .or(file.trash_days)
        .map_or(DEFAULT_TRASH_KEEP, |days| {
            Duration::from_secs(days.saturating_mul(86_400))
        });
    let ports = if args.ports.is_empty() {
        match file.port {
            None => Vec::new(),
            Some(OneOrMany::One(p)) => vec![p],
            Some(OneOrMany::Many(ps)) => ps,
        }
        .into_iter()
        .map(|p| match p.as_str() {
            "auto" => PortSpec::Auto,
            _ => PortSpec::Path(in_file(PathBuf::from(p))),
        })
        .collect()
    } else {
        args.ports.into_iter().map(PortSpec::from_path).collect()
    };
    let listen = args.listen.or(file_listen).unwrap_or(defaults.listen);
    let allow_hosts = if args.allow_hosts.is_empty() {
        match file.allow_host {
            None => Vec::new(),
            Some(OneOrMany::One(h)) => vec![h],
            Some(OneOrMany::Many(hs)) => hs,
        }
    } else {
        args.allow_hosts
    };
    if let Some(bad) = allow_hosts
        .iter()
        .find(|h| h.trim().is_empty() || h.contains(['/', ':', ' ', '@']))
    {
        bail!("allow-host {bad:?} is not a host name; give a name like laptrace.hospital.example (no scheme, port or path)");
    }
    // Loopback unless asked: OpenIGTLink has no authentication, whatever `listen` is.
    let igtl_ip = args
        .igtl_listen
        .or(file.igtl_listen)
        .unwrap_or(std::net::Ipv4Addr::LOCALHOST.into());
    let igtl = args
        .igtl_port
        .or(file.igtl_port)
        .map(|port| SocketAddr::new(igtl_ip, port));
    Ok(ServeConfig {
        simulate: args.simulate || file.simulate.unwrap_or(defaults.simulate),
        simulate_trainee: args.simulate_trainee
            || file.simulate_trainee.unwrap_or(defaults.simulate_trainee),
        ports,
        baud_bd: args.baud_bd.or(file.baud).unwrap_or(defaults.baud_bd),
        listen,
        data_dir: args.data_dir.or(file.data_dir.map(in_file)),
        config_file,
        track: igtl.is_some() || args.track || file.track.unwrap_or(false),
        igtl,
        tracking,
        allow_hosts,
        secure_cookie: args.secure_cookie || file.secure_cookie.unwrap_or(false),
        limits,
        trash_keep,
    })
}

/// `--longest-session-min` and `--min-free-disk-mb` over the file over the defaults; 0 turns
/// a limit off.
fn recording_limits(args: &ServeArgs, file: &FileConfig) -> RecordingLimits {
    let defaults = RecordingLimits::default();
    let longest_session = match args.longest_session_min.or(file.longest_session_min) {
        None => defaults.longest_session,
        Some(0) => None,
        Some(min) => Some(Duration::from_secs(min.saturating_mul(60))),
    };
    let min_free_bytes = args
        .min_free_disk_mb
        .or(file.min_free_disk_mb)
        .map_or(defaults.min_free_bytes, |mb| mb.saturating_mul(1_000_000));
    RecordingLimits {
        longest_session,
        min_free_bytes,
    }
}

/// Longest instrument name: `<name>ShaftToPivot` must fit OpenIGTLink's 20-byte names.
const MAX_INSTRUMENT_NAME_BYTES: usize = 20 - "ShaftToPivot".len();

fn axis(text: &str, whence: &str) -> anyhow::Result<ShaftAxis> {
    text.parse()
        .map_err(|e| anyhow::anyhow!("{whence}: shaft-axis: {e}"))
}

fn sensor_to_tip(m: f64, whence: &str) -> anyhow::Result<f64> {
    if !(m.is_finite() && m > 0.0 && m < 5.0) {
        bail!("{whence}: sensor-to-tip-m = {m} must be between 0 and 5 metres (IMU to tip along the shaft)");
    }
    Ok(m)
}

/// The instruments: flags over the file's top-level keys over the simulator's geometry;
/// `[instrument.ID]` tables over those, per device.
fn tracking_config(
    args: &ServeArgs,
    file: &FileConfig,
    file_name: &str,
) -> anyhow::Result<TrackingConfig> {
    let mut config = TrackingConfig::default();
    let whence = format!("config file {file_name}");
    if let Some(a) = &file.shaft_axis {
        config.default.shaft_axis = axis(a, &whence)?;
    }
    if let Some(m) = file.sensor_to_tip_m {
        config.default.sensor_to_tip_m = sensor_to_tip(m, &whence)?;
    }
    if let Some(a) = args.shaft_axis {
        config.default.shaft_axis = a;
    }
    if let Some(m) = args.sensor_to_tip_m {
        config.default.sensor_to_tip_m = sensor_to_tip(m, "--sensor-to-tip-m")?;
    }
    for (id, table) in file.instrument.iter().flatten() {
        let whence = format!("config file {file_name}: [instrument.{id}]");
        let device_id: u8 = id.parse().map_err(|_| {
            anyhow::anyhow!("{whence}: the table's name must be a device id, 0 to 254")
        })?;
        let mut i = InstrumentConfig {
            name: table.name.clone(),
            ..config.default.clone()
        };
        if let Some(name) = &i.name {
            if name.is_empty()
                || name.len() > MAX_INSTRUMENT_NAME_BYTES
                || !name.chars().all(|c| c.is_ascii_alphanumeric())
            {
                bail!("{whence}: name = {name:?} must be 1 to {MAX_INSTRUMENT_NAME_BYTES} letters or digits (OpenIGTLink device names are 20 bytes)");
            }
        }
        if let Some(a) = &table.shaft_axis {
            i.shaft_axis = axis(a, &whence)?;
        }
        if let Some(m) = table.sensor_to_tip_m {
            i.sensor_to_tip_m = sensor_to_tip(m, &whence)?;
        }
        config.devices.insert(device_id, i);
    }
    let rate_hz = args.igtl_rate_hz.or(file.igtl_rate_hz);
    if let Some(hz) = rate_hz {
        if !(hz.is_finite() && hz > 0.0 && hz <= 10_000.0) {
            bail!("igtl-rate-hz = {hz}: give a rate between 0 and 10000 poses per second (at most the sample rate takes effect)");
        }
        config.rate_hz = hz;
    }
    Ok(config)
}

/// The data dir `laptrace export` reads: `--data-dir`, else the configuration file's.
pub fn export_data_dir(args: &ExportArgs) -> anyhow::Result<PathBuf> {
    if let Some(dir) = &args.data_dir {
        return Ok(dir.clone());
    }
    if let Some(path) = find(args.config.as_deref(), None)? {
        if let Some(dir) = load(&path)?.data_dir {
            return Ok(relative_to(&path, dir));
        }
    }
    bail!(
        "which sessions? Pass --data-dir DIR, the folder `laptrace serve --data-dir` records into"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, text: &str) -> PathBuf {
        std::fs::create_dir_all(dir).unwrap();
        let path = dir.join(CONFIG_FILE);
        std::fs::write(&path, text).unwrap();
        path
    }

    fn temp(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("laptrace-config-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    #[test]
    fn flags_win_over_the_file_which_wins_over_defaults() {
        let dir = temp("merge");
        let path = write(
            &dir,
            "listen = \"0.0.0.0:9000\"\nport = [\"auto\", \"tty0\"]\nbaud = 250000\ndata-dir = \"data\"\nsimulate = true\nsimulate-trainee = true\n",
        );
        let from_file = serve_config(ServeArgs {
            config: Some(path.clone()),
            ..ServeArgs::default()
        })
        .unwrap();
        assert_eq!(
            from_file,
            ServeConfig {
                simulate: true,
                simulate_trainee: true,
                ports: vec![PortSpec::Auto, PortSpec::Path(dir.join("tty0"))],
                baud_bd: 250_000,
                listen: "0.0.0.0:9000".parse().unwrap(),
                data_dir: Some(dir.join("data")),
                config_file: Some(path.clone()),
                ..ServeConfig::default()
            }
        );
        let flags = serve_config(ServeArgs {
            config: Some(path),
            ports: vec!["/dev/ttyACM0".into()],
            baud_bd: Some(1_000_000),
            listen: Some("127.0.0.1:0".parse().unwrap()),
            data_dir: Some("/elsewhere".into()),
            ..ServeArgs::default()
        })
        .unwrap();
        assert_eq!(flags.ports, vec![PortSpec::Path("/dev/ttyACM0".into())]);
        assert_eq!(flags.baud_bd, 1_000_000);
        assert_eq!(flags.listen, "127.0.0.1:0".parse().unwrap());
        assert_eq!(flags.data_dir, Some("/elsewhere".into()));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn instruments_and_openigtlink_from_the_file_and_flags() {
        let dir = temp("instruments");
        let path = write(
            &dir,
            "listen = \"0.0.0.0:9000\"\nigtl-port = 18944\nigtl-rate-hz = 30\nshaft-axis = \"-y\"\n\n[instrument.1]\nname = \"Grasper\"\nsensor-to-tip-m = 0.45\n",
        );
        let config = serve_config(ServeArgs {
            config: Some(path.clone()),
            ..ServeArgs::default()
        })
        .unwrap();
        // Loopback, although `listen` is not: OpenIGTLink has no authentication.
        assert_eq!(config.igtl, Some("127.0.0.1:18944".parse().unwrap()));
        assert!(config.track);
        let t = &config.tracking;
        assert_eq!(t.rate_hz, 30.0);
        assert_eq!(t.instrument(0).shaft_axis, ShaftAxis::NegY);
        assert_eq!(t.instrument(0).sensor_to_tip_m, 0.40);
        assert_eq!(t.name(0), "Left");
        assert_eq!(t.instrument(1).shaft_axis, ShaftAxis::NegY);
        assert_eq!(t.instrument(1).sensor_to_tip_m, 0.45);
        assert_eq!(t.name(1), "Grasper");
        assert_eq!(t.name(2), "Dev2");
        // Flags win; a network address only when asked for.
        let flags = serve_config(ServeArgs {
            config: Some(path),
            listen: Some("127.0.0.1:0".parse().unwrap()),
            igtl_port: Some(0),
            igtl_listen: Some("0.0.0.0".parse().unwrap()),
            shaft_axis: Some(ShaftAxis::PosZ),
            ..ServeArgs::default()
        })
        .unwrap();
        assert_eq!(flags.igtl, Some("0.0.0.0:0".parse().unwrap()));
        assert_eq!(flags.tracking.instrument(0).shaft_axis, ShaftAxis::PosZ);
        // Off unless asked for.
        let none = serve_config(ServeArgs {
            config: Some(write(&dir, "simulate = true\n")),
            ..ServeArgs::default()
        })
        .unwrap();
        assert_eq!(
            (none.igtl, none.track, none.simulate_trainee),
            (None, false, false)
        );
        for (bad, says) in [
            ("shaft-axis = \"w\"\n", "unknown shaft axis"),
            ("igtl-rate-hz = 0\n", "igtl-rate-hz"),
            ("[instrument.x]\n", "device id"),
            (
                "[instrument.0]\nname = \"AVeryLongName\"\n",
                "letters or digits",
            ),
            ("[instrument.0]\nsensor-to-tip-m = -1\n", "between 0 and 5"),
        ] {
            let err = serve_config(ServeArgs {
                config: Some(write(&dir, bad)),
                ..ServeArgs::default()
            })
            .unwrap_err()
            .to_string();
            assert!(err.contains(says), "{bad}: {err}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_data_dirs_file_is_found_and_bad_files_are_named() {
        let dir = temp("found");
        write(&dir, "port = \"auto\"\n");
        let config = serve_config(ServeArgs {
            data_dir: Some(dir.clone()),
            ..ServeArgs::default()
        })
        .unwrap();
        if !Path::new(CONFIG_FILE).is_file() {
            assert_eq!(config.ports, vec![PortSpec::Auto]);
        }
        let bad = write(&dir, "prot = \"auto\"\n");
        let err = serve_config(ServeArgs {
            config: Some(bad.clone()),
            ..ServeArgs::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            err.contains(&bad.display().to_string()) && err.contains("prot"),
            "{err}"
        );
        let bad = write(&dir, "listen = \"everywhere\"\n");
        let err = serve_config(ServeArgs {
            config: Some(bad),
            ..ServeArgs::default()
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("not an address"), "{err}");
        let missing = serve_config(ServeArgs {
            config: Some(dir.join("nope.toml")),
            ..ServeArgs::default()
        });
        assert!(missing.unwrap_err().to_string().contains("does not exist"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
