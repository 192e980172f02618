//! The browser's side of the bridge, for a test: a WebSocket client that collects every
//! binary message while the simulated board runs.

use std::time::{Duration, Instant};

use futures_util::StreamExt;
use tokio_tungstenite::tungstenite::Message as WsMessage;

use crate::board::{Done, Harness};

/// What came through the WebSocket in one run.
#[derive(Debug)]
pub struct Capture {
    /// The binary messages' bytes, concatenated: the firmware's frames as relayed.
    pub bytes: Vec<u8>,
    /// The harness's end-of-run report.
    pub done: Done,
    /// The bridge's `/api/health` after the run (for telling a serial-side loss from a
    /// WebSocket-side one).
    pub health: String,
}

/// Connects to the bridge at `addr`, waits until it counts the client, starts the firmware
/// and collects until the simulated run is over and all but a last, perhaps torn, frame
/// has come through.
pub async fn capture(harness: &mut Harness, addr: &str) -> Capture {
    let (mut ws, _) = tokio_tungstenite::connect_async(format!("ws://{addr}/ws"))
        .await
        .expect("connecting to the bridge's WebSocket");
    // A task of its own reads the WebSocket, so no read is ever cancelled half-way.
    let (chunks_tx, mut chunks) = tokio::sync::mpsc::unbounded_channel();
    let reader = tokio::spawn(async move {
        while let Some(message) = ws.next().await {
            match message {
                Ok(WsMessage::Binary(b)) => {
                    if chunks_tx.send(b).is_err() {
                        break;
                    }
                }
                Ok(_) => {}
                Err(e) => panic!("WebSocket error: {e}"),
            }
        }
    });
    // The handshake completes before the bridge's handler subscribes to the stream; wait
    // until the bridge counts this client, so the first frames are not broadcast before
    // anyone listens.
    let subscribed_by = Instant::now() + Duration::from_secs(10);
    while !http_get(addr, "/api/health")
        .await
        .contains("\"clients\":1")
    {
        assert!(
            Instant::now() < subscribed_by,
            "the bridge did not count the WebSocket client within 10 s"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    harness.go();
    let streaming_since = Instant::now();
    let mut bytes = Vec::new();
    let mut done = None;
    let mut quiet_since = Instant::now();
    loop {
        match tokio::time::timeout(Duration::from_millis(200), chunks.recv()).await {
            Ok(Some(b)) => {
                bytes.extend_from_slice(&b);
                quiet_since = Instant::now();
            }
            Ok(None) => panic!("the bridge closed the WebSocket"),
            Err(_) => {}
        }
        if done.is_none() {
            done = harness.try_done();
        }
        // After the simulated run, wait until all but the last (perhaps torn) frame has come
        // through; a loaded machine may take a while, so only long silence ends it.
        if let Some(d) = &done {
            let all_but_torn = bytes.len() as u64 + 25 > d.tx_bytes;
            let quiet = quiet_since.elapsed();
            if (all_but_torn && quiet > Duration::from_millis(300))
                || quiet > Duration::from_secs(15)
            {
                break;
            }
        }
        assert!(
            streaming_since.elapsed() < Duration::from_secs(180),
            "the simulated run did not end within 3 minutes ({} bytes so far)",
            bytes.len()
        );
    }
    reader.abort();
    let health = http_get(addr, "/api/health").await;
    Capture {
        bytes,
        done: done.expect("the loop ends only after the done line"),
        health,
    }
}

/// A plain HTTP/1.0 GET; returns the body (or what went wrong, as text).
pub async fn http_get(addr: &str, path: &str) -> String {
    use tokio::io::{AsyncReadExt, AsyncWriteExt};
    let fetch = async {
        let mut tcp = tokio::net::TcpStream::connect(addr).await?;
        tcp.write_all(format!("GET {path} HTTP/1.0\r\nHost: {addr}\r\n\r\n").as_bytes())
            .await?;
        let mut text = String::new();
        tcp.read_to_string(&mut text).await?;
        Ok::<_, std::io::Error>(text.split("\r\n\r\n").nth(1).unwrap_or("").to_owned())
    };
    match tokio::time::timeout(Duration::from_secs(5), fetch).await {
        Ok(Ok(body)) => body,
        Ok(Err(e)) => format!("(GET {path} failed: {e})"),
        Err(_) => format!("(GET {path} timed out)"),
    }
}
