//! Why a recording stopped, and the limits that stop one the lab forgot or one the disk can
//! no longer hold: the longest session, and the free space the recordings' folder must keep.
//!
//! A forgotten recording left overnight at 2 × 1 kHz is ~2 GB and an assessment that no one
//! wants; a disk that fills up takes the library (SQLite needs room to commit) and the
//! operating system's logs with it. Both are stopped cleanly, with the reason stored in the
//! session's row and shown by the page, instead of found in the morning.

use std::path::Path;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// Default [`RecordingLimits::longest_session`]: longer than any training task.
pub const DEFAULT_LONGEST_SESSION: Duration = Duration::from_secs(2 * 3600);

/// Default [`RecordingLimits::min_free_bytes`]: minutes of recording at 2 × 1 kHz (25 kB/s
/// per device), and room for SQLite's journal and the system's logs.
pub const DEFAULT_MIN_FREE_BYTES: u64 = 256_000_000;

/// How often the open recording is checked against the limits.
pub const WATCH_PERIOD: Duration = Duration::from_secs(1);

/// The limits a recording runs under (`laptrace serve --longest-session-min`,
/// `--min-free-disk-mb`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RecordingLimits {
    /// A recording is stopped when it has run this long; `None`: never.
    pub longest_session: Option<Duration>,
    /// A recording does not start, and one that runs is stopped, when the recordings'
    /// folder has less free space than this (0: only a failed write stops it).
    pub min_free_bytes: u64,
}

impl Default for RecordingLimits {
    fn default() -> Self {
        Self {
            longest_session: Some(DEFAULT_LONGEST_SESSION),
            min_free_bytes: DEFAULT_MIN_FREE_BYTES,
        }
    }
}

/// Why a session's recording ended. Stored as JSON in its row (`stop_json`) and sent in its
/// `stop` field (docs/SESSIONS-API.md), with [`StopReason::sentence`] as `message`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum StopReason {
    /// Stopped through the API (the page's Stop button, a script).
    Requested,
    /// The bridge was shut down (Ctrl-C, SIGTERM) while it recorded.
    Shutdown,
    /// It reached the longest session allowed.
    LongestSession {
        /// The limit, seconds.
        limit_s: u64,
    },
    /// The recordings' folder fell below its free-space threshold.
    DiskLow {
        /// Free bytes when it was stopped.
        free_bytes: u64,
        /// The threshold.
        min_free_bytes: u64,
    },
    /// Writing the recording failed; the file ends at the last whole frame written.
    WriteFailed {
        /// The operating system's words.
        error: String,
    },
    /// Closed by start-up recovery: the bridge had stopped without closing it.
    Recovered,
    /// Found at start-up as a recording without a library row, and listed again.
    Adopted,
}

impl StopReason {
    /// The reason in a sentence, for the page and the log.
    pub fn sentence(&self) -> String {
        match self {
            Self::Requested => "stopped by the lab".into(),
            Self::Shutdown => "stopped because the bridge was shut down".into(),
            Self::LongestSession { limit_s } => format!(
                "stopped after {}, the longest session allowed (laptrace serve --longest-session-min)",
                duration_words(*limit_s)
            ),
            Self::DiskLow {
                free_bytes,
                min_free_bytes,
            } => format!(
                "stopped because the disk is nearly full: {} MB free, below the {} MB the bridge keeps free (--min-free-disk-mb); free some space before the next session",
                free_bytes / 1_000_000,
                min_free_bytes / 1_000_000
            ),
            Self::WriteFailed { error } => format!(
                "stopped because writing the recording failed ({error}); it ends at the last whole frame written"
            ),
            Self::Recovered => {
                "closed at its last intact frame after the bridge stopped unexpectedly".into()
            }
            Self::Adopted => {
                "listed again at start-up: its recording was in the data dir without a library row"
                    .into()
            }
        }
    }

    /// Whether the lab should be told (anything but a stop it asked for).
    pub fn is_unexpected(&self) -> bool {
        !matches!(self, Self::Requested)
    }
}

/// "2 h", "90 min", "45 s".
fn duration_words(s: u64) -> String {
    if s >= 3600 && s.is_multiple_of(3600) {
        format!("{} h", s / 3600)
    } else if s >= 60 && s.is_multiple_of(60) {
        format!("{} min", s / 60)
    } else {
        format!("{s} s")
    }
}

/// A session's stop reason as the API sends it: the reason's fields and its sentence.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct StopView {
    /// The reason.
    #[serde(flatten)]
    pub reason: StopReason,
    /// [`StopReason::sentence`].
    pub message: String,
}

impl From<&StopReason> for StopView {
    fn from(reason: &StopReason) -> Self {
        Self {
            reason: reason.clone(),
            message: reason.sentence(),
        }
    }
}

/// Free bytes for an unprivileged writer on the file system that holds `path`.
pub fn free_bytes(path: &Path) -> std::io::Result<u64> {
    let stat = rustix::fs::statvfs(path)?;
    Ok(stat.f_bavail.saturating_mul(stat.f_frsize))
}

/// What the limits say of a recording that has run `elapsed` with `free` bytes left, if it
/// must stop. The longest session is checked first: a forgotten session that also filled
/// the disk was forgotten first.
pub fn check(limits: &RecordingLimits, elapsed: Duration, free: Option<u64>) -> Option<StopReason> {
    if let Some(longest) = limits.longest_session {
        if elapsed >= longest {
            return Some(StopReason::LongestSession {
                limit_s: longest.as_secs(),
            });
        }
    }
    match free {
        Some(free_bytes) if free_bytes < limits.min_free_bytes => Some(StopReason::DiskLow {
            free_bytes,
            min_free_bytes: limits.min_free_bytes,
        }),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn limits_stop_a_long_session_then_a_full_disk() {
        let limits = RecordingLimits {
            longest_session: Some(Duration::from_secs(7200)),
            min_free_bytes: 1000,
        };
        let hour = Duration::from_secs(3600);
        assert_eq!(check(&limits, hour, Some(5000)), None);
        assert_eq!(check(&limits, hour, None), None, "free space unknown");
        assert_eq!(
            check(&limits, hour, Some(999)),
            Some(StopReason::DiskLow {
                free_bytes: 999,
                min_free_bytes: 1000
            })
        );
        assert_eq!(
            check(&limits, 2 * hour, Some(999)),
            Some(StopReason::LongestSession { limit_s: 7200 })
        );
        let unlimited = RecordingLimits {
            longest_session: None,
            min_free_bytes: 0,
        };
        assert_eq!(check(&unlimited, 100 * hour, Some(0)), None);
    }

    #[test]
    fn reasons_round_trip_as_tagged_json_and_read_as_sentences() {
        let reasons = [
            StopReason::Requested,
            StopReason::Shutdown,
            StopReason::LongestSession { limit_s: 7200 },
            StopReason::DiskLow {
                free_bytes: 12_000_000,
                min_free_bytes: 256_000_000,
            },
            StopReason::WriteFailed {
                error: "No space left on device (os error 28)".into(),
            },
            StopReason::Recovered,
            StopReason::Adopted,
        ];
        for reason in &reasons {
            let json = serde_json::to_string(reason).unwrap();
            assert_eq!(&serde_json::from_str::<StopReason>(&json).unwrap(), reason);
        }
        assert_eq!(
            serde_json::to_value(StopView::from(&reasons[2])).unwrap(),
            serde_json::json!({"kind": "longest_session", "limit_s": 7200,
                "message": "stopped after 2 h, the longest session allowed (laptrace serve --longest-session-min)"})
        );
        assert!(reasons[3]
            .sentence()
            .contains("12 MB free, below the 256 MB"));
        assert!(!StopReason::Requested.is_unexpected());
        assert!(StopReason::Shutdown.is_unexpected());
        assert_eq!(duration_words(90 * 60), "90 min");
        assert_eq!(duration_words(45), "45 s");
    }

    #[test]
    fn free_space_is_read_for_an_existing_folder_and_refused_for_a_missing_one() {
        let here = std::env::temp_dir();
        assert!(free_bytes(&here).unwrap() > 0);
        assert!(free_bytes(&here.join("no-such-folder-for-laptrace")).is_err());
    }
}
