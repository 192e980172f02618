//! The session API of docs/SESSIONS-API.md: handlers only; the work is in
//! [`crate::store::sessions`], the formats in [`crate::export`].
//!
//! Ids and tokens from the path are checked for their exact shape before anything else
//! ([`SessionId::parse`], [`Token::parse`]): anything else is a 404, and no path or query is
//! ever built from unchecked input.

use std::io::{self, Read as _, Write};
use std::sync::Arc;

use axum::body::{Body, Bytes};
use axum::extract::rejection::{JsonRejection, QueryRejection};
use axum::extract::{Path, Query, State};
use axum::http::{header, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};

use crate::export::{self, Format};
use crate::http::visible::Visible;
use crate::http::{AppError, AppState};
use crate::store::ids::{SessionId, Token};
use crate::store::queries::ShareRef;
use crate::store::recorder::now_us;
use crate::store::sessions::{SessionError, Sessions};
use crate::store::{ListFilter, NewSession, Session, SessionView, Share, SortKey};

impl From<SessionError> for AppError {
    fn from(e: SessionError) -> Self {
        match e {
            SessionError::NotFound => Self::NotFound("no such session or share link".into()),
            SessionError::RawMissing(_) => Self::NotFound(e.to_string()),
            SessionError::AlreadyOpen(_) | SessionError::StillOpen(_) => {
                Self::Conflict(e.to_string())
            }
            SessionError::DiskLow { .. } => Self::InsufficientStorage(e.to_string()),
            SessionError::Library(_)
            | SessionError::Io { .. }
            | SessionError::Rng(_)
            | SessionError::Internal(_) => Self::Internal(e.to_string()),
        }
    }
}

fn sessions(state: &AppState) -> Result<&Arc<Sessions>, AppError> {
    state.sessions.as_ref().ok_or(AppError::NoDataDir)
}

fn session_id(id: &str) -> Result<SessionId, AppError> {
    SessionId::parse(id).ok_or_else(|| AppError::NotFound("no such session".into()))
}

fn session_json(session: &Session) -> Json<SessionView> {
    Json(session.view(now_us(), true))
}

/// A share link as the API answers it: its number and first characters; the token and the
/// page it opens only in the answer that made it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub(crate) struct ShareView {
    /// Its number, for `DELETE /api/shares/{id}`.
    id: i64,
    /// The token's first characters, to tell links apart.
    prefix: String,
    /// The token: only when just made (the library keeps its hash alone).
    #[serde(skip_serializing_if = "Option::is_none")]
    token: Option<String>,
    /// The page it opens, `/s/<token>`: only when just made.
    #[serde(skip_serializing_if = "Option::is_none")]
    url: Option<String>,
    /// The session it opens.
    session_id: String,
    /// Created, µs since the Unix epoch.
    created_at_us: i64,
}

fn share_view(share: &Share) -> ShareView {
    ShareView {
        id: share.id,
        prefix: share.prefix.clone(),
        token: share.token.clone(),
        url: share.token.as_ref().map(|t| format!("/s/{t}")),
        session_id: share.session_id.as_str().to_owned(),
        created_at_us: share.created_at_us,
    }
}

/// `POST /api/sessions`
pub(crate) async fn create(
    State(state): State<AppState>,
    body: Result<Json<NewSession>, JsonRejection>,
) -> Result<(StatusCode, Json<SessionView>), AppError> {
    let sessions = sessions(&state)?;
    let Json(new) = body.map_err(|rejection| {
        if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
            AppError::TooLarge
        } else {
            AppError::BadRequest(format!(
                "{}; send JSON like {{\"trainee\": \"...\", \"task\": \"peg transfer\", \"devices\": [{{\"device_id\": 0}}]}} with Content-Type: application/json",
                rejection.body_text()
            ))
        }
    })?;
    new.validate().map_err(AppError::BadRequest)?;
    let session = sessions.start(new).await?;
    Ok((StatusCode::CREATED, session_json(&session)))
}

/// `POST /api/sessions/{id}/stop`
pub(crate) async fn stop(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<SessionView>, AppError> {
    let sessions = sessions(&state)?;
    Ok(session_json(&sessions.stop(&session_id(&id)?).await?))
}

/// The query of `GET /api/sessions`.
#[derive(Debug, Default, Deserialize)]
pub(crate) struct ListQuery {
    trainee: Option<String>,
    task: Option<String>,
    from: Option<String>,
    to: Option<String>,
    sort: Option<String>,
    order: Option<String>,
}

fn non_empty(s: Option<String>) -> Option<String> {
    s.filter(|s| !s.trim().is_empty())
}

impl ListQuery {
    fn filter(self) -> Result<ListFilter, AppError> {
        let sort = match non_empty(self.sort).as_deref() {
            None | Some("started_at") => SortKey::StartedAt,
            Some("duration") => SortKey::Duration,
            Some("trainee") => SortKey::Trainee,
            Some(other) => {
                return Err(AppError::BadRequest(format!(
                    "sort={other:?} is not one of started_at, duration, trainee"
                )))
            }
        };
        let ascending = match non_empty(self.order).as_deref() {
            None | Some("desc") => false,
            Some("asc") => true,
            Some(other) => {
                return Err(AppError::BadRequest(format!(
                    "order={other:?} is not asc or desc"
                )))
            }
        };
        let time = |name: &str, value: Option<String>, end: bool| {
            non_empty(value)
                .map(|v| {
                    parse_time_us(v.trim(), end).ok_or_else(|| {
                        AppError::BadRequest(format!(
                            "{name}={v:?} is neither a date (YYYY-MM-DD, UTC) nor microseconds since 1970"
                        ))
                    })
                })
                .transpose()
        };
        Ok(ListFilter {
            trainee: non_empty(self.trainee),
            task: non_empty(self.task),
            from_us: time("from", self.from, false)?,
            until_us: time("to", self.to, true)?,
            sort,
            ascending,
        })
    }
}

/// Microseconds since the Unix epoch for `YYYY-MM-DD` (UTC midnight; with `end`, the next
/// midnight, so that `to` includes its day) or for a plain number of microseconds (with
/// `end`, one more, so that `to` is inclusive).
fn parse_time_us(s: &str, end: bool) -> Option<i64> {
    if !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()) {
        return s.parse::<i64>().ok()?.checked_add(i64::from(end));
    }
    let mut parts = s.splitn(3, '-');
    let (y, m, d) = (parts.next()?, parts.next()?, parts.next()?);
    if y.len() != 4 || m.len() != 2 || d.len() != 2 {
        return None;
    }
    let (y, m, d): (i64, i64, i64) = (y.parse().ok()?, m.parse().ok()?, d.parse().ok()?);
    let days_in_month = match m {
        1 | 3 | 5 | 7 | 8 | 10 | 12 => 31,
        4 | 6 | 9 | 11 => 30,
        2 if (y % 4 == 0 && y % 100 != 0) || y % 400 == 0 => 29,
        2 => 28,
        _ => return None,
    };
    if !(1..=days_in_month).contains(&d) {
        return None;
    }
    let days = days_from_civil(y, m, d) + i64::from(end);
    Some(days * 86_400 * 1_000_000)
}

/// Days since 1970-01-01 of a proleptic Gregorian date (H. Hinnant, "chrono-Compatible
/// Low-Level Date Algorithms").
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// `GET /api/sessions`
pub(crate) async fn list(
    State(state): State<AppState>,
    query: Result<Query<ListQuery>, QueryRejection>,
) -> Result<Json<Vec<SessionView>>, AppError> {
    let sessions = sessions(&state)?;
    let Query(query) = query.map_err(|e| AppError::BadRequest(e.body_text()))?;
    let now = now_us();
    let list = sessions.list(query.filter()?).await?;
    Ok(Json(list.iter().map(|s| s.view(now, true)).collect()))
}

/// `GET /api/sessions/current`
pub(crate) async fn current(
    State(state): State<AppState>,
) -> Result<Json<Option<SessionView>>, AppError> {
    let sessions = sessions(&state)?;
    Ok(Json(
        sessions.current().await?.map(|s| s.view(now_us(), true)),
    ))
}

/// `GET /api/sessions/{id}`, `GET /api/shared/{token}` (a share link's: without the notes).
pub(crate) async fn get_one(visible: Visible) -> Json<SessionView> {
    Json(visible.session_view(now_us()))
}

/// `DELETE /api/sessions/{id}`
pub(crate) async fn delete_one(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, AppError> {
    let sessions = sessions(&state)?;
    sessions.delete(&session_id(&id)?).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// `GET /api/trash`: the sessions in the trash and how long it keeps them.
pub(crate) async fn trash(State(state): State<AppState>) -> Result<Json<TrashView>, AppError> {
    let sessions = sessions(&state)?;
    let now = now_us();
    let keep_us = sessions.trash_keep().as_micros() as i64;
    let trashed = sessions.trashed().await?;
    Ok(Json(TrashView {
        keep_days: sessions.trash_keep().as_secs_f64() / 86_400.0,
        sessions: trashed
            .iter()
            .map(|s| TrashedView {
                purge_at_us: s.deleted_at_us.unwrap_or_default() + keep_us,
                session: s.view(now, true),
            })
            .collect(),
    }))
}

/// `POST /api/trash/{id}/restore`
pub(crate) async fn restore(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<SessionView>, AppError> {
    let sessions = sessions(&state)?;
    Ok(session_json(&sessions.restore(&session_id(&id)?).await?))
}

/// `DELETE /api/trash/{id}`: for good, now.
pub(crate) async fn purge(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<StatusCode, AppError> {
    let sessions = sessions(&state)?;
    sessions.purge(&session_id(&id)?).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The answer of `GET /api/trash`.
#[derive(Debug, Serialize)]
pub(crate) struct TrashView {
    /// Days a deleted session stays restorable.
    keep_days: f64,
    /// The sessions in the trash, the most recently deleted first.
    sessions: Vec<TrashedView>,
}

/// A session in the trash: the session (with `deleted_at_us`) and when it goes for good.
#[derive(Debug, Serialize)]
pub(crate) struct TrashedView {
    #[serde(flatten)]
    session: SessionView,
    /// Host time it will be deleted for good, µs since the Unix epoch.
    purge_at_us: i64,
}

fn download(bytes: impl Into<Body>, session: &Session, format: Format) -> Response {
    let (extension, content_type) = format.extension_and_type();
    (
        [
            (header::CONTENT_TYPE, content_type.to_owned()),
            (
                header::CONTENT_DISPOSITION,
                format!(
                    "attachment; filename=\"laptrace-{}.{extension}\"",
                    session.id
                ),
            ),
            (header::CACHE_CONTROL, "no-cache".to_owned()),
        ],
        bytes.into(),
    )
        .into_response()
}

/// `GET /api/sessions/{id}/raw`, `GET /api/shared/{token}/raw`
pub(crate) async fn raw(visible: Visible) -> Result<Response, AppError> {
    let (file, len) = visible.sessions.open_raw(&visible.session).await?;
    let mut response = download(
        Body::from_stream(file_chunks(file, len)),
        &visible.session,
        Format::Raw,
    );
    response
        .headers_mut()
        .insert(header::CONTENT_LENGTH, len.into());
    Ok(response)
}

/// The first `len` bytes of `file` in [`BODY_CHUNK_BYTES`] chunks, so that a long
/// recording is never in memory at once, however many download it.
fn file_chunks(
    file: tokio::fs::File,
    len: u64,
) -> impl futures_util::Stream<Item = io::Result<Bytes>> {
    use tokio::io::AsyncReadExt as _;
    futures_util::stream::unfold((file, len), |(mut file, left)| async move {
        if left == 0 {
            return None;
        }
        let mut buf = vec![0u8; BODY_CHUNK_BYTES.min(usize::try_from(left).unwrap_or(usize::MAX))];
        match file.read(&mut buf).await {
            Ok(0) => Some((
                Err(io::Error::new(
                    io::ErrorKind::UnexpectedEof,
                    "the recording got shorter while it was sent",
                )),
                (file, 0),
            )),
            Ok(n) => {
                buf.truncate(n);
                Some((Ok(Bytes::from(buf)), (file, left - n as u64)))
            }
            Err(e) => Some((Err(e), (file, 0))),
        }
    })
}

/// A `Write` that sends what is written as body chunks (from a blocking task).
struct BodyWriter {
    tx: tokio::sync::mpsc::Sender<io::Result<Bytes>>,
    buf: Vec<u8>,
}

const BODY_CHUNK_BYTES: usize = 64 * 1024;

impl Write for BodyWriter {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.buf.extend_from_slice(bytes);
        if self.buf.len() >= BODY_CHUNK_BYTES {
            self.flush()?;
        }
        Ok(bytes.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        if self.buf.is_empty() {
            return Ok(());
        }
        let chunk = Bytes::from(std::mem::take(&mut self.buf));
        self.tx
            .blocking_send(Ok(chunk))
            .map_err(|_| io::Error::new(io::ErrorKind::BrokenPipe, "the client went away"))
    }
}

/// The CSV of `raw`, streamed as it is computed (a 10-minute session is tens of MB).
/// The CSV of the recording `raw` (its first `len` bytes: an open session's file grows),
/// tracked on the blocking pool as the client reads it: a frame at a time from the file,
/// a chunk at a time to the socket, so memory does not grow with the recording.
fn csv_body(raw: std::fs::File, len: u64) -> Body {
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    tokio::task::spawn_blocking(move || {
        let mut out = BodyWriter {
            tx,
            buf: Vec::with_capacity(BODY_CHUNK_BYTES),
        };
        // A client that went away ends the export; nothing to report.
        let _ = export::write_csv(raw.take(len), &mut out);
    });
    Body::from_stream(futures_util::stream::unfold(rx, |mut rx| async move {
        rx.recv().await.map(|item| (item, rx))
    }))
}

/// `GET /api/sessions/{id}/export.csv`, `GET /api/shared/{token}/export.csv`
pub(crate) async fn export_csv(visible: Visible) -> Result<Response, AppError> {
    let (file, len) = visible.sessions.open_raw(&visible.session).await?;
    let file = file.into_std().await;
    Ok(download(csv_body(file, len), &visible.session, Format::Csv))
}

/// `GET /api/sessions/{id}/export.json` (the lab's only: it carries the notes)
pub(crate) async fn export_json(visible: Visible) -> Result<Response, AppError> {
    let Visible {
        sessions, session, ..
    } = visible;
    let (file, len) = sessions.open_raw(&session).await?;
    let file = file.into_std().await;
    let now = now_us();
    let for_json = session.clone();
    let failed = |e: &dyn std::fmt::Display| {
        AppError::Internal(format!("exporting session {}: {e}", session.id))
    };
    let value = tokio::task::spawn_blocking(move || export::json(&for_json, file.take(len), now))
        .await
        .map_err(|e| failed(&e))?
        .map_err(|e| failed(&e))?;
    let text = serde_json::to_vec_pretty(&value).map_err(|e| failed(&e))?;
    Ok(download(text, &session, Format::Json))
}

/// `POST /api/sessions/{id}/shares`
pub(crate) async fn create_share(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<(StatusCode, Json<ShareView>), AppError> {
    let sessions = sessions(&state)?;
    let share = sessions.share(&session_id(&id)?).await?;
    Ok((StatusCode::CREATED, Json(share_view(&share))))
}

/// `GET /api/sessions/{id}/shares`
pub(crate) async fn list_shares(
    State(state): State<AppState>,
    Path(id): Path<String>,
) -> Result<Json<Vec<ShareView>>, AppError> {
    let sessions = sessions(&state)?;
    let shares = sessions.shares(&session_id(&id)?).await?;
    Ok(Json(shares.iter().map(share_view).collect()))
}

/// `DELETE /api/shares/{share}`: by the number the list shows, or by the whole token.
pub(crate) async fn revoke(
    State(state): State<AppState>,
    Path(share): Path<String>,
) -> Result<StatusCode, AppError> {
    let sessions = sessions(&state)?;
    let share = match (Token::parse(&share), share.parse::<i64>()) {
        (Some(token), _) => ShareRef::Token(token),
        (None, Ok(id)) if id > 0 => ShareRef::Id(id),
        _ => return Err(AppError::NotFound("no such share link".into())),
    };
    sessions.revoke(share).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_microseconds() {
        assert_eq!(parse_time_us("1970-01-01", false), Some(0));
        assert_eq!(parse_time_us("1970-01-01", true), Some(86_400_000_000));
        assert_eq!(
            parse_time_us("2024-02-29", false),
            Some(1_709_164_800_000_000)
        );
        assert_eq!(parse_time_us("2023-02-29", false), None);
        assert_eq!(parse_time_us("2024-13-01", false), None);
        assert_eq!(parse_time_us("123", false), Some(123));
        assert_eq!(parse_time_us("123", true), Some(124));
        assert_eq!(parse_time_us("yesterday", false), None);
        assert_eq!(parse_time_us("-5", false), None);
    }
}
