//! The assessor: one OS thread that computes sessions' metrics, so that neither the async
//! runtime nor the recorder ever waits for the tracker (a 5-minute two-instrument session
//! is seconds of CPU), and at most one core is busy with it however many sessions close
//! or are opened at once.
//!
//! Jobs come in order: each session closed ([`Assessor::schedule`]), the closed sessions
//! lacking a current assessment once at start-up, and a report that wants one now
//! ([`Assessor::ensure`], which waits for its answer). After its metrics, a session is
//! compared with its task's closest expert, and the result stored with the expert set it
//! was computed against; a report whose expert set has changed since asks for it again
//! ([`Assessor::ensure_comparison`]), so however many reports are opened at once, the
//! alignments run here, one at a time, once per expert set. A session already assessed at the
//! current version is skipped, so a job queued twice costs one database read. A panic in
//! the computation is caught and stored as that session's error, never the thread's end.
//!
//! What a panic cannot catch (the process killed, out of memory, a power cut) is caught by
//! a mark: each computation is marked in the library before it begins and the mark goes
//! with its result. A mark left at start-up is stored as that session's failure, with a
//! sentence, and not tried again: a recording that kills the bridge must not kill it at
//! every start (a crash loop under systemd's `Restart=on-failure`).

use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};

use super::{
    assess, compare_with_experts, experts_key, Assessment, Comparison, StoredTraces,
    ASSESSMENT_VERSION,
};
use crate::store::ids::SessionId;
use crate::store::recorder::now_us;
use crate::store::{raw_path, Library, LibraryError, StoredAssessment};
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
    /// The session's comparison with its task's experts, unless one is stored for the
    /// current expert set.
    Compare(SessionId, Option<Reply>),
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
            Job::Compare(id, _) => write!(f, "Compare({id})"),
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

    /// Waits until `id` has a comparison stored for its task's current expert set
    /// (computing it on this thread if needed: reports never align on their own).
    pub async fn ensure_comparison(&self, id: &SessionId) -> Result<(), AssessError> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        if !self.send(Job::Compare(id.clone(), Some(tx))) {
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
            Job::Compare(id, reply) => {
                let result = compare_one(library, &id);
                if let Err(e) = &result {
                    tracing::error!("comparing session {id} with its experts: {e}");
                }
                if let Some(reply) = reply {
                    let _ = reply.send(result);
                }
            }
            Job::One(id, reply) => {
                let result = assess_one(library, data_dir, instruments, &id)
                    .and_then(|()| compare_one(library, &id));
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
                if let Err(e) = fail_interrupted(&lock()) {
                    tracing::error!("reading the assessments left unfinished: {e}");
                    continue;
                }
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

/// Computes and stores `id`'s comparison with its task's experts unless one is stored for
/// the current expert set. The library is locked only to read and to store.
fn compare_one(library: &Mutex<Library>, id: &SessionId) -> Result<(), AssessError> {
    let lock = || library.lock().unwrap_or_else(|e| e.into_inner());
    let loaded = {
        let lib = lock();
        let Some(stored) = lib.assessment(id).map_err(library_error)? else {
            return Ok(()); // not assessed (yet): nothing to compare
        };
        let experts = lib
            .expert_assessments(&stored.session.task, id, ASSESSMENT_VERSION)
            .map_err(library_error)?;
        let key = experts_key(&experts);
        let current = lib.comparison(id).map_err(library_error)?;
        if current.is_some_and(|(k, _)| k == key) {
            return Ok(());
        }
        let traces = lib.assessment_traces(id).map_err(library_error)?;
        let mut with_traces = Vec::new();
        for e in experts.into_iter().take(super::view::MAX_EXPERTS_ALIGNED) {
            let t = lib
                .assessment_traces(&e.session.id)
                .map_err(library_error)?;
            with_traces.push((e, t));
        }
        (stored, traces, with_traces)
    };
    let (stored, traces, experts) = loaded;
    let started = std::time::Instant::now();
    let parse_traces = |t: Option<String>| -> StoredTraces {
        t.and_then(|t| serde_json::from_str(&t).ok())
            .unwrap_or_default()
    };
    let comparison = match serde_json::from_str::<Assessment>(&stored.metrics_json) {
        Ok(assessment) => {
            let assessment = assessment.join(parse_traces(traces));
            let experts: Vec<(StoredAssessment, StoredTraces)> = experts
                .into_iter()
                .map(|(e, t)| (e, parse_traces(t)))
                .collect();
            compare_with_experts(&assessment, &experts)
        }
        Err(_) => Comparison::default(),
    };
    let json = serde_json::to_string(&comparison).unwrap_or_else(|_| "{}".into());
    lock()
        .store_comparison(id, &comparison.experts_key, now_us() as i64, &json)
        .map_err(library_error)?;
    if !comparison.by_role.is_empty() {
        tracing::info!(
            "session {id}: compared with the closest of its task's experts in {:.1} s",
            started.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// What an assessment the bridge died computing is stored as.
pub const INTERRUPTED: &str = "computing the metrics did not finish: the bridge stopped during it (killed, out of memory, or a power cut), so it is not tried again at each start; the recording is kept, and `laptrace process --instrument` on it shows whether it tracks";

/// Stores every assessment left marked as begun as a failure ([`INTERRUPTED`]).
fn fail_interrupted(library: &Library) -> Result<(), LibraryError> {
    for id in library.interrupted_assessments()? {
        let now = now_us() as i64;
        store(
            library,
            &id,
            Assessment::failed(INTERRUPTED.to_owned(), now),
            now,
        )?;
        tracing::error!("session {id}: {INTERRUPTED}");
    }
    Ok(())
}

/// Stores `assessment` as `id`'s, computed at `now`; returns its metrics.
fn store(
    library: &Library,
    id: &SessionId,
    assessment: Assessment,
    now: i64,
) -> Result<Assessment, LibraryError> {
    let (metrics, traces) = assessment.split();
    // Serialising plain structs of numbers and strings cannot fail.
    let metrics_json = serde_json::to_string(&metrics).unwrap_or_else(|_| "{}".into());
    let traces_json = serde_json::to_string(&traces).unwrap_or_else(|_| "[]".into());
    library.store_assessment(id, metrics.version, now, &metrics_json, &traces_json)?;
    Ok(metrics)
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
    lock().mark_assessing(id, now).map_err(library_error)?;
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
    let metrics = store(&lock(), id, assessment, now).map_err(library_error)?;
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
