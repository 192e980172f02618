//! Faults a lab PC meets, on the real binary or real sessions: a disk that fills up (a
//! size-limited tmpfs the test mounts over the recordings' folder), a session forgotten
//! running, a library lost with its recordings kept, an assessment the bridge died in (a
//! left mark, and a real `kill -9` mid-computation), and the trash's expiry.

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{get, post_json, temp_dir, Bridge};
use laptrace_bridge::store::{RecordingLimits, SESSIONS_DIR};
use laptrace_bridge::{app, AppState, Relay, Sessions};
use laptrace_core::protocol::{encode, Decoder, Event, MarkKind, Message};
use laptrace_core::sim::{SimConfig, Simulator};
use serde_json::{json, Value};

/// A tmpfs of `size` mounted on `at` for the test's length; `None` (with a message) where
/// mounting is not allowed (not root, or no CAP_SYS_ADMIN in a container).
struct Tmpfs(std::path::PathBuf);

impl Tmpfs {
    fn mount(at: &Path, size: &str) -> Option<Self> {
        std::fs::create_dir_all(at).unwrap();
        let status = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(at)
            .stderr(std::process::Stdio::null())
            .status();
        if status.is_ok_and(|s| s.success()) {
            Some(Self(at.to_path_buf()))
        } else {
            eprintln!(
                "SKIPPED: cannot mount a tmpfs here (needs root); the full-disk cases are not run"
            );
            None
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// The session's JSON once it has stopped (the watch stops it within a second of the cause).
async fn wait_stopped(url: &str, id: &str, within: Duration) -> Value {
    let deadline = Instant::now() + within;
    loop {
        let session = get(url, &format!("/api/sessions/{id}")).await.json();
        if !session["ended_at_us"].is_null() {
            return session;
        }
        assert!(
            Instant::now() < deadline,
            "session {id} still records after {within:?}: {session}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

/// Every frame of the recording decodes: no torn frame, no CRC error; returns the last
/// message and how many samples there are.
fn check_whole(path: &Path) -> (Option<Message>, u64) {
    let bytes = std::fs::read(path).unwrap();
    assert_eq!(bytes.last(), Some(&0), "{} ends mid-frame", path.display());
    let mut decoder = Decoder::new();
    let (mut last, mut samples) = (None, 0);
    decoder.push(&bytes, |event| {
        if let Event::Message(m) = event {
            samples += u64::from(matches!(m, Message::Sample(_)));
            last = Some(m);
        }
    });
    let stats = decoder.stats();
    assert_eq!(
        (stats.crc_errors, stats.malformed, stats.bytes_discarded),
        (0, 0, 0),
        "{}: {stats:?}",
        path.display()
    );
    (last, samples)
}

/// `laptrace serve --simulate` recording into `data` with `--min-free-disk-mb MB`.
fn serve_keeping(data: &Path, mb: &str) -> Bridge {
    Bridge::serve(&[
        "--simulate",
        "--data-dir",
        data.to_str().unwrap(),
        "--min-free-disk-mb",
        mb,
    ])
}

/// Starts a session and waits for the bridge to stop it on its own: its id, its JSON, and
/// what its file holds (which must decode whole).
async fn recorded_until_stopped(bridge: &Bridge, recordings: &Path) -> (String, Value, u64) {
    let id = start(&bridge.url).await.unwrap();
    let session = wait_stopped(&bridge.url, &id, Duration::from_secs(30)).await;
    let (_, samples) = check_whole(&recordings.join(format!("{id}.ltraw")));
    assert!(samples > 2000, "{samples} samples before the stop");
    assert_eq!(
        session["summary"]["samples"].as_u64(),
        Some(samples),
        "the summary counts what the file holds"
    );
    (id, session, samples)
}

async fn start(url: &str) -> Result<String, (u16, String)> {
    let created = post_json(url, "/api/sessions", &[], &json!({"trainee": "disk test"})).await;
    if created.status == 201 {
        Ok(created.json()["id"].as_str().unwrap().to_owned())
    } else {
        Err((created.status, created.text()))
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_disk_stops_the_recording_cleanly_with_its_reason() {
    let dir = temp_dir("full-disk");
    let data = dir.join("data");
    let recordings = data.join(SESSIONS_DIR);

    // 1. Below the threshold when it would start: refused with the numbers (507).
    {
        let Some(_disk) = Tmpfs::mount(&recordings, "900k") else {
            return;
        };
        let bridge = serve_keeping(&data, "1");
        let (status, text) = start(&bridge.url).await.unwrap_err();
        assert_eq!(status, 507, "{text}");
        assert!(
            text.contains("MB free") && text.contains("--min-free-disk-mb"),
            "{text}"
        );
        assert!(bridge.terminate());
    }

    // 2. The threshold reached while recording (2 × 1 kHz, ~50 kB/s): stopped by the watch,
    //    with the reason, the file whole and closed.
    {
        let _disk = Tmpfs::mount(&recordings, "1200k").unwrap();
        let bridge = serve_keeping(&data, "1");
        let (id, session, _) = recorded_until_stopped(&bridge, &recordings).await;
        assert_eq!(session["stop"]["kind"], "disk_low", "{session}");
        assert!(session["stop"]["free_bytes"].as_u64().unwrap() < 1_000_000);
        let message = session["stop"]["message"].as_str().unwrap();
        assert!(message.contains("nearly full"), "{message}");
        let (last, _) = check_whole(&recordings.join(format!("{id}.ltraw")));
        assert!(
            matches!(last, Some(Message::Mark(m)) if m.kind == MarkKind::RecordingStopped),
            "{last:?}"
        );
        assert!(
            bridge.stderr().contains("nearly full"),
            "the log says why too"
        );
        assert!(bridge.terminate());
    }

    // 3. No threshold: the disk fills up and a write fails. The file is cut back to its
    //    last whole frame, the session stops with the OS's words, and what came before the
    //    fault is all there.
    {
        let _disk = Tmpfs::mount(&recordings, "200k").unwrap();
        let bridge = serve_keeping(&data, "0");
        let (id, session, _) = recorded_until_stopped(&bridge, &recordings).await;
        assert_eq!(session["stop"]["kind"], "write_failed", "{session}");
        let error = session["stop"]["error"].as_str().unwrap();
        assert!(error.contains("No space left"), "{error}");
        let path = recordings.join(format!("{id}.ltraw"));
        assert_eq!(
            session["raw_bytes"].as_u64(),
            Some(std::fs::metadata(&path).unwrap().len())
        );
        let health = get(&bridge.url, "/api/health").await.json();
        let errors = &health["recording"]["recorder"]["write_errors"];
        assert!(errors.as_u64().is_some_and(|n| n > 0), "{health}");
        assert!(bridge.terminate());
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_forgotten_session_stops_at_the_longest_session() {
    let dir = temp_dir("longest");
    let relay = Relay::new();
    let (sessions, _) = Sessions::open(&dir, &relay).unwrap();
    let sessions = Arc::new(sessions.with_limits(RecordingLimits {
        longest_session: Some(Duration::from_millis(1500)),
        min_free_bytes: 0,
    }));
    tokio::spawn(sessions.clone().watch());
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let url = format!("http://{}", listener.local_addr().unwrap());
    let state = AppState::new(relay.clone()).with_sessions(sessions.clone());
    tokio::spawn(async move { axum::serve(listener, app(state)).await });

    let mut sim = Simulator::new(SimConfig::default());
    let mut feed = relay.add_source("test");
    let id = start(&url).await.unwrap();
    let started = Instant::now();
    let mut frames = Vec::new();
    // Data arrives as from a real instrument, 10 samples every 10 ms, until the stop.
    let session = loop {
        for _ in 0..10 {
            encode(&Message::Sample(sim.next_sample()), &mut frames);
        }
        feed.push(&frames);
        frames.clear();
        tokio::time::sleep(Duration::from_millis(10)).await;
        let session = sessions.current().await.unwrap();
        if session.is_none() {
            break get(&url, &format!("/api/sessions/{id}")).await.json();
        }
        assert!(started.elapsed() < Duration::from_secs(10), "never stopped");
    };
    let duration_s = session["duration_s"].as_f64().unwrap();
    assert!(
        (1.5..3.0).contains(&duration_s),
        "stopped after {duration_s} s for a 1.5 s limit"
    );
    assert_eq!(session["stop"]["kind"], "longest_session", "{session}");
    assert!(session["stop"]["message"]
        .as_str()
        .unwrap()
        .contains("longest session allowed"));
    // A stop the lab asks for says so.
    let id = start(&url).await.unwrap();
    let stopped = post_json(&url, &format!("/api/sessions/{id}/stop"), &[], &json!({})).await;
    assert_eq!(stopped.json()["stop"]["kind"], "requested");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_library_and_an_unfinished_assessment_lose_no_recording() {
    let dir = temp_dir("lost-library");
    let data = dir.join("data");
    let data_arg = data.to_str().unwrap();
    let args = ["--simulate", "--data-dir", data_arg];

    // A session recorded, stopped and assessed.
    let bridge = Bridge::serve(&args);
    let id = start(&bridge.url).await.unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let stopped = post_json(
        &bridge.url,
        &format!("/api/sessions/{id}/stop"),
        &[],
        &json!({}),
    )
    .await
    .json();
    let samples = stopped["summary"]["samples"].as_u64().unwrap();
    assert!(samples > 1000, "{stopped}");
    let assessment = get(&bridge.url, &format!("/api/sessions/{id}/assessment")).await;
    assert_eq!(assessment.status, 200, "{}", assessment.text());
    assert!(bridge.terminate());

    // The bridge dies computing it (as a kill -9 or an OOM kill mid-computation leaves the
    // library): its result gone, its mark left.
    {
        let db = rusqlite::Connection::open(data.join("laptrace.sqlite")).unwrap();
        db.execute("DELETE FROM assessments WHERE session_id = ?1", [&id])
            .unwrap();
        db.execute(
            "INSERT INTO assessing (session_id, started_at_us) VALUES (?1, 1)",
            [&id],
        )
        .unwrap();
    }
    let bridge = Bridge::serve(&args);
    let assessment = get(&bridge.url, &format!("/api/sessions/{id}/assessment")).await;
    let text = assessment.text();
    assert!(
        text.contains("did not finish") && text.contains("not tried again"),
        "the failure is stored with a sentence, not retried: {text}"
    );
    assert!(bridge.stderr().contains("did not finish"));
    assert!(bridge.terminate());

    // The library lost altogether: the recording is listed again at start-up.
    let path = data.join(SESSIONS_DIR).join(format!("{id}.ltraw"));
    let file_bytes = std::fs::metadata(&path).unwrap().len();
    for name in [
        "laptrace.sqlite",
        "laptrace.sqlite-wal",
        "laptrace.sqlite-shm",
    ] {
        let _ = std::fs::remove_file(data.join(name));
    }
    let bridge = Bridge::serve(&args);
    let stdout = bridge.stdout();
    assert!(
        stdout.contains(&id) && stdout.contains("without a library row"),
        "{stdout}"
    );
    let list = get(&bridge.url, "/api/sessions").await.json();
    let session = &list[0];
    assert_eq!(session["id"], id.as_str(), "{list}");
    assert_eq!(session["stop"]["kind"], "adopted");
    assert_eq!(session["recovered"], true);
    assert_eq!(session["summary"]["samples"].as_u64(), Some(samples));
    let duration_s = session["duration_s"].as_f64().unwrap();
    assert!(
        (1.0..3.0).contains(&duration_s),
        "its times come from its marks: {duration_s} s"
    );
    assert_eq!(
        std::fs::metadata(&path).unwrap().len(),
        file_bytes,
        "a closed recording is adopted as it is"
    );
    assert!(bridge.terminate());
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_trash_is_emptied_after_its_time_and_at_once_without_one() {
    let dir = temp_dir("trash");
    let relay = Relay::new();
    let (sessions, _) = Sessions::open(&dir, &relay).unwrap();
    let sessions = sessions.with_trash_keep(Duration::from_millis(300));
    let file = |id: &laptrace_bridge::store::ids::SessionId| {
        dir.join(SESSIONS_DIR).join(format!("{id}.ltraw"))
    };
    let a = sessions.start(Default::default()).await.unwrap().id;
    sessions.stop(&a).await.unwrap();
    let b = sessions.start(Default::default()).await.unwrap().id;
    sessions.stop(&b).await.unwrap();
    sessions.delete(&a).await.unwrap();
    assert_eq!(sessions.purge_expired().await.unwrap(), 0, "not yet");
    tokio::time::sleep(Duration::from_millis(400)).await;
    sessions.delete(&b).await.unwrap();
    assert_eq!(
        sessions.purge_expired().await.unwrap(),
        1,
        "only what has been there long enough"
    );
    assert!(!file(&a).exists() && file(&b).exists());
    let trashed: Vec<_> = sessions
        .trashed()
        .await
        .unwrap()
        .into_iter()
        .map(|s| s.id)
        .collect();
    assert_eq!(trashed, std::slice::from_ref(&b));

    // Without a trash (--trash-days 0), a delete is for good at once.
    let sessions = sessions.with_trash_keep(Duration::ZERO);
    let c = sessions.start(Default::default()).await.unwrap().id;
    sessions.stop(&c).await.unwrap();
    sessions.delete(&c).await.unwrap();
    assert!(!file(&c).exists());
    assert!(sessions.trashed().await.unwrap().iter().all(|s| s.id != c));
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_assessor_killed_mid_computation_fails_once_not_at_every_start() {
    let dir = temp_dir("assessor-kill");
    let data = dir.join("data");
    std::fs::create_dir_all(data.join(SESSIONS_DIR)).unwrap();
    // A 5-minute task of the simulator, left in the data dir without a row: adopted at
    // start-up, then assessed by the backlog (seconds of CPU, long enough to be killed in).
    let (bytes, _, _) = common::simulated_recording(SimConfig::default());
    let id = "0123456789abcdef0123456789abcdef";
    std::fs::write(data.join(SESSIONS_DIR).join(format!("{id}.ltraw")), &bytes).unwrap();
    let args = ["--data-dir", data.to_str().unwrap()];
    let bridge = Bridge::serve(&args);
    let marked = |data: &Path| {
        rusqlite::Connection::open(data.join("laptrace.sqlite"))
            .and_then(|db| {
                db.query_row("SELECT count(*) FROM assessing", [], |row| {
                    row.get::<_, i64>(0)
                })
            })
            .unwrap_or(0)
    };
    let deadline = Instant::now() + Duration::from_secs(20);
    while marked(&data) == 0 {
        assert!(Instant::now() < deadline, "the assessment never began");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    bridge.kill9();

    for start in 0..2 {
        let bridge = Bridge::serve(&args);
        let assessment = get(&bridge.url, &format!("/api/sessions/{id}/assessment")).await;
        let text = assessment.text();
        assert!(text.contains("did not finish"), "start {start}: {text}");
        assert_eq!(marked(&data), 0, "no mark left");
        let log = bridge.stderr();
        assert!(
            !log.contains("metrics of"),
            "start {start}: computed again:\n{log}"
        );
        assert!(bridge.terminate());
    }
}
