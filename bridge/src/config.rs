//! `laptrace.toml`: the same settings as `laptrace serve`'s flags, for a lab PC that runs the
//! bridge as a service. Flags win over the file; the file wins over the defaults.
//!
//! ```toml
//! listen = "0.0.0.0:8080"
//! data-dir = "/var/lib/laptrace"
//! port = ["auto"]          # or "/dev/ttyACM0", or a list
//! baud = 500000
//! simulate = false
//! ```
//!
//! Relative paths in the file are relative to the file's folder.

use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context as _};
use serde::Deserialize;

use crate::cli::{ExportArgs, ServeArgs};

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
#[derive(Debug, Clone, Default, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields)]
struct FileConfig {
    simulate: Option<bool>,
    port: Option<OneOrMany>,
    baud: Option<u32>,
    listen: Option<String>,
    #[serde(rename = "data-dir", alias = "data_dir")]
    data_dir: Option<PathBuf>,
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
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServeConfig {
    /// Stream the simulator.
    pub simulate: bool,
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
}

impl Default for ServeConfig {
    fn default() -> Self {
        Self {
            simulate: false,
            ports: Vec::new(),
            baud_bd: DEFAULT_BAUD_BD,
            listen: SocketAddr::from(([127, 0, 0, 1], 8080)),
            data_dir: None,
            config_file: None,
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
            "config file {}: {}\nIts keys are those of `laptrace serve --help`: simulate, port, baud, listen, data-dir",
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
    Ok(ServeConfig {
        simulate: args.simulate || file.simulate.unwrap_or(defaults.simulate),
        ports,
        baud_bd: args.baud_bd.or(file.baud).unwrap_or(defaults.baud_bd),
        listen: args.listen.or(file_listen).unwrap_or(defaults.listen),
        data_dir: args.data_dir.or(file.data_dir.map(in_file)),
        config_file,
    })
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
            "listen = \"0.0.0.0:9000\"\nport = [\"auto\", \"tty0\"]\nbaud = 250000\ndata-dir = \"data\"\nsimulate = true\n",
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
                ports: vec![PortSpec::Auto, PortSpec::Path(dir.join("tty0"))],
                baud_bd: 250_000,
                listen: "0.0.0.0:9000".parse().unwrap(),
                data_dir: Some(dir.join("data")),
                config_file: Some(path.clone()),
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
