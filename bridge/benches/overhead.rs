//! What recording costs: CPU of the whole bridge process and the live view's latency, with
//! and without a session recording, and the publish path's own cost per chunk. A bench, not
//! a test (timings on a shared machine are noise to a test): `cargo bench -p
//! laptrace-bridge --bench overhead`, or `cargo xtask bench`. It prints the numbers, and
//! asserts only that recording kept up and lost nothing.

#[path = "../tests/common/mod.rs"]
mod common;

use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use common::{connect_ws, get, post_json, sample_frames, stop_session, temp_dir, Bridge, WsClient};
use futures_util::StreamExt as _;
use laptrace_bridge::store::recorder::{now_us, Recorder};
use laptrace_bridge::Relay;
use laptrace_core::protocol::{Decoder, Event, Message};
use tokio_tungstenite::tungstenite::Message as WsMessage;

/// CPU time of every thread of `pid`, nanoseconds (`/proc/PID/task/*/schedstat`, field 1).
fn cpu_ns(pid: u32) -> u64 {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return 0;
    };
    tasks
        .filter_map(Result::ok)
        .filter_map(|t| std::fs::read_to_string(t.path().join("schedstat")).ok())
        .filter_map(|s| s.split_whitespace().next()?.parse::<u64>().ok())
        .sum()
}

/// Wall time minus device time of the last sample of each message, µs.
async fn offsets(ws: &mut WsClient, window: Duration) -> Vec<i64> {
    let mut decoder = Decoder::new();
    let mut out = Vec::new();
    let end = tokio::time::Instant::now() + window;
    while let Ok(Some(Ok(message))) = tokio::time::timeout_at(end, ws.next()).await {
        let received_us = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_micros() as i64;
        if let WsMessage::Binary(bytes) = message {
            let mut last = None;
            decoder.push(&bytes, |e| {
                if let Event::Message(Message::Sample(s)) = e {
                    last = Some(s.t_us);
                }
            });
            if let Some(t_us) = last {
                out.push(received_us - i64::from(t_us));
            }
        }
    }
    out
}

fn percentile_ms(sorted: &[i64], min: i64, p: f64) -> f64 {
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    (sorted[i] - min) as f64 / 1000.0
}

fn main() {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
        .block_on(recording_overhead());
}

async fn recording_overhead() {
    const WINDOW: Duration = Duration::from_millis(2500);
    let dir = temp_dir("overhead");
    let data = dir.join("data");
    let bridge = Bridge::serve(&["--simulate", "--data-dir", data.to_str().unwrap()]);
    let pid = bridge.pid();
    let mut ws = connect_ws(&bridge.url).await;
    offsets(&mut ws, Duration::from_millis(300)).await; // warm up

    let mut phases = Vec::new();
    for recording in [false, true] {
        let id = if recording {
            let r = post_json(&bridge.url, "/api/sessions", &[], &serde_json::json!({})).await;
            assert_eq!(r.status, 201);
            Some(r.json()["id"].as_str().unwrap().to_owned())
        } else {
            None
        };
        let (cpu0, t0) = (cpu_ns(pid), Instant::now());
        let mut sorted = offsets(&mut ws, WINDOW).await;
        let cpu = (cpu_ns(pid) - cpu0) as f64 / t0.elapsed().as_nanos() as f64;
        sorted.sort_unstable();
        phases.push((recording, cpu, sorted));
        if let Some(id) = id {
            let r = stop_session(&bridge.url, &id).await;
            assert_eq!(r.status, 200);
            let s = r.json();
            assert_eq!(s["summary"]["frames_dropped"], 0, "{s}");
            assert!(s["summary"]["samples"].as_u64().unwrap() >= 2000, "{s}");
        }
    }
    let health = get(&bridge.url, "/api/health").await.json();
    let recorder = &health["recording"]["recorder"];
    assert_eq!(recorder["dropped_chunks"], 0);
    assert_eq!(recorder["write_errors"], 0);
    let min = phases.iter().map(|p| p.2[0]).min().unwrap();
    for (recording, cpu, sorted) in &phases {
        eprintln!(
            "recording {}: bridge CPU {:.2} % of one core; live-view latency above the fastest message p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms ({} messages)",
            if *recording { "on " } else { "off" },
            cpu * 100.0,
            percentile_ms(sorted, min, 0.5),
            percentile_ms(sorted, min, 0.99),
            percentile_ms(sorted, min, 1.0),
            sorted.len()
        );
    }
    eprintln!(
        "recorder: max fdatasync {} µs, {} syncs",
        recorder["max_sync_us"], recorder["syncs"]
    );

    // The publish path alone, in this process: what a chunk costs with the recorder's queue.
    let relay = Relay::new();
    let recorder = Recorder::spawn(&relay).unwrap();
    let mut feed = relay.add_source("bench");
    let _rx = relay.subscribe();
    let chunk = sample_frames(0, 0..10);
    let mut per_chunk_ns = Vec::new();
    for recording in [false, true] {
        if recording {
            recorder
                .start(&dir.join("bench.ltraw"), now_us())
                .await
                .unwrap();
        }
        let started = Instant::now();
        for _ in 0..20_000 {
            feed.push(&chunk);
        }
        per_chunk_ns.push(started.elapsed().as_nanos() as f64 / 20_000.0);
    }
    let bytes = recorder.stop(now_us()).await.unwrap();
    assert!(bytes >= 20_000 * chunk.len() as u64);
    eprintln!(
        "publish path per 10-frame chunk: {:.0} ns without recording, {:.0} ns with",
        per_chunk_ns[0], per_chunk_ns[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
