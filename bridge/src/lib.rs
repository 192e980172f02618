//! The LapTrace bridge (`laptrace`): serves the web app, relays the instrument's raw wire
//! frames from serial ports (or the simulator) to every connected browser, and records
//! sessions into a data dir (raw streams plus a SQLite library) with a share-link API.
//!
//! The binary is a thin `main` over this library, so tests drive the real router and sources.

pub mod assessment;
pub mod cmd;
pub mod export;
pub mod http;
pub mod out_file;
pub mod relay;
pub mod report;
pub mod source;
pub mod store;
pub mod throttle;
pub mod tracking;

pub use http::{app, AppError, AppState};
pub use relay::Relay;
pub use store::sessions::Sessions;
