//! Helpers shared by the bridge's integration tests: real processes, real sockets.

#![allow(dead_code)] // each test binary uses a different subset

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use laptrace_core::protocol::{encode, Decoder, DecoderStats, Event, Message, Sample};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message as WsMessage;

pub type WsClient = tokio_tungstenite::WebSocketStream<TcpStream>;

/// A fresh, empty directory for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("laptrace-bridge-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A sample frame's message with a recognisable payload.
pub fn sample(device_id: u8, seq: u16) -> Message {
    Message::Sample(Sample {
        device_id,
        seq,
        t_us: u32::from(seq) * 1000,
        raw: [512, 513, 514, 380, 381, 382],
    })
}

/// Encoded sample frames for `seqs`.
pub fn sample_frames(device_id: u8, seqs: impl IntoIterator<Item = u16>) -> Vec<u8> {
    let mut out = Vec::new();
    for seq in seqs {
        encode(&sample(device_id, seq), &mut out);
    }
    out
}

/// What a browser would make of the stream: every event in order, and the decoder's counts.
#[derive(Debug, Default)]
pub struct Received {
    decoder: Decoder,
    pub events: Vec<Event>,
    pub messages: usize,
    pub bytes: usize,
    pub samples: usize,
}

impl Received {
    pub fn push(&mut self, bytes: &[u8]) {
        self.bytes += bytes.len();
        let events = &mut self.events;
        let samples = &mut self.samples;
        self.decoder.push(bytes, |e| {
            if let Event::Message(Message::Sample(_)) = e {
                *samples += 1;
            }
            events.push(e);
        });
        self.messages += 1;
    }

    pub fn stats(&self) -> DecoderStats {
        self.decoder.stats()
    }

    /// Sequence numbers of `device_id`'s samples, in arrival order.
    pub fn seqs(&self, device_id: u8) -> Vec<u16> {
        self.events
            .iter()
            .filter_map(|e| match e {
                Event::Message(Message::Sample(s)) if s.device_id == device_id => Some(s.seq),
                _ => None,
            })
            .collect()
    }
}

/// Connects a WebSocket client to `base_url` (`http://host:port/`) + `ws`.
pub async fn connect_ws(base_url: &str) -> WsClient {
    let addr = base_url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_owned();
    let stream = TcpStream::connect(&addr).await.unwrap();
    let (ws, _response) = tokio_tungstenite::client_async(format!("ws://{addr}/ws"), stream)
        .await
        .unwrap();
    ws
}

/// Reads binary messages into `received` until `done` says so or `timeout` passes;
/// returns whether `done` was reached.
pub async fn read_until(
    ws: &mut WsClient,
    received: &mut Received,
    timeout: Duration,
    mut done: impl FnMut(&Received) -> bool,
) -> bool {
    let deadline = tokio::time::Instant::now() + timeout;
    while !done(received) {
        match tokio::time::timeout_at(deadline, ws.next()).await {
            Err(_elapsed) => return false,
            Ok(None) => panic!("the bridge closed the WebSocket"),
            Ok(Some(Err(e))) => panic!("WebSocket error: {e}"),
            Ok(Some(Ok(WsMessage::Binary(bytes)))) => received.push(&bytes),
            Ok(Some(Ok(WsMessage::Text(text)))) => panic!("unexpected text message: {text}"),
            Ok(Some(Ok(_control))) => {}
        }
    }
    true
}

/// A minimal HTTP/1.1 GET (the tests need no HTTP client crate): status and body.
pub async fn http_get(base_url: &str, path: &str) -> (u16, String) {
    let addr = base_url.trim_start_matches("http://").trim_end_matches('/');
    let mut stream = TcpStream::connect(addr).await.unwrap();
    let request = format!("GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n");
    stream.write_all(request.as_bytes()).await.unwrap();
    let mut response = Vec::new();
    stream.read_to_end(&mut response).await.unwrap();
    let response = String::from_utf8_lossy(&response).into_owned();
    let (head, body) = response.split_once("\r\n\r\n").unwrap();
    let status = head.split(' ').nth(1).unwrap().parse().unwrap();
    (status, body.to_owned())
}

/// `GET /api/health`, parsed.
pub async fn health(base_url: &str) -> serde_json::Value {
    let (status, body) = http_get(base_url, "/api/health").await;
    assert_eq!(status, 200, "{body}");
    serde_json::from_str(&body).unwrap()
}

/// Polls `/api/health` until `check` holds; panics with the last answer after `timeout`.
pub async fn wait_for_health(
    base_url: &str,
    timeout: Duration,
    what: &str,
    check: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + timeout;
    loop {
        let h = health(base_url).await;
        if check(&h) {
            return h;
        }
        assert!(
            Instant::now() < deadline,
            "timed out waiting for {what}; health: {h}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The real `laptrace` binary, killed when dropped; its stderr is kept for assertions.
#[derive(Debug)]
pub struct Bridge {
    child: Child,
    pub url: String,
    stderr: Arc<Mutex<String>>,
}

impl Bridge {
    /// Runs `laptrace serve ARGS --listen 127.0.0.1:0` and waits for the URL it prints.
    pub fn serve(args: &[&str]) -> Self {
        let mut child = Command::new(env!("CARGO_BIN_EXE_laptrace"))
            .arg("serve")
            .args(args)
            .args(["--listen", "127.0.0.1:0"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = collect(child.stderr.take().unwrap());
        let (url_tx, url_rx) = mpsc::channel();
        let stdout = child.stdout.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if let Some(url) = line.strip_prefix("LapTrace is serving on ") {
                    let _ = url_tx.send(url.to_owned());
                }
            }
        });
        let url = match url_rx.recv_timeout(Duration::from_secs(20)) {
            Ok(url) => url,
            Err(_) => {
                let _ = child.kill();
                let status = child.wait().unwrap();
                std::thread::sleep(Duration::from_millis(100));
                panic!(
                    "laptrace printed no URL ({status}); stderr:\n{}",
                    stderr.lock().unwrap()
                );
            }
        };
        Self { child, url, stderr }
    }

    /// Everything the bridge logged so far.
    pub fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }
}

impl Drop for Bridge {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// Reads a pipe to its end on a thread, into a shared string.
fn collect(mut pipe: impl Read + Send + 'static) -> Arc<Mutex<String>> {
    let text = Arc::new(Mutex::new(String::new()));
    let sink = text.clone();
    std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = pipe.read(&mut buf) {
            if n == 0 {
                break;
            }
            sink.lock()
                .unwrap()
                .push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    });
    text
}

/// A virtual serial cable: `socat` joining two ptys, reachable at `a` and `b`.
#[derive(Debug)]
pub struct Socat {
    child: Child,
    pub a: PathBuf,
    pub b: PathBuf,
}

impl Socat {
    /// Starts socat and waits until both ends exist. Fails (never skips) without socat.
    pub fn start(a: &Path, b: &Path) -> Self {
        let child = Command::new("socat")
            .arg("-d")
            .arg("-d")
            .arg(format!("pty,raw,echo=0,link={}", a.display()))
            .arg(format!("pty,raw,echo=0,link={}", b.display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap_or_else(|e| {
                panic!(
                    "cannot run socat ({e}): the serial tests need it for a virtual port pair; \
                     install it with `apt-get install socat`"
                )
            });
        let socat = Self {
            child,
            a: a.to_path_buf(),
            b: b.to_path_buf(),
        };
        let deadline = Instant::now() + Duration::from_secs(5);
        while !(a.exists() && b.exists()) {
            assert!(
                Instant::now() < deadline,
                "socat made no ptys at {a:?}, {b:?}"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        socat
    }

    /// Ends socat the way an unplug ends a device: both ptys go away.
    pub fn stop(mut self) {
        self.terminate();
    }

    fn terminate(&mut self) {
        // SIGTERM, so that socat removes its links; SIGKILL would leave them dangling.
        let _ = Command::new("kill")
            .arg(self.child.id().to_string())
            .status();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.a);
        let _ = std::fs::remove_file(&self.b);
    }
}

impl Drop for Socat {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            self.terminate();
        }
    }
}
