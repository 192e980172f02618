//! The OpenIGTLink server (`--igtl-port`): the tracked instruments for 3D Slicer
//! (OpenIGTLinkIF), PLUS, MITK and any other OpenIGTLink client.
//!
//! For every published pose of an instrument (`--igtl-rate-hz` per instrument), each client
//! gets two TRANSFORM messages in the PLUS naming convention, both in that instrument's
//! pivot frame (origin at its port, Z up), translations in millimetres:
//!
//! - `<Name>TipToPivot`: the tip (origin at the tip, axes the IMU's);
//! - `<Name>ShaftToPivot`: the instrument as a rigid body at its IMU (origin at the IMU on
//!   the handle, axes the IMU's; the shaft runs along the configured shaft axis).
//!
//! `<Name>` is `Left` (device 0), `Right` (device 1), `Dev<id>` or the configured name. A
//! client that sends STT_TDATA (answered by RTS_TDATA) also gets TDATA messages with both
//! elements of every instrument, no more often than the resolution it asked for, until
//! STP_TDATA. STATUS goes out on connecting, on GET_STATUS and when an instrument's pivot
//! calibration changes (13 "not ready" while pending, 1 OK, 10 when it failed). GET_TRANSFORM
//! answers with the latest TRANSFORMs.
//!
//! Each client has its own writer task and its own lossy receiver of the poses: a client
//! that reads slowly skips poses, one whose writes make no progress for
//! [`SEND_TIMEOUT`] is dropped (its socket's send buffer is kept small, so that happens
//! within seconds), and neither slows the other clients, the tracker or the recorder.

pub mod wire;

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, TcpSocket, TcpStream};
use tokio::sync::broadcast::error::RecvError;
use tokio::sync::mpsc;

use crate::throttle::Throttle;
use crate::tracking::{Calibration, TrackedPose, Tracking};
use wire::StatusCode;

/// The port OpenIGTLink servers use unless told otherwise.
pub const STANDARD_PORT: u16 = 18944;

/// A client whose socket accepts nothing for this long is dropped.
pub const SEND_TIMEOUT: Duration = Duration::from_secs(3);

/// Send buffer of a client's socket: ~2 s of TRANSFORMs and TDATA at 60 Hz for two
/// instruments, so a client that stops reading is noticed quickly.
const SEND_BUFFER_BYTES: u32 = 32 * 1024;

/// Clients at once: a navigation system or two and a recorder; the next is closed at once
/// (with at most one warning every 10 s).
pub const MAX_CLIENTS: usize = 8;

/// A client that neither asks nor is sent anything for this long is closed; it can
/// reconnect. Poses flow at `--igtl-rate-hz` while an instrument streams, so this is a
/// connection left behind, not a quiet navigation system.
pub const IDLE_TIMEOUT: Duration = Duration::from_secs(300);

/// At most one warning this often about refused clients.
const WARN_PERIOD: Duration = Duration::from_secs(10);

/// Bodies a client may send us; queries have none or a few bytes.
const MAX_BODY_BYTES: u64 = 64 * 1024;

/// Latencies kept for `/api/tracking`'s percentiles.
const LATENCY_WINDOW: usize = 20_000;

/// Device name of the server's own STATUS and of TDATA messages.
pub const TRACKER_NAME: &str = "LapTrace";

/// Counters for `/api/tracking`.
#[derive(Debug, Default)]
pub struct IgtlStats {
    /// Clients connected now.
    pub clients: AtomicUsize,
    /// Clients connected since the start.
    pub connections: AtomicU64,
    /// Clients closed at once because [`MAX_CLIENTS`] were connected.
    pub refused: AtomicU64,
    /// Clients closed after [`IDLE_TIMEOUT`] without a query or a message to them.
    pub closed_idle: AtomicU64,
    /// Clients dropped because their socket accepted nothing for [`SEND_TIMEOUT`].
    pub dropped_slow: AtomicU64,
    /// Poses a client skipped because it fell behind, summed over clients.
    pub skipped_poses: AtomicU64,
    /// TRANSFORM messages written.
    pub transforms_sent: AtomicU64,
    /// TDATA messages written.
    pub tdata_sent: AtomicU64,
    /// Microseconds from the relay chunk's arrival at the tracker to the TRANSFORM pair's
    /// write into the socket, last [`LATENCY_WINDOW`] pairs.
    latencies_us: Mutex<std::collections::VecDeque<u32>>,
}

impl IgtlStats {
    fn record_latency(&self, latency: Duration) {
        let us = latency.as_micros().min(u128::from(u32::MAX)) as u32;
        let mut l = self.latencies_us.lock().unwrap_or_else(|e| e.into_inner());
        if l.len() == LATENCY_WINDOW {
            l.pop_front();
        }
        l.push_back(us);
    }

    /// `(count, p50, p99)` of the recent latencies, microseconds.
    pub fn latency_percentiles_us(&self) -> (usize, u32, u32) {
        let mut v: Vec<u32> = self
            .latencies_us
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .copied()
            .collect();
        if v.is_empty() {
            return (0, 0, 0);
        }
        v.sort_unstable();
        let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        (v.len(), at(0.5), at(0.99))
    }
}

/// Binds the listener (before anything is printed, so a busy port fails at once).
pub async fn bind(addr: SocketAddr) -> std::io::Result<TcpListener> {
    let socket = if addr.is_ipv4() {
        TcpSocket::new_v4()?
    } else {
        TcpSocket::new_v6()?
    };
    socket.set_reuseaddr(true)?;
    // Accepted sockets inherit it.
    socket.set_send_buffer_size(SEND_BUFFER_BYTES)?;
    socket.bind(addr)?;
    socket.listen(64)
}

/// Serves every client of `listener` until the process ends.
pub fn spawn(listener: TcpListener, tracking: Tracking, stats: Arc<IgtlStats>) {
    tokio::spawn(async move {
        let refusals = Throttle::new(WARN_PERIOD);
        loop {
            match listener.accept().await {
                Ok((stream, peer)) => {
                    // Counted here, not in the client's task, so a burst cannot pass the cap.
                    let admitted = stats
                        .clients
                        .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| {
                            (n < MAX_CLIENTS).then_some(n + 1)
                        })
                        .is_ok();
                    if !admitted {
                        drop(stream);
                        stats.refused.fetch_add(1, Ordering::Relaxed);
                        if let Some(n) = refusals.event() {
                            tracing::warn!(
                                "OpenIGTLink: {n} client(s) refused ({MAX_CLIENTS} connected already; the last from {peer})"
                            );
                        }
                        continue;
                    }
                    tracing::info!("OpenIGTLink client {peer} connected");
                    tokio::spawn(client(stream, peer, tracking.clone(), stats.clone()));
                }
                Err(e) => {
                    // Out of file descriptors and the like: wait instead of spinning.
                    tracing::warn!("OpenIGTLink: accept failed: {e}");
                    tokio::time::sleep(Duration::from_millis(100)).await;
                }
            }
        }
    });
}

/// What a client asked for.
#[derive(Debug)]
enum Query {
    StartTdata { resolution_ms: u32 },
    StopTdata,
    Status,
    Transform { device_name: String },
}

/// Reads the client's messages; ends at EOF or on garbage.
async fn read_queries(read: OwnedReadHalf, queries: mpsc::Sender<Query>, peer: SocketAddr) {
    let mut crc_mismatches = 0u64;
    read_queries_counting(read, queries, peer, &mut crc_mismatches).await;
    if crc_mismatches > 1 {
        tracing::warn!("OpenIGTLink client {peer}: {crc_mismatches} messages with a CRC mismatch in all, ignored");
    }
}

/// [`read_queries`]' loop; warns of the first CRC mismatch and counts the rest.
async fn read_queries_counting(
    mut read: OwnedReadHalf,
    queries: mpsc::Sender<Query>,
    peer: SocketAddr,
    crc_mismatches: &mut u64,
) {
    let mut header = [0u8; wire::HEADER_BYTES];
    loop {
        if read.read_exact(&mut header).await.is_err() {
            return;
        }
        let h = wire::parse_header(&header);
        if h.body_bytes > MAX_BODY_BYTES {
            tracing::warn!(
                "OpenIGTLink client {peer}: a {} message of {} bytes; closing",
                h.type_name,
                h.body_bytes
            );
            return;
        }
        let mut body = vec![0u8; h.body_bytes as usize];
        if read.read_exact(&mut body).await.is_err() {
            return;
        }
        if wire::crc64(&body) != h.crc {
            // Some clients send 0 for messages without a body; refuse only real mismatches.
            if !(h.crc == 0 && body.is_empty()) {
                *crc_mismatches += 1;
                if *crc_mismatches == 1 {
                    tracing::warn!(
                        "OpenIGTLink client {peer}: CRC mismatch on {}; ignored (later ones are counted, not logged)",
                        h.type_name
                    );
                }
                continue;
            }
        }
        let content = wire::content(&h, &body).unwrap_or(&[]);
        let query = match h.type_name.as_str() {
            "STT_TDATA" => Query::StartTdata {
                resolution_ms: wire::stt_tdata_resolution_ms(content),
            },
            "STP_TDATA" => Query::StopTdata,
            "GET_STATUS" => Query::Status,
            "GET_TRANSFORM" => Query::Transform {
                device_name: h.device_name,
            },
            other => {
                tracing::debug!("OpenIGTLink client {peer}: {other} ignored");
                continue;
            }
        };
        // A client flooding queries loses some; the writer is never held up by them.
        let _ = queries.try_send(query);
    }
}

/// Names of one instrument's messages.
#[derive(Debug, Clone)]
struct Names {
    instrument: String,
    tip: String,
    shaft: String,
}

/// One client's writer.
struct Client {
    write: OwnedWriteHalf,
    tracking: Tracking,
    stats: Arc<IgtlStats>,
    names: BTreeMap<u8, Names>,
    latest: BTreeMap<u8, TrackedPose>,
    calibration: BTreeMap<u8, Calibration>,
    message_id: u32,
    /// TDATA asked for: the least time between two, and when the last went out.
    tdata: Option<(Duration, Option<Instant>)>,
    /// Messages waiting to be written.
    buf: Vec<u8>,
    /// When the chunk behind the TRANSFORMs in `buf` reached the tracker (for latency).
    pending_release: Option<Instant>,
}

impl std::fmt::Debug for Client {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Client")
            .field("names", &self.names)
            .finish()
    }
}

async fn client(stream: TcpStream, peer: SocketAddr, tracking: Tracking, stats: Arc<IgtlStats>) {
    let _ = stream.set_nodelay(true);
    // `clients` was counted when the connection was admitted.
    stats.connections.fetch_add(1, Ordering::Relaxed);
    let (read, write) = stream.into_split();
    let (queries_tx, queries) = mpsc::channel(16);
    let reader = tokio::spawn(read_queries(read, queries_tx, peer));
    let mut c = Client {
        write,
        stats: stats.clone(),
        names: BTreeMap::new(),
        latest: BTreeMap::new(),
        calibration: BTreeMap::new(),
        message_id: 0,
        tdata: None,
        buf: Vec::with_capacity(1024),
        pending_release: None,
        tracking,
    };
    let why = c.serve(queries).await;
    reader.abort();
    stats.clients.fetch_sub(1, Ordering::Relaxed);
    tracing::info!("OpenIGTLink client {peer}: {why}");
}

impl Client {
    fn names(&mut self, device_id: u8) -> &Names {
        let config = self.tracking.config();
        self.names.entry(device_id).or_insert_with(|| {
            let name = config.name(device_id);
            Names {
                tip: format!("{name}TipToPivot"),
                shaft: format!("{name}ShaftToPivot"),
                instrument: name,
            }
        })
    }

    fn next_id(&mut self) -> u32 {
        self.message_id = self.message_id.wrapping_add(1);
        self.message_id
    }

    async fn serve(&mut self, mut queries: mpsc::Receiver<Query>) -> String {
        let mut poses = self.tracking.subscribe();
        for p in self.tracking.latest() {
            self.latest.insert(p.device_id, p);
        }
        self.status_all();
        if let Err(why) = self.flush(None).await {
            return why;
        }
        loop {
            tokio::select! {
                query = queries.recv() => match query {
                    None => return "disconnected".to_owned(),
                    Some(q) => self.answer(q),
                },
                () = tokio::time::sleep(IDLE_TIMEOUT) => {
                    self.stats.closed_idle.fetch_add(1, Ordering::Relaxed);
                    return format!("closed: nothing asked or sent for {} s", IDLE_TIMEOUT.as_secs());
                }
                pose = poses.recv() => match pose {
                    Ok(p) => self.pose(p),
                    Err(RecvError::Lagged(n)) => {
                        self.stats.skipped_poses.fetch_add(n, Ordering::Relaxed);
                        continue;
                    }
                    Err(RecvError::Closed) => return "tracking stopped".to_owned(),
                },
            }
            let released = self.pending_release.take();
            if let Err(why) = self.flush(released).await {
                return why;
            }
        }
    }

    fn message(&mut self, type_name: &str, device_name: &str, unix_s: f64, content: &[u8]) {
        let id = self.next_id();
        wire::message(&mut self.buf, type_name, device_name, unix_s, id, content);
    }

    /// STATUS of the server, then of every instrument known.
    fn status_all(&mut self) {
        let ids: Vec<u8> = self.latest.keys().copied().collect();
        let instruments: Vec<String> = ids
            .iter()
            .map(|&id| format!("{} (device {id})", self.names(id).instrument))
            .collect();
        let text = format!(
            "LapTrace {}: {} instrument{} tracked{}{}",
            env!("CARGO_PKG_VERSION"),
            ids.len(),
            if ids.len() == 1 { "" } else { "s" },
            if ids.is_empty() { "" } else { ": " },
            instruments.join(", ")
        );
        let content = wire::status_content(StatusCode::Ok, "", &text);
        self.message(
            "STATUS",
            TRACKER_NAME,
            crate::tracking::unix_now_s(),
            &content,
        );
        for id in ids {
            self.status_of(id);
        }
    }

    /// STATUS of one instrument's pivot calibration.
    fn status_of(&mut self, device_id: u8) {
        let Some(pose) = self.latest.get(&device_id).copied() else {
            return;
        };
        let name = self.names(device_id).instrument.clone();
        let (code, error, text) = match pose.calibration {
            Calibration::Pending => (
                StatusCode::NotReady,
                "Calibrating",
                format!("{name}: pivot calibration pending (rest, then pivot the instrument about its port for a few seconds)"),
            ),
            Calibration::Calibrated {
                sensor_to_pivot_m,
                sigma_m,
            } => (
                StatusCode::Ok,
                "",
                format!(
                    "{name}: calibrated, sensor to pivot {:.1} mm ± {:.1} mm",
                    sensor_to_pivot_m * 1000.0,
                    sigma_m * 1000.0
                ),
            ),
            Calibration::Failed => (
                StatusCode::ConfigurationError,
                "CalibrationFailed",
                format!("{name}: pivot calibration failed (check the shaft axis and pivot more); tracking continues"),
            ),
        };
        let content = wire::status_content(code, error, &text);
        self.message("STATUS", &name, pose.host_time_s, &content);
        self.calibration.insert(device_id, pose.calibration);
    }

    fn transforms(&mut self, pose: &TrackedPose) {
        let names = self.names(pose.device_id).clone();
        let q = pose.pivot_from_sensor;
        let tip = wire::transform_content(q, pose.tip_m);
        let shaft = wire::transform_content(q, pose.sensor_m);
        self.message("TRANSFORM", &names.tip, pose.host_time_s, &tip);
        self.message("TRANSFORM", &names.shaft, pose.host_time_s, &shaft);
        self.stats.transforms_sent.fetch_add(2, Ordering::Relaxed);
    }

    fn tdata(&mut self, unix_s: f64) {
        let poses: Vec<TrackedPose> = self.latest.values().copied().collect();
        let mut content = Vec::with_capacity(poses.len() * 2 * wire::TDATA_ELEMENT_BYTES);
        for p in &poses {
            let names = self.names(p.device_id).clone();
            wire::tdata_element(&mut content, &names.tip, p.pivot_from_sensor, p.tip_m);
            wire::tdata_element(&mut content, &names.shaft, p.pivot_from_sensor, p.sensor_m);
        }
        self.message("TDATA", TRACKER_NAME, unix_s, &content);
        self.stats.tdata_sent.fetch_add(1, Ordering::Relaxed);
    }

    fn pose(&mut self, pose: TrackedPose) {
        self.latest.insert(pose.device_id, pose);
        if self.calibration.get(&pose.device_id) != Some(&pose.calibration) {
            self.status_of(pose.device_id);
        }
        self.transforms(&pose);
        self.pending_release = Some(pose.released_at);
        if let Some((every, last)) = self.tdata {
            let now = Instant::now();
            if last.is_none_or(|t| now.duration_since(t) >= every) {
                self.tdata = Some((every, Some(now)));
                self.tdata(pose.host_time_s);
            }
        }
    }

    fn answer(&mut self, query: Query) {
        match query {
            Query::StartTdata { resolution_ms } => {
                self.tdata = Some((Duration::from_millis(u64::from(resolution_ms)), None));
                self.message(
                    "RTS_TDATA",
                    TRACKER_NAME,
                    crate::tracking::unix_now_s(),
                    &[0],
                );
            }
            Query::StopTdata => {
                self.tdata = None;
                self.message(
                    "RTS_TDATA",
                    TRACKER_NAME,
                    crate::tracking::unix_now_s(),
                    &[0],
                );
            }
            Query::Status => self.status_all(),
            Query::Transform { device_name } => {
                let poses: Vec<TrackedPose> = self.latest.values().copied().collect();
                for p in poses {
                    let names = self.names(p.device_id).clone();
                    if device_name.is_empty()
                        || device_name == names.tip
                        || device_name == names.shaft
                    {
                        self.transforms(&p);
                    }
                }
            }
        }
    }

    /// Writes what is waiting; a socket that accepts nothing for [`SEND_TIMEOUT`] ends
    /// the client.
    async fn flush(&mut self, released: Option<Instant>) -> Result<(), String> {
        if self.buf.is_empty() {
            return Ok(());
        }
        match tokio::time::timeout(SEND_TIMEOUT, self.write.write_all(&self.buf)).await {
            Ok(Ok(())) => {
                self.buf.clear();
                if let Some(t) = released {
                    self.stats.record_latency(t.elapsed());
                }
                Ok(())
            }
            Ok(Err(e)) => Err(format!("closed ({e})")),
            Err(_) => {
                self.stats.dropped_slow.fetch_add(1, Ordering::Relaxed);
                Err(format!(
                    "dropped: its socket accepted nothing for {} s",
                    SEND_TIMEOUT.as_secs()
                ))
            }
        }
    }
}
