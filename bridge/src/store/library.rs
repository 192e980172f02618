//! The session library's file: one SQLite file, `DIR/laptrace.sqlite`, next to the raw
//! recordings in `DIR/sessions/<id>.ltraw` (docs/SESSIONS-API.md has the schema): opening it,
//! its migrations, its errors and where a recording's file lives. What a row holds is
//! `rows.rs`; the session and share queries are `queries.rs`, the assessments'
//! `assessments.rs`.
//!
//! Migrations are the numbered statements of `MIGRATIONS`; `PRAGMA user_version` says how
//! many have run. The raw files are the record of truth: the library only indexes them, so a
//! lost library loses names and notes, never data.

use std::path::{Path, PathBuf};

use rusqlite::{Connection, OpenFlags};

use crate::store::ids::SessionId;

/// File name of the library inside the data dir.
pub const LIBRARY_FILE: &str = "laptrace.sqlite";

/// Folder of the raw recordings inside the data dir.
pub const SESSIONS_DIR: &str = "sessions";

/// Extension of a raw recording.
pub const RAW_EXTENSION: &str = "ltraw";

/// One step of the schema: SQL, or Rust where SQLite cannot do the work (hashing).
enum Step {
    Sql(&'static str),
    Rust(fn(&rusqlite::Transaction<'_>) -> rusqlite::Result<()>),
}

/// The schema, one step per entry; never edit a step that has shipped, add one.
const MIGRATIONS: &[Step] = &[
    // 1: sessions and share links.
    Step::Sql(
        "CREATE TABLE sessions (
        id TEXT PRIMARY KEY NOT NULL,
        started_at_us INTEGER NOT NULL,
        ended_at_us INTEGER,
        trainee TEXT NOT NULL DEFAULT '',
        task TEXT NOT NULL DEFAULT '',
        notes TEXT NOT NULL DEFAULT '',
        expert INTEGER NOT NULL DEFAULT 0,
        devices_json TEXT NOT NULL DEFAULT '[]',
        raw_file TEXT NOT NULL,
        raw_bytes INTEGER NOT NULL DEFAULT 0,
        summary_json TEXT,
        recovered INTEGER NOT NULL DEFAULT 0
    );
    CREATE INDEX sessions_by_start ON sessions (started_at_us);
    -- At most one open session: a second start is refused by the database itself.
    CREATE UNIQUE INDEX sessions_one_open ON sessions (ended_at_us IS NULL)
        WHERE ended_at_us IS NULL;
    CREATE TABLE shares (
        token TEXT PRIMARY KEY NOT NULL,
        session_id TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
        created_at_us INTEGER NOT NULL,
        revoked_at_us INTEGER
    );
    CREATE INDEX shares_by_session ON shares (session_id);",
    ),
    // 2: skill assessments, computed when a session closes: the metrics (small,
    // read for every expert reference and progress chart) apart from the plot traces.
    Step::Sql(
        "CREATE TABLE assessments (
        session_id TEXT PRIMARY KEY NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
        version INTEGER NOT NULL,
        computed_at_us INTEGER NOT NULL,
        metrics_json TEXT NOT NULL,
        traces_json TEXT NOT NULL DEFAULT '[]'
    );",
    ),
    // 3: share tokens kept only as their SHA-256 and first characters; the links made
    // before keep working.
    Step::Rust(hash_share_tokens),
    // 4: why each session stopped (NULL for older rows: a stop the lab asked for, or a
    // recovery, which `recovered` says); when it was moved to the trash (NULL: it is not);
    // the assessments begun and not yet stored (a mark left over at start-up means the
    // bridge died computing it, and it is not retried); and the stored comparisons with
    // the closest expert, with the expert set they were computed against.
    Step::Sql(
        "ALTER TABLE sessions ADD COLUMN stop_json TEXT;
    ALTER TABLE sessions ADD COLUMN deleted_at_us INTEGER;
    CREATE TABLE assessing (
        session_id TEXT PRIMARY KEY NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
        started_at_us INTEGER NOT NULL
    );
    -- The closest-expert alignment of each instrument, computed once per expert set.
    CREATE TABLE comparisons (
        session_id TEXT PRIMARY KEY NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
        experts_key TEXT NOT NULL,
        computed_at_us INTEGER NOT NULL,
        overlays_json TEXT NOT NULL
    );",
    ),
];

/// Migration 3: `shares.token` (the token itself) becomes `share_links.token_sha256`, with
/// the first characters kept so that the lab can tell its links apart.
fn hash_share_tokens(tx: &rusqlite::Transaction<'_>) -> rusqlite::Result<()> {
    tx.execute_batch(
        "CREATE TABLE share_links (
            id INTEGER PRIMARY KEY AUTOINCREMENT,
            token_sha256 BLOB NOT NULL UNIQUE,
            prefix TEXT NOT NULL,
            session_id TEXT NOT NULL REFERENCES sessions (id) ON DELETE CASCADE,
            created_at_us INTEGER NOT NULL,
            revoked_at_us INTEGER
        );
        CREATE INDEX share_links_by_session ON share_links (session_id);",
    )?;
    let old: Vec<(String, String, i64, Option<i64>)> = {
        let mut statement = tx.prepare(
            "SELECT token, session_id, created_at_us, revoked_at_us FROM shares ORDER BY created_at_us, token",
        )?;
        let rows = statement.query_map([], |row| {
            Ok((row.get(0)?, row.get(1)?, row.get(2)?, row.get(3)?))
        })?;
        rows.collect::<Result<_, _>>()?
    };
    for (token, session_id, created_at_us, revoked_at_us) in old {
        // Rows were only ever written with checked tokens; one that is not is dropped (it
        // could never have opened anything).
        let Some(token) = crate::store::ids::Token::parse(&token) else {
            continue;
        };
        tx.execute(
            "INSERT INTO share_links (token_sha256, prefix, session_id, created_at_us, revoked_at_us)
             VALUES (?1, ?2, ?3, ?4, ?5)",
            rusqlite::params![
                token.sha256().as_slice(),
                token.prefix(),
                session_id,
                created_at_us,
                revoked_at_us
            ],
        )?;
    }
    // Zero the freed pages, so the tokens leave the file and not only the schema.
    tx.execute_batch("PRAGMA secure_delete = ON; DROP TABLE shares;")
}

/// What can go wrong with the library; each names the file and what to do.
#[derive(Debug, thiserror::Error)]
pub enum LibraryError {
    /// SQLite refused.
    #[error("session library {path}: {source}; is the data dir on a writable local disk?")]
    Sqlite {
        /// The library file.
        path: PathBuf,
        /// SQLite's words.
        source: rusqlite::Error,
    },
    /// The file was written by a newer laptrace.
    #[error(
        "session library {path} has schema version {found}, newer than this laptrace knows ({known}); upgrade laptrace"
    )]
    Newer {
        /// The library file.
        path: PathBuf,
        /// Its `user_version`.
        found: i64,
        /// The newest this build knows.
        known: usize,
    },
    /// The library is older than this build and was opened read-only.
    #[error(
        "session library {path} has schema version {found}, older than this laptrace's {known}; run `laptrace serve --data-dir` once to upgrade it"
    )]
    Older {
        /// The library file.
        path: PathBuf,
        /// Its `user_version`.
        found: i64,
        /// The newest this build knows.
        known: usize,
    },
    /// A folder could not be made.
    #[error("cannot create {path}: {source}; is the data dir writable?")]
    Io {
        /// The folder.
        path: PathBuf,
        /// The OS's words.
        source: std::io::Error,
    },
    /// A start while another session records.
    #[error("session {0} is recording; stop it first")]
    AlreadyOpen(SessionId),
}

/// The library: a SQLite connection and the data dir it indexes.
#[derive(Debug)]
pub struct Library {
    pub(super) conn: Connection,
    data_dir: PathBuf,
    path: PathBuf,
}

impl Library {
    /// Opens (creating if needed) the library in `data_dir`, with its `sessions/` folder, and
    /// brings the schema up to date.
    pub fn open(data_dir: &Path) -> Result<Self, LibraryError> {
        let sessions = data_dir.join(SESSIONS_DIR);
        std::fs::create_dir_all(&sessions).map_err(|source| LibraryError::Io {
            path: sessions.clone(),
            source,
        })?;
        let path = data_dir.join(LIBRARY_FILE);
        let conn = Connection::open(&path).map_err(|source| LibraryError::Sqlite {
            path: path.clone(),
            source,
        })?;
        let mut library = Self {
            conn,
            data_dir: data_dir.to_path_buf(),
            path,
        };
        library.configure()?;
        library.migrate()?;
        Ok(library)
    }

    /// Opens an existing library without writing to it (for `laptrace export`, which may run
    /// while `serve` records).
    pub fn open_read_only(data_dir: &Path) -> Result<Self, LibraryError> {
        let path = data_dir.join(LIBRARY_FILE);
        let conn = Connection::open_with_flags(
            &path,
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX,
        )
        .map_err(|source| LibraryError::Sqlite {
            path: path.clone(),
            source,
        })?;
        let library = Self {
            conn,
            data_dir: data_dir.to_path_buf(),
            path,
        };
        let found = library.user_version()?;
        match usize::try_from(found) {
            Ok(v) if v == MIGRATIONS.len() => Ok(library),
            Ok(v) if v < MIGRATIONS.len() => Err(LibraryError::Older {
                path: library.path,
                found,
                known: MIGRATIONS.len(),
            }),
            _ => Err(LibraryError::Newer {
                path: library.path,
                found,
                known: MIGRATIONS.len(),
            }),
        }
    }

    pub(super) fn sqlite(&self, source: rusqlite::Error) -> LibraryError {
        LibraryError::Sqlite {
            path: self.path.clone(),
            source,
        }
    }

    fn configure(&self) -> Result<(), LibraryError> {
        // WAL: readers (export, the API) never wait for the writer. FULL: each commit is on
        // disk before it returns (NORMAL under WAL may lose the last commits at a power cut:
        // a revoked share link back, a stop lost), and the library writes only a few rows
        // per session, so the fsyncs cost nothing that matters (https://sqlite.org/pragma.html#pragma_synchronous).
        // Foreign keys make deleting a session delete its shares.
        self.conn
            .execute_batch(
                "PRAGMA journal_mode = WAL; PRAGMA synchronous = FULL; PRAGMA foreign_keys = ON; PRAGMA busy_timeout = 5000;",
            )
            .map_err(|e| self.sqlite(e))
    }

    fn user_version(&self) -> Result<i64, LibraryError> {
        self.conn
            .query_row("PRAGMA user_version", [], |row| row.get(0))
            .map_err(|e| self.sqlite(e))
    }

    fn migrate(&mut self) -> Result<(), LibraryError> {
        let found = self.user_version()?;
        let known = MIGRATIONS.len();
        let Ok(done) = usize::try_from(found) else {
            return Err(LibraryError::Newer {
                path: self.path.clone(),
                found,
                known,
            });
        };
        if done > known {
            return Err(LibraryError::Newer {
                path: self.path.clone(),
                found,
                known,
            });
        }
        for (i, step) in MIGRATIONS.iter().enumerate().skip(done) {
            let path = self.path.clone();
            let sqlite = |source| LibraryError::Sqlite {
                path: path.clone(),
                source,
            };
            let tx = self.conn.transaction().map_err(sqlite)?;
            match step {
                Step::Sql(sql) => tx.execute_batch(sql),
                Step::Rust(run) => run(&tx),
            }
            .map_err(sqlite)?;
            tx.pragma_update(None, "user_version", i as i64 + 1)
                .map_err(sqlite)?;
            tx.commit().map_err(sqlite)?;
        }
        Ok(())
    }

    /// The schema version in the file (for tests).
    pub fn schema_version(&self) -> Result<i64, LibraryError> {
        self.user_version()
    }

    /// The data dir this library indexes.
    pub fn data_dir(&self) -> &Path {
        &self.data_dir
    }

    /// Where the raw recording of `id` lives. The only way a path is built from an id.
    pub fn raw_path(&self, id: &SessionId) -> PathBuf {
        raw_path(&self.data_dir, id)
    }
}

/// Where the raw recording of `id` lives under `data_dir`.
pub fn raw_path(data_dir: &Path, id: &SessionId) -> PathBuf {
    data_dir
        .join(SESSIONS_DIR)
        .join(format!("{id}.{RAW_EXTENSION}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::ids::Token;
    use crate::store::queries::ShareRef;
    use crate::store::stop::StopReason;
    use crate::store::{ListFilter, NewSession, SortKey};
    use laptrace_core::summary::SessionSummary;

    fn dir(name: &str) -> PathBuf {
        let dir =
            std::env::temp_dir().join(format!("laptrace-library-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir
    }

    fn new(trainee: &str, task: &str) -> NewSession {
        NewSession {
            trainee: trainee.into(),
            task: task.into(),
            ..NewSession::default()
        }
    }

    #[test]
    fn commits_are_durable_and_readers_do_not_wait() {
        let dir = dir("durable");
        let lib = Library::open(&dir).unwrap();
        let pragma = |name: &str| -> String {
            lib.conn
                .query_row(&format!("PRAGMA {name}"), [], |row| {
                    row.get::<_, rusqlite::types::Value>(0)
                })
                .map(|v| format!("{v:?}"))
                .unwrap()
        };
        // 2 is FULL (https://sqlite.org/pragma.html#pragma_synchronous).
        assert_eq!(pragma("synchronous"), "Integer(2)");
        assert_eq!(pragma("journal_mode"), "Text(\"wal\")");
        drop(lib);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn migrates_once_and_refuses_a_newer_schema() {
        let dir = dir("migrate");
        let lib = Library::open(&dir).unwrap();
        assert_eq!(lib.schema_version().unwrap(), MIGRATIONS.len() as i64);
        drop(lib);
        let lib = Library::open(&dir).unwrap(); // a second open runs nothing
        lib.conn.pragma_update(None, "user_version", 99).unwrap();
        drop(lib);
        let err = Library::open(&dir).unwrap_err().to_string();
        assert!(
            err.contains("newer") && err.contains("laptrace.sqlite"),
            "{err}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn share_links_made_before_hashing_keep_working_and_are_no_longer_stored() {
        let dir = dir("hash-shares");
        std::fs::create_dir_all(&dir).unwrap();
        // A library as version 2 left it: a live and a revoked link in plain text.
        let (live, revoked) = (Token::random().unwrap(), Token::random().unwrap());
        let id = SessionId::random().unwrap();
        {
            let mut conn = Connection::open(dir.join(LIBRARY_FILE)).unwrap();
            let tx = conn.transaction().unwrap();
            for step in &MIGRATIONS[..2] {
                let Step::Sql(sql) = step else {
                    panic!("steps 1 and 2 are SQL")
                };
                tx.execute_batch(sql).unwrap();
            }
            tx.pragma_update(None, "user_version", 2).unwrap();
            tx.execute(
                "INSERT INTO sessions (id, started_at_us, ended_at_us, raw_file) VALUES (?1, 1, 2, 'x')",
                [id.as_str()],
            )
            .unwrap();
            for (token, revoked_at) in [(&live, None), (&revoked, Some(4_i64))] {
                tx.execute(
                    "INSERT INTO shares (token, session_id, created_at_us, revoked_at_us) VALUES (?1, ?2, 3, ?3)",
                    rusqlite::params![token.as_str(), id.as_str(), revoked_at],
                )
                .unwrap();
            }
            tx.commit().unwrap();
        }
        let lib = Library::open(&dir).unwrap();
        assert_eq!(lib.schema_version().unwrap(), MIGRATIONS.len() as i64);
        assert_eq!(lib.shared(&live).unwrap().unwrap().id, id);
        assert!(lib.shared(&revoked).unwrap().is_none());
        let listed = lib.shares(&id).unwrap();
        assert_eq!(listed.len(), 1);
        assert_eq!(listed[0].prefix, live.prefix());
        assert_eq!(listed[0].token, None);
        drop(lib);
        // No token is left anywhere in the file (the WAL checkpointed at close).
        let bytes = std::fs::read(dir.join(LIBRARY_FILE)).unwrap();
        for token in [&live, &revoked] {
            assert!(
                !bytes.windows(43).any(|w| w == token.as_str().as_bytes()),
                "a token is still in the file"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn assessments_are_stored_listed_and_deleted_with_their_session() {
        let dir = dir("assessments");
        let lib = Library::open(&dir).unwrap();
        let (a, b) = (SessionId::random().unwrap(), SessionId::random().unwrap());
        let mut expert = new("Ann", "Peg transfer");
        expert.expert = true;
        lib.insert(&a, &expert, 1_000).unwrap();
        lib.close(&a, 2_000, 0, None, &StopReason::Requested)
            .unwrap();
        lib.insert(&b, &new("ann", "peg transfer"), 3_000).unwrap();
        // Only closed sessions wait for an assessment.
        assert_eq!(lib.unassessed(1).unwrap(), vec![a.clone()]);
        lib.close(&b, 4_000, 0, None, &StopReason::Requested)
            .unwrap();
        lib.store_assessment(&a, 1, 5, "{\"m\":1}", "[]").unwrap();
        lib.store_assessment(&b, 0, 5, "{}", "[]").unwrap();
        // An older version counts as missing.
        assert_eq!(lib.unassessed(1).unwrap(), vec![b.clone()]);
        lib.store_assessment(&b, 1, 6, "{\"m\":2}", "[1]").unwrap();
        assert!(lib.unassessed(1).unwrap().is_empty());
        assert_eq!(
            lib.assessment(&b).unwrap().unwrap().metrics_json,
            "{\"m\":2}"
        );
        assert_eq!(lib.assessment_traces(&b).unwrap().as_deref(), Some("[1]"));
        let experts = lib.expert_assessments("PEG TRANSFER", &b, 1).unwrap();
        assert_eq!(experts.len(), 1);
        assert_eq!(experts[0].session.id, a);
        assert!(lib
            .expert_assessments("peg transfer", &a, 1)
            .unwrap()
            .is_empty());
        let mine = lib
            .trainee_assessments("ANN", Some("peg transfer"), 1)
            .unwrap();
        assert_eq!(
            mine.iter().map(|s| &s.session.id).collect::<Vec<_>>(),
            [&a, &b]
        );
        assert!(lib.trainee_assessments("An", None, 1).unwrap().is_empty());
        lib.delete(&a).unwrap();
        assert!(
            lib.assessment(&a).unwrap().is_none(),
            "deleted with its session"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn one_open_session_filters_sorting_and_shares() {
        let dir = dir("rows");
        let lib = Library::open(&dir).unwrap();
        let a = SessionId::random().unwrap();
        let b = SessionId::random().unwrap();
        lib.insert(&a, &new("Ann O'Neil", "peg transfer"), 1_000)
            .unwrap();
        let err = lib.insert(&b, &new("Bob", "suturing"), 2_000).unwrap_err();
        assert!(
            matches!(&err, LibraryError::AlreadyOpen(id) if *id == a),
            "{err}"
        );
        lib.close(
            &a,
            61_000_000,
            10,
            Some(&SessionSummary::default()),
            &StopReason::Requested,
        )
        .unwrap();
        lib.insert(&b, &new("bob_100%", "Suturing"), 2_000).unwrap();
        assert_eq!(lib.current().unwrap().unwrap().id, b);

        let all = lib.list(&ListFilter::default(), 3_000).unwrap();
        assert_eq!(all.iter().map(|s| &s.id).collect::<Vec<_>>(), [&b, &a]);
        let by_duration = ListFilter {
            sort: SortKey::Duration,
            ..ListFilter::default()
        };
        assert_eq!(lib.list(&by_duration, 3_000).unwrap()[0].id, a);
        let only = |f: ListFilter| lib.list(&f, 3_000).unwrap().len();
        // `%` and `_` are matched literally, not as wildcards.
        assert_eq!(
            only(ListFilter {
                trainee: Some("100%".into()),
                ..ListFilter::default()
            }),
            1
        );
        assert_eq!(
            only(ListFilter {
                trainee: Some("b_1".into()),
                ..ListFilter::default()
            }),
            1
        );
        assert_eq!(
            only(ListFilter {
                trainee: Some("b%1".into()),
                ..ListFilter::default()
            }),
            0
        );
        assert_eq!(
            only(ListFilter {
                trainee: Some("o'n".into()),
                ..ListFilter::default()
            }),
            1
        );
        assert_eq!(
            only(ListFilter {
                task: Some("suturing".into()),
                ..ListFilter::default()
            }),
            1
        );
        assert_eq!(
            only(ListFilter {
                from_us: Some(1_500),
                ..ListFilter::default()
            }),
            1
        );
        assert_eq!(
            only(ListFilter {
                until_us: Some(1_500),
                ..ListFilter::default()
            }),
            1
        );

        let token = Token::random().unwrap();
        lib.add_share(&a, &token, 5).unwrap();
        assert_eq!(lib.shared(&token).unwrap().unwrap().id, a);
        assert_eq!(lib.shares(&a).unwrap().len(), 1);
        assert_eq!(lib.shares(&a).unwrap()[0].prefix, token.prefix());
        assert!(lib
            .revoke_share(&ShareRef::Token(token.clone()), 6)
            .unwrap());
        assert!(!lib
            .revoke_share(&ShareRef::Token(token.clone()), 7)
            .unwrap());
        assert!(lib.shared(&token).unwrap().is_none());

        let by_id = Token::random().unwrap();
        let made = lib.add_share(&a, &by_id, 8).unwrap();
        assert!(lib.revoke_share(&ShareRef::Id(made.id), 9).unwrap());
        assert!(lib.shared(&by_id).unwrap().is_none());
        let live = Token::random().unwrap();
        lib.add_share(&a, &live, 8).unwrap();
        assert!(lib.delete(&a).unwrap());
        assert!(
            lib.shared(&live).unwrap().is_none(),
            "deleting a session deletes its shares"
        );
        assert_eq!(
            lib.ids_with_prefix(&b.as_str()[..6]).unwrap(),
            vec![b.clone()]
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
