//! OpenIGTLink with a real, independent client: `laptrace serve --simulate --igtl-port 0`
//! and `pyigtl` from PyPI (bridge/tests/py/igtl_client.py) over real sockets; the poses
//! compared with `GET /ws/poses`.

mod common;
mod py;

use std::process::Command;
use std::time::{Duration, Instant};

use common::{addr_of, http_get, igtl_port, temp_dir, Bridge};
use futures_util::StreamExt;
use glam::{DMat3, DQuat};
use serde_json::Value;
use tokio::net::TcpStream;
use tokio_tungstenite::tungstenite::Message;

const RATE_HZ: f64 = 60.0;

/// Collects `/ws/poses` until `stop` resolves.
async fn collect_poses(url: String, stop: tokio::sync::oneshot::Receiver<()>) -> Vec<Value> {
    let addr = addr_of(&url);
    let stream = TcpStream::connect(&addr).await.unwrap();
    let (mut ws, _) = tokio_tungstenite::client_async(format!("ws://{addr}/ws/poses"), stream)
        .await
        .unwrap();
    let mut poses = Vec::new();
    let mut stop = stop;
    loop {
        tokio::select! {
            _ = &mut stop => return poses,
            m = ws.next() => match m {
                Some(Ok(Message::Text(t))) => poses.push(serde_json::from_str(&t).unwrap()),
                Some(Ok(_)) => {}
                other => panic!("/ws/poses ended: {other:?}"),
            },
        }
    }
}

fn vec3(v: &Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|i| a[i].as_f64().unwrap())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pyigtl_gets_every_instrument_at_the_rate_matching_ws_poses() {
    let python = py::python();
    let dir = temp_dir("igtl");
    let bridge = Bridge::serve(&[
        "--simulate",
        "--igtl-port",
        "0",
        "--igtl-rate-hz",
        &RATE_HZ.to_string(),
    ]);
    let port = igtl_port(&bridge);
    let (stop_tx, stop_rx) = tokio::sync::oneshot::channel();
    let ws = tokio::spawn(collect_poses(bridge.url.clone(), stop_rx));
    let out = dir.join("igtl.json");
    let (url, out_arg) = (bridge.url.clone(), out.clone());
    let client = tokio::task::spawn_blocking(move || {
        Command::new(python)
            .arg(py::script("igtl_client.py"))
            .args(["check", &port.to_string(), &url, &RATE_HZ.to_string(), "10"])
            .arg(&out_arg)
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    let _ = stop_tx.send(());
    let poses = ws.await.unwrap();
    assert!(
        client.status.success(),
        "pyigtl client failed:\n{}\n{}\nbridge log:\n{}",
        String::from_utf8_lossy(&client.stdout),
        String::from_utf8_lossy(&client.stderr),
        bridge.stderr()
    );
    eprintln!("pyigtl: {}", String::from_utf8_lossy(&client.stdout).trim());

    // Every TRANSFORM pyigtl got is a pose of /ws/poses: same time, same tip (or IMU),
    // same rotation.
    let result: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let transforms = result["transforms"].as_array().unwrap();
    assert!(
        transforms.len() as f64 > 4.0 * RATE_HZ * 5.0,
        "{}",
        transforms.len()
    );
    let mut worst_mm = 0.0f64;
    let mut worst_rotation = 0.0f64;
    for t in transforms {
        let name = t["name"].as_str().unwrap();
        let (instrument, part) = name
            .strip_suffix("ToPivot")
            .and_then(|n| {
                n.strip_suffix("Tip")
                    .map(|i| (i, "tip_m"))
                    .or_else(|| n.strip_suffix("Shaft").map(|i| (i, "sensor_m")))
            })
            .unwrap_or_else(|| panic!("unexpected name {name}"));
        let timestamp = t["timestamp"].as_f64().unwrap();
        let pose = poses
            .iter()
            .find(|p| {
                p["name"] == instrument
                    && (p["timestamp_s"].as_f64().unwrap() - timestamp).abs() < 1e-5
            })
            .unwrap_or_else(|| {
                panic!(
                    "{name} at {timestamp}: no /ws/poses pose at that time ({} poses)",
                    poses.len()
                )
            });
        let m = t["matrix"].as_array().unwrap();
        let row = |i: usize| vec3(&m[i]);
        let expected_m = vec3(&pose[part]);
        for (i, want_m) in expected_m.iter().enumerate() {
            let got_mm = m[i].as_array().unwrap()[3].as_f64().unwrap();
            worst_mm = worst_mm.max((got_mm - want_m * 1000.0).abs());
        }
        let q = vec3(&pose["quaternion"]);
        let w = pose["quaternion"][3].as_f64().unwrap();
        let r = DMat3::from_quat(DQuat::from_xyzw(q[0], q[1], q[2], w));
        for i in 0..3 {
            for (j, got) in row(i).iter().enumerate() {
                worst_rotation = worst_rotation.max((got - r.col(j)[i]).abs());
            }
        }
    }
    eprintln!(
        "{} TRANSFORMs matched to /ws/poses: worst translation difference {worst_mm:.5} mm, rotation {worst_rotation:.2e}",
        transforms.len()
    );
    assert!(worst_mm < 0.1, "translation differs by {worst_mm} mm");
    assert!(
        worst_rotation < 1e-5,
        "rotation differs by {worst_rotation}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Not a pass/fail bound on a shared machine: prints the pose latency (relay chunk at
/// the tracker → TRANSFORM written to the socket) and the bridge's CPU with 0 and 5
/// clients (`-- --nocapture` to see them).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn five_clients_cost_and_latency() {
    let python = py::python();
    let bridge = Bridge::serve(&["--simulate", "--igtl-port", "0"]);
    let port = igtl_port(&bridge);
    let (url, pid) = (bridge.url.clone(), bridge.pid());
    let out = tokio::task::spawn_blocking(move || {
        Command::new(python)
            .arg(py::script("igtl_client.py"))
            .args(["cost", &port.to_string(), &url, &pid.to_string(), "5", "10"])
            .output()
            .unwrap()
    })
    .await
    .unwrap();
    assert!(
        out.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!(
        "bridge CPU (--simulate, two instruments tracked): {:.1} % of a core with 0 OpenIGTLink clients, {:.1} % with 5; {:.0} TRANSFORMs/s received in all; latency relay chunk → TRANSFORM sent: p50 {} µs, p99 {} µs ({} pairs), after the tracker's smoothing lag of {} s",
        r["cpu_0_clients"].as_f64().unwrap() * 100.0,
        r["cpu_n_clients"].as_f64().unwrap() * 100.0,
        r["transforms_per_s_all_clients"].as_f64().unwrap(),
        r["latency_us"]["p50"],
        r["latency_us"]["p99"],
        r["latency_us"]["count"],
        r["lag_s"],
    );
    // Five clients, four transforms at 60 Hz each.
    let per_s = r["transforms_per_s_all_clients"].as_f64().unwrap();
    assert!(
        (per_s - 5.0 * 4.0 * RATE_HZ).abs() < 0.1 * 5.0 * 4.0 * RATE_HZ,
        "{r}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_igtl_port_or_track_there_is_no_tracker() {
    let bridge = Bridge::serve(&["--simulate"]);
    let (status, body) = http_get(&bridge.url, "/api/tracking").await;
    assert_eq!(status, 503, "{body}");
    assert!(body.contains("--igtl-port"), "{body}");
    assert!(!bridge.stdout().contains("OpenIGTLink"));
    // With --track, /api/tracking answers (no OpenIGTLink server).
    let tracking = Bridge::serve(&["--simulate", "--track"]);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let (status, body) = http_get(&tracking.url, "/api/tracking").await;
        assert_eq!(status, 200, "{body}");
        let v: Value = serde_json::from_str(&body).unwrap();
        assert_eq!(v["igtl"], Value::Null);
        if v["devices"].as_array().unwrap().len() == 2 {
            assert_eq!(v["devices"][0]["name"], "Left");
            assert_eq!(v["devices"][1]["name"], "Right");
            break;
        }
        assert!(Instant::now() < deadline, "no poses of two devices: {v}");
        tokio::time::sleep(Duration::from_millis(200)).await;
    }
}

/// Reads from `stream` until it closes or `within` passes; true if it closed.
async fn closes_within(stream: &mut TcpStream, within: Duration) -> bool {
    use tokio::io::AsyncReadExt as _;
    let mut buf = [0u8; 4096];
    let deadline = tokio::time::Instant::now() + within;
    loop {
        match tokio::time::timeout_at(deadline, stream.read(&mut buf)).await {
            Err(_) => return false,
            Ok(Ok(0) | Err(_)) => return true,
            Ok(Ok(_)) => {}
        }
    }
}

/// OpenIGTLink's own limits: on loopback even when the page is on the network, at most
/// MAX_CLIENTS at once (the next is closed at once and counted), and a header that declares
/// a 4 GiB body closes that client without the bridge reading, let alone allocating, it.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn loopback_by_default_a_client_cap_and_no_huge_bodies() {
    use laptrace_bridge::tracking::igtl::{wire, MAX_CLIENTS};
    use tokio::io::AsyncWriteExt as _;
    let data = temp_dir("igtl-limits");
    let bridge = Bridge::serve_on(
        "0.0.0.0:0",
        &[
            "--simulate",
            "--igtl-port",
            "0",
            "--data-dir",
            data.to_str().unwrap(),
        ],
    );
    let line = bridge.stdout_with("OpenIGTLink on ");
    let token = std::fs::read_to_string(data.join("lab-token")).unwrap();
    let bearer = format!("Bearer {}", token.trim());
    assert!(line.contains("OpenIGTLink on 127.0.0.1:"), "{line}");
    let port = igtl_port(&bridge);
    let addr = format!("127.0.0.1:{port}");

    let mut admitted = Vec::new();
    for _ in 0..MAX_CLIENTS {
        admitted.push(TcpStream::connect(&addr).await.unwrap());
    }
    let mut extra = TcpStream::connect(&addr).await.unwrap();
    assert!(
        closes_within(&mut extra, Duration::from_secs(5)).await,
        "a client past the cap of {MAX_CLIENTS} stayed open"
    );
    // The admitted ones are served (their STATUS and the poses keep coming).
    for client in &mut admitted {
        assert!(!closes_within(client, Duration::from_millis(200)).await);
    }

    // A header declaring a 4 GiB body, from one of the admitted clients.
    let mut huge = Vec::new();
    wire::message(&mut huge, "GET_STATUS", "x", 0.0, 1, &[]);
    huge[42..50].copy_from_slice(&(4u64 << 30).to_be_bytes());
    let mut attacker = admitted.pop().unwrap();
    attacker
        .write_all(&huge[..wire::HEADER_BYTES])
        .await
        .unwrap();
    assert!(
        closes_within(&mut attacker, Duration::from_secs(5)).await,
        "a 4 GiB body was waited for"
    );
    drop(admitted);
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let answer = common::http(
            &bridge.url,
            "GET",
            "/api/tracking",
            &[("Authorization", &bearer)],
            &[],
        )
        .await;
        assert_eq!(answer.status, 200, "{}", answer.text());
        let v = answer.json();
        if v["igtl"]["clients"] == 0 {
            assert_eq!(v["igtl"]["refused"], 1, "{v}");
            let _ = std::fs::remove_dir_all(&data);
            break;
        }
        assert!(Instant::now() < deadline, "clients still counted: {v}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}
