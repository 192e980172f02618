//! Sources of wire bytes: the simulated instrument and serial ports (named, or found by
//! `--port auto`). Each runs as its own task and publishes through its own
//! [`crate::relay::Feed`].

pub mod auto;
pub mod serial;
pub mod sim;
