//! Sessions: the library, the recorder and the files, kept in step. Start, stop, share,
//! delete to the trash and restore; the watch that stops a recording at its limits
//! ([`crate::store::stop`]) and empties the trash. At start-up it runs
//! [`crate::store::recovery`] first.
//!
//! Every SQLite call and every file read runs on tokio's blocking pool, never on a runtime
//! thread; starts and stops are serialised so that the library's open session and the
//! recorder's open file always agree.

use std::fs::File;
use std::io;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use laptrace_core::summary::SessionSummary;

use crate::assessment::Assessor;
use crate::relay::Relay;
use crate::store::chunks::summarize_chunks;
use crate::store::ids::{RngError, SessionId, Token};
use crate::store::queries::ShareRef;
use crate::store::recorder::{now_us, Recorder, RecorderCounts};
pub use crate::store::recovery::Recovered;
use crate::store::recovery::{adopt_orphans, recover};
use crate::store::stop::{self, free_bytes, RecordingLimits, StopReason, WATCH_PERIOD};
use crate::store::{
    raw_path, Library, LibraryError, ListFilter, NewSession, Session, Share, SESSIONS_DIR,
};
use crate::tracking::TrackingConfig;

/// Default [`Sessions::trash_keep`]: a month, long enough to notice a mistaken delete.
pub const DEFAULT_TRASH_KEEP: std::time::Duration = std::time::Duration::from_secs(30 * 86_400);

/// How often the watch empties the trash of what has been there long enough.
const PURGE_PERIOD: std::time::Duration = std::time::Duration::from_secs(3600);

/// What a session operation can fail with; the HTTP layer maps each to a status.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// No such session (or share link).
    #[error("no such session")]
    NotFound,
    /// A start while another records.
    #[error("session {0} is recording; stop it before starting another")]
    AlreadyOpen(SessionId),
    /// A delete of the session that records.
    #[error("session {0} is recording; stop it before deleting it")]
    StillOpen(SessionId),
    /// The recording file is gone.
    #[error("the recording {0} is missing from the data dir")]
    RawMissing(String),
    /// A start with less free space than the limits keep.
    #[error("cannot start recording: {} MB free in {}, below the {} MB the bridge keeps free (--min-free-disk-mb); free some space first", free_bytes / 1_000_000, folder.display(), min_free_bytes / 1_000_000)]
    DiskLow {
        /// The recordings' folder.
        folder: PathBuf,
        /// Its free bytes.
        free_bytes: u64,
        /// The threshold.
        min_free_bytes: u64,
    },
    /// The library failed.
    #[error(transparent)]
    Library(LibraryError),
    /// A file operation failed.
    #[error("{what} {}: {source}; is the data dir writable and the disk not full?", path.display())]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// The OS's words.
        source: io::Error,
    },
    /// No randomness.
    #[error(transparent)]
    Rng(#[from] RngError),
    /// A blocking task panicked or was cancelled (a bug).
    #[error("internal error: {0}")]
    Internal(String),
}

impl From<LibraryError> for SessionError {
    fn from(e: LibraryError) -> Self {
        match e {
            LibraryError::AlreadyOpen(id) => Self::AlreadyOpen(id),
            other => Self::Library(other),
        }
    }
}

/// Sessions of one data dir.
#[derive(Debug)]
pub struct Sessions {
    data_dir: PathBuf,
    library: Arc<Mutex<Library>>,
    recorder: Recorder,
    /// Starts and stops, one at a time.
    control: tokio::sync::Mutex<()>,
    /// Computes each closed session's metrics on its own thread.
    assessor: Assessor,
    /// When a recording may not start, and when the watch stops one.
    limits: RecordingLimits,
    /// How long a deleted session stays in the trash.
    trash_keep: std::time::Duration,
}

impl Sessions {
    /// Opens the library in `data_dir` (creating it), closes any session a crash left open,
    /// lists again the recordings without a library row, and attaches a recorder to `relay`.
    /// Returns what recovery did. Recordings run under the default [`RecordingLimits`].
    pub fn open(data_dir: &Path, relay: &Relay) -> Result<(Self, Vec<Recovered>), SessionError> {
        Self::open_with(data_dir, relay, TrackingConfig::default())
    }

    /// [`Self::open`], with the instrument settings (laptrace.toml, flags) that sessions'
    /// metrics fall back on for devices their own settings do not describe.
    pub fn open_with(
        data_dir: &Path,
        relay: &Relay,
        instruments: TrackingConfig,
    ) -> Result<(Self, Vec<Recovered>), SessionError> {
        let library = Library::open(data_dir)?;
        let mut recovered = recover(&library)?;
        recovered.extend(adopt_orphans(&library)?);
        let recorder = Recorder::spawn(relay).map_err(|source| SessionError::Io {
            what: "cannot start the recorder thread for",
            path: data_dir.to_path_buf(),
            source,
        })?;
        let library = Arc::new(Mutex::new(library));
        let assessor = Assessor::spawn(library.clone(), data_dir.to_path_buf(), instruments)
            .map_err(|source| SessionError::Io {
                what: "cannot start the assessor thread for",
                path: data_dir.to_path_buf(),
                source,
            })?;
        Ok((
            Self {
                data_dir: data_dir.to_path_buf(),
                library,
                recorder,
                control: tokio::sync::Mutex::new(()),
                assessor,
                limits: RecordingLimits::default(),
                trash_keep: DEFAULT_TRASH_KEEP,
            },
            recovered,
        ))
    }

    /// The same sessions, recorded under `limits`.
    #[must_use]
    pub fn with_limits(mut self, limits: RecordingLimits) -> Self {
        self.limits = limits;
        self
    }

    /// The recordings' folder.
    fn recordings_dir(&self) -> PathBuf {
        self.data_dir.join(SESSIONS_DIR)
    }

    /// The data dir.
    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }

    /// The recorder's counters.
    pub fn recorder_counts(&self) -> RecorderCounts {
        self.recorder.counts()
    }

    /// The metrics' assessor.
    pub fn assessor(&self) -> &Assessor {
        &self.assessor
    }

    pub(crate) async fn db<R: Send + 'static>(
        &self,
        f: impl FnOnce(&Library) -> Result<R, LibraryError> + Send + 'static,
    ) -> Result<R, SessionError> {
        let library = self.library.clone();
        tokio::task::spawn_blocking(move || {
            let library = library.lock().unwrap_or_else(|e| e.into_inner());
            f(&library)
        })
        .await
        .map_err(|e| SessionError::Internal(e.to_string()))?
        .map_err(SessionError::from)
    }

    /// Starts recording a new session, if the disk has the room the limits keep.
    pub async fn start(&self, new: NewSession) -> Result<Session, SessionError> {
        let _one_at_a_time = self.control.lock().await;
        let folder = self.recordings_dir();
        if let Ok(free_bytes) = free_bytes(&folder) {
            if free_bytes < self.limits.min_free_bytes {
                return Err(SessionError::DiskLow {
                    folder,
                    free_bytes,
                    min_free_bytes: self.limits.min_free_bytes,
                });
            }
        }
        let id = SessionId::random()?;
        let started_at_us = now_us();
        let insert_id = id.clone();
        let session = self
            .db(move |lib| lib.insert(&insert_id, &new, started_at_us as i64))
            .await?;
        let path = raw_path(&self.data_dir, &id);
        if let Err(source) = self.recorder.start(&path, started_at_us).await {
            let delete_id = id.clone();
            if let Err(e) = self.db(move |lib| lib.delete(&delete_id)).await {
                tracing::error!("cannot remove the failed session {id}: {e}");
            }
            return Err(SessionError::Io {
                what: "cannot create the recording",
                path,
                source,
            });
        }
        tracing::info!("recording session {id} into {}", path.display());
        Ok(session)
    }

    /// Stops the session `id` at the lab's request (a stopped one is returned as it is).
    pub async fn stop(&self, id: &SessionId) -> Result<Session, SessionError> {
        self.stop_because(id, StopReason::Requested).await
    }

    /// Stops the session `id`, storing `reason` (a stopped one is returned as it is).
    pub async fn stop_because(
        &self,
        id: &SessionId,
        reason: StopReason,
    ) -> Result<Session, SessionError> {
        let _one_at_a_time = self.control.lock().await;
        let get_id = id.clone();
        let session = self
            .db(move |lib| lib.get(&get_id))
            .await?
            .ok_or(SessionError::NotFound)?;
        if session.ended_at_us.is_some() {
            return Ok(session);
        }
        let ended_at_us = now_us();
        let path = raw_path(&self.data_dir, id);
        if let Err(e) = self.recorder.stop(ended_at_us).await {
            // The file holds what was written; close the session on that.
            tracing::error!("stopping session {id}: {e}");
        }
        let read_path = path.clone();
        let (raw_bytes, summary) = tokio::task::spawn_blocking(move || summarize_file(&read_path))
            .await
            .map_err(|e| SessionError::Internal(e.to_string()))?
            .map_err(|source| SessionError::Io {
                what: "cannot read the recording",
                path,
                source,
            })?;
        let close_id = id.clone();
        let stored_reason = reason.clone();
        let session = self
            .db(move |lib| {
                lib.close(
                    &close_id,
                    ended_at_us as i64,
                    raw_bytes,
                    Some(&summary),
                    &stored_reason,
                )?;
                lib.get(&close_id)
            })
            .await?
            .ok_or(SessionError::NotFound)?;
        // Its metrics, on the assessor's thread: the answer does not wait for them.
        self.assessor.schedule(id);
        let line = format!(
            "session {id} stopped: {:.1} s, {} samples, {} frames dropped",
            summary.duration_s, summary.samples, summary.frames_dropped
        );
        if reason.is_unexpected() {
            tracing::warn!("{line}; {}", reason.sentence());
        } else {
            tracing::info!("{line}");
        }
        Ok(session)
    }

    /// Stops whatever records (at shutdown).
    pub async fn stop_current(&self) -> Result<Option<Session>, SessionError> {
        match self.current().await? {
            Some(open) => self
                .stop_because(&open.id, StopReason::Shutdown)
                .await
                .map(Some),
            None => Ok(None),
        }
    }

    /// Why the open session must stop now, if it must: a failed write, its length, the
    /// free space left.
    fn must_stop(&self, open: &Session) -> Option<StopReason> {
        if let Some(error) = self.recorder.failure() {
            return Some(StopReason::WriteFailed { error });
        }
        let elapsed_us = (now_us() as i64 - open.started_at_us).max(0) as u64;
        let free = free_bytes(&self.recordings_dir()).ok();
        stop::check(
            &self.limits,
            std::time::Duration::from_micros(elapsed_us),
            free,
        )
    }

    /// Checks the open recording every [`WATCH_PERIOD`] and stops it, with its reason, when
    /// a limit is reached or its file can no longer be written; empties the trash of what
    /// has been there long enough, at start and hourly. Runs until the process ends.
    pub async fn watch(self: Arc<Self>) {
        let mut tick = tokio::time::interval(WATCH_PERIOD);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        let mut last_purge: Option<std::time::Instant> = None;
        loop {
            tick.tick().await;
            if last_purge.is_none_or(|at| at.elapsed() >= PURGE_PERIOD) {
                last_purge = Some(std::time::Instant::now());
                match self.purge_expired().await {
                    Ok(0) => {}
                    Ok(n) => tracing::info!("emptied {n} sessions from the trash"),
                    Err(e) => tracing::error!("emptying the trash: {e}"),
                }
            }
            let open = match self.current().await {
                Ok(Some(open)) => open,
                Ok(None) => continue,
                Err(e) => {
                    tracing::error!("watching the open recording: {e}");
                    continue;
                }
            };
            let Some(reason) = self.must_stop(&open) else {
                continue;
            };
            if let Err(e) = self.stop_because(&open.id, reason).await {
                tracing::error!("stopping session {} at its limit: {e}", open.id);
            }
        }
    }

    /// An open session's `raw_bytes` are what the recorder has written so far.
    fn live(&self, mut session: Session) -> Session {
        if session.ended_at_us.is_none() {
            session.raw_bytes = self.recorder.counts().bytes_written;
        }
        session
    }

    /// One session.
    pub async fn get(&self, id: &SessionId) -> Result<Session, SessionError> {
        let id = id.clone();
        let session = self
            .db(move |lib| lib.get(&id))
            .await?
            .ok_or(SessionError::NotFound)?;
        Ok(self.live(session))
    }

    /// The open session, if any.
    pub async fn current(&self) -> Result<Option<Session>, SessionError> {
        Ok(self.db(Library::current).await?.map(|s| self.live(s)))
    }

    /// A listing.
    pub async fn list(&self, filter: ListFilter) -> Result<Vec<Session>, SessionError> {
        let now = now_us() as i64;
        let list = self.db(move |lib| lib.list(&filter, now)).await?;
        Ok(list.into_iter().map(|s| self.live(s)).collect())
    }

    /// Moves a stopped session to the trash: it leaves the list, its share links and the
    /// expert references at once, and is deleted for good [`Self::trash_keep`] later
    /// (at once when that is zero).
    pub async fn delete(&self, id: &SessionId) -> Result<(), SessionError> {
        let _one_at_a_time = self.control.lock().await;
        let session = self.get(id).await?;
        if session.ended_at_us.is_none() {
            return Err(SessionError::StillOpen(id.clone()));
        }
        if self.trash_keep.is_zero() {
            return self.purge_locked(id).await;
        }
        let trash_id = id.clone();
        let at = now_us() as i64;
        if !self.db(move |lib| lib.trash(&trash_id, at)).await? {
            return Err(SessionError::NotFound);
        }
        tracing::info!(
            "session {id} moved to the trash (deleted for good after {} days)",
            self.trash_keep.as_secs() / 86_400
        );
        Ok(())
    }

    /// How long a deleted session stays in the trash.
    pub fn trash_keep(&self) -> std::time::Duration {
        self.trash_keep
    }

    /// The same sessions, keeping deleted ones in the trash for `keep` (zero: deleting is
    /// for good at once).
    #[must_use]
    pub fn with_trash_keep(mut self, keep: std::time::Duration) -> Self {
        self.trash_keep = keep;
        self
    }

    /// The sessions in the trash, the most recently deleted first.
    pub async fn trashed(&self) -> Result<Vec<Session>, SessionError> {
        self.db(Library::trashed).await
    }

    /// Takes a session out of the trash, as it was.
    pub async fn restore(&self, id: &SessionId) -> Result<Session, SessionError> {
        let _one_at_a_time = self.control.lock().await;
        let restore_id = id.clone();
        let restored = self
            .db(move |lib| {
                Ok(if lib.restore(&restore_id)? {
                    lib.get(&restore_id)?
                } else {
                    None
                })
            })
            .await?
            .ok_or(SessionError::NotFound)?;
        tracing::info!("session {id} restored from the trash");
        Ok(restored)
    }

    /// Deletes a session in the trash for good: its file, its row, its shares.
    pub async fn purge(&self, id: &SessionId) -> Result<(), SessionError> {
        let _one_at_a_time = self.control.lock().await;
        let get_id = id.clone();
        let trashed = self.db(move |lib| lib.get_any(&get_id)).await?;
        if trashed.is_none_or(|s| s.deleted_at_us.is_none()) {
            return Err(SessionError::NotFound);
        }
        self.purge_locked(id).await
    }

    /// Deletes for good what has been in the trash longer than [`Self::trash_keep`];
    /// returns how many.
    pub async fn purge_expired(&self) -> Result<usize, SessionError> {
        let cutoff = now_us() as i64 - self.trash_keep.as_micros() as i64;
        let expired: Vec<SessionId> = self
            .trashed()
            .await?
            .into_iter()
            .filter(|s| s.deleted_at_us.is_some_and(|at| at <= cutoff))
            .map(|s| s.id)
            .collect();
        let _one_at_a_time = self.control.lock().await;
        let mut purged = 0;
        for id in expired {
            // Restored meanwhile? Then it stays.
            let get_id = id.clone();
            let still = self.db(move |lib| lib.get_any(&get_id)).await?;
            if still.is_some_and(|s| s.deleted_at_us.is_some_and(|at| at <= cutoff)) {
                self.purge_locked(&id).await?;
                purged += 1;
            }
        }
        Ok(purged)
    }

    /// The file first, then the row: a crash between the two leaves a row whose recording
    /// is missing, never a recording that start-up would list again.
    async fn purge_locked(&self, id: &SessionId) -> Result<(), SessionError> {
        let path = raw_path(&self.data_dir, id);
        match tokio::fs::remove_file(&path).await {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(SessionError::Io {
                    what: "cannot remove the recording, so the session is kept:",
                    path,
                    source,
                })
            }
        }
        let delete_id = id.clone();
        self.db(move |lib| lib.delete(&delete_id)).await?;
        tracing::info!("session {id} deleted for good");
        Ok(())
    }

    /// The recording's file opened for reading, and its length now (it grows while the
    /// session records): for a download that streams it rather than holding it in memory.
    pub async fn open_raw(
        &self,
        session: &Session,
    ) -> Result<(tokio::fs::File, u64), SessionError> {
        let path = raw_path(&self.data_dir, &session.id);
        let opened = async {
            let file = tokio::fs::File::open(&path).await?;
            let len = file.metadata().await?.len();
            Ok((file, len))
        };
        opened.await.map_err(|e| raw_error(e, session, path))
    }

    /// Makes a share link of `id`; the answer is the only place its token ever is.
    pub async fn share(&self, id: &SessionId) -> Result<Share, SessionError> {
        self.get(id).await?;
        let token = Token::random()?;
        let created_at_us = now_us() as i64;
        let share_id = id.clone();
        self.db(move |lib| lib.add_share(&share_id, &token, created_at_us))
            .await
    }

    /// The live share links of `id`.
    pub async fn shares(&self, id: &SessionId) -> Result<Vec<Share>, SessionError> {
        self.get(id).await?;
        let id = id.clone();
        self.db(move |lib| lib.shares(&id)).await
    }

    /// Revokes a share link.
    pub async fn revoke(&self, share: ShareRef) -> Result<(), SessionError> {
        let at = now_us() as i64;
        if self.db(move |lib| lib.revoke_share(&share, at)).await? {
            Ok(())
        } else {
            Err(SessionError::NotFound)
        }
    }

    /// The session a live share link opens.
    pub async fn shared(&self, token: &Token) -> Result<Session, SessionError> {
        let token = token.clone();
        self.db(move |lib| lib.shared(&token))
            .await?
            .ok_or(SessionError::NotFound)
    }
}

/// The length and summary of the recording at `path`, read a chunk at a time.
fn summarize_file(path: &Path) -> io::Result<(u64, SessionSummary)> {
    summarize_chunks(File::open(path)?, |_| {})
}

/// What reading `session`'s recording at `path` failing means.
fn raw_error(e: io::Error, session: &Session, path: PathBuf) -> SessionError {
    if e.kind() == io::ErrorKind::NotFound {
        SessionError::RawMissing(session.raw_file.clone())
    } else {
        SessionError::Io {
            what: "cannot read the recording",
            path,
            source: e,
        }
    }
}
