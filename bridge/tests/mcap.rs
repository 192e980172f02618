//! `laptrace export SESSION --format mcap` read back by the `mcap` package from PyPI
//! (bridge/tests/py/mcap_read.py): every channel, the message counts and the session's time
//! range, on a real recording of `laptrace serve --simulate` (two instruments).

mod common;
mod py;

use std::process::Command;
use std::time::Duration;

use common::{http_get, post_json, stop_session, temp_dir, Bridge};
use serde_json::{json, Value};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_exported_mcap_has_every_channel_count_and_the_sessions_time_range() {
    let python = py::python();
    let dir = temp_dir("mcap");
    let data = dir.join("data");
    let data_arg = data.to_str().unwrap().to_owned();
    let bridge = Bridge::serve(&["--simulate", "--data-dir", &data_arg]);
    // Right away: the recording starts in the simulated instruments' initial rest.
    let created = post_json(
        &bridge.url,
        "/api/sessions",
        &[],
        &json!({"trainee": "mcap", "task": "peg transfer",
                "devices": [{"device_id": 0, "geometry": {"sensor_to_tip_m": 0.40}}]}),
    )
    .await;
    assert_eq!(created.status, 201, "{}", created.text());
    let id = created.json()["id"].as_str().unwrap().to_owned();
    tokio::time::sleep(Duration::from_secs(6)).await;
    let stopped = stop_session(&bridge.url, &id).await;
    assert_eq!(stopped.status, 200, "{}", stopped.text());
    let session = stopped.json();
    // The assessment, so that the export has metrics to carry.
    let (status, metrics) =
        http_get(&bridge.url, &format!("/api/sessions/{id}/metrics.json")).await;
    let has_metrics = status == 200;
    eprintln!("metrics.json: {status}");
    drop(bridge);

    let out = dir.join("session.mcap");
    let export = Command::new(env!("CARGO_BIN_EXE_laptrace"))
        .args([
            "export",
            &id,
            "--format",
            "mcap",
            "--data-dir",
            &data_arg,
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        export.status.success(),
        "{}",
        String::from_utf8_lossy(&export.stderr)
    );
    let read = Command::new(python)
        .arg(py::script("mcap_read.py"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        read.status.success(),
        "mcap reader failed:\n{}",
        String::from_utf8_lossy(&read.stderr)
    );
    let r: Value = serde_json::from_slice(&read.stdout).unwrap();
    let topics = r["topics"].as_object().unwrap();
    let mut expected: Vec<String> = ["Left", "Right"]
        .iter()
        .flat_map(|n| ["imu", "tip", "shaft", "depth"].map(|c| format!("/{n}/{c}")))
        .collect();
    expected.push("/tf".to_owned());
    if has_metrics {
        expected.push("/metrics".to_owned());
    }
    expected.sort();
    let mut found: Vec<String> = topics.keys().cloned().collect();
    found.sort();
    assert_eq!(found, expected, "{metrics}");
    for (topic, schema) in [
        ("/Left/imu", "laptrace.ImuSample"),
        ("/Left/tip", "foxglove.PoseInFrame"),
        ("/Right/shaft", "foxglove.PoseInFrame"),
        ("/tf", "foxglove.FrameTransform"),
    ] {
        assert_eq!(topics[topic]["schema"], schema, "{topic}");
        assert_eq!(topics[topic]["encoding"], "jsonschema");
        assert_eq!(topics[topic]["message_encoding"], "json");
    }

    // Every sample of the session is an IMU message.
    let count = |t: &str| topics[t]["count"].as_u64().unwrap();
    let samples = session["summary"]["samples"].as_u64().unwrap();
    assert_eq!(count("/Left/imu") + count("/Right/imu"), samples);
    assert!(count("/Left/imu").abs_diff(count("/Right/imu")) <= 1);
    // Poses at 100 Hz from the first tracked sample (the initial rest found, ~1 s in).
    let duration_s = samples as f64 / 2.0 / 1000.0;
    for n in ["Left", "Right"] {
        let poses = count(&format!("/{n}/tip"));
        assert_eq!(poses, count(&format!("/{n}/shaft")));
        assert_eq!(poses, count(&format!("/{n}/depth")));
        assert!(
            poses as f64 > (duration_s - 2.0) * 100.0 && poses as f64 <= duration_s * 100.0 + 1.0,
            "{n}: {poses} poses in {duration_s} s"
        );
    }
    assert_eq!(count("/tf"), 2 * (count("/Left/tip") + count("/Right/tip")));
    if has_metrics {
        assert_eq!(count("/metrics"), 1);
    }
    let total: u64 = topics.values().map(|t| t["count"].as_u64().unwrap()).sum();
    assert_eq!(r["statistics"]["message_count"].as_u64().unwrap(), total);

    // The time range is the session's: it starts at the recording's start and lasts as
    // long as the samples (device clock).
    let started_ns = session["started_at_us"].as_u64().unwrap() * 1000;
    let ended_ns = session["ended_at_us"].as_u64().unwrap() * 1000;
    let imu_start = topics["/Left/imu"]["start_ns"].as_u64().unwrap();
    let imu_end = topics["/Left/imu"]["end_ns"].as_u64().unwrap();
    let start = r["statistics"]["message_start_time"].as_u64().unwrap();
    let end = r["statistics"]["message_end_time"].as_u64().unwrap();
    assert_eq!(
        start,
        imu_start.min(topics["/Right/imu"]["start_ns"].as_u64().unwrap())
    );
    assert!(
        start.abs_diff(started_ns) < 50_000_000,
        "starts {} ms from the session",
        (start as f64 - started_ns as f64) / 1e6
    );
    let span_s = (imu_end - imu_start) as f64 / 1e9;
    assert!(
        (span_s - (duration_s - 0.001)).abs() < 0.002,
        "IMU spans {span_s} s of {duration_s}"
    );
    assert!(
        end <= ended_ns + 100_000_000,
        "ends {} ms after the session",
        (end as f64 - ended_ns as f64) / 1e6
    );
    let meta = &r["metadata"]["laptrace.session"];
    assert_eq!(meta["id"], id.as_str());
    assert_eq!(meta["trainee"], "mcap");
    eprintln!(
        "MCAP: {} messages on {} channels, {:.2} s, {} bytes",
        total,
        topics.len(),
        (end - start) as f64 / 1e9,
        std::fs::metadata(&out).unwrap().len()
    );
    let _ = std::fs::remove_dir_all(&dir);
}
