//! The LapTrace bridge (`laptrace`): serves the web app and relays the instrument's raw
//! wire frames from serial ports (or the simulator) to every connected browser.
//!
//! The binary is a thin `main` over this library, so tests drive the real router and sources.

pub mod assets;
pub mod cli;
pub mod http;
pub mod ports;
pub mod relay;
pub mod serve;
pub mod source;
mod ws;

pub use http::{app, AppError, AppState};
pub use relay::Relay;
