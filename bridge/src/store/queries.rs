//! The session and share queries of the library: insert, close, get, list, delete; shares
//! added, revoked, listed and followed.

use rusqlite::{params, OptionalExtension as _, Row};

use super::library::{Library, LibraryError, RAW_EXTENSION, SESSIONS_DIR};
use super::rows::{devices_from_json, ListFilter, NewSession, Session, Share, SortKey};
use crate::store::ids::{SessionId, Token};
use crate::store::stop::StopReason;
use laptrace_core::summary::SessionSummary;

pub(super) const COLUMNS: &str = "id, started_at_us, ended_at_us, trainee, task, notes, expert, devices_json, raw_file, raw_bytes, summary_json, recovered, stop_json, deleted_at_us";

/// How many [`COLUMNS`] there are (a join's own columns come after them).
pub(super) const COLUMN_COUNT: usize = 14;

pub(super) fn session_from_row(row: &Row<'_>) -> rusqlite::Result<Session> {
    let id: String = row.get(0)?;
    let devices_json: String = row.get(7)?;
    let summary_json: Option<String> = row.get(10)?;
    Ok(Session {
        // Rows are only ever written with checked ids; a hand-edited one is an error.
        id: SessionId::parse(&id).ok_or_else(|| {
            rusqlite::Error::InvalidColumnType(0, "id".into(), rusqlite::types::Type::Text)
        })?,
        started_at_us: row.get(1)?,
        ended_at_us: row.get(2)?,
        trainee: row.get(3)?,
        task: row.get(4)?,
        notes: row.get(5)?,
        expert: row.get(6)?,
        devices: devices_from_json(&devices_json),
        raw_file: row.get(8)?,
        raw_bytes: row.get::<_, i64>(9)?.max(0) as u64,
        summary: summary_json.and_then(|s| serde_json::from_str(&s).ok()),
        recovered: row.get(11)?,
        // Written only by `close`; an unknown reason (a newer bridge's) reads as none.
        stop: row
            .get::<_, Option<String>>(12)?
            .and_then(|json| serde_json::from_str(&json).ok()),
        deleted_at_us: row.get(13)?,
    })
}

/// A share link as the lab names it to revoke it: by its number, or by the whole token (which
/// only whoever holds the link has).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ShareRef {
    /// The number the list shows.
    Id(i64),
    /// The token of the link.
    Token(Token),
}

impl Library {
    /// Adds an open session started at `started_at_us`.
    pub fn insert(
        &self,
        id: &SessionId,
        new: &NewSession,
        started_at_us: i64,
    ) -> Result<Session, LibraryError> {
        if let Some(open) = self.current()? {
            return Err(LibraryError::AlreadyOpen(open.id));
        }
        let devices = serde_json::to_string(&new.devices).unwrap_or_else(|_| "[]".into());
        let raw_file = format!("{SESSIONS_DIR}/{id}.{RAW_EXTENSION}");
        let inserted = self.conn.execute(
            "INSERT INTO sessions (id, started_at_us, trainee, task, notes, expert, devices_json, raw_file)
             VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
            params![id.as_str(), started_at_us, new.trainee, new.task, new.notes, new.expert, devices, raw_file],
        );
        match inserted {
            Ok(_) => {}
            // Lost a race with another start: the unique index says no.
            Err(rusqlite::Error::SqliteFailure(e, _))
                if e.code == rusqlite::ErrorCode::ConstraintViolation =>
            {
                let open = self.current()?.map_or_else(|| id.clone(), |s| s.id);
                return Err(LibraryError::AlreadyOpen(open));
            }
            Err(e) => return Err(self.sqlite(e)),
        }
        self.get(id)?
            .ok_or_else(|| self.sqlite(rusqlite::Error::QueryReturnedNoRows))
    }

    /// Closes an open session; `stop` says why (recovered when it is
    /// [`StopReason::Recovered`] or [`StopReason::Adopted`]).
    pub fn close(
        &self,
        id: &SessionId,
        ended_at_us: i64,
        raw_bytes: u64,
        summary: Option<&SessionSummary>,
        stop: &StopReason,
    ) -> Result<(), LibraryError> {
        let summary = summary.and_then(|s| serde_json::to_string(s).ok());
        let recovered = matches!(stop, StopReason::Recovered | StopReason::Adopted);
        let stop = serde_json::to_string(stop).ok();
        self.conn
            .execute(
                "UPDATE sessions SET ended_at_us = ?2, raw_bytes = ?3, summary_json = ?4, recovered = ?5, stop_json = ?6 WHERE id = ?1",
                params![id.as_str(), ended_at_us, raw_bytes as i64, summary, recovered, stop],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(())
    }

    /// One session, unless it is in the trash.
    pub fn get(&self, id: &SessionId) -> Result<Option<Session>, LibraryError> {
        Ok(self.get_any(id)?.filter(|s| s.deleted_at_us.is_none()))
    }

    /// One session, in the trash or not.
    pub fn get_any(&self, id: &SessionId) -> Result<Option<Session>, LibraryError> {
        self.conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM sessions WHERE id = ?1"),
                [id.as_str()],
                session_from_row,
            )
            .optional()
            .map_err(|e| self.sqlite(e))
    }

    /// The open session, if any.
    pub fn current(&self) -> Result<Option<Session>, LibraryError> {
        self.conn
            .query_row(
                &format!("SELECT {COLUMNS} FROM sessions WHERE ended_at_us IS NULL"),
                [],
                session_from_row,
            )
            .optional()
            .map_err(|e| self.sqlite(e))
    }

    /// Sessions matching `filter`, in its order; `now_us` is an open session's end for sorting.
    pub fn list(&self, filter: &ListFilter, now_us: i64) -> Result<Vec<Session>, LibraryError> {
        // Only fixed words go into the SQL text; every user value is a bound parameter.
        let order_by = match filter.sort {
            SortKey::StartedAt => "started_at_us",
            SortKey::Duration => "(COALESCE(ended_at_us, ?5) - started_at_us)",
            SortKey::Trainee => "trainee COLLATE NOCASE",
        };
        let direction = if filter.ascending { "ASC" } else { "DESC" };
        let sql = format!(
            "SELECT {COLUMNS} FROM sessions
             WHERE deleted_at_us IS NULL
               AND (?1 IS NULL OR trainee LIKE ?1 ESCAPE '\\')
               AND (?2 IS NULL OR task = ?2 COLLATE NOCASE)
               AND (?3 IS NULL OR started_at_us >= ?3)
               AND (?4 IS NULL OR started_at_us < ?4)
               AND ?5 IS NOT NULL
             ORDER BY {order_by} {direction}, started_at_us DESC, id"
        );
        let trainee = filter.trainee.as_ref().map(|t| {
            let escaped = t
                .replace('\\', "\\\\")
                .replace('%', "\\%")
                .replace('_', "\\_");
            format!("%{escaped}%")
        });
        let mut statement = self.conn.prepare(&sql).map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map(
                params![
                    trainee,
                    filter.task,
                    filter.from_us,
                    filter.until_us,
                    now_us
                ],
                session_from_row,
            )
            .map_err(|e| self.sqlite(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))
    }

    /// Ids that start with `prefix` (for `laptrace export` with a shortened id).
    pub fn ids_with_prefix(&self, prefix: &str) -> Result<Vec<SessionId>, LibraryError> {
        if !prefix.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Ok(Vec::new());
        }
        let mut statement = self
            .conn
            .prepare("SELECT id FROM sessions WHERE substr(id, 1, ?2) = ?1 AND deleted_at_us IS NULL ORDER BY id")
            .map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map(
                params![prefix.to_ascii_lowercase(), prefix.len() as i64],
                |row| row.get::<_, String>(0),
            )
            .map_err(|e| self.sqlite(e))?;
        let ids: Vec<String> = rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))?;
        Ok(ids.iter().filter_map(|id| SessionId::parse(id)).collect())
    }

    /// Moves a closed session to the trash at `at_us`: it leaves every list, link and
    /// reference until it is restored; false if there was no such closed session outside it.
    pub fn trash(&self, id: &SessionId, at_us: i64) -> Result<bool, LibraryError> {
        let n = self
            .conn
            .execute(
                "UPDATE sessions SET deleted_at_us = ?2
                 WHERE id = ?1 AND ended_at_us IS NOT NULL AND deleted_at_us IS NULL",
                params![id.as_str(), at_us],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(n > 0)
    }

    /// Takes a session out of the trash, as it was (its share links work again); false if
    /// it was not in the trash.
    pub fn restore(&self, id: &SessionId) -> Result<bool, LibraryError> {
        let n = self
            .conn
            .execute(
                "UPDATE sessions SET deleted_at_us = NULL WHERE id = ?1 AND deleted_at_us IS NOT NULL",
                [id.as_str()],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(n > 0)
    }

    /// The sessions in the trash, the most recently deleted first.
    pub fn trashed(&self) -> Result<Vec<Session>, LibraryError> {
        let mut statement = self
            .conn
            .prepare(&format!(
                "SELECT {COLUMNS} FROM sessions WHERE deleted_at_us IS NOT NULL
                 ORDER BY deleted_at_us DESC, id"
            ))
            .map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map([], session_from_row)
            .map_err(|e| self.sqlite(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))
    }

    /// Removes a session and its shares for good; false if there was none.
    pub fn delete(&self, id: &SessionId) -> Result<bool, LibraryError> {
        let n = self
            .conn
            .execute("DELETE FROM sessions WHERE id = ?1", [id.as_str()])
            .map_err(|e| self.sqlite(e))?;
        Ok(n > 0)
    }

    /// Records a share link of `id`: its token's SHA-256 and prefix, never the token.
    pub fn add_share(
        &self,
        id: &SessionId,
        token: &Token,
        created_at_us: i64,
    ) -> Result<Share, LibraryError> {
        self.conn
            .execute(
                "INSERT INTO share_links (token_sha256, prefix, session_id, created_at_us) VALUES (?1, ?2, ?3, ?4)",
                params![token.sha256().as_slice(), token.prefix(), id.as_str(), created_at_us],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(Share {
            id: self.conn.last_insert_rowid(),
            prefix: token.prefix().to_owned(),
            token: Some(token.as_str().to_owned()),
            session_id: id.clone(),
            created_at_us,
        })
    }

    /// Revokes a share link; false if there was no live one.
    pub fn revoke_share(&self, share: &ShareRef, revoked_at_us: i64) -> Result<bool, LibraryError> {
        let n = match share {
            ShareRef::Token(token) => self.conn.execute(
                "UPDATE share_links SET revoked_at_us = ?2 WHERE token_sha256 = ?1 AND revoked_at_us IS NULL",
                params![token.sha256().as_slice(), revoked_at_us],
            ),
            ShareRef::Id(id) => self.conn.execute(
                "UPDATE share_links SET revoked_at_us = ?2 WHERE id = ?1 AND revoked_at_us IS NULL",
                params![id, revoked_at_us],
            ),
        }
        .map_err(|e| self.sqlite(e))?;
        Ok(n > 0)
    }

    /// The live share links of a session, oldest first (their ids and prefixes).
    pub fn shares(&self, id: &SessionId) -> Result<Vec<Share>, LibraryError> {
        let mut statement = self
            .conn
            .prepare(
                "SELECT id, prefix, created_at_us FROM share_links
                 WHERE session_id = ?1 AND revoked_at_us IS NULL ORDER BY created_at_us, id",
            )
            .map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map([id.as_str()], |row| {
                Ok(Share {
                    id: row.get(0)?,
                    prefix: row.get(1)?,
                    token: None,
                    session_id: id.clone(),
                    created_at_us: row.get(2)?,
                })
            })
            .map_err(|e| self.sqlite(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))
    }

    /// The session a live (not revoked) share link opens.
    pub fn shared(&self, token: &Token) -> Result<Option<Session>, LibraryError> {
        self.conn
            .query_row(
                &format!(
                    "SELECT {} FROM sessions JOIN share_links ON share_links.session_id = sessions.id
                     WHERE share_links.token_sha256 = ?1 AND share_links.revoked_at_us IS NULL
                       AND sessions.deleted_at_us IS NULL",
                    COLUMNS
                        .split(", ")
                        .map(|c| format!("sessions.{c}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
                [token.sha256().as_slice()],
                session_from_row,
            )
            .optional()
            .map_err(|e| self.sqlite(e))
    }
}
