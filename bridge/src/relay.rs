//! The relay: every source's raw wire bytes go out on one broadcast channel to every browser.
//!
//! A producer never waits for a client: [`tokio::sync::broadcast`] overwrites the oldest
//! chunk when a receiver falls behind, and that receiver then skips ahead (the browser sees
//! the sequence gap and counts it). The relay also decodes each source's stream, only to keep
//! the last [`Info`] of every device (sent first to a new client) and per-source counters.
//!
//! The recorder is not a broadcast client: it must lose nothing, so the publish path hands
//! it every chunk (and every device gone/back event) on its own unbounded queue
//! ([`RecorderTap`]), in the same critical section that updates the known devices, so that a
//! recording's first Info snapshot and its chunks agree.
//!
//! The relay also knows whether anything has consumed the stream yet (a browser, the
//! bridge's tracking, a recording): a source with a script of its own, the simulator, waits
//! for that ([`Relay::first_consumer`]), so whoever opens the page sees the script from its
//! start.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::{Arc, Mutex, MutexGuard};

use bytes::Bytes;
use laptrace_core::protocol::{
    decode_block, encode, Decoder, DecoderStats, Event, Info, MarkKind, Message, DELIMITER,
    MAX_WIRE_FRAME_LEN,
};
use tokio::sync::{broadcast, watch};

use crate::store::recorder::{now_us, RecorderTap};

/// Chunks the channel holds for a lagging client: a serial reader at 1 kHz makes at most
/// about 1000 chunks a second, so this is several seconds of data.
pub const CHANNEL_CAPACITY_CHUNKS: usize = 8192;

/// A source's bytes after its last frame delimiter are held back until the frame completes,
/// so chunks of different sources never interleave inside a frame. Past this many bytes
/// without a delimiter the line carries garbage, which is passed on (the decoder drops it).
const MAX_HELD_BACK_BYTES: usize = 16 * MAX_WIRE_FRAME_LEN;

/// Where a source stands, as `/api/health` reports it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SourceState {
    /// Open, no data yet.
    Open,
    /// Data arriving.
    Streaming,
    /// Open, but no data for a while (firmware stopped, or the writer closed its end).
    Stalled,
    /// The device is gone; the source is trying to reopen it.
    Disconnected,
}

impl SourceState {
    /// Lower-case name used in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Open => "open",
            Self::Streaming => "streaming",
            Self::Stalled => "stalled",
            Self::Disconnected => "disconnected",
        }
    }
}

/// What the relay knows about one source.
#[derive(Clone, Debug)]
pub struct SourceStatus {
    /// Human name: `simulator` or the port path.
    pub name: String,
    /// Where it stands now.
    pub state: SourceState,
    /// Bytes received from it, as received.
    pub bytes_received: u64,
    /// Times the device came back after being gone.
    pub reconnects: u64,
    /// Frames of the bridge's own types (Mark, Command) that came from the source and were
    /// left out of what is relayed and recorded.
    pub bridge_frames_dropped: u64,
    /// Counters of the relay's own decoding of this source's stream.
    pub decoder: DecoderStats,
}

#[derive(Debug, Default)]
struct Shared {
    /// Last Info per device id, whichever source sent it.
    devices: BTreeMap<u8, Info>,
    sources: Vec<SourceStatus>,
    recorder: Option<RecorderTap>,
}

/// Handle to the relay; cheap to clone.
#[derive(Clone, Debug)]
pub struct Relay {
    tx: broadcast::Sender<Bytes>,
    shared: Arc<Mutex<Shared>>,
    /// True once anything subscribed or a recording started; never false again.
    consumed: Arc<watch::Sender<bool>>,
}

impl Default for Relay {
    fn default() -> Self {
        Self::new()
    }
}

impl Relay {
    /// A relay with no sources and no clients.
    pub fn new() -> Self {
        let (tx, _) = broadcast::channel(CHANNEL_CAPACITY_CHUNKS);
        Self {
            tx,
            shared: Arc::default(),
            consumed: Arc::new(watch::Sender::new(false)),
        }
    }

    /// Registers a source; it publishes through the returned [`Feed`].
    pub fn add_source(&self, name: impl Into<String>) -> Feed {
        let mut shared = self.lock();
        let index = shared.sources.len();
        shared.sources.push(SourceStatus {
            name: name.into(),
            state: SourceState::Open,
            bytes_received: 0,
            reconnects: 0,
            bridge_frames_dropped: 0,
            decoder: DecoderStats::default(),
        });
        Feed {
            relay: self.clone(),
            index,
            decoder: Decoder::new(),
            held_back: Vec::new(),
            device_ids: BTreeSet::new(),
        }
    }

    /// Hands every chunk published from now on (while the tap is open) to `tap` as well.
    pub(crate) fn attach_recorder(&self, tap: RecorderTap) {
        self.lock().recorder = Some(tap);
    }

    /// Runs `f` on the recorder's tap and the known devices under the relay's lock: nothing
    /// is published in between, so a recording can start with a consistent Info snapshot.
    pub(crate) fn with_recorder<R>(
        &self,
        f: impl FnOnce(Option<&mut RecorderTap>, &BTreeMap<u8, Info>) -> R,
    ) -> R {
        let mut shared = self.lock();
        let Shared {
            devices, recorder, ..
        } = &mut *shared;
        f(recorder.as_mut(), devices)
    }

    /// A receiver of every chunk published from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Bytes> {
        self.consumer_arrived();
        self.tx.subscribe()
    }

    /// Something will consume the stream from now on (a recording starting; subscribers
    /// say so by subscribing).
    pub(crate) fn consumer_arrived(&self) {
        self.consumed.send_replace(true);
    }

    /// Whether anything has consumed the stream yet.
    pub fn has_had_consumer(&self) -> bool {
        *self.consumed.borrow()
    }

    /// Returns once anything has consumed the stream: at once if something already has.
    pub async fn first_consumer(&self) {
        let mut consumed = self.consumed.subscribe();
        // The sender lives as long as `self`, so this cannot fail.
        let _ = consumed.wait_for(|&c| c).await;
    }

    /// The latest Info frame of every known device, encoded and concatenated (empty if none).
    pub fn info_frames(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for info in self.lock().devices.values() {
            encode(&Message::Info(*info), &mut out);
        }
        out
    }

    /// The latest Info of every known device, by device id.
    pub fn devices(&self) -> Vec<Info> {
        self.lock().devices.values().copied().collect()
    }

    /// A snapshot of every source's status.
    pub fn sources(&self) -> Vec<SourceStatus> {
        self.lock().sources.clone()
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        // The lock is never held across a panic-prone call; a poisoned one still holds valid data.
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// A source's way into the relay: it owns the source's decoder and its held-back bytes.
#[derive(Debug)]
pub struct Feed {
    relay: Relay,
    index: usize,
    decoder: Decoder,
    held_back: Vec<u8>,
    /// Device ids seen on this source: what a gone/back mark is about.
    device_ids: BTreeSet<u8>,
}

/// The device id of a mark about a source that has not yet said which devices it carries,
/// or about the whole recording (PROTOCOL.md's Mark; docs/SESSIONS-API.md).
pub const ALL_DEVICES: u8 = 0xFF;

impl Feed {
    /// Publishes bytes exactly as the source produced them (the raw stream is the record of
    /// truth); only the chunk boundaries move, to the last frame delimiter.
    pub fn push(&mut self, bytes: &[u8]) {
        let mut infos = Vec::new();
        let mut bridge_frames = false;
        let device_ids = &mut self.device_ids;
        self.decoder.push(bytes, |event| match event {
            Event::Message(Message::Info(info)) => {
                device_ids.insert(info.device_id);
                infos.push(info);
            }
            Event::Message(Message::Sample(sample)) => {
                device_ids.insert(sample.device_id);
            }
            Event::Message(Message::Mark(_) | Message::Command(_)) => bridge_frames = true,
            _ => {}
        });

        self.held_back.extend_from_slice(bytes);
        let cut = match self.held_back.iter().rposition(|&b| b == DELIMITER) {
            Some(last_delimiter) => Some(last_delimiter + 1),
            None if self.held_back.len() > MAX_HELD_BACK_BYTES => Some(self.held_back.len()),
            None => None,
        };
        let mut chunk = cut.map(|cut| {
            let tail = self.held_back.split_off(cut);
            Bytes::from(std::mem::replace(&mut self.held_back, tail))
        });
        // Every frame the decoder completed in this push ends inside this chunk.
        let mut dropped = 0;
        if bridge_frames {
            if let Some(c) = chunk.take() {
                let (kept, n) = without_bridge_frames(&c);
                dropped = n;
                chunk = Some(kept.map_or(c, Bytes::from));
            }
        }
        {
            let mut shared = self.relay.lock();
            for info in infos {
                shared.devices.insert(info.device_id, info);
            }
            let status = &mut shared.sources[self.index];
            status.bytes_received += bytes.len() as u64;
            if dropped > 0 && status.bridge_frames_dropped == 0 {
                // Once per source: `/api/health` counts the rest.
                tracing::warn!(
                    "{}: frames of the bridge's own types (Mark, Command) came from the source; they are left out of the relay and the recordings",
                    status.name
                );
            }
            status.bridge_frames_dropped += dropped;
            status.decoder = self.decoder.stats();
            status.state = SourceState::Streaming;
            if let (Some(chunk), Some(tap)) = (&chunk, &mut shared.recorder) {
                tap.chunk(chunk.clone());
            }
        }
        if let Some(chunk) = chunk {
            // An error only means that no client is connected right now.
            let _ = self.relay.tx.send(chunk);
        }
    }

    /// The device went away: its torn last frame is dropped, not glued to what comes next.
    pub fn device_gone(&mut self) {
        self.held_back.clear();
        // A delimiter ends the torn frame in the decoder too, where it counts as malformed.
        self.decoder.push(&[DELIMITER], |_| {});
        let at_us = now_us();
        let mut shared = self.relay.lock();
        let status = &mut shared.sources[self.index];
        status.decoder = self.decoder.stats();
        status.state = SourceState::Disconnected;
        if let Some(tap) = &mut shared.recorder {
            tap.marks(self.mark_devices(), MarkKind::DeviceGone, at_us);
        }
    }

    fn mark_devices(&self) -> Vec<u8> {
        if self.device_ids.is_empty() {
            vec![ALL_DEVICES]
        } else {
            self.device_ids.iter().copied().collect()
        }
    }

    /// The device is back after [`Feed::device_gone`].
    pub fn device_back(&mut self) {
        let at_us = now_us();
        let mut shared = self.relay.lock();
        let status = &mut shared.sources[self.index];
        status.reconnects += 1;
        status.state = SourceState::Open;
        if let Some(tap) = &mut shared.recorder {
            tap.marks(self.mark_devices(), MarkKind::DeviceBack, at_us);
        }
    }

    /// No data for a while, though the device is still open.
    pub fn stalled(&mut self) {
        self.relay.lock().sources[self.index].state = SourceState::Stalled;
    }
}

/// `chunk` (whole frames) without its valid Mark and Command frames: only the bridge writes
/// Marks, into recordings, and Commands go to devices (PROTOCOL.md), so from a source they
/// are forged or echoed, and a recording's recovery must not trust them. Everything else,
/// garbage included, stays byte for byte. `None` when nothing was left out.
fn without_bridge_frames(chunk: &[u8]) -> (Option<Vec<u8>>, u64) {
    let mut kept: Option<Vec<u8>> = None;
    let mut dropped = 0;
    let mut start = 0;
    for (end, _) in chunk.iter().enumerate().filter(|(_, &b)| b == DELIMITER) {
        let block = &chunk[start..end];
        let bridge_only = matches!(
            decode_block(block),
            Some(Message::Mark(_) | Message::Command(_))
        );
        if bridge_only {
            dropped += 1;
            kept.get_or_insert_with(|| chunk[..start].to_vec());
        } else if let Some(kept) = &mut kept {
            kept.extend_from_slice(&chunk[start..=end]);
        }
        start = end + 1;
    }
    if let Some(kept) = &mut kept {
        kept.extend_from_slice(&chunk[start..]);
    }
    (kept, dropped)
}

#[cfg(test)]
mod tests {
    use super::*;
    use laptrace_core::protocol::{ProfileId, Sample};

    fn frame(msg: Message) -> Vec<u8> {
        let mut out = Vec::new();
        encode(&msg, &mut out);
        out
    }

    fn sample(seq: u16) -> Vec<u8> {
        frame(Message::Sample(Sample {
            device_id: 0,
            seq,
            t_us: 0,
            raw: [1, 2, 3, 4, 5, 6],
        }))
    }

    #[test]
    fn chunks_end_at_frame_boundaries() {
        let relay = Relay::new();
        let mut rx = relay.subscribe();
        let mut feed = relay.add_source("test");
        let mut bytes = sample(0);
        bytes.extend(sample(1));
        let (first, rest) = bytes.split_at(bytes.len() / 2 + 3);

        feed.push(first);
        assert_eq!(rx.try_recv().unwrap(), Bytes::from(sample(0)));
        assert!(rx.try_recv().is_err(), "half a frame must be held back");
        feed.push(rest);
        assert_eq!(rx.try_recv().unwrap(), Bytes::from(sample(1)));
        assert_eq!(relay.sources()[0].decoder.frames_ok, 2);
        assert_eq!(relay.sources()[0].bytes_received, bytes.len() as u64);
    }

    #[test]
    fn a_torn_frame_is_not_glued_to_the_next_device_session() {
        let relay = Relay::new();
        let mut rx = relay.subscribe();
        let mut feed = relay.add_source("test");
        feed.push(&sample(0)[..10]);
        feed.device_gone();
        assert_eq!(relay.sources()[0].state, SourceState::Disconnected);
        feed.device_back();
        feed.push(&sample(1));
        assert_eq!(rx.try_recv().unwrap(), Bytes::from(sample(1)));
        let status = &relay.sources()[0];
        assert_eq!((status.decoder.frames_ok, status.decoder.malformed), (1, 1));
        assert_eq!(status.reconnects, 1);
    }

    #[test]
    fn remembers_the_latest_info_per_device() {
        let relay = Relay::new();
        let mut feed = relay.add_source("test");
        let info = |device_id, sample_rate_hz| Info {
            device_id,
            firmware_version: [0, 1, 0],
            profile: ProfileId::SeedAnalog,
            sample_rate_hz,
            adc_ref_mv: 3300,
            adc_bits: 10,
            oversampling: 1,
        };
        feed.push(&frame(Message::Info(info(2, 500))));
        feed.push(&frame(Message::Info(info(1, 1000))));
        feed.push(&frame(Message::Info(info(2, 1000))));
        assert_eq!(relay.devices(), vec![info(1, 1000), info(2, 1000)]);
        let mut expected = frame(Message::Info(info(1, 1000)));
        expected.extend(frame(Message::Info(info(2, 1000))));
        assert_eq!(relay.info_frames(), expected);
    }

    #[tokio::test]
    async fn first_consumer_waits_for_a_subscriber() {
        let relay = Relay::new();
        let waiting = tokio::spawn({
            let relay = relay.clone();
            async move { relay.first_consumer().await }
        });
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        assert!(!waiting.is_finished() && !relay.has_had_consumer());
        let _rx = relay.subscribe();
        tokio::time::timeout(std::time::Duration::from_secs(5), waiting)
            .await
            .expect("the subscriber wakes the waiting source")
            .unwrap();
        assert!(relay.has_had_consumer());
        // And at once for a source that starts later.
        tokio::time::timeout(std::time::Duration::from_secs(5), relay.first_consumer())
            .await
            .expect("no wait once consumed");
    }

    #[test]
    fn marks_and_commands_from_a_source_are_left_out() {
        let relay = Relay::new();
        let mut rx = relay.subscribe();
        let mut feed = relay.add_source("serial");
        let forged = frame(Message::Mark(laptrace_core::protocol::Mark {
            device_id: ALL_DEVICES,
            kind: MarkKind::RecordingStopped,
            host_time_us: 1,
        }));
        let echoed = frame(Message::Command(laptrace_core::protocol::Command::Stop));
        let garbage = [7u8, 7, 7, DELIMITER];
        let mut bytes = sample(0);
        bytes.extend_from_slice(&forged);
        bytes.extend_from_slice(&sample(1));
        bytes.extend_from_slice(&echoed);
        bytes.extend_from_slice(&garbage);
        bytes.extend_from_slice(&sample(2));
        // Split inside the forged Mark: the filter sees whole frames only.
        let split = sample(0).len() + 3;
        feed.push(&bytes[..split]);
        feed.push(&bytes[split..]);
        let mut relayed = Vec::new();
        while let Ok(chunk) = rx.try_recv() {
            relayed.extend_from_slice(&chunk);
        }
        let mut want = sample(0);
        want.extend_from_slice(&sample(1));
        want.extend_from_slice(&garbage);
        want.extend_from_slice(&sample(2));
        assert_eq!(relayed, want);
        assert_eq!(relay.sources()[0].bridge_frames_dropped, 2);
        // Nothing to leave out: the chunk is relayed as it came.
        assert_eq!(without_bridge_frames(&want), (None, 0));
    }
}
