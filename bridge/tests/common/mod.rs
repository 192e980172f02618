//! Helpers shared by the bridge's integration tests: real processes, real sockets.

#![allow(dead_code)] // each test binary uses a different subset

use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

use futures_util::StreamExt;
use laptrace_core::instrument::bench::{simulate_with, TipTruth};
use laptrace_core::protocol::{encode, Decoder, DecoderStats, Event, Message, Sample};
use laptrace_core::sim::{SimConfig, Simulator};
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

/// The header of `laptrace process`'s CSV in free mode.
pub const FREE_HEADER: &str = "time_s,quat_w,quat_x,quat_y,quat_z,pos_x_m,pos_y_m,pos_z_m";
/// The header of `laptrace process --instrument`'s CSV.
pub const INSTRUMENT_HEADER: &str =
    "time_s,quat_w,quat_x,quat_y,quat_z,pos_x_m,pos_y_m,pos_z_m,tip_x_m,tip_y_m,tip_z_m,depth_m";

/// Runs the real `laptrace` binary with `args` to the end, its stderr echoed to the test's
/// output (a failing assertion then shows what the binary said).
pub fn laptrace(args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_laptrace"))
        .args(args)
        .output()
        .unwrap();
    eprintln!(
        "laptrace {}: {}\n{}",
        args.join(" "),
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `laptrace process INPUT --out OUT ARGS` (see [`laptrace`]).
pub fn process(input: &Path, out: &Path, args: &[&str]) -> Output {
    let head = [
        "process",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let all: Vec<&str> = head.into_iter().chain(args.iter().copied()).collect();
    laptrace(&all)
}

/// [`process`] in instrument mode: the shaft along `shaft_axis`, the tip `sensor_to_tip_m`
/// from the sensor, then `args`.
pub fn process_instrument(
    input: &Path,
    out: &Path,
    shaft_axis: &str,
    sensor_to_tip_m: &str,
    args: &[&str],
) -> Output {
    let mut all = vec![
        "--instrument",
        "--shaft-axis",
        shaft_axis,
        "--sensor-to-tip-m",
        sensor_to_tip_m,
    ];
    all.extend_from_slice(args);
    process(input, out, &all)
}

/// The rows of a CSV that `laptrace process` wrote, as numbers, after checking the header.
pub fn read_rows(path: &Path, header: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(header));
    let width = header.split(',').count();
    lines
        .map(|l| {
            let row: Vec<f64> = l.split(',').map(|f| f.parse().unwrap()).collect();
            assert_eq!(row.len(), width, "row {l}");
            row
        })
        .collect()
}

/// A simulated recording as the bridge records it (its Info, then every sample), with the
/// truth per sample and where the task starts (after the calibration phase).
pub fn simulated_recording(config: SimConfig) -> (Vec<u8>, Vec<TipTruth>, usize) {
    let mut bytes = Vec::new();
    for info in Simulator::new(config).infos() {
        encode(&Message::Info(info), &mut bytes);
    }
    let pass = simulate_with(&config, |s| encode(&Message::Sample(*s), &mut bytes));
    (bytes, pass.truth, pass.task_start)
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

    /// Asserts that the stream came through whole: no CRC errors, malformed frames or gaps.
    pub fn assert_intact(&self) {
        let stats = self.stats();
        assert_eq!(
            (stats.crc_errors, stats.malformed, stats.gaps),
            (0, 0, 0),
            "{stats:?}"
        );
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

/// `host:port` of a bridge's `http://host:port/` URL.
pub fn addr_of(url: &str) -> String {
    url.trim_start_matches("http://")
        .trim_end_matches('/')
        .to_owned()
}

/// Connects a WebSocket client to `base_url` (`http://host:port/`) + `ws`.
pub async fn connect_ws(base_url: &str) -> WsClient {
    let addr = addr_of(base_url);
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

/// An HTTP answer.
#[derive(Debug)]
pub struct HttpResponse {
    pub status: u16,
    /// Header names in lower case.
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl HttpResponse {
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }

    pub fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not JSON ({e}): {}", self.text()))
    }

    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| v.as_str())
    }
}

/// A minimal HTTP/1.1 client (the tests need no HTTP client crate): sends `path` exactly as
/// given (no normalisation, so `..` reaches the server), reads to the end, undoes chunking.
pub async fn http(
    base_url: &str,
    method: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &[u8],
) -> HttpResponse {
    let addr = addr_of(base_url);
    let mut stream = TcpStream::connect(&addr).await.unwrap();
    let request = request_head(&addr, method, path, headers, body);
    stream.write_all(request.as_bytes()).await.unwrap();
    // The server may answer (413) before taking the whole body: that is not an error here.
    let _ = stream.write_all(body).await;
    let mut response = Vec::new();
    let _ = stream.read_to_end(&mut response).await;
    parse_response(&response, "")
}

/// The head of an HTTP/1.1 request to `addr` (`host:port`): `Connection: close` unless
/// `headers` name a connection (a WebSocket upgrade's `Upgrade`), `Host: addr` unless they
/// name a host, then `headers`, and `Content-Length` for a body or a POST.
pub fn request_head(
    addr: &str,
    method: &str,
    path: &str,
    headers: &[(&str, impl std::fmt::Display)],
    body: &[u8],
) -> String {
    let mut request = format!("{method} {path} HTTP/1.1\r\n");
    if !headers
        .iter()
        .any(|(name, _)| name.eq_ignore_ascii_case("connection"))
    {
        request.push_str("Connection: close\r\n");
    }
    if !headers
        .iter()
        .any(|(name, _)| name.eq_ignore_ascii_case("host"))
    {
        request.push_str(&format!("Host: {addr}\r\n"));
    }
    for (name, value) in headers {
        request.push_str(&format!("{name}: {value}\r\n"));
    }
    if !body.is_empty() || method == "POST" {
        request.push_str(&format!("Content-Length: {}\r\n", body.len()));
    }
    request.push_str("\r\n");
    request
}

/// The status, headers (names in lower case) and body of the HTTP/1.1 answer in `bytes`,
/// chunking undone (not for a `101`, whose bytes after the head are the new protocol's);
/// `what` names the request in a panic.
pub fn parse_response(bytes: &[u8], what: &str) -> HttpResponse {
    let split = bytes
        .windows(4)
        .position(|w| w == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("{what}no HTTP head in {:?}", String::from_utf8_lossy(bytes)));
    let head = String::from_utf8_lossy(&bytes[..split]).into_owned();
    let mut lines = head.split("\r\n");
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(n, v)| (n.trim().to_ascii_lowercase(), v.trim().to_owned()))
        .collect();
    let mut body = bytes[split + 4..].to_vec();
    if status != 101
        && headers
            .iter()
            .any(|(n, v)| n == "transfer-encoding" && v.contains("chunked"))
    {
        body = dechunk(&body);
    }
    HttpResponse {
        status,
        headers,
        body,
    }
}

pub fn dechunk(mut bytes: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let line_end = bytes.windows(2).position(|w| w == b"\r\n").unwrap();
        let size_text = String::from_utf8_lossy(&bytes[..line_end]);
        let size = usize::from_str_radix(size_text.split(';').next().unwrap().trim(), 16).unwrap();
        bytes = &bytes[line_end + 2..];
        if size == 0 {
            return out;
        }
        out.extend_from_slice(&bytes[..size]);
        bytes = &bytes[size + 2..];
    }
}

/// The status `method path` (no headers, no body) answers with.
pub async fn status_of(base_url: &str, method: &str, path: &str) -> u16 {
    http(base_url, method, path, &[], &[]).await.status
}

/// `GET path`: status and body as text.
pub async fn http_get(base_url: &str, path: &str) -> (u16, String) {
    let response = http(base_url, "GET", path, &[], &[]).await;
    (response.status, response.text())
}

/// `GET path` (no headers).
pub async fn get(base_url: &str, path: &str) -> HttpResponse {
    http(base_url, "GET", path, &[], &[]).await
}

/// `POST /api/sessions/ID/stop` (no headers, no body).
pub async fn stop_session(base_url: &str, id: impl std::fmt::Display) -> HttpResponse {
    http(
        base_url,
        "POST",
        &format!("/api/sessions/{id}/stop"),
        &[],
        &[],
    )
    .await
}

/// `POST /api/sessions/ID/shares` (no headers, no body): a new share link.
pub async fn create_share(base_url: &str, id: impl std::fmt::Display) -> HttpResponse {
    http(
        base_url,
        "POST",
        &format!("/api/sessions/{id}/shares"),
        &[],
        &[],
    )
    .await
}

/// `POST path` with a JSON body (and the extra headers).
pub async fn post_json(
    base_url: &str,
    path: &str,
    headers: &[(&str, &str)],
    body: &serde_json::Value,
) -> HttpResponse {
    let mut all = vec![("Content-Type", "application/json")];
    all.extend_from_slice(headers);
    http(base_url, "POST", path, &all, body.to_string().as_bytes()).await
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

/// The real `laptrace` binary, killed when dropped; its stdout and stderr are kept.
#[derive(Debug)]
pub struct Bridge {
    child: Child,
    pub url: String,
    stdout: Arc<Mutex<String>>,
    stderr: Arc<Mutex<String>>,
}

impl Bridge {
    /// Runs `laptrace serve ARGS --listen 127.0.0.1:0` and waits for the URL it prints.
    pub fn serve(args: &[&str]) -> Self {
        Self::serve_on("127.0.0.1:0", args)
    }

    /// Runs `laptrace serve ARGS --listen LISTEN`; the URL it returns always points at
    /// 127.0.0.1 (an unspecified address such as 0.0.0.0 is reached through loopback).
    pub fn serve_on(listen: &str, args: &[&str]) -> Self {
        Self::serve_wrapped(&[], listen, args)
    }

    /// Like [`Bridge::serve_on`], run through `wrapper` (such as `ip netns exec NS`), which
    /// must exec laptrace in its own place; the URL is the one laptrace prints.
    pub fn serve_wrapped(wrapper: &[&str], listen: &str, args: &[&str]) -> Self {
        let mut command = match wrapper.split_first() {
            None => Command::new(env!("CARGO_BIN_EXE_laptrace")),
            Some((program, rest)) => {
                let mut c = Command::new(program);
                c.args(rest).arg(env!("CARGO_BIN_EXE_laptrace"));
                c
            }
        };
        let mut child = command
            .arg("serve")
            .args(args)
            .args(["--listen", listen])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let stderr = collect(child.stderr.take().unwrap());
        let stdout_text = Arc::new(Mutex::new(String::new()));
        let (url_tx, url_rx) = mpsc::channel();
        let stdout = child.stdout.take().unwrap();
        let sink = stdout_text.clone();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                sink.lock().unwrap().push_str(&format!("{line}\n"));
                if let Some(url) = line.strip_prefix("LapTrace is serving on ") {
                    let _ = url_tx.send(url.to_owned());
                }
            }
        });
        let url = match url_rx.recv_timeout(Duration::from_secs(20)) {
            Ok(url) => url.replace("0.0.0.0", "127.0.0.1"),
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
        Self {
            child,
            url,
            stdout: stdout_text,
            stderr,
        }
    }

    /// Everything the bridge printed on stdout so far (lines before the URL line are in).
    pub fn stdout(&self) -> String {
        self.stdout.lock().unwrap().clone()
    }

    /// Stdout once it holds `needle` (lines printed after the URL line may come later).
    pub fn stdout_with(&self, needle: &str) -> String {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let text = self.stdout();
            if text.contains(needle) || Instant::now() > deadline {
                return text;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Everything the bridge logged so far.
    pub fn stderr(&self) -> String {
        self.stderr.lock().unwrap().clone()
    }

    /// The process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// `kill -9`: no chance to flush or close anything. Returns when the process is gone.
    pub fn kill9(mut self) {
        let _ = self.child.kill(); // SIGKILL on Unix
        let _ = self.child.wait();
    }

    /// SIGTERM, as systemd stops it; waits for the exit and returns whether it succeeded.
    pub fn terminate(mut self) -> bool {
        let _ = Command::new("kill")
            .arg(self.child.id().to_string())
            .status();
        self.child.wait().unwrap().success()
    }
}

/// The port of the bridge's `OpenIGTLink on ADDR` line.
pub fn igtl_port(bridge: &Bridge) -> u16 {
    let stdout = bridge.stdout_with("OpenIGTLink on ");
    let line = stdout
        .lines()
        .find_map(|l| l.strip_prefix("OpenIGTLink on "))
        .unwrap_or_else(|| panic!("no OpenIGTLink line: {stdout}"));
    let addr = line.split_whitespace().next().unwrap();
    addr.rsplit_once(':').unwrap().1.parse().unwrap()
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

/// `laptrace ARGS` under util-linux's `script`, so that its standard output and error are a
/// real pseudo-terminal; `ci` sets `CI`. What the terminal showed comes back as stdout.
pub fn on_terminal(args: &[&str], ci: bool) -> Output {
    script(&[], args, ci)
}

/// Like [`on_terminal`] for a command that runs until stopped (`laptrace serve`): `timeout`
/// sends it SIGINT after `seconds`.
pub fn on_terminal_for(seconds: u32, args: &[&str]) -> Output {
    let limit = seconds.to_string();
    script(&["timeout", "-s", "INT", &limit], args, false)
}

fn script(prefix: &[&str], args: &[&str], ci: bool) -> Output {
    let quoted: Vec<String> = prefix
        .iter()
        .copied()
        .chain(std::iter::once(env!("CARGO_BIN_EXE_laptrace")))
        .chain(args.iter().copied())
        .map(|a| format!("'{}'", a.replace('\'', r"'\''")))
        .collect();
    let mut cmd = Command::new("script");
    cmd.args(["-q", "-e", "-c", &quoted.join(" "), "/dev/null"])
        .env("TERM", "xterm")
        .env("COLUMNS", "120")
        .stdin(Stdio::null());
    if ci {
        cmd.env("CI", "true");
    } else {
        cmd.env_remove("CI");
    }
    cmd.output()
        .expect("`script` (util-linux) runs the command on a pseudo-terminal")
}
