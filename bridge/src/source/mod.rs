//! Sources of wire bytes: the simulated instrument and serial ports. Each runs as its own
//! task and publishes through its own [`crate::relay::Feed`].

pub mod serial;
pub mod sim;
