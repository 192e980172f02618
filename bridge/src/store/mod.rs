//! Storage: the SQLite session library, the raw recordings beside it, the recorder that
//! writes them, the limits that stop it, and the random names that are the only user input
//! to reach a path or a query. The library's types are re-exported here, so a user names `store::Session`
//! whichever file holds it.

pub mod assessments;
pub mod chunks;
pub mod ids;
pub mod library;
pub mod queries;
pub mod recorder;
pub mod recovery;
pub mod rows;
pub mod sessions;
pub mod stop;

pub use assessments::StoredAssessment;
pub use library::{raw_path, Library, LibraryError, LIBRARY_FILE, RAW_EXTENSION, SESSIONS_DIR};
pub use rows::{ListFilter, NewSession, Session, SessionView, Share, SortKey, MAX_NAME_CHARS};
pub use stop::{RecordingLimits, StopReason};
