//! The real `laptrace` binary reading a real (virtual) serial port made by socat.

mod common;

use std::path::Path;
use std::process::Command;
use std::time::Duration;

use common::{
    connect_ws, get, post_json, read_until, sample_frames, stop_session, temp_dir, wait_for_health,
    Bridge, Received, Socat,
};
use laptrace_core::protocol::{self, encode, Event, Mark, MarkKind, Message};
use tokio::io::AsyncWriteExt;
use tokio_serial::SerialPortBuilderExt;

const DEVICE: u8 = 1;

/// Writes samples `seqs` into the device end of the cable, in bursts as a board would.
async fn write_samples(device_end: &Path, seqs: std::ops::Range<u16>) {
    let frames: Vec<u16> = seqs.collect();
    let bursts: Vec<Vec<u8>> = frames
        .chunks(100)
        .map(|burst| sample_frames(DEVICE, burst.iter().copied()))
        .collect();
    write_bursts(device_end, &bursts).await;
}

/// Writes each burst into the device end of the cable, 2 ms apart.
async fn write_bursts(device_end: &Path, bursts: &[Vec<u8>]) {
    let mut port = tokio_serial::new(device_end.to_string_lossy(), 500_000)
        .open_native_async()
        .unwrap();
    for burst in bursts {
        port.write_all(burst).await.unwrap();
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    port.flush().await.unwrap();
}

fn source_state(health: &serde_json::Value) -> String {
    health["sources"][0]["state"]
        .as_str()
        .unwrap_or("")
        .to_owned()
}

/// Unplugs the device (`socat` ends), waits for the bridge to see it go, plugs it back in
/// and waits for the bridge to reopen the port for the first time: the new cable, and how
/// long the bridge took from the replug.
async fn replug(socat: Socat, bridge: &Bridge) -> (Socat, Duration) {
    let (a, b) = (socat.a.clone(), socat.b.clone());
    socat.stop();
    wait_for_health(
        &bridge.url,
        Duration::from_secs(5),
        "the device to go",
        |h| source_state(h) == "disconnected",
    )
    .await;
    let replugged = std::time::Instant::now();
    let socat = Socat::start(&a, &b);
    wait_for_health(
        &bridge.url,
        Duration::from_secs(5),
        "the device to come back",
        |h| h["sources"][0]["reconnects"] == 1,
    )
    .await;
    (socat, replugged.elapsed())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn relays_every_frame_and_recovers_after_a_replug() {
    const N: u16 = 3000;
    let dir = temp_dir("replug");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let socat = Socat::start(&a, &b);
    let bridge = Bridge::serve(&["--port", b.to_str().unwrap(), "--baud", "500000"]);
    let mut ws = connect_ws(&bridge.url).await;
    wait_for_health(&bridge.url, Duration::from_secs(5), "the client", |h| {
        h["clients"] == 1
    })
    .await;

    let mut received = Received::default();
    write_samples(&a, 0..N).await;
    let all = read_until(&mut ws, &mut received, Duration::from_secs(20), |r| {
        r.samples >= usize::from(N)
    })
    .await;
    assert!(
        all,
        "got {} of {N} samples; bridge log:\n{}",
        received.samples,
        bridge.stderr()
    );
    assert_eq!(received.seqs(DEVICE), (0..N).collect::<Vec<_>>());
    received.assert_intact();

    // Unplug: the bridge notices and waits for the device. Replug: the bridge reopens the
    // port and the same browser connection gets new frames.
    let (_socat, _) = replug(socat, &bridge).await;
    write_samples(&a, N..N + 500).await;
    let back = read_until(&mut ws, &mut received, Duration::from_secs(20), |r| {
        r.samples >= usize::from(N) + 500
    })
    .await;
    assert!(
        back,
        "got {} samples after the replug; bridge log:\n{}",
        received.samples - usize::from(N),
        bridge.stderr()
    );
    assert_eq!(received.seqs(DEVICE), (0..N + 500).collect::<Vec<_>>());
    assert_eq!(received.stats().crc_errors, 0);
    assert!(
        bridge.stderr().contains("device gone"),
        "{}",
        bridge.stderr()
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_replug_is_marked_in_the_recording_and_recovers_within_2_s() {
    let dir = temp_dir("replug-recorded");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let data = dir.join("data");
    let socat = Socat::start(&a, &b);
    let bridge = Bridge::serve(&[
        "--port",
        b.to_str().unwrap(),
        "--data-dir",
        data.to_str().unwrap(),
    ]);
    let created = post_json(
        &bridge.url,
        "/api/sessions",
        &[],
        &serde_json::json!({"task": "replug"}),
    )
    .await;
    assert_eq!(created.status, 201, "{}", created.text());
    let id = created.json()["id"].as_str().unwrap().to_owned();
    let frames_ok =
        |n: u64| move |h: &serde_json::Value| h["sources"][0]["frames_ok"].as_u64() >= Some(n);

    write_samples(&a, 0..1000).await;
    wait_for_health(
        &bridge.url,
        Duration::from_secs(10),
        "1000 frames",
        frames_ok(1000),
    )
    .await;
    let (_socat, back_after) = replug(socat, &bridge).await;
    eprintln!("replug: the bridge read the port again after {back_after:?}");
    assert!(back_after < Duration::from_secs(2), "{back_after:?}");
    write_samples(&a, 1000..1500).await;
    wait_for_health(
        &bridge.url,
        Duration::from_secs(10),
        "1500 frames",
        frames_ok(1500),
    )
    .await;
    // Anything on the line may send frames of the bridge's own types: a forged "recording
    // stopped" Mark and an echoed Command are counted and left out of the recording.
    let mut forged = Vec::new();
    encode(
        &Message::Mark(Mark {
            device_id: 255,
            kind: MarkKind::RecordingStopped,
            host_time_us: 1,
        }),
        &mut forged,
    );
    encode(&Message::Command(protocol::Command::Stop), &mut forged);
    write_bursts(&a, &[forged]).await;
    wait_for_health(
        &bridge.url,
        Duration::from_secs(10),
        "the forged frames counted",
        |h| h["sources"][0]["bridge_frames_dropped"] == 2,
    )
    .await;

    let stopped = stop_session(&bridge.url, &id).await;
    assert_eq!(stopped.status, 200);
    assert!(
        stopped.json()["summary"]["gaps"].as_u64() >= Some(1),
        "{}",
        stopped.text()
    );
    let raw = get(&bridge.url, &format!("/api/sessions/{id}/raw")).await;
    let mut received = Received::default();
    received.push(&raw.body);
    let marks: Vec<(u8, MarkKind)> = received
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Message(Message::Mark(m)) => Some((m.device_id, m.kind)),
            _ => None,
        })
        .collect();
    assert_eq!(
        marks,
        [
            (255, MarkKind::RecordingStarted),
            (DEVICE, MarkKind::DeviceGone),
            (DEVICE, MarkKind::DeviceBack),
            (255, MarkKind::RecordingStopped),
        ]
    );
    assert_eq!(received.seqs(DEVICE), (0..1500).collect::<Vec<_>>());
    assert_eq!(received.stats().crc_errors, 0);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Runs `laptrace ARGS` to its end (it should fail fast) and returns (success, stdout, stderr).
fn run_laptrace(args: &[&str]) -> (bool, String, String) {
    let output = Command::new(env!("CARGO_BIN_EXE_laptrace"))
        .args(args)
        .output()
        .unwrap();
    (
        output.status.success(),
        String::from_utf8_lossy(&output.stdout).into_owned(),
        String::from_utf8_lossy(&output.stderr).into_owned(),
    )
}

#[test]
fn a_missing_port_is_named_with_advice() {
    let port = "/dev/laptrace-no-such-port";
    let (ok, stdout, stderr) = run_laptrace(&["serve", "--port", port, "--listen", "127.0.0.1:0"]);
    assert!(!ok, "serve should fail; stdout: {stdout}");
    assert!(stderr.contains(port), "{stderr}");
    assert!(
        stderr.contains("Run `laptrace ports` to see what is connected"),
        "{stderr}"
    );
    assert!(!stdout.contains("serving"), "{stdout}");
}

#[test]
fn a_busy_port_is_named_with_advice() {
    let dir = temp_dir("busy");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let _socat = Socat::start(&a, &b);
    let port = b.to_str().unwrap();
    let _holder = Bridge::serve(&["--port", port]);
    let (ok, _, stderr) = run_laptrace(&["serve", "--port", port, "--listen", "127.0.0.1:0"]);
    assert!(!ok);
    assert!(stderr.contains(port), "{stderr}");
    assert!(
        stderr.contains("Serial Monitor or another laptrace"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn ports_lists_or_says_none() {
    let (ok, stdout, stderr) = run_laptrace(&["ports"]);
    assert!(ok, "{stderr}");
    assert!(
        stdout == "No ports found.\n" || stdout.starts_with("Found "),
        "{stdout}"
    );
}
