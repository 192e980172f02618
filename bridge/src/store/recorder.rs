//! The recorder: appends the relay's raw chunks, plus the bridge's own `Mark` frames, to the
//! open session's `.ltraw` file, and `fdatasync`s it every [`SYNC_PERIOD`].
//!
//! It runs on its own OS thread, so neither a slow disk nor an `fdatasync` can hold up the
//! relay, a serial reader or a browser. The relay's publish path hands it every chunk on an
//! unbounded queue ([`RecorderTap`]), never the lossy broadcast: a recorder that falls behind
//! catches up later. Only past [`MAX_QUEUED_BYTES`] waiting (a disk that stopped) does it
//! drop chunks, and then it says so in the file (a `DeviceGone`/`DeviceBack` pair of marks
//! for device 255 around the hole), in the log and in `/api/health`.
//!
//! A file is written with plain `write`s, no user-space buffer: a `kill -9` of the bridge
//! loses only what was still queued (milliseconds); a power cut loses at most what came
//! after the last `fdatasync`. A torn last frame fails its CRC/COBS check in any decoder, and
//! start-up recovery cuts it off (`crate::store::sessions`).
//!
//! A write that fails (a full disk takes what fits and refuses the rest) is cut back to the
//! last whole frame, and nothing more is written but the closing mark: the file then holds
//! everything up to the fault and ends cleanly, and [`Recorder::failure`] tells the
//! sessions' watch to stop the session with the OS's words as the reason.

use std::fs::File;
use std::io::{self, Write as _};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use bytes::Bytes;
use laptrace_core::protocol::{encode, Mark, MarkKind, Message};
use tokio::sync::oneshot;

use crate::relay::{Relay, ALL_DEVICES};

/// How often an open recording is `fdatasync`ed while data arrives.
pub const SYNC_PERIOD: Duration = Duration::from_millis(200);

/// Bytes the queue may hold before chunks are dropped (and the hole marked): at 25 kB/s per
/// device, tens of minutes of a stalled disk.
pub const MAX_QUEUED_BYTES: u64 = 64 * 1024 * 1024;

/// The bridge's clock, microseconds since the Unix epoch (0 if the clock is before 1970).
pub fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_micros() as u64)
}

/// Counters of the recorder, for `/api/health`.
#[derive(Debug, Default)]
pub struct RecorderStats {
    /// Bytes written to the open file (reset at each start).
    pub bytes_written: AtomicU64,
    /// Bytes queued for the recorder and not yet written.
    pub queued_bytes: AtomicU64,
    /// `fdatasync` calls since start-up.
    pub syncs: AtomicU64,
    /// The longest `fdatasync` so far, microseconds.
    pub max_sync_us: AtomicU64,
    /// Chunks dropped because the queue was full (never silently: also marked in the file).
    pub dropped_chunks: AtomicU64,
    /// Bytes in those chunks.
    pub dropped_bytes: AtomicU64,
    /// Writes or syncs that failed (disk full, file system gone), since start-up.
    pub write_errors: AtomicU64,
    /// The open recording's first failed write or sync, in the OS's words (reset at each
    /// start): the session's watch stops it with this as the reason.
    failure: Mutex<Option<String>>,
}

/// A snapshot of [`RecorderStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct RecorderCounts {
    /// See [`RecorderStats::bytes_written`].
    pub bytes_written: u64,
    /// See [`RecorderStats::queued_bytes`].
    pub queued_bytes: u64,
    /// See [`RecorderStats::syncs`].
    pub syncs: u64,
    /// See [`RecorderStats::max_sync_us`].
    pub max_sync_us: u64,
    /// See [`RecorderStats::dropped_chunks`].
    pub dropped_chunks: u64,
    /// See [`RecorderStats::dropped_bytes`].
    pub dropped_bytes: u64,
    /// See [`RecorderStats::write_errors`].
    pub write_errors: u64,
}

impl RecorderStats {
    /// The counters now.
    pub fn counts(&self) -> RecorderCounts {
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        RecorderCounts {
            bytes_written: get(&self.bytes_written),
            queued_bytes: get(&self.queued_bytes),
            syncs: get(&self.syncs),
            max_sync_us: get(&self.max_sync_us),
            dropped_chunks: get(&self.dropped_chunks),
            dropped_bytes: get(&self.dropped_bytes),
            write_errors: get(&self.write_errors),
        }
    }

    fn failure(&self) -> Option<String> {
        self.failure
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }

    fn set_failure(&self, failure: Option<String>) {
        *self.failure.lock().unwrap_or_else(|e| e.into_inner()) = failure;
    }
}

/// What the recorder thread is told, in publish order.
#[derive(Debug)]
enum Input {
    Chunk(Bytes),
    Marks(Vec<Mark>),
    /// Chunks were dropped between these host times (the queue was full).
    Dropped {
        since_us: u64,
        until_us: u64,
    },
    Start {
        path: PathBuf,
        /// The first bytes of the file: a RecordingStarted mark and every known Info.
        header: Vec<u8>,
        reply: oneshot::Sender<io::Result<()>>,
    },
    Stop {
        at_us: u64,
        reply: oneshot::Sender<io::Result<u64>>,
    },
}

/// The relay's end of the recorder's queue; lives inside the relay's lock.
#[derive(Debug)]
pub struct RecorderTap {
    tx: mpsc::Sender<Input>,
    stats: Arc<RecorderStats>,
    /// Whether a recording is open (chunks are only queued then).
    open: bool,
    /// Host time of the first chunk dropped since the queue was last accepting.
    dropping_since_us: Option<u64>,
}

impl RecorderTap {
    /// Queues a chunk for the open recording, if any; drops it (counted) when the queue is full.
    pub(crate) fn chunk(&mut self, chunk: Bytes) {
        if !self.open {
            return;
        }
        let len = chunk.len() as u64;
        let queued = self.stats.queued_bytes.load(Ordering::Relaxed);
        if queued + len > MAX_QUEUED_BYTES {
            if self.dropping_since_us.is_none() {
                self.dropping_since_us = Some(now_us());
                tracing::error!(
                    "the recorder is {queued} bytes behind (is the disk stalled?): dropping data, marked in the recording"
                );
            }
            self.stats.dropped_chunks.fetch_add(1, Ordering::Relaxed);
            self.stats.dropped_bytes.fetch_add(len, Ordering::Relaxed);
            return;
        }
        if let Some(since_us) = self.dropping_since_us.take() {
            self.send(Input::Dropped {
                since_us,
                until_us: now_us(),
            });
        }
        self.stats.queued_bytes.fetch_add(len, Ordering::Relaxed);
        self.send(Input::Chunk(chunk));
    }

    /// Queues one mark per device for the open recording, if any.
    pub(crate) fn marks(&mut self, device_ids: Vec<u8>, kind: MarkKind, host_time_us: u64) {
        if self.open {
            let marks = device_ids
                .into_iter()
                .map(|device_id| Mark {
                    device_id,
                    kind,
                    host_time_us,
                })
                .collect();
            self.send(Input::Marks(marks));
        }
    }

    fn send(&self, input: Input) {
        // The thread only ends with the process; if it died, recording is over anyway and the
        // start/stop replies say so.
        let _ = self.tx.send(input);
    }
}

/// The recorder's control side: start and stop recording into a file.
#[derive(Clone, Debug)]
pub struct Recorder {
    relay: Relay,
    stats: Arc<RecorderStats>,
}

impl Recorder {
    /// Starts the recorder thread and attaches it to `relay`'s publish path.
    pub fn spawn(relay: &Relay) -> io::Result<Self> {
        let (tx, rx) = mpsc::channel();
        let stats = Arc::new(RecorderStats::default());
        let thread_stats = stats.clone();
        std::thread::Builder::new()
            .name("laptrace-recorder".into())
            .spawn(move || run(&rx, &thread_stats))?;
        relay.attach_recorder(RecorderTap {
            tx,
            stats: stats.clone(),
            open: false,
            dropping_since_us: None,
        });
        Ok(Self {
            relay: relay.clone(),
            stats,
        })
    }

    /// The counters now.
    pub fn counts(&self) -> RecorderCounts {
        self.stats.counts()
    }

    /// Why the open recording can no longer be written, if it cannot (the OS's words).
    pub fn failure(&self) -> Option<String> {
        self.stats.failure()
    }

    /// Creates `path` (which must not exist) and records into it from now on: a
    /// RecordingStarted mark at `at_us`, the latest Info of every known device, then every
    /// chunk published.
    pub async fn start(&self, path: &Path, at_us: u64) -> io::Result<()> {
        let (reply, answer) = oneshot::channel();
        self.relay.consumer_arrived();
        self.relay.with_recorder(|tap, devices| {
            let Some(tap) = tap else { return };
            let mut header = Vec::new();
            encode(
                &Message::Mark(Mark {
                    device_id: ALL_DEVICES,
                    kind: MarkKind::RecordingStarted,
                    host_time_us: at_us,
                }),
                &mut header,
            );
            for info in devices.values() {
                encode(&Message::Info(*info), &mut header);
            }
            tap.open = true;
            tap.dropping_since_us = None;
            tap.send(Input::Start {
                path: path.to_path_buf(),
                header,
                reply,
            });
        });
        let result = answer.await.unwrap_or_else(|_| Err(thread_gone()));
        if result.is_err() {
            self.relay.with_recorder(|tap, _| {
                if let Some(tap) = tap {
                    tap.open = false;
                }
            });
        }
        result
    }

    /// Ends the open recording with a RecordingStopped mark at `at_us`, syncs and closes it;
    /// returns the file's length. Chunks published before this call are in the file.
    pub async fn stop(&self, at_us: u64) -> io::Result<u64> {
        let (reply, answer) = oneshot::channel();
        self.relay.with_recorder(|tap, _| {
            if let Some(tap) = tap {
                tap.open = false;
                tap.send(Input::Stop { at_us, reply });
            }
        });
        answer.await.unwrap_or_else(|_| Err(thread_gone()))
    }
}

fn thread_gone() -> io::Error {
    io::Error::other("the recorder thread has stopped (see the log for why)")
}

/// The open file and its bookkeeping.
#[derive(Debug)]
struct Open {
    file: File,
    path: PathBuf,
    bytes: u64,
    dirty: bool,
    last_sync: Instant,
    /// A write or sync failed: nothing more is written but the RecordingStopped mark, so the
    /// file is what was recorded up to the failure, whole frames only.
    failed: bool,
}

impl Open {
    /// Appends whole frames, unless an earlier write failed.
    fn write(&mut self, bytes: &[u8], stats: &RecorderStats) {
        if !self.failed {
            self.append(bytes, stats);
        }
    }

    fn append(&mut self, bytes: &[u8], stats: &RecorderStats) {
        match self.file.write_all(bytes) {
            Ok(()) => {
                self.bytes += bytes.len() as u64;
                self.dirty = true;
                stats
                    .bytes_written
                    .fetch_add(bytes.len() as u64, Ordering::Relaxed);
            }
            Err(e) => {
                // A short write (a full disk takes what fits) would leave a torn frame in
                // the middle of the file: cut back to the last whole frame.
                if let Err(cut) = self.file.set_len(self.bytes) {
                    tracing::error!(
                        "cannot cut the recording {} back to its last whole frame: {cut}",
                        self.path.display()
                    );
                }
                self.failed(&e, "write to", stats);
            }
        }
    }

    fn sync(&mut self, stats: &RecorderStats) {
        let started = Instant::now();
        match self.file.sync_data() {
            Ok(()) => {
                self.dirty = false;
                stats.syncs.fetch_add(1, Ordering::Relaxed);
                stats
                    .max_sync_us
                    .fetch_max(started.elapsed().as_micros() as u64, Ordering::Relaxed);
            }
            Err(e) => self.failed(&e, "fdatasync", stats),
        }
        self.last_sync = Instant::now();
    }

    fn failed(&mut self, e: &io::Error, what: &str, stats: &RecorderStats) {
        stats.write_errors.fetch_add(1, Ordering::Relaxed);
        if !self.failed {
            self.failed = true;
            stats.set_failure(Some(format!("cannot {what} the file: {e}")));
            tracing::error!(
                "cannot {what} the recording {}: {e}; is the disk full or gone? The session is stopped at its last whole frame",
                self.path.display()
            );
        }
    }
}

fn mark_frame(device_id: u8, kind: MarkKind, host_time_us: u64) -> Vec<u8> {
    let mut out = Vec::new();
    encode(
        &Message::Mark(Mark {
            device_id,
            kind,
            host_time_us,
        }),
        &mut out,
    );
    out
}

fn create(path: &Path) -> io::Result<File> {
    let file = File::options().append(true).create_new(true).open(path)?;
    // The new directory entry must survive a power cut too.
    if let Some(dir) = path.parent() {
        File::open(dir)?.sync_all()?;
    }
    Ok(file)
}

/// The recorder thread: writes in arrival order, syncs every [`SYNC_PERIOD`] while dirty.
fn run(rx: &mpsc::Receiver<Input>, stats: &RecorderStats) {
    let mut open: Option<Open> = None;
    loop {
        let wait = match &open {
            Some(o) if o.dirty => SYNC_PERIOD.saturating_sub(o.last_sync.elapsed()),
            _ => Duration::from_secs(3600),
        };
        match rx.recv_timeout(wait) {
            Ok(input) => handle(input, &mut open, stats),
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => {
                if let Some(o) = &mut open {
                    o.sync(stats);
                }
                return;
            }
        }
        if let Some(o) = &mut open {
            if o.dirty && o.last_sync.elapsed() >= SYNC_PERIOD {
                o.sync(stats);
            }
        }
    }
}

fn handle(input: Input, open: &mut Option<Open>, stats: &RecorderStats) {
    match input {
        Input::Chunk(chunk) => {
            stats
                .queued_bytes
                .fetch_sub(chunk.len() as u64, Ordering::Relaxed);
            if let Some(o) = open {
                o.write(&chunk, stats);
            }
        }
        Input::Marks(marks) => {
            if let Some(o) = open {
                let mut bytes = Vec::new();
                for mark in marks {
                    encode(&Message::Mark(mark), &mut bytes);
                }
                o.write(&bytes, stats);
            }
        }
        Input::Dropped { since_us, until_us } => {
            if let Some(o) = open {
                let mut bytes = mark_frame(ALL_DEVICES, MarkKind::DeviceGone, since_us);
                bytes.extend(mark_frame(ALL_DEVICES, MarkKind::DeviceBack, until_us));
                o.write(&bytes, stats);
            }
        }
        Input::Start {
            path,
            header,
            reply,
        } => {
            if let Some(mut previous) = open.take() {
                // Not reached through the session API (one session at a time), but never
                // leave a file half-synced.
                previous.sync(stats);
            }
            let result = create(&path).map(|file| {
                stats.bytes_written.store(0, Ordering::Relaxed);
                stats.set_failure(None);
                let mut o = Open {
                    file,
                    path,
                    bytes: 0,
                    dirty: false,
                    last_sync: Instant::now(),
                    failed: false,
                };
                o.write(&header, stats);
                o.sync(stats);
                *open = Some(o);
            });
            let _ = reply.send(result);
        }
        Input::Stop { at_us, reply } => {
            let result = match open.take() {
                Some(mut o) => {
                    // Tried even after a failure: a disk that was full may have room for
                    // one frame now that the torn one is cut off.
                    o.append(
                        &mark_frame(ALL_DEVICES, MarkKind::RecordingStopped, at_us),
                        stats,
                    );
                    o.sync(stats);
                    if o.failed {
                        Err(io::Error::other(format!(
                            "writing the recording {} failed (see the log); what was written is kept",
                            o.path.display()
                        )))
                    } else {
                        Ok(o.bytes)
                    }
                }
                None => Err(io::Error::other("no recording is open")),
            };
            let _ = reply.send(result);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::protocol::{Decoder, Event, Sample};

    fn sample_frame(seq: u16) -> Vec<u8> {
        let mut out = Vec::new();
        encode(
            &Message::Sample(Sample {
                device_id: 0,
                seq,
                t_us: u32::from(seq) * 1000,
                raw: [1, 2, 3, 4, 5, 6],
            }),
            &mut out,
        );
        out
    }

    fn decode(bytes: &[u8]) -> Vec<Message> {
        let mut messages = Vec::new();
        Decoder::new().push(bytes, |e| {
            if let Event::Message(m) = e {
                messages.push(m);
            }
        });
        messages
    }

    #[tokio::test]
    async fn records_marks_and_chunks_in_order_and_only_while_open() {
        let dir = std::env::temp_dir().join(format!("laptrace-recorder-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.ltraw");

        let relay = Relay::new();
        let recorder = Recorder::spawn(&relay).unwrap();
        let mut feed = relay.add_source("test");
        feed.push(&sample_frame(0)); // before the start: not recorded
        recorder.start(&path, 1).await.unwrap();
        assert!(recorder.start(&path, 1).await.is_err(), "never overwrites");
        // The failed start closed the tap: reopen for the rest of the test.
        std::fs::remove_file(&path).unwrap();
        recorder.start(&path, 1).await.unwrap();
        feed.push(&sample_frame(1));
        feed.device_gone();
        feed.device_back();
        feed.push(&sample_frame(2));
        let len = recorder.stop(9).await.unwrap();
        feed.push(&sample_frame(3)); // after the stop: not recorded

        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(bytes.len() as u64, len);
        let messages = decode(&bytes);
        let mark = |device_id, kind, host_time_us| {
            Message::Mark(Mark {
                device_id,
                kind,
                host_time_us,
            })
        };
        assert_eq!(
            messages[0],
            mark(ALL_DEVICES, MarkKind::RecordingStarted, 1)
        );
        assert!(matches!(messages[1], Message::Sample(s) if s.seq == 1));
        assert!(
            matches!(messages[2], Message::Mark(m) if m.kind == MarkKind::DeviceGone && m.device_id == 0)
        );
        assert!(
            matches!(messages[3], Message::Mark(m) if m.kind == MarkKind::DeviceBack && m.device_id == 0)
        );
        assert!(matches!(messages[4], Message::Sample(s) if s.seq == 2));
        assert_eq!(
            messages[5],
            mark(ALL_DEVICES, MarkKind::RecordingStopped, 9)
        );
        assert_eq!(messages.len(), 6);
        let counts = recorder.counts();
        assert_eq!(counts.queued_bytes, 0);
        assert!(counts.syncs >= 2);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
