//! Sessions: the library, the recorder and the files, kept in step. Start, stop, share,
//! delete; and at start-up, the recovery of a session a crash left open.
//!
//! Every SQLite call and every file read runs on tokio's blocking pool, never on a runtime
//! thread; starts and stops are serialised so that the library's open session and the
//! recorder's open file always agree.

use std::fs::File;
use std::io::{self, Write as _};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use laptrace_core::protocol::{encode, Decoder, Event, Mark, MarkKind, Message};
use laptrace_core::summary::{summarize, SessionSummary};

use crate::assessment::Assessor;
use crate::relay::{Relay, ALL_DEVICES};
use crate::store::ids::{RngError, SessionId, Token};
use crate::store::queries::ShareRef;
use crate::store::recorder::{now_us, Recorder, RecorderCounts};
use crate::store::{raw_path, Library, LibraryError, ListFilter, NewSession, Session, Share};
use crate::tracking::TrackingConfig;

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

/// What start-up recovery did with one session left open.
#[derive(Debug, Clone, PartialEq)]
pub struct Recovered {
    /// The session.
    pub session: Session,
    /// Bytes of a torn last frame cut off the file.
    pub torn_bytes: u64,
    /// The recording was missing altogether.
    pub missing: bool,
}

impl Recovered {
    /// One line for the start-up report.
    pub fn describe(&self) -> String {
        let s = &self.session;
        let who = match (s.trainee.as_str(), s.task.as_str()) {
            ("", "") => String::new(),
            (trainee, task) => format!(" (trainee {trainee:?}, task {task:?})"),
        };
        if self.missing {
            return format!(
                "  {}{who}: its recording {} is missing; closed as empty",
                s.id, s.raw_file
            );
        }
        let summary = s.summary.unwrap_or_default();
        let torn = if self.torn_bytes > 0 {
            format!("; {} bytes of a torn last frame cut off", self.torn_bytes)
        } else {
            String::new()
        };
        format!(
            "  {}{who}: closed at its last intact frame, {:.1} s, {} samples, {} bytes kept{torn}",
            s.id, summary.duration_s, summary.samples, s.raw_bytes
        )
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
}

impl Sessions {
    /// Opens the library in `data_dir` (creating it), closes any session a crash left open,
    /// and attaches a recorder to `relay`. Returns what recovery did.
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
        let recovered = recover(&library)?;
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
            },
            recovered,
        ))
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

    /// Starts recording a new session.
    pub async fn start(&self, new: NewSession) -> Result<Session, SessionError> {
        let _one_at_a_time = self.control.lock().await;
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

    /// Stops the session `id` (a stopped one is returned as it is).
    pub async fn stop(&self, id: &SessionId) -> Result<Session, SessionError> {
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
        let (raw_bytes, summary) = tokio::task::spawn_blocking(move || {
            std::fs::read(&read_path).map(|raw| (raw.len() as u64, summarize(&raw)))
        })
        .await
        .map_err(|e| SessionError::Internal(e.to_string()))?
        .map_err(|source| SessionError::Io {
            what: "cannot read the recording",
            path,
            source,
        })?;
        let close_id = id.clone();
        let session = self
            .db(move |lib| {
                lib.close(
                    &close_id,
                    ended_at_us as i64,
                    raw_bytes,
                    Some(&summary),
                    false,
                )?;
                lib.get(&close_id)
            })
            .await?
            .ok_or(SessionError::NotFound)?;
        // Its metrics, on the assessor's thread: the answer does not wait for them.
        self.assessor.schedule(id);
        tracing::info!(
            "session {id} stopped: {:.1} s, {} samples, {} frames dropped",
            summary.duration_s,
            summary.samples,
            summary.frames_dropped
        );
        Ok(session)
    }

    /// Stops whatever records (at shutdown).
    pub async fn stop_current(&self) -> Result<Option<Session>, SessionError> {
        match self.current().await? {
            Some(open) => self.stop(&open.id).await.map(Some),
            None => Ok(None),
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

    /// Deletes a stopped session, its file and its shares.
    pub async fn delete(&self, id: &SessionId) -> Result<(), SessionError> {
        let _one_at_a_time = self.control.lock().await;
        let session = self.get(id).await?;
        if session.ended_at_us.is_none() {
            return Err(SessionError::StillOpen(id.clone()));
        }
        let delete_id = id.clone();
        self.db(move |lib| lib.delete(&delete_id)).await?;
        let path = raw_path(&self.data_dir, id);
        match tokio::fs::remove_file(&path).await {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(source) => {
                return Err(SessionError::Io {
                    what: "the session is deleted but its recording could not be removed:",
                    path,
                    source,
                })
            }
        }
        tracing::info!("session {id} deleted");
        Ok(())
    }

    /// The raw recording (of an open session: what is written so far).
    pub async fn raw(&self, session: &Session) -> Result<Vec<u8>, SessionError> {
        let path = raw_path(&self.data_dir, &session.id);
        tokio::fs::read(&path)
            .await
            .map_err(|e| raw_error(e, session, path))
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

/// What a recording's bytes say about where it ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Tail {
    /// Offset just past the last intact frame.
    intact_end: usize,
    /// Host time of the last mark, if any.
    last_mark_us: Option<u64>,
}

fn scan_tail(bytes: &[u8]) -> Tail {
    let mut decoder = Decoder::new();
    let mut tail = Tail::default();
    let mut block_start = 0;
    for (i, &byte) in bytes.iter().enumerate() {
        if byte != 0 {
            continue;
        }
        let before = decoder.stats().frames_ok;
        decoder.push(&bytes[block_start..=i], |event| {
            if let Event::Message(Message::Mark(mark)) = event {
                tail.last_mark_us = Some(mark.host_time_us);
            }
        });
        if decoder.stats().frames_ok > before {
            tail.intact_end = i + 1;
        }
        block_start = i + 1;
    }
    tail
}

/// Closes every session a crash left open at its last intact frame: cuts a torn tail off
/// its file, appends a RecordingStopped mark at the time of the file's last write, and
/// stores the summary with `recovered = 1`.
pub fn recover(library: &Library) -> Result<Vec<Recovered>, SessionError> {
    let mut recovered = Vec::new();
    // The library holds at most one open session; the loop ends when none is left.
    while let Some(open) = library.current()? {
        let path = library.raw_path(&open.id);
        let (raw_bytes, ended_at_us, summary, torn_bytes, missing) =
            match recover_file(&path, open.started_at_us) {
                Ok(Some(r)) => (r.0, r.1, Some(r.2), r.3, false),
                Ok(None) => (0, open.started_at_us, None, 0, true),
                Err(source) => {
                    return Err(SessionError::Io {
                        what: "cannot recover the recording",
                        path,
                        source,
                    })
                }
            };
        library.close(&open.id, ended_at_us, raw_bytes, summary.as_ref(), true)?;
        let session = library.get(&open.id)?.ok_or(SessionError::NotFound)?;
        recovered.push(Recovered {
            session,
            torn_bytes,
            missing,
        });
    }
    Ok(recovered)
}

/// (bytes kept, end time, summary, torn bytes cut), or `None` if the file is missing.
fn recover_file(
    path: &Path,
    started_at_us: i64,
) -> io::Result<Option<(u64, i64, SessionSummary, u64)>> {
    let mut bytes = match std::fs::read(path) {
        Ok(bytes) => bytes,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e),
    };
    let last_write_us = std::fs::metadata(path)?
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_micros() as i64);
    let tail = scan_tail(&bytes);
    let ended_at_us = last_write_us
        .into_iter()
        .chain(tail.last_mark_us.map(|us| us as i64))
        .chain([started_at_us])
        .max()
        .unwrap_or(started_at_us)
        .min(now_us() as i64)
        .max(started_at_us);
    let torn_bytes = (bytes.len() - tail.intact_end) as u64;
    bytes.truncate(tail.intact_end);
    let mut stop = Vec::new();
    encode(
        &Message::Mark(Mark {
            device_id: ALL_DEVICES,
            kind: MarkKind::RecordingStopped,
            host_time_us: ended_at_us as u64,
        }),
        &mut stop,
    );
    let file = File::options().write(true).open(path)?;
    file.set_len(tail.intact_end as u64)?;
    file.sync_all()?;
    let mut file = File::options().append(true).open(path)?;
    file.write_all(&stop)?;
    file.sync_all()?;
    bytes.extend_from_slice(&stop);
    Ok(Some((
        bytes.len() as u64,
        ended_at_us,
        summarize(&bytes),
        torn_bytes,
    )))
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

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::protocol::Sample;

    #[test]
    fn the_tail_ends_at_the_last_intact_frame() {
        let mut bytes = Vec::new();
        encode(
            &Message::Mark(Mark {
                device_id: ALL_DEVICES,
                kind: MarkKind::RecordingStarted,
                host_time_us: 42,
            }),
            &mut bytes,
        );
        for seq in 0..3 {
            encode(
                &Message::Sample(Sample {
                    device_id: 0,
                    seq,
                    t_us: 0,
                    raw: [0; 6],
                }),
                &mut bytes,
            );
        }
        let whole = bytes.len();
        assert_eq!(
            scan_tail(&bytes),
            Tail {
                intact_end: whole,
                last_mark_us: Some(42)
            }
        );
        // A torn frame with its delimiter (bytes of a later write), then one without.
        let mut torn = bytes.clone();
        torn.extend_from_slice(&bytes[whole - 25..whole - 10]);
        torn.push(0);
        torn.extend_from_slice(&bytes[whole - 25..whole - 5]);
        assert_eq!(scan_tail(&torn).intact_end, whole);
        assert_eq!(scan_tail(&[]).intact_end, 0);
    }
}
