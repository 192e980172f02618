//! Output files that appear whole or not at all: written to `OUT.tmp`, fsynced, renamed onto
//! `OUT`, and the folder fsynced, so an interrupted `laptrace export`, `process` or
//! `calibrate` never leaves a torn file under the name a script waits for, nor overwrites a
//! good one with half of a new one (rename(2) is atomic within a file system).

use std::ffi::OsString;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::anyhow;

/// `path` with `.tmp` appended to its file name.
pub fn temporary_path(path: &Path) -> PathBuf {
    let mut name: OsString = path.file_name().map(OsString::from).unwrap_or_default();
    name.push(".tmp");
    path.with_file_name(name)
}

/// Writes `bytes` to `OUT.tmp`, flushes it to disk, renames it onto `out` and flushes the
/// folder (so the rename survives a power cut too); on any failure the temporary file is
/// removed and `out` is as it was.
pub fn write_atomically(out: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    write_atomically_with(out, |w| Ok(w.write_all(bytes)?))
}

/// [`write_atomically`] of what `write` writes (buffered), so that a large output need not
/// be in memory at once; an error of `write` removes the temporary file and is returned as
/// it is.
pub fn write_atomically_with(
    out: &Path,
    write: impl FnOnce(&mut dyn Write) -> anyhow::Result<()>,
) -> anyhow::Result<()> {
    let tmp = temporary_path(out);
    let cannot = |e: std::io::Error| anyhow!("cannot write {}: {e}", out.display());
    let result = (|| -> anyhow::Result<()> {
        let mut w = BufWriter::with_capacity(1 << 16, File::create(&tmp).map_err(cannot)?);
        // A bare I/O error is the output's (the readers' errors carry their own context).
        write(&mut w).map_err(|e| {
            if e.chain().count() == 1 {
                match e.downcast::<std::io::Error>() {
                    Ok(io) => cannot(io),
                    Err(e) => e,
                }
            } else {
                e
            }
        })?;
        let file = w.into_inner().map_err(|e| cannot(e.into_error()))?;
        file.sync_all().map_err(cannot)?;
        std::fs::rename(&tmp, out).map_err(cannot)?;
        sync_folder_of(out).map_err(cannot)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// fsync(2) of `path`'s folder, which makes a rename in it durable (a no-op where folders
/// cannot be opened, as on Windows).
fn sync_folder_of(path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        let folder = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        File::open(folder)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporary_name() {
        assert_eq!(
            temporary_path(Path::new("/a/b/out.csv")),
            PathBuf::from("/a/b/out.csv.tmp")
        );
    }

    #[test]
    fn a_failed_write_leaves_the_old_file() {
        let dir = std::env::temp_dir().join(format!("laptrace-out-file-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("out.csv");
        write_atomically(&out, b"old\n").unwrap();
        let err = write_atomically_with(&out, |w| {
            w.write_all(b"half of a new")?;
            Err(anyhow!("the input ended early"))
        })
        .unwrap_err();
        assert_eq!(err.to_string(), "the input ended early");
        assert_eq!(std::fs::read(&out).unwrap(), b"old\n");
        assert!(!temporary_path(&out).exists());
        write_atomically(&out, b"new\n").unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"new\n");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
