//! LapTrace browser app.
//!
//! The bridge relays the device's raw wire frames over a WebSocket; this crate feeds them to
//! `laptrace-core`'s [`StreamTracker`](laptrace_core::stream::StreamTracker) and draws the
//! reconstructed 3-D path with wgpu (WebGPU where the browser has it, WebGL2 otherwise).
//!
//! Everything that can be decided without a browser (camera maths, scene geometry, the path
//! buffer, rate meters, status text, URL routing, the replay's clock, tracks and scene
//! layout, each instrument's settings, readout and segments, the session list's filters and
//! formatting) lives in target-independent modules so that
//! a plain `cargo test -p laptrace-web` checks it. Only `app` (DOM, WebSocket) and `render`
//! (wgpu) are compiled for `wasm32` alone.

pub mod backoff;
pub mod bench;
pub mod camera;
pub mod compare;
pub mod config;
pub mod geometry;
pub mod instrument;
pub mod pane;
pub mod path;
pub mod playback;
pub mod rate;
pub mod replay;
pub mod replay_scene;
pub mod route;
pub mod sessions;
pub mod status;
pub mod viewport;

#[cfg(target_arch = "wasm32")]
mod app;
#[cfg(target_arch = "wasm32")]
mod render;
