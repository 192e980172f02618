//! The assessor: one OS thread that computes sessions' metrics, so that neither the async
//! runtime nor the recorder ever waits for the tracker (a 5-minute two-instrument session
//! is seconds of CPU), and at most one core is busy with it however many sessions close
//! or are opened at once.
//!
//! Jobs come in order: each session closed ([`Assessor::schedule`]), the closed sessions
//! lacking a current assessment once at start-up, and a report that wants one now
//! ([`Assessor::ensure`], which waits for its answer). A session already assessed at the
//! current version is skipped, so a job queued twice costs one database read. A panic in
//! the computation is caught and stored as that session's error, never the thread's end.

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use super::{assess, Assessment, ASSESSMENT_VERSION};
use crate::store::ids::SessionId;
use crate::store::recorder::now_us;
use crate::store::{raw_path, Library, LibraryError};
use crate::tracking::TrackingConfig;

/// Why a session has no assessment to show.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum AssessError {
    /// No such session.
    #[error("no such session")]
    NotFound,
    /// It is still recording.
    #[error("session {0} is still recording; its metrics are computed when it stops")]
    StillOpen(SessionId),
    /// The library failed (the text says how).
    #[error("{0}")]
    Library(String),
    /// The assessor thread is gone (a bug).
    #[error("the assessor thread has stopped; restart laptrace")]
    Stopped,
}

type Reply = tokio::sync::oneshot::Sender<Result<(), AssessError>>;

enum Job {
    One(SessionId, Option<Reply>),
    Backlog,
}

/// Handle of the assessor thread; dropping every handle ends it.
#[derive(Debug)]
pub struct Assessor {
    jobs: Mutex<mpsc::Sender<Job>>,
}

impl std::fmt::Debug for Job {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Job::One(id, _) => write!(f, "One({id})"),
            Job::Backlog => f.write_str("Backlog"),
        }
    }
}

impl Assessor {
    /// Starts the thread over `library` (shared with the sessions) and queues the
    /// sessions that lack a current assessment.
    /// `instruments`: the geometry of devices a session's settings do not give.
    pub fn spawn(
        library: Arc<Mutex<Library>>,
        data_dir: PathBuf,
        instruments: TrackingConfig,
    ) -> std::io::Result<Self> {
        let (tx, rx) = mpsc::channel::<Job>();
        std::thread::Builder::new()
            .name("laptrace-assessor".into())
            .spawn(move || run(&library, &data_dir, &instruments, &rx))?;
        let assessor = Self {
            jobs: Mutex::new(tx),
        };
        assessor.send(Job::Backlog);
        Ok(assessor)
    }

    fn send(&self, job: Job) -> bool {
        self.jobs
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .send(job)
            .is_ok()
    }

    /// Queues `id` (a session that just closed); returns at once.
    pub fn schedule(&self, id: &SessionId) {
        if !self.send(Job::One(id.clone(), None)) {
            tracing::error!("cannot assess session {id}: the assessor thread has stopped");
        }
    }

    /// Waits until `id` has a current assessment (computing it if needed).
    pub async fn ensure(&self, id: &SessionId) -> Result<(), AssessError> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        if !self.send(Job::One(id.clone(), Some(tx))) {
            return Err(AssessError::Stopped);
        }
        rx.await.map_err(|_| AssessError::Stopped)?
    }
}

fn run(
    library: &Mutex<Library>,
    data_dir: &std::path::Path,
    instruments: &TrackingConfig,
    jobs: &mpsc::Receiver<Job>,
) {
    let lock = || library.lock().unwrap_or_else(|e| e.into_inner());
    while let Ok(job) = jobs.recv() {
        match job {
            Job::One(id, reply) => {
                let result = assess_one(library, data_dir, instruments, &id);
                if let Err(e) = &result {
                    if reply.is_none() && *e != AssessError::NotFound {
                        tracing::error!("assessing session {id}: {e}");
                    }
                }
                if let Some(reply) = reply {
                    let _ = reply.send(result);
                }
            }
            Job::Backlog => {
                let ids = match lock().unassessed(ASSESSMENT_VERSION) {
                    Ok(ids) => ids,
                    Err(e) => {
                        tracing::error!("listing sessions to assess: {e}");
                        continue;
                    }
                };
                if !ids.is_empty() {
                    tracing::info!("computing the metrics of {} earlier sessions", ids.len());
                }
                for id in ids {
                    if let Err(e) = assess_one(library, data_dir, instruments, &id) {
                        tracing::error!("assessing session {id}: {e}");
                    }
                }
            }
        }
    }
}

fn library_error(e: LibraryError) -> AssessError {
    AssessError::Library(e.to_string())
}

/// Computes and stores the assessment of `id` unless a current one is stored. The library
/// is locked only to read the row and to store the result, never while computing.
fn assess_one(
    library: &Mutex<Library>,
    data_dir: &std::path::Path,
    instruments: &TrackingConfig,
    id: &SessionId,
) -> Result<(), AssessError> {
    let lock = || library.lock().unwrap_or_else(|e| e.into_inner());
    let (session, stored) = {
        let lib = lock();
        let session = lib.get(id).map_err(library_error)?;
        (session, lib.assessment(id).map_err(library_error)?)
    };
    let session = session.ok_or(AssessError::NotFound)?;
    if session.ended_at_us.is_none() {
        return Err(AssessError::StillOpen(id.clone()));
    }
    if stored.is_some_and(|s| s.version == ASSESSMENT_VERSION) {
        return Ok(());
    }
    let started = std::time::Instant::now();
    let path = raw_path(data_dir, id);
    let now = now_us() as i64;
    let assessment = match std::fs::read(&path) {
        Ok(raw) => {
            let devices = session.devices.clone();
            std::panic::catch_unwind(AssertUnwindSafe(|| assess(&raw, &devices, instruments, now)))
                .unwrap_or_else(|panic| {
                    let what = panic
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                        .unwrap_or_default();
                    Assessment::failed(
                        format!("internal error while computing the metrics ({what}); please report it with the recording"),
                        now,
                    )
                })
        }
        Err(e) => Assessment::failed(
            format!("cannot read the recording {}: {e}", session.raw_file),
            now,
        ),
    };
    let (metrics, traces) = assessment.split();
    let metrics_json =
        serde_json::to_string(&metrics).map_err(|e| AssessError::Library(e.to_string()))?;
    let traces_json =
        serde_json::to_string(&traces).map_err(|e| AssessError::Library(e.to_string()))?;
    lock()
        .store_assessment(id, metrics.version, now, &metrics_json, &traces_json)
        .map_err(library_error)?;
    let errors: Vec<String> = metrics
        .error
        .iter()
        .cloned()
        .chain(metrics.instruments.iter().filter_map(|i| {
            i.error
                .as_ref()
                .map(|e| format!("{} (device {}): {e}", i.role, i.device_id))
        }))
        .collect();
    tracing::info!(
        "session {id}: metrics of {} instruments computed in {:.1} s{}",
        metrics.instruments.len(),
        started.elapsed().as_secs_f64(),
        if errors.is_empty() {
            String::new()
        } else {
            format!("; {}", errors.join("; "))
        }
    );
    Ok(())
}
