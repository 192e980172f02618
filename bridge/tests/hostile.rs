//! Hostile clients while the bridge records two instruments at 1 kHz: the real binary
//! (`--simulate --igtl-port 0`), a recording under way, and at once 300 idle TCP
//! connections (past the cap of 256), a 64 MiB WebSocket message, an OpenIGTLink header that
//! declares a 4 GiB body, 20 concurrent report requests and 50 live viewers. Printed: the
//! samples the recorder lost (asserted 0), the bridge's peak memory before and after
//! (asserted under [`PEAK_RSS_BOUND_MB`]), and the viewers' largest gaps between messages.
//!
//! `HOSTILE_SECONDS` (default 6) is how long the attack lasts; the soak runs it longer.

mod common;

use std::time::{Duration, Instant};

use common::{addr_of, connect_ws, get, igtl_port, post_json, temp_dir, Bridge};
use futures_util::{SinkExt as _, StreamExt as _};
use serde_json::json;
use tokio::io::{AsyncReadExt as _, AsyncWriteExt as _};
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message as WsMessage;

/// The bound bridge/README.md gives the bridge's peak resident memory under this attack.
const PEAK_RSS_BOUND_MB: f64 = 100.0;

/// The bridge's peak resident memory so far (`VmHWM`), MB.
fn peak_rss_mb(pid: u32) -> f64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: f64 = status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .unwrap();
    kb / 1024.0
}

/// A viewer: reads `/ws` for `seconds`; the number of messages and the gaps between them.
async fn viewer(url: String, seconds: f64) -> (usize, Vec<f64>) {
    let mut ws = connect_ws(&url).await;
    let deadline = tokio::time::Instant::now() + Duration::from_secs_f64(seconds);
    let (mut n, mut gaps, mut last) = (0, Vec::new(), None::<Instant>);
    while let Ok(Some(Ok(message))) = tokio::time::timeout_at(deadline, ws.next()).await {
        if let WsMessage::Binary(_) = message {
            let now = Instant::now();
            if let Some(t) = last {
                gaps.push(now.duration_since(t).as_secs_f64() * 1e3);
            }
            last = Some(now);
            n += 1;
        }
    }
    (n, gaps)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn recording_survives_hostile_clients_losing_nothing() {
    let seconds: f64 = std::env::var("HOSTILE_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6.0);
    let dir = temp_dir("hostile");
    let data = dir.join("data");
    let bridge = Bridge::serve(&[
        "--simulate",
        "--data-dir",
        data.to_str().unwrap(),
        "--igtl-port",
        "0",
    ]);
    let url = bridge.url.clone();
    let addr = addr_of(&url);
    let igtl = format!("127.0.0.1:{}", igtl_port(&bridge));

    // A stopped session for the reports to ask about.
    let earlier = post_json(&url, "/api/sessions", &[], &json!({"task": "peg transfer"})).await;
    let earlier_id = earlier.json()["id"].as_str().unwrap().to_owned();
    tokio::time::sleep(Duration::from_secs(2)).await;
    post_json(
        &url,
        &format!("/api/sessions/{earlier_id}/stop"),
        &[],
        &json!({}),
    )
    .await;
    let baseline_mb = peak_rss_mb(bridge.pid());

    let recording = post_json(
        &url,
        "/api/sessions",
        &[],
        &json!({"trainee": "under attack"}),
    )
    .await;
    assert_eq!(recording.status, 201, "{}", recording.text());
    let id = recording.json()["id"].as_str().unwrap().to_owned();
    let started = Instant::now();

    // 300 idle connections, held: past the cap of 256 the bridge answers 503 at once.
    let mut idle = Vec::new();
    for _ in 0..300 {
        idle.push(TcpStream::connect(&addr).await.unwrap());
    }
    tokio::time::sleep(Duration::from_millis(500)).await;
    let mut refused = 0;
    for s in idle.iter_mut().rev().take(60) {
        let mut buf = [0u8; 64];
        if let Ok(Ok(n)) = tokio::time::timeout(Duration::from_millis(200), s.read(&mut buf)).await
        {
            refused += usize::from(buf[..n].starts_with(b"HTTP/1.1 503"));
        }
    }
    assert!(
        refused >= 40,
        "{refused} of the last 60 idle connections refused with 503"
    );
    drop(idle);
    tokio::time::sleep(Duration::from_millis(200)).await;

    // A 64 MiB WebSocket message: the socket is closed at the 4 KiB cap, nothing buffered.
    let huge = tokio::spawn({
        let url = url.clone();
        async move {
            let mut ws = connect_ws(&url).await;
            let sent = ws.send(WsMessage::Binary(vec![0u8; 64 << 20].into())).await;
            // Either the send fails or the next read says the socket is gone.
            let closed = sent.is_err()
                || matches!(
                    tokio::time::timeout(Duration::from_secs(10), async {
                        loop {
                            match ws.next().await {
                                None | Some(Err(_)) | Some(Ok(WsMessage::Close(_))) => return,
                                Some(Ok(_)) => {}
                            }
                        }
                    })
                    .await,
                    Ok(())
                );
            closed
        }
    });

    // An OpenIGTLink header declaring a 4 GiB body: the client is dropped, nothing allocated.
    let igtl_task = tokio::spawn(async move {
        let mut s = TcpStream::connect(&igtl).await.unwrap();
        let mut header = vec![0u8; 58];
        header[..2].copy_from_slice(&2u16.to_be_bytes());
        header[2..11].copy_from_slice(b"TRANSFORM");
        header[42..50].copy_from_slice(&(4u64 << 30).to_be_bytes());
        s.write_all(&header).await.unwrap();
        let _ = s.write_all(&[0u8; 4096]).await;
        let mut buf = [0u8; 4096];
        let t0 = Instant::now();
        loop {
            match tokio::time::timeout(Duration::from_secs(10), s.read(&mut buf)).await {
                Ok(Ok(0)) | Ok(Err(_)) => return Some(t0.elapsed()),
                Ok(Ok(_)) => {}
                Err(_) => return None,
            }
        }
    });

    // 20 concurrent report requests and 50 live viewers.
    let reports: Vec<_> = (0..20)
        .map(|_| {
            let (url, path) = (
                url.clone(),
                format!("/api/sessions/{earlier_id}/assessment"),
            );
            tokio::spawn(async move { get(&url, &path).await.status })
        })
        .collect();
    let viewers: Vec<_> = (0..50)
        .map(|_| tokio::spawn(viewer(url.clone(), seconds)))
        .collect();

    let mut statuses = Vec::new();
    for r in reports {
        statuses.push(r.await.unwrap());
    }
    let mut counts = Vec::new();
    let mut gaps = Vec::new();
    for v in viewers {
        let (n, g) = v.await.unwrap();
        counts.push(n);
        gaps.extend(g);
    }
    assert!(
        huge.await.unwrap(),
        "the 64 MiB message's socket was not closed"
    );
    let igtl_closed = igtl_task.await.unwrap();
    let left = Duration::from_secs_f64(seconds).saturating_sub(started.elapsed());
    tokio::time::sleep(left).await;

    let stopped = post_json(&url, &format!("/api/sessions/{id}/stop"), &[], &json!({})).await;
    let summary = &stopped.json()["summary"];
    let peak_mb = peak_rss_mb(bridge.pid());
    gaps.sort_by(f64::total_cmp);
    let p99 = gaps[(gaps.len() as f64 * 0.99) as usize];
    eprintln!(
        "hostile clients for {:.1} s while recording: {} samples recorded, {} frames dropped, {} gaps; \
         reports {statuses:?}; viewers got {}-{} messages, gaps between messages p50 {:.1} ms, p99 {p99:.1} ms, max {:.1} ms; \
         OpenIGTLink 4 GiB header closed after {igtl_closed:?}; peak RSS {baseline_mb:.1} MB before, {peak_mb:.1} MB after",
        started.elapsed().as_secs_f64(),
        summary["samples"],
        summary["frames_dropped"],
        summary["gaps"],
        counts.iter().min().unwrap(),
        counts.iter().max().unwrap(),
        gaps[gaps.len() / 2],
        gaps[gaps.len() - 1],
    );
    assert_eq!(summary["frames_dropped"], 0, "{summary}");
    assert_eq!(summary["gaps"], 0, "the recorder lost samples: {summary}");
    let samples = summary["samples"].as_f64().unwrap();
    let expected = 2000.0 * stopped.json()["duration_s"].as_f64().unwrap();
    assert!(samples > 0.95 * expected, "{samples} samples of {expected}");
    assert!(
        statuses.iter().all(|s| *s == 200 || *s == 503) && statuses.contains(&200),
        "{statuses:?}"
    );
    assert!(
        counts.iter().all(|n| *n > 0),
        "every viewer was served: {counts:?}"
    );
    assert!(
        igtl_closed.is_some(),
        "the 4 GiB OpenIGTLink header left the client open"
    );
    assert!(
        peak_mb < PEAK_RSS_BOUND_MB,
        "peak RSS {peak_mb:.1} MB (bound {PEAK_RSS_BOUND_MB} MB)"
    );
}
