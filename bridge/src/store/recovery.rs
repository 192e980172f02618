//! Start-up recovery: every session a crash left open is closed at its last intact frame,
//! and every recording found without a library row is listed again. The raw files are the
//! record of truth; this is where the library catches up with them.

use std::fs::File;
use std::io::{self, Write as _};
use std::path::Path;

use laptrace_core::protocol::{encode, Decoder, Event, Mark, MarkKind, Message};
use laptrace_core::summary::SessionSummary;

use crate::relay::ALL_DEVICES;
use crate::store::chunks::{for_each_chunk, summarize_chunks};
use crate::store::ids::SessionId;
use crate::store::recorder::now_us;
use crate::store::sessions::SessionError;
use crate::store::stop::StopReason;
use crate::store::{Library, NewSession, Session, RAW_EXTENSION, SESSIONS_DIR};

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
        let what = if s.stop == Some(StopReason::Adopted) {
            "a recording without a library row, listed again"
        } else {
            "closed at its last intact frame"
        };
        format!(
            "  {}{who}: {what}, {:.1} s, {} samples, {} bytes kept{torn}",
            s.id, summary.duration_s, summary.samples, s.raw_bytes
        )
    }
}

/// What a recording's bytes say about where it starts and ends.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Tail {
    /// Offset just past the last intact frame.
    intact_end: u64,
    /// Host time of the first mark, if any (the RecordingStarted the recorder writes first).
    first_mark_us: Option<u64>,
    /// Host time of the last mark, if any.
    last_mark_us: Option<u64>,
    /// The last intact frame is a RecordingStopped mark: the recording was closed.
    ends_stopped: bool,
}

/// Finds a recording's [`Tail`] from its bytes pushed in order, split anywhere (frames
/// straddle chunks; the decoder keeps the part of a block it has seen).
#[derive(Debug, Default)]
struct TailScan {
    decoder: Decoder,
    tail: Tail,
    /// Bytes pushed so far.
    offset: u64,
}

impl TailScan {
    fn push(&mut self, bytes: &[u8]) {
        let mut block_start = 0;
        for (i, &byte) in bytes.iter().enumerate() {
            if byte != 0 {
                continue;
            }
            let before = self.decoder.stats().frames_ok;
            let mut stopped = false;
            let tail = &mut self.tail;
            self.decoder.push(&bytes[block_start..=i], |event| {
                if let Event::Message(message) = event {
                    if let Message::Mark(mark) = message {
                        tail.first_mark_us.get_or_insert(mark.host_time_us);
                        tail.last_mark_us = Some(mark.host_time_us);
                    }
                    stopped =
                        matches!(message, Message::Mark(m) if m.kind == MarkKind::RecordingStopped);
                }
            });
            if self.decoder.stats().frames_ok > before {
                tail.intact_end = self.offset + i as u64 + 1;
                tail.ends_stopped = stopped;
            }
            block_start = i + 1;
        }
        // No delimiter in the rest: the decoder keeps it for the next push, with no event.
        self.decoder.push(&bytes[block_start..], |_| {});
        self.offset += bytes.len() as u64;
    }
}

/// Closes every session a crash left open at its last intact frame: cuts a torn tail off
/// its file, appends a RecordingStopped mark at the time of the file's last write, and
/// stores the summary with `recovered = 1`.
pub fn recover(library: &Library) -> Result<Vec<Recovered>, SessionError> {
    let mut recovered = Vec::new();
    // The library holds at most one open session; the loop ends when none is left.
    while let Some(open) = library.current()? {
        let path = library.raw_path(&open.id);
        let closed =
            close_file(&path, Some(open.started_at_us)).map_err(|source| SessionError::Io {
                what: "cannot recover the recording",
                path,
                source,
            })?;
        let (raw_bytes, ended_at_us, summary, torn_bytes) = match &closed {
            Some(c) => (c.raw_bytes, c.ended_at_us, Some(c.summary), c.torn_bytes),
            None => (0, open.started_at_us, None, 0),
        };
        library.close(
            &open.id,
            ended_at_us,
            raw_bytes,
            summary.as_ref(),
            &StopReason::Recovered,
        )?;
        let session = library.get(&open.id)?.ok_or(SessionError::NotFound)?;
        recovered.push(Recovered {
            session,
            torn_bytes,
            missing: closed.is_none(),
        });
    }
    Ok(recovered)
}

/// Lists again every recording in the data dir that has no library row (a library restored
/// from an older backup, a row lost with a damaged file): a closed session, `recovered = 1`,
/// named by its file, started at its RecordingStarted mark. Its names and notes are gone with
/// the row; its data is not. A file that is not named like a recording is left alone.
pub fn adopt_orphans(library: &Library) -> Result<Vec<Recovered>, SessionError> {
    let folder = library.data_dir().join(SESSIONS_DIR);
    let io_error = |what, path: &Path| {
        let path = path.to_path_buf();
        move |source| SessionError::Io { what, path, source }
    };
    let mut orphans = Vec::new();
    for entry in std::fs::read_dir(&folder).map_err(io_error("cannot list", &folder))? {
        let path = entry.map_err(io_error("cannot list", &folder))?.path();
        if path.extension().and_then(|e| e.to_str()) != Some(RAW_EXTENSION) {
            continue;
        }
        let Some(id) = path
            .file_stem()
            .and_then(|s| s.to_str())
            .and_then(SessionId::parse)
        else {
            continue;
        };
        // A session in the trash keeps its row (and its file) until it is emptied.
        if library.get_any(&id)?.is_none() {
            orphans.push((id, path));
        }
    }
    orphans.sort_by(|a, b| a.1.cmp(&b.1));
    let mut adopted = Vec::new();
    for (id, path) in orphans {
        let Some(closed) = close_file(&path, None).map_err(io_error(
            "cannot read the recording without a library row",
            &path,
        ))?
        else {
            continue;
        };
        let new = NewSession {
            notes: "Listed again at start-up: the library had no row for this recording (its trainee, task and notes were in that row).".into(),
            ..NewSession::default()
        };
        library.insert(&id, &new, closed.started_at_us)?;
        library.close(
            &id,
            closed.ended_at_us,
            closed.raw_bytes,
            Some(&closed.summary),
            &StopReason::Adopted,
        )?;
        let session = library.get(&id)?.ok_or(SessionError::NotFound)?;
        adopted.push(Recovered {
            session,
            torn_bytes: closed.torn_bytes,
            missing: false,
        });
    }
    Ok(adopted)
}

/// A recording file made whole: what [`close_file`] did.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ClosedFile {
    /// Its length now.
    raw_bytes: u64,
    /// When it started: the row's start, else its first mark, else its end.
    started_at_us: i64,
    /// When it ended: its RecordingStopped mark, else its last write.
    ended_at_us: i64,
    /// Its headline numbers.
    summary: SessionSummary,
    /// Bytes of a torn last frame cut off.
    torn_bytes: u64,
}

/// Cuts a torn last frame off the recording at `path` and, unless it already ends with
/// one, appends a RecordingStopped mark at the time of its last write; `None` if the file
/// is missing. `started_at_us`: the library's start, when it has a row.
fn close_file(path: &Path, started_at_us: Option<i64>) -> io::Result<Option<ClosedFile>> {
    let file = match File::open(path) {
        Ok(file) => file,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e),
    };
    let last_write_us = file
        .metadata()?
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_micros() as i64);
    let mut scan = TailScan::default();
    let len = for_each_chunk(file, |chunk| scan.push(chunk))?;
    let tail = scan.tail;
    let mark_us = |us: Option<u64>| us.map(|us| us as i64);
    let now = now_us() as i64;
    let started_at_us = started_at_us
        .or(mark_us(tail.first_mark_us))
        .or(last_write_us)
        .unwrap_or(now);
    let ended_at_us = if tail.ends_stopped {
        mark_us(tail.last_mark_us).unwrap_or(started_at_us)
    } else {
        last_write_us
            .into_iter()
            .chain(mark_us(tail.last_mark_us))
            .max()
            .unwrap_or(started_at_us)
            .min(now)
    }
    .max(started_at_us);
    let torn_bytes = len - tail.intact_end;
    if torn_bytes > 0 {
        let file = File::options().write(true).open(path)?;
        file.set_len(tail.intact_end)?;
        file.sync_all()?;
    }
    if !tail.ends_stopped {
        let mut stop = Vec::new();
        encode(
            &Message::Mark(Mark {
                device_id: ALL_DEVICES,
                kind: MarkKind::RecordingStopped,
                host_time_us: ended_at_us as u64,
            }),
            &mut stop,
        );
        let mut file = File::options().append(true).open(path)?;
        file.write_all(&stop)?;
        file.sync_all()?;
    }
    // The file as it is now, read again: its tail was only known at its end.
    let (raw_bytes, summary) = summarize_chunks(File::open(path)?, |_| {})?;
    Ok(Some(ClosedFile {
        raw_bytes,
        started_at_us,
        ended_at_us,
        summary,
        torn_bytes,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::protocol::Sample;

    /// The [`Tail`] of `bytes` pushed whole, checked to be the same pushed a byte at a time
    /// and in pieces of 7 (frames straddling the pieces).
    fn scan_tail(bytes: &[u8]) -> Tail {
        let scan = |piece: usize| {
            let mut scan = TailScan::default();
            bytes.chunks(piece).for_each(|c| scan.push(c));
            scan.tail
        };
        let whole = scan(bytes.len().max(1));
        assert_eq!(scan(1), whole);
        assert_eq!(scan(7), whole);
        whole
    }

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
                intact_end: whole as u64,
                first_mark_us: Some(42),
                last_mark_us: Some(42),
                ends_stopped: false,
            }
        );
        // A torn frame with its delimiter (bytes of a later write), then one without.
        let mut torn = bytes.clone();
        torn.extend_from_slice(&bytes[whole - 25..whole - 10]);
        torn.push(0);
        torn.extend_from_slice(&bytes[whole - 25..whole - 5]);
        assert_eq!(scan_tail(&torn).intact_end, whole as u64);
        assert_eq!(scan_tail(&[]).intact_end, 0);
    }
}
