//! The lab token: what every write needs when the bridge listens beyond loopback, like a
//! notebook server's token. Made once from the OS RNG and kept in `DIR/lab-token` (mode
//! 0600). It is shown once, as a URL, when it is made and standard output is a terminal;
//! printed anywhere else it would end up in a service's journal, so there the bridge names
//! the file instead ([`sign_in_line`]).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context as _;

use crate::store::ids::Token;

/// File name of the token inside the data dir.
pub const LAB_TOKEN_FILE: &str = "lab-token";

/// The data dir's token, and whether it was made just now.
pub fn load_or_create(data_dir: &Path) -> anyhow::Result<(Token, bool)> {
    let path = data_dir.join(LAB_TOKEN_FILE);
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let token = Token::parse(text.trim()).with_context(|| {
                format!(
                    "{} does not hold a lab token; delete it and restart laptrace to make a new one",
                    path.display()
                )
            })?;
            warn_if_readable_by_others(&path);
            Ok((token, false))
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            let token = Token::random()?;
            write_private(&path, token.as_str())
                .with_context(|| format!("cannot write the lab token to {}", path.display()))?;
            Ok((token, true))
        }
        Err(e) => Err(e).with_context(|| format!("cannot read the lab token {}", path.display())),
    }
}

fn write_private(path: &Path, token: &str) -> std::io::Result<()> {
    let mut options = std::fs::File::options();
    options.write(true).create_new(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt as _;
        options.mode(0o600);
    }
    let mut file = options.open(path)?;
    writeln!(file, "{token}")?;
    file.sync_all()
}

fn warn_if_readable_by_others(path: &Path) {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        if let Ok(meta) = std::fs::metadata(path) {
            let mode = meta.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                tracing::warn!(
                    "{} is readable by other users (mode {mode:o}); run `chmod 600 {}`",
                    path.display(),
                    path.display()
                );
            }
        }
    }
    #[cfg(not(unix))]
    let _ = path;
}

/// A private folder (mode 0700) for a token kept for this run only (no `--data-dir`), so
/// that it need not be printed.
pub fn run_dir() -> anyhow::Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!(
        "laptrace-{}-{}",
        std::process::id(),
        &Token::random()?.as_str()[..8]
    ));
    let mut builder = std::fs::DirBuilder::new();
    #[cfg(unix)]
    {
        use std::os::unix::fs::DirBuilderExt as _;
        builder.mode(0o700);
    }
    builder.create(&dir).with_context(|| {
        format!(
            "cannot make a folder for this run's lab token: {}",
            dir.display()
        )
    })?;
    Ok(dir)
}

/// Where the token is and how it was made, for [`sign_in_line`].
#[derive(Debug, Clone, Copy)]
pub struct TokenFile<'a> {
    pub path: &'a Path,
    /// Made just now (else read from an earlier run).
    pub created: bool,
    /// In the data dir (else in a [`run_dir`], for this run only).
    pub kept: bool,
}

/// The line `laptrace serve` prints about signing in at `base_url` (`http://host:port`).
/// The token itself is in it only when it was just made and `on_terminal`.
pub fn sign_in_line(
    token: &Token,
    file: TokenFile<'_>,
    base_url: &str,
    on_terminal: bool,
) -> String {
    let path = file.path.display();
    let lifetime = if file.kept {
        ""
    } else {
        " (this run only: without --data-dir it is not kept)"
    };
    if on_terminal && file.created {
        format!(
            "Lab token{lifetime}, shown only this once (also in {path}): {base_url}/?token={}",
            token.as_str()
        )
    } else if on_terminal {
        format!("Sign in with the lab token in {path} at {base_url}/login")
    } else {
        format!(
            "Lab token{lifetime} in {path} (not printed: this output may be kept in a log); \
             sign in at {base_url}/login, or open {base_url}/?token=<the file's contents>"
        )
    }
}

/// The host name to print in the token's URL when listening on every address.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .or_else(|_| std::fs::read_to_string("/etc/hostname"))
        .map(|s| s.trim().to_owned())
        .ok()
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| "localhost".to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn made_once_private_and_kept() {
        let dir = std::env::temp_dir().join(format!("laptrace-token-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let (token, created) = load_or_create(&dir).unwrap();
        assert!(created);
        let (again, created) = load_or_create(&dir).unwrap();
        assert!(!created);
        assert_eq!(token, again);
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt as _;
            let mode = std::fs::metadata(dir.join(LAB_TOKEN_FILE))
                .unwrap()
                .permissions()
                .mode();
            assert_eq!(mode & 0o777, 0o600);
        }
        std::fs::write(dir.join(LAB_TOKEN_FILE), "not a token").unwrap();
        let err = format!("{:#}", load_or_create(&dir).unwrap_err());
        assert!(
            err.contains("lab-token") && err.contains("delete it"),
            "{err}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
