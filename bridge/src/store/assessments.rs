//! The assessments in the library: stored, read back, and which sessions still lack one;
//! the marks of those begun; the stored comparisons with the closest expert.

use rusqlite::{params, OptionalExtension as _, Row};

use super::library::{Library, LibraryError};
use super::queries::{session_from_row, COLUMNS, COLUMN_COUNT};
use super::rows::Session;
use crate::store::ids::SessionId;

/// A stored assessment's row: its version and metrics JSON (see `crate::assessment`).
#[derive(Debug, Clone, PartialEq)]
pub struct StoredAssessment {
    /// The session.
    pub session: Session,
    /// `crate::assessment::ASSESSMENT_VERSION` it was computed with.
    pub version: i64,
    /// The metrics, JSON.
    pub metrics_json: String,
}

/// `sessions.`-prefixed [`COLUMNS`], for joins.
fn session_columns() -> String {
    COLUMNS
        .split(", ")
        .map(|c| format!("sessions.{c}"))
        .collect::<Vec<_>>()
        .join(", ")
}

fn stored_from_row(row: &Row<'_>) -> rusqlite::Result<StoredAssessment> {
    Ok(StoredAssessment {
        session: session_from_row(row)?,
        version: row.get(COLUMN_COUNT)?,
        metrics_json: row.get(COLUMN_COUNT + 1)?,
    })
}

/// The assessments: stored, read back, and which sessions still lack one.
impl Library {
    /// Stores (or replaces) the assessment of `id`.
    pub fn store_assessment(
        &self,
        id: &SessionId,
        version: i64,
        computed_at_us: i64,
        metrics_json: &str,
        traces_json: &str,
    ) -> Result<(), LibraryError> {
        // With its "computing" mark cleared, in one transaction: a mark never outlives the
        // result, and a result never lacks the mark's removal.
        let tx = self
            .conn
            .unchecked_transaction()
            .map_err(|e| self.sqlite(e))?;
        tx.execute(
            "INSERT OR REPLACE INTO assessments (session_id, version, computed_at_us, metrics_json, traces_json)
             VALUES (?1, ?2, ?3, ?4, ?5)",
            params![id.as_str(), version, computed_at_us, metrics_json, traces_json],
        )
        .map_err(|e| self.sqlite(e))?;
        tx.execute("DELETE FROM assessing WHERE session_id = ?1", [id.as_str()])
            .map_err(|e| self.sqlite(e))?;
        tx.commit().map_err(|e| self.sqlite(e))
    }

    /// Marks `id`'s assessment as begun at `started_at_us` ([`Self::store_assessment`] clears
    /// the mark): a mark found at start-up is a computation the bridge died in.
    pub fn mark_assessing(&self, id: &SessionId, started_at_us: i64) -> Result<(), LibraryError> {
        self.conn
            .execute(
                "INSERT OR REPLACE INTO assessing (session_id, started_at_us) VALUES (?1, ?2)",
                params![id.as_str(), started_at_us],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(())
    }

    /// Sessions whose assessment was begun and never stored, oldest first.
    pub fn interrupted_assessments(&self) -> Result<Vec<SessionId>, LibraryError> {
        let mut statement = self
            .conn
            .prepare("SELECT session_id FROM assessing ORDER BY started_at_us, session_id")
            .map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map([], |row| row.get::<_, String>(0))
            .map_err(|e| self.sqlite(e))?;
        let ids: Vec<String> = rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))?;
        Ok(ids.iter().filter_map(|id| SessionId::parse(id)).collect())
    }

    /// Stores (or replaces) `id`'s comparison with its task's experts, computed against
    /// the expert set `experts_key` names.
    pub fn store_comparison(
        &self,
        id: &SessionId,
        experts_key: &str,
        computed_at_us: i64,
        overlays_json: &str,
    ) -> Result<(), LibraryError> {
        self.conn
            .execute(
                "INSERT OR REPLACE INTO comparisons (session_id, experts_key, computed_at_us, overlays_json)
                 VALUES (?1, ?2, ?3, ?4)",
                params![id.as_str(), experts_key, computed_at_us, overlays_json],
            )
            .map_err(|e| self.sqlite(e))?;
        Ok(())
    }

    /// `id`'s stored comparison: its expert set's key and its JSON.
    pub fn comparison(&self, id: &SessionId) -> Result<Option<(String, String)>, LibraryError> {
        self.conn
            .query_row(
                "SELECT experts_key, overlays_json FROM comparisons WHERE session_id = ?1",
                [id.as_str()],
                |row| Ok((row.get(0)?, row.get(1)?)),
            )
            .optional()
            .map_err(|e| self.sqlite(e))
    }

    /// The stored assessment of `id` (any version), if any.
    pub fn assessment(&self, id: &SessionId) -> Result<Option<StoredAssessment>, LibraryError> {
        self.conn
            .query_row(
                &format!(
                    "SELECT {}, assessments.version, assessments.metrics_json FROM sessions
                     JOIN assessments ON assessments.session_id = sessions.id WHERE sessions.id = ?1",
                    session_columns()
                ),
                [id.as_str()],
                stored_from_row,
            )
            .optional()
            .map_err(|e| self.sqlite(e))
    }

    /// The stored plot traces of `id`, JSON.
    pub fn assessment_traces(&self, id: &SessionId) -> Result<Option<String>, LibraryError> {
        self.conn
            .query_row(
                "SELECT traces_json FROM assessments WHERE session_id = ?1",
                [id.as_str()],
                |row| row.get(0),
            )
            .optional()
            .map_err(|e| self.sqlite(e))
    }

    /// Closed sessions without an assessment of `version`, oldest first.
    pub fn unassessed(&self, version: i64) -> Result<Vec<SessionId>, LibraryError> {
        let mut statement = self
            .conn
            .prepare(
                "SELECT sessions.id FROM sessions LEFT JOIN assessments ON assessments.session_id = sessions.id
                 WHERE sessions.ended_at_us IS NOT NULL AND sessions.deleted_at_us IS NULL
                   AND (assessments.version IS NULL OR assessments.version != ?1)
                 ORDER BY sessions.started_at_us",
            )
            .map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map([version], |row| row.get::<_, String>(0))
            .map_err(|e| self.sqlite(e))?;
        let ids: Vec<String> = rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))?;
        Ok(ids.iter().filter_map(|id| SessionId::parse(id)).collect())
    }

    /// Assessed expert sessions of `task` (case-insensitive) at `version`, newest first,
    /// without `except`.
    pub fn expert_assessments(
        &self,
        task: &str,
        except: &SessionId,
        version: i64,
    ) -> Result<Vec<StoredAssessment>, LibraryError> {
        self.assessments_where(
            "sessions.expert = 1 AND sessions.task = ?1 COLLATE NOCASE AND sessions.id != ?2
             AND assessments.version = ?3 ORDER BY sessions.started_at_us DESC",
            params![task, except.as_str(), version],
        )
    }

    /// Assessed sessions of `trainee` (case-insensitive, whole name), of `task` if given,
    /// at `version`, oldest first.
    pub fn trainee_assessments(
        &self,
        trainee: &str,
        task: Option<&str>,
        version: i64,
    ) -> Result<Vec<StoredAssessment>, LibraryError> {
        self.assessments_where(
            "sessions.trainee = ?1 COLLATE NOCASE AND (?2 IS NULL OR sessions.task = ?2 COLLATE NOCASE)
             AND assessments.version = ?3 ORDER BY sessions.started_at_us, sessions.id",
            params![trainee, task, version],
        )
    }

    fn assessments_where(
        &self,
        condition: &str,
        values: impl rusqlite::Params,
    ) -> Result<Vec<StoredAssessment>, LibraryError> {
        let sql = format!(
            "SELECT {}, assessments.version, assessments.metrics_json FROM sessions
             JOIN assessments ON assessments.session_id = sessions.id
             WHERE sessions.ended_at_us IS NOT NULL AND sessions.deleted_at_us IS NULL
               AND {condition}",
            session_columns()
        );
        let mut statement = self.conn.prepare(&sql).map_err(|e| self.sqlite(e))?;
        let rows = statement
            .query_map(values, stored_from_row)
            .map_err(|e| self.sqlite(e))?;
        rows.collect::<Result<_, _>>().map_err(|e| self.sqlite(e))
    }
}
