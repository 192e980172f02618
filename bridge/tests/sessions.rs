//! Sessions end to end: a real SQLite file in a temp dir, a real server on loopback, real
//! HTTP and WebSocket clients, and the real binary for `kill -9` and the lab token.

mod common;

use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use common::{
    connect_ws, create_share, get, http, http_get, laptrace, on_terminal_for, post_json,
    read_until, status_of, stop_session, temp_dir, Bridge, HttpResponse, Received,
};
use laptrace_bridge::{app, AppState, Relay, Sessions};
use laptrace_core::protocol::{encode, Event, MarkKind, Message};
use laptrace_core::sim::{SimConfig, Simulator};
use serde_json::{json, Value};
use tokio::net::TcpListener;

const CSV_HEADER: &str = "device,time_s,acc_x_m_s2,acc_y_m_s2,acc_z_m_s2,gyr_x_rad_s,gyr_y_rad_s,gyr_z_rad_s,quat_w,quat_x,quat_y,quat_z,pos_x_mm,pos_y_mm,pos_z_mm";

async fn serve(state: AppState) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app(state)).await });
    format!("http://{addr}/")
}

fn now_us() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap()
        .as_micros() as u64
}

/// Decodes a recording: every event, and the marks' kinds in order.
fn decode(raw: &[u8]) -> (Received, Vec<MarkKind>) {
    let mut received = Received::default();
    received.push(raw);
    let marks = received
        .events
        .iter()
        .filter_map(|e| match e {
            Event::Message(Message::Mark(m)) => Some(m.kind),
            _ => None,
        })
        .collect();
    (received, marks)
}

fn assert_contiguous(seqs: &[u16]) {
    for pair in seqs.windows(2) {
        assert_eq!(pair[1], pair[0].wrapping_add(1), "sequence jumps");
    }
}

/// Checks a CSV export the way a user's tools read it: python3's csv module, and pandas
/// when it is installed. Returns the number of data rows.
fn check_csv_with_python(csv: &[u8], dir: &Path) -> usize {
    assert!(csv.starts_with(b"device,time_s,"), "no BOM, header first");
    assert!(!csv.contains(&b'\r'), "\\n line ends only");
    let path = dir.join("export.csv");
    std::fs::write(&path, csv).unwrap();
    let script = r#"
import csv, sys
expected = sys.argv[2].split(",")
with open(sys.argv[1], newline="") as f:
    rows = list(csv.reader(f))
assert rows[0] == expected, rows[0]
for row in rows[1:]:
    assert len(row) == len(expected), row
    [float(x) for x in row]
n = len(rows) - 1
try:
    import pandas
    frame = pandas.read_csv(sys.argv[1])
    assert list(frame.columns) == expected
    assert len(frame) == n
    assert all(str(t) in ("int64", "float64") for t in frame.dtypes), frame.dtypes
    print("pandas", n)
except ImportError:
    print("csv", n)
"#;
    let output = Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(&path)
        .arg(CSV_HEADER)
        .output()
        .expect("the CSV test needs python3 (apt-get install python3)");
    assert!(
        output.status.success(),
        "python could not read the CSV: {}",
        String::from_utf8_lossy(&output.stderr)
    );
    let answer = String::from_utf8_lossy(&output.stdout);
    eprintln!("CSV read by python3 ({})", answer.trim());
    answer.split_whitespace().nth(1).unwrap().parse().unwrap()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn record_list_export_share_revoke_delete() {
    const SAMPLES: usize = 3000;
    let dir = temp_dir("api");
    let relay = Relay::new();
    let (sessions, recovered) = Sessions::open(&dir, &relay).unwrap();
    assert!(recovered.is_empty());
    let url = serve(AppState::new(relay.clone()).with_sessions(Arc::new(sessions))).await;

    let mut sim = Simulator::new(SimConfig::default());
    let mut feed = relay.add_source("test");
    let mut info = Vec::new();
    encode(&Message::Info(sim.info()), &mut info);
    feed.push(&info); // before the session: the recording starts with it anyway

    let body = json!({
        "trainee": "Ann O'Neil", "task": "peg transfer", "notes": "left-handed", "expert": false,
        "devices": [{"device_id": 0, "instrument": "grasper", "hand": "right", "mode": "free",
                     "geometry": {"shaft_axis": "-y", "sensor_to_tip_m": 0.36}}]
    });
    let created = post_json(&url, "/api/sessions", &[], &body).await;
    assert_eq!(created.status, 201, "{}", created.text());
    let session = created.json();
    let id = session["id"].as_str().unwrap().to_owned();
    assert_eq!(id.len(), 32);
    assert_eq!(session["ended_at_us"], Value::Null);
    assert_eq!(
        session["devices"][0],
        json!({"device_id": 0, "instrument": "grasper", "hand": "right", "mode": "free",
               "geometry": {"shaft_axis": "-y", "sensor_to_tip_m": 0.36}}),
        "the set-up comes back as it was sent"
    );
    let again = post_json(&url, "/api/sessions", &[], &json!({})).await;
    assert_eq!(again.status, 409, "{}", again.text());
    assert!(again.json()["error"].as_str().unwrap().contains("stop it"));
    let (status, current) = http_get(&url, "/api/sessions/current").await;
    assert_eq!(status, 200);
    assert_eq!(serde_json::from_str::<Value>(&current).unwrap()["id"], id);

    let mut frames = Vec::new();
    for i in 0..SAMPLES {
        encode(&Message::Sample(sim.next_sample()), &mut frames);
        if i % 10 == 9 {
            feed.push(&frames);
            frames.clear();
        }
    }
    // An open session's raw_bytes grow as the recorder writes (it runs behind on its own thread).
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    loop {
        let (_, current) = http_get(&url, "/api/sessions/current").await;
        let written = serde_json::from_str::<Value>(&current).unwrap()["raw_bytes"]
            .as_u64()
            .unwrap();
        if written >= SAMPLES as u64 * 25 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "raw_bytes of the open session: {written}"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let delete_open = http(&url, "DELETE", &format!("/api/sessions/{id}"), &[], &[]).await;
    assert_eq!(delete_open.status, 409, "{}", delete_open.text());

    let stopped = stop_session(&url, &id).await;
    assert_eq!(stopped.status, 200, "{}", stopped.text());
    let stopped = stopped.json();
    assert_eq!(stopped["summary"]["samples"], SAMPLES);
    assert_eq!(stopped["summary"]["frames_dropped"], 0);
    assert_eq!(stopped["summary"]["devices"], 1);
    assert!(stopped["ended_at_us"].as_i64().unwrap() >= stopped["started_at_us"].as_i64().unwrap());
    assert_eq!(stopped["recovered"], false);
    let (_, current) = http_get(&url, "/api/sessions/current").await;
    assert_eq!(current, "null");

    // The raw stream: marks around Info and every sample, nothing lost or torn.
    let raw = get(&url, &format!("/api/sessions/{id}/raw")).await;
    assert_eq!(raw.status, 200);
    assert_eq!(raw.header("content-type"), Some("application/octet-stream"));
    assert_eq!(
        raw.body.len() as u64,
        stopped["raw_bytes"].as_u64().unwrap()
    );
    let (received, marks) = decode(&raw.body);
    assert_eq!(
        marks,
        [MarkKind::RecordingStarted, MarkKind::RecordingStopped]
    );
    assert!(matches!(
        received.events[1],
        Event::Message(Message::Info(_))
    ));
    let seqs = received.seqs(0);
    assert_eq!(seqs.len(), SAMPLES);
    assert_contiguous(&seqs);
    received.assert_intact();

    // Exports.
    let csv = get(&url, &format!("/api/sessions/{id}/export.csv")).await;
    assert_eq!(csv.status, 200);
    assert_eq!(csv.header("content-type"), Some("text/csv; charset=utf-8"));
    assert!(csv
        .header("content-disposition")
        .unwrap()
        .contains(&format!("laptrace-{id}.csv")));
    assert_eq!(check_csv_with_python(&csv.body, &dir), SAMPLES);
    let exported = get(&url, &format!("/api/sessions/{id}/export.json")).await;
    assert_eq!(exported.status, 200);
    let exported = exported.json();
    assert_eq!(exported["summary"], stopped["summary"]);
    assert_eq!(exported["session"]["notes"], "left-handed");
    assert_eq!(exported["device_info"][0]["sample_rate_hz"], 1000);

    // The list: filters and sorting.
    let list = |query: &'static str| {
        let url = url.clone();
        async move {
            let r = get(&url, &format!("/api/sessions{query}")).await;
            (r.status, r.json())
        }
    };
    assert_eq!(list("").await.1.as_array().unwrap().len(), 1);
    assert_eq!(list("?trainee=o%27neil").await.1[0]["id"], id);
    assert_eq!(
        list("?task=Peg%20Transfer")
            .await
            .1
            .as_array()
            .unwrap()
            .len(),
        1
    );
    assert_eq!(list("?task=suturing").await.1.as_array().unwrap().len(), 0);
    assert_eq!(
        list("?from=2999-01-01").await.1.as_array().unwrap().len(),
        0
    );
    assert_eq!(list("?to=1999-12-31").await.1.as_array().unwrap().len(), 0);
    assert_eq!(
        list("?from=2000-01-01&sort=duration&order=asc")
            .await
            .1
            .as_array()
            .unwrap()
            .len(),
        1
    );
    let (status, error) = list("?sort=bogus").await;
    assert_eq!(status, 400);
    assert!(
        error["error"].as_str().unwrap().contains("started_at"),
        "{error}"
    );
    assert_eq!(list("?from=tomorrow").await.0, 400);

    // Share, open without notes, revoke: 404 from then on.
    let share = create_share(&url, &id).await;
    assert_eq!(share.status, 201, "{}", share.text());
    let share = share.json();
    let token = share["token"].as_str().unwrap().to_owned();
    assert_eq!(token.len(), 43);
    assert_eq!(share["url"], format!("/s/{token}"));
    let shared = get(&url, &format!("/api/shared/{token}")).await;
    assert_eq!(shared.status, 200);
    let shared = shared.json();
    assert_eq!(shared["trainee"], "Ann O'Neil");
    assert_eq!(
        shared.get("notes"),
        None,
        "a share link leaves the notes out"
    );
    let shared_raw = get(&url, &format!("/api/shared/{token}/raw")).await;
    assert_eq!(shared_raw.body, raw.body);
    let (status, page) = http_get(&url, &format!("/s/{token}")).await;
    assert_eq!(status, 200);
    assert!(page.contains("<html"));
    // The list shows the link's number and first characters, never its token again.
    let listed = get(&url, &format!("/api/sessions/{id}/shares")).await;
    assert_eq!(listed.json()[0]["prefix"], token[..6]);
    assert_eq!(listed.json()[0]["id"], share["id"]);
    assert!(!listed.text().contains(&token), "{}", listed.text());
    let revoked = http(&url, "DELETE", &format!("/api/shares/{token}"), &[], &[]).await;
    assert_eq!(revoked.status, 204);
    for path in [
        format!("/api/shared/{token}"),
        format!("/api/shared/{token}/raw"),
    ] {
        assert_eq!(get(&url, &path).await.status, 404, "{path}");
    }
    let twice = http(&url, "DELETE", &format!("/api/shares/{token}"), &[], &[]).await;
    assert_eq!(twice.status, 404);

    // Delete: to the trash, out of the list and its share links; restorable; then for good.
    let share = create_share(&url, &id).await;
    let token = share.json()["token"].as_str().unwrap().to_owned();
    let deleted = http(&url, "DELETE", &format!("/api/sessions/{id}"), &[], &[]).await;
    assert_eq!(deleted.status, 204, "{}", deleted.text());
    assert_eq!(
        status_of(&url, "GET", &format!("/api/sessions/{id}")).await,
        404
    );
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{token}")).await,
        404
    );
    let listed = get(&url, "/api/sessions").await.json();
    assert_eq!(listed, json!([]), "a deleted session leaves the list");
    let file = dir.join("sessions").join(format!("{id}.ltraw"));
    assert!(file.exists(), "the trash keeps the recording");
    let trash = get(&url, "/api/trash").await.json();
    assert_eq!(trash["keep_days"], 30.0);
    assert_eq!(trash["sessions"][0]["id"], id.as_str());
    assert_eq!(trash["sessions"][0]["trainee"], "Ann O'Neil");
    let deleted_at = trash["sessions"][0]["deleted_at_us"].as_i64().unwrap();
    assert_eq!(
        trash["sessions"][0]["purge_at_us"].as_i64().unwrap() - deleted_at,
        30 * 86_400 * 1_000_000
    );
    let restored = http(&url, "POST", &format!("/api/trash/{id}/restore"), &[], &[]).await;
    assert_eq!(restored.status, 200, "{}", restored.text());
    assert_eq!(restored.json()["summary"]["samples"], SAMPLES);
    assert!(restored.json().get("deleted_at_us").is_none());
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{token}")).await,
        200,
        "restored as it was, its share link with it"
    );
    let again = http(&url, "POST", &format!("/api/trash/{id}/restore"), &[], &[]).await;
    assert_eq!(again.status, 404, "not in the trash any more");
    let deleted = http(&url, "DELETE", &format!("/api/sessions/{id}"), &[], &[]).await;
    assert_eq!(deleted.status, 204, "{}", deleted.text());
    let purged = http(&url, "DELETE", &format!("/api/trash/{id}"), &[], &[]).await;
    assert_eq!(purged.status, 204, "{}", purged.text());
    assert!(!file.exists());
    let trash = get(&url, "/api/trash").await.json();
    assert_eq!(trash["sessions"], json!([]));
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{token}")).await,
        404
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn traversal_oversized_malformed_and_cross_site_requests_are_refused() {
    let dir = temp_dir("refuse");
    std::fs::write(dir.join("secret"), "secret").unwrap();
    let relay = Relay::new();
    let (sessions, _) = Sessions::open(&dir.join("data"), &relay).unwrap();
    let url = serve(AppState::new(relay).with_sessions(Arc::new(sessions))).await;

    for path in [
        "/api/sessions/..%2F..%2Fetc/raw",
        "/api/sessions/..%2F..%2Fsecret",
        "/api/sessions/../../secret",
        "/api/sessions/%2E%2E/raw",
        "/api/sessions/0123456789abcdef0123456789abcdeF/raw",
        "/api/shared/..%2F..%2F..%2Fetc%2Fpasswd/raw",
        "/pkg/../Cargo.toml",
        "/pkg/..%2F..%2FCargo.toml",
        "/pkg/%2e%2e/%2e%2e/bridge/Cargo.toml",
    ] {
        let r = get(&url, path).await;
        assert_eq!(r.status, 404, "{path}: {}", r.text());
        assert!(
            !r.text().contains("[package]") && !r.text().contains("secret\n"),
            "{path}"
        );
    }
    for (method, path) in [
        ("POST", "/api/sessions/..%2F..%2Fetc/stop"),
        ("DELETE", "/api/sessions/..%2F..%2Fdata"),
        ("DELETE", "/api/shares/..%2F..%2Fdata%2Flaptrace.sqlite"),
    ] {
        assert_eq!(
            http(&url, method, path, &[], &[]).await.status,
            404,
            "{path}"
        );
    }
    assert!(dir.join("data").join("laptrace.sqlite").exists());

    // Over 64 KiB: refused whether or not the handler reads a body.
    let big = json!({ "notes": "x".repeat(70 * 1024) });
    let r = post_json(&url, "/api/sessions", &[], &big).await;
    assert_eq!(r.status, 413, "{}", r.text());
    assert!(r.json()["error"].as_str().unwrap().contains("64 KiB"));
    let r = http(
        &url,
        "POST",
        "/api/sessions/0123456789abcdef0123456789abcdef/stop",
        &[],
        &vec![b' '; 65 * 1024],
    )
    .await;
    assert_eq!(r.status, 413);
    let (status, _) = http_get(&url, "/api/sessions/current").await;
    assert_eq!(status, 200, "nothing was started");

    // Malformed or mistyped bodies: 400 with advice, nothing started.
    let r = http(
        &url,
        "POST",
        "/api/sessions",
        &[("Content-Type", "application/json")],
        b"{not json",
    )
    .await;
    assert_eq!(r.status, 400);
    assert!(r.json()["error"].as_str().unwrap().contains("send JSON"));
    let r = post_json(&url, "/api/sessions", &[], &json!({"expert": "yes"})).await;
    assert_eq!(r.status, 400, "{}", r.text());
    let r = post_json(
        &url,
        "/api/sessions",
        &[],
        &json!({"trainee": "x".repeat(201)}),
    )
    .await;
    assert_eq!(r.status, 400, "{}", r.text());
    let r = post_json(
        &url,
        "/api/sessions",
        &[],
        &json!({"devices": [{"device_id": 0}, {"device_id": 0}]}),
    )
    .await;
    assert_eq!(r.status, 400, "{}", r.text());
    let r = http(&url, "POST", "/api/sessions", &[], b"{}").await;
    assert_eq!(
        r.status,
        400,
        "a body without Content-Type: application/json: {}",
        r.text()
    );

    // A page of another site cannot start a recording here; this page's own origin can.
    let r = post_json(
        &url,
        "/api/sessions",
        &[("Origin", "http://evil.example")],
        &json!({}),
    )
    .await;
    assert_eq!(r.status, 403, "{}", r.text());
    let origin = url.trim_end_matches('/').to_owned();
    let r = post_json(&url, "/api/sessions", &[("Origin", &origin)], &json!({})).await;
    assert_eq!(r.status, 201, "{}", r.text());
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test]
async fn without_a_data_dir_the_api_says_how_to_record() {
    let url = serve(AppState::new(Relay::new())).await;
    for (method, path) in [
        ("GET", "/api/sessions"),
        ("POST", "/api/sessions"),
        ("GET", "/api/sessions/current"),
    ] {
        let r = http(
            &url,
            method,
            path,
            &[("Content-Type", "application/json")],
            b"{}",
        )
        .await;
        assert_eq!(r.status, 503, "{path}");
        assert!(r.json()["error"].as_str().unwrap().contains("--data-dir"));
    }
}

/// Device time of the last sample, mapped to host time through the RecordingStarted mark
/// and the first sample after it (the simulator streams in real time).
fn last_sample_host_time_us(received: &Received) -> u64 {
    let mut start_us = None;
    let mut first_t_us = None;
    let mut last_t_us = None;
    for event in &received.events {
        match event {
            Event::Message(Message::Mark(m)) if m.kind == MarkKind::RecordingStarted => {
                start_us = Some(m.host_time_us);
            }
            Event::Message(Message::Sample(s)) => {
                first_t_us.get_or_insert(s.t_us);
                last_t_us = Some(s.t_us);
            }
            _ => {}
        }
    }
    let span_us = last_t_us.unwrap().wrapping_sub(first_t_us.unwrap());
    start_us.unwrap() + u64::from(span_us)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_mid_session_then_restart_recovers_it() {
    let dir = temp_dir("kill9");
    let data = dir.join("data");
    let data_arg = data.to_str().unwrap();
    let bridge = Bridge::serve(&["--simulate", "--data-dir", data_arg]);
    let created = post_json(
        &bridge.url,
        "/api/sessions",
        &[],
        &json!({"trainee": "crash test", "task": "peg transfer"}),
    )
    .await;
    assert_eq!(created.status, 201, "{}", created.text());
    let id = created.json()["id"].as_str().unwrap().to_owned();

    // Live view meanwhile: the recording must not disturb it.
    let mut ws = connect_ws(&bridge.url).await;
    let mut live = Received::default();
    read_until(&mut ws, &mut live, Duration::from_millis(1300), |_| false).await;
    assert!(
        live.samples > 1000,
        "live view got {} samples",
        live.samples
    );
    let killed_at_us = now_us();
    bridge.kill9();

    let bridge = Bridge::serve(&["--simulate", "--data-dir", data_arg]);
    let stdout = bridge.stdout();
    assert!(stdout.contains("Recovered 1 session left open"), "{stdout}");
    assert!(
        stdout.contains(&id) && stdout.contains("closed at its last intact frame"),
        "{stdout}"
    );
    let list = get(&bridge.url, "/api/sessions").await.json();
    let session = &list[0];
    assert_eq!(session["id"], id);
    assert_eq!(session["recovered"], true);
    assert_eq!(session["trainee"], "crash test");
    let ended = session["ended_at_us"].as_u64().expect("recovery closed it");
    assert!(
        ended <= killed_at_us + 50_000,
        "ended {ended} after the kill {killed_at_us}"
    );
    let (_, current) = http_get(&bridge.url, "/api/sessions/current").await;
    assert_eq!(current, "null");
    // The library came through the kill whole.
    let check: String = rusqlite::Connection::open(data.join("laptrace.sqlite"))
        .unwrap()
        .query_row("PRAGMA integrity_check", [], |row| row.get(0))
        .unwrap();
    assert_eq!(check, "ok");
    // On loopback, a request for another host name (DNS rebinding) is refused.
    let rebound = http(
        &bridge.url,
        "GET",
        "/api/sessions",
        &[("Host", "evil.example:8080")],
        &[],
    )
    .await;
    assert_eq!(rebound.status, 421, "{}", rebound.text());

    // Intact up to the end: no CRC error, no torn frame, no gap, every sample in order.
    let raw = get(&bridge.url, &format!("/api/sessions/{id}/raw")).await;
    let (received, marks) = decode(&raw.body);
    received.assert_intact();
    assert_eq!(
        marks,
        [MarkKind::RecordingStarted, MarkKind::RecordingStopped]
    );
    // `--simulate` streams two instruments, devices 0 and 1.
    let (seqs, seqs_right) = (received.seqs(0), received.seqs(1));
    assert_contiguous(&seqs);
    assert_contiguous(&seqs_right);
    assert!(seqs.len().abs_diff(seqs_right.len()) <= 1);
    let samples = seqs.len() + seqs_right.len();
    assert_eq!(
        session["summary"]["samples"].as_u64().unwrap(),
        samples as u64
    );
    assert!(seqs.len() > 1000, "{} samples recorded", seqs.len());
    let loss_ms = (killed_at_us as f64 - last_sample_host_time_us(&received) as f64) / 1000.0;
    eprintln!(
        "kill -9 data loss: {loss_ms:.1} ms (last recorded sample vs. the kill; {} samples kept, fdatasync every 200 ms)",
        samples
    );
    assert!(loss_ms < 250.0, "lost {loss_ms} ms");

    // The recovered session replays and exports like any other; and from the command line.
    let csv = get(&bridge.url, &format!("/api/sessions/{id}/export.csv")).await;
    assert_eq!(check_csv_with_python(&csv.body, &dir), samples);
    let out = dir.join("cli.csv");
    let out_arg = out.to_str().unwrap();
    let export = |session: &str, format: &str, out: Option<&str>| {
        let mut args = vec![
            "export",
            session,
            "--format",
            format,
            "--data-dir",
            data_arg,
        ];
        args.extend(out.map(|o| ["--out", o]).into_iter().flatten());
        laptrace(&args)
    };
    let cli = export(&id[..8], "csv", Some(out_arg));
    assert!(
        cli.status.success(),
        "{}",
        String::from_utf8_lossy(&cli.stderr)
    );
    assert_eq!(std::fs::read(&out).unwrap(), csv.body);
    let json_out = export(&id, "json", None);
    let exported: Value = serde_json::from_slice(&json_out.stdout).unwrap();
    assert_eq!(exported["session"]["recovered"], true);
    let raw_out = export(&id, "raw", None);
    assert_eq!(raw_out.stdout, raw.body);
    let missing = export("ffffffff", "raw", None);
    assert!(!missing.status.success());
    assert!(String::from_utf8_lossy(&missing.stderr).contains("no session \"ffffffff\""));
    // A failed export onto an existing --out leaves it as it was, and no temporary file.
    let failed = export("ffffffff", "csv", Some(out_arg));
    assert!(!failed.status.success());
    assert_eq!(std::fs::read(&out).unwrap(), csv.body);
    assert!(!dir.join("cli.csv.tmp").exists());

    // A clean stop (SIGTERM) closes an open session as stopped, not as recovered.
    let created = post_json(&bridge.url, "/api/sessions", &[], &json!({})).await;
    let second = created.json()["id"].as_str().unwrap().to_owned();
    tokio::time::sleep(Duration::from_millis(300)).await;
    assert!(bridge.terminate(), "exit status of a SIGTERM");
    let bridge = Bridge::serve(&["--data-dir", data_arg]);
    assert!(
        !bridge.stdout().contains("Recovered"),
        "{}",
        bridge.stdout()
    );
    let s = get(&bridge.url, &format!("/api/sessions/{second}"))
        .await
        .json();
    assert_eq!(s["recovered"], false);
    assert!(s["summary"]["samples"].as_u64().unwrap() > 100);
    let _ = std::fs::remove_dir_all(&dir);
}

fn bearer(token: &str) -> String {
    format!("Bearer {token}")
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_lab_token_is_needed_beyond_loopback() {
    let dir = temp_dir("token");
    let data = dir.join("data");
    let data_arg = data.to_str().unwrap();
    // 0.0.0.0 is beyond loopback; the test still only talks to 127.0.0.1.
    let bridge = Bridge::serve_on("0.0.0.0:0", &["--data-dir", data_arg]);
    // Standard output is a pipe here, as under a service manager: the line names the file
    // and keeps the token out of what a journal would keep.
    let stdout = bridge.stdout_with("Lab token");
    let token = std::fs::read_to_string(data.join("lab-token"))
        .unwrap()
        .trim()
        .to_owned();
    assert_eq!(token.len(), 43);
    let line = stdout
        .lines()
        .find(|l| l.starts_with("Lab token"))
        .unwrap_or_else(|| panic!("no token line in {stdout}"));
    assert!(
        line.contains(&data.join("lab-token").display().to_string()) && line.contains("/login"),
        "{line}"
    );
    assert!(!stdout.contains(&token), "the token was printed: {stdout}");
    assert!(!bridge.stderr().contains(&token), "the token was logged");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(data.join("lab-token"))
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
    }
    let health = get(&bridge.url, "/api/health").await.json();
    assert_eq!(health["writes_need_token"], true);

    let url = bridge.url.clone();
    let refused = |r: HttpResponse| {
        assert_eq!(r.status, 401, "{}", r.text());
        assert!(r.json()["error"].as_str().unwrap().contains("lab token"));
    };
    refused(post_json(&url, "/api/sessions", &[], &json!({})).await);
    refused(
        post_json(
            &url,
            "/api/sessions",
            &[("Authorization", "Bearer wrong")],
            &json!({}),
        )
        .await,
    );
    let wrong_same_length = bearer(&"A".repeat(43));
    refused(
        post_json(
            &url,
            "/api/sessions",
            &[("Authorization", &wrong_same_length)],
            &json!({}),
        )
        .await,
    );
    let auth = bearer(&token);
    let created = post_json(
        &url,
        "/api/sessions",
        &[("Authorization", &auth)],
        &json!({"trainee": "t"}),
    )
    .await;
    assert_eq!(created.status, 201, "{}", created.text());
    let id = created.json()["id"].as_str().unwrap().to_owned();
    refused(stop_session(&url, &id).await);
    let stopped = http(
        &url,
        "POST",
        &format!("/api/sessions/{id}/stop"),
        &[("Authorization", &auth)],
        &[],
    )
    .await;
    assert_eq!(stopped.status, 200);
    refused(create_share(&url, &id).await);
    let share = http(
        &url,
        "POST",
        &format!("/api/sessions/{id}/shares"),
        &[("Authorization", &auth)],
        &[],
    )
    .await;
    assert_eq!(share.status, 201);
    let share_token = share.json()["token"].as_str().unwrap().to_owned();
    refused(http(&url, "DELETE", &format!("/api/sessions/{id}"), &[], &[]).await);
    refused(
        http(
            &url,
            "DELETE",
            &format!("/api/shares/{share_token}"),
            &[],
            &[],
        )
        .await,
    );

    // Reading the lab's data needs it too; a share link is its own capability.
    for path in [
        "/api/sessions".to_owned(),
        format!("/api/sessions/{id}"),
        format!("/api/sessions/{id}/shares"),
        "/ws".to_owned(),
    ] {
        refused(get(&url, &path).await);
    }
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{share_token}")).await,
        200
    );
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{share_token}/raw")).await,
        200
    );
    assert_eq!(
        status_of(&url, "GET", &format!("/s/{share_token}")).await,
        200
    );
    let revoked = http(
        &url,
        "DELETE",
        &format!("/api/shares/{share_token}"),
        &[("Authorization", &auth)],
        &[],
    )
    .await;
    assert_eq!(revoked.status, 204);
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{share_token}")).await,
        404
    );
    drop(bridge);

    // A restart keeps the token and again only says where it is.
    let bridge = Bridge::serve_on("0.0.0.0:0", &["--data-dir", data_arg]);
    let stdout = bridge.stdout_with("Lab token in");
    assert!(!stdout.contains(&token), "{stdout}");
    let deleted = http(
        &bridge.url,
        "DELETE",
        &format!("/api/sessions/{id}"),
        &[("Authorization", &auth)],
        &[],
    )
    .await;
    assert_eq!(deleted.status, 204);
    drop(bridge);

    // On loopback no token is needed (and none is made for a fresh data dir).
    let fresh = dir.join("fresh");
    let bridge = Bridge::serve(&["--data-dir", fresh.to_str().unwrap()]);
    let created = post_json(&bridge.url, "/api/sessions", &[], &json!({})).await;
    assert_eq!(created.status, 201);
    assert!(!fresh.join("lab-token").exists());
    let _ = std::fs::remove_dir_all(&dir);
}

/// On a terminal (someone starting the bridge by hand) the token is shown once, as a URL,
/// when it is made; the next start names its file instead.
#[test]
fn the_lab_token_is_shown_once_on_a_terminal() {
    let dir = temp_dir("token-terminal");
    let data = dir.join("data");
    let args = [
        "serve",
        "--listen",
        "0.0.0.0:0",
        "--data-dir",
        data.to_str().unwrap(),
    ];
    let shown = |out: std::process::Output| String::from_utf8_lossy(&out.stdout).into_owned();
    let first = shown(on_terminal_for(4, &args));
    let token = std::fs::read_to_string(data.join("lab-token"))
        .unwrap_or_else(|e| panic!("no lab-token ({e}); the terminal showed:\n{first}"))
        .trim()
        .to_owned();
    assert!(first.contains(&format!("/?token={token}")), "{first}");
    assert!(first.contains("shown only this once"), "{first}");
    let again = shown(on_terminal_for(4, &args));
    assert!(!again.contains(&token), "shown twice: {again}");
    assert!(again.contains("Sign in with the lab token in"), "{again}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn laptrace_toml_sets_what_flags_leave_out() {
    let dir = temp_dir("config");
    let data = dir.join("data");
    std::fs::write(
        dir.join("laptrace.toml"),
        "simulate = true\ndata-dir = \"data\"\nlisten = \"127.0.0.1:1\"\n",
    )
    .unwrap();
    let config = dir.join("laptrace.toml");
    // The file's listen address is overridden by the flag (port 0); the rest comes from it.
    let bridge = Bridge::serve(&["--config", config.to_str().unwrap()]);
    let health = get(&bridge.url, "/api/health").await.json();
    assert_eq!(health["sources"][0]["name"], "simulator");
    assert_eq!(health["recording"]["data_dir"], data.display().to_string());
    assert!(data.join("laptrace.sqlite").exists());
    drop(bridge);
    std::fs::write(&config, "simulte = true\n").unwrap();
    let output = Command::new(env!("CARGO_BIN_EXE_laptrace"))
        .args(["serve", "--config", config.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("laptrace.toml") && stderr.contains("simulte"),
        "{stderr}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `POST /api/sessions` with `devices`, answered.
async fn start_with(url: &str, devices: Value) -> HttpResponse {
    post_json(
        url,
        "/api/sessions",
        &[],
        &json!({"trainee": "T", "devices": devices}),
    )
    .await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bad_device_setup_is_refused_with_the_field_and_its_range() {
    let dir = temp_dir("bad-setup");
    let relay = Relay::new();
    let (sessions, _) = Sessions::open(&dir, &relay).unwrap();
    let url = serve(AppState::new(relay).with_sessions(Arc::new(sessions))).await;
    // Each set-up is refused (400) with every one of its words in the error.
    let cases: [(Value, &[&str]); 6] = [
        // Out of range: the device, the field, the value and the range.
        (
            json!([{"device_id": 1, "mode": "instrument",
            "geometry": {"shaft_axis": "x", "sensor_to_tip_m": 400}}]),
            &[
                "device 1",
                "geometry.sensor_to_tip_m = 400 m",
                "0.1-0.7 m (100-700 mm)",
            ],
        ),
        (
            json!([{"device_id": 0, "geometry": {"port_m": [0.0, 0.9, 0.0]}}]),
            &["geometry.port_m", "±0.5 m"],
        ),
        // Not of its type: serde's words with the path to the field.
        (
            json!([{"device_id": 0, "mode": "trocar"}]),
            &["devices[0].mode", "`instrument`"],
        ),
        (
            json!([{"device_id": 0, "geometry": {"shaft_axis": "w"}}]),
            &["x, -x, y, -y, z, -z"],
        ),
        (
            json!([{"device_id": 0, "geometry": {"sensor_to_tip_mm": 400}}]),
            &["sensor_to_tip_mm", "sensor_to_tip_m`"],
        ),
        (
            json!([{"device_id": 0, "geometry": {"sensor_to_tip_m": "0.4"}}]),
            &[],
        ),
    ];
    for (devices, needles) in cases {
        let r = start_with(&url, devices.clone()).await;
        assert_eq!(r.status, 400, "{devices}: {}", r.text());
        let why = r.json()["error"].as_str().unwrap().to_owned();
        for needle in needles {
            assert!(why.contains(needle), "{devices}: {why}");
        }
    }

    // Nothing was started by any of them; a good one starts.
    let (status, current) = http_get(&url, "/api/sessions/current").await;
    assert_eq!((status, current.trim()), (200, "null"));
    let r = start_with(
        &url,
        json!([{"device_id": 0, "geometry": {"sensor_to_tip_m": 0.7}}]),
    )
    .await;
    assert_eq!(r.status, 201, "{}", r.text());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A session row exactly as the library stored it before the set-up was typed: the page's
/// JSON kept as it came, with `"mode": ""` and `"geometry": null` for what a client left out,
/// the `trocar` alias, fields the bridge does not know, and a length out of today's range.
const OLD_DEVICES_JSON: &str = r#"[{"device_id":0,"instrument":"grasper","hand":"left","mode":"instrument","geometry":{"sensor_to_tip_m":0.4,"shaft_axis":"-y","port_m":[-0.05,0.0,0.0]}},{"device_id":1,"instrument":"","hand":"","mode":"","geometry":null},{"device_id":2,"instrument":"scissors","hand":"right","mode":"trocar","geometry":{"shaft_m":0.36,"shaft_axis":"w","sensor_to_tip_m":9.0,"port_m":[0.1,"x",0]},"colour":"red"},{"device_id":3,"mode":"something new","geometry":{"shaft_m":0.36}},{"instrument":"no id"}]"#;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_old_session_row_still_loads_and_lists() {
    let dir = temp_dir("old-row");
    // The schema as the bridge makes it, then a row written the old way, by hand.
    drop(laptrace_bridge::store::Library::open(&dir).unwrap());
    let conn = rusqlite::Connection::open(dir.join("laptrace.sqlite")).unwrap();
    let id = "0123456789abcdef0123456789abcdef";
    conn.execute(
        "INSERT INTO sessions (id, started_at_us, ended_at_us, trainee, task, notes, expert, devices_json, raw_file, raw_bytes, summary_json, recovered)
         VALUES (?1, 1000000, 61000000, 'Ann', 'peg transfer', 'old', 0, ?2, ?3, 0, NULL, 0)",
        rusqlite::params![id, OLD_DEVICES_JSON, format!("sessions/{id}.ltraw")],
    )
    .unwrap();
    drop(conn);
    std::fs::write(dir.join("sessions").join(format!("{id}.ltraw")), b"").unwrap();

    let relay = Relay::new();
    let (sessions, _) = Sessions::open(&dir, &relay).unwrap();
    let url = serve(AppState::new(relay).with_sessions(Arc::new(sessions))).await;
    let (status, one) = http_get(&url, &format!("/api/sessions/{id}")).await;
    assert_eq!(status, 200, "{one}");
    let one: Value = serde_json::from_str(&one).unwrap();
    assert_eq!(
        one["devices"],
        json!([
            {"device_id": 0, "instrument": "grasper", "hand": "left", "mode": "instrument",
             "geometry": {"shaft_axis": "-y", "sensor_to_tip_m": 0.4, "port_m": [-0.05, 0.0, 0.0]}},
            {"device_id": 1, "instrument": "", "hand": ""},
            // The alias is instrument mode; what has no type is dropped; the length is kept
            // as recorded, and whoever tracks with it says it is out of range.
            {"device_id": 2, "instrument": "scissors", "hand": "right", "mode": "instrument",
             "geometry": {"sensor_to_tip_m": 9.0}},
            {"device_id": 3, "instrument": "", "hand": ""},
        ]),
        "{one}"
    );
    assert_eq!(one["trainee"], "Ann");
    let (status, list) = http_get(&url, "/api/sessions").await;
    assert_eq!(status, 200);
    let list: Value = serde_json::from_str(&list).unwrap();
    assert_eq!(list[0]["devices"], one["devices"]);
    let _ = std::fs::remove_dir_all(&dir);
}
