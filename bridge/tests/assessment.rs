//! Skill assessment end to end: a real SQLite library in a temp dir, sessions
//! recorded through the real recorder from core's simulator (two instruments, as
//! `serve --simulate` streams them, from the task's start), real HTTP on loopback.
//!
//! Checks that the metrics are stored when a session closes (without anyone asking for
//! them) and agree with the ground truth's; that a calibration failure is stored as a
//! sentence and the recording is left as it was; that two expert sessions form the
//! reference (median, range, n) and the sentence follows the ratio; the DTW overlay; the
//! CSV/JSON exports; a trainee's progress; sessions closed by an older bridge assessed at
//! start-up; and the access rules (share links read one session without the others' names,
//! revoked links and bad ids are 404, DNS rebinding is refused).

mod common;

use std::path::Path;
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::{create_share, get, http, post_json, status_of, stop_session, temp_dir};
use laptrace_bridge::relay::Feed;
use laptrace_bridge::store::{Library, NewSession, StopReason};
use laptrace_bridge::{app, AppState, Relay, Sessions};
use laptrace_core::metrics::{kinematics, MetricSettings, TrajectorySample};
use laptrace_core::protocol::{encode, Mark, MarkKind, Message};
use laptrace_core::sim::{Cohort, Simulator, Skill};
use serde_json::{json, Value};
use tokio::net::TcpListener;

/// Simulated seconds per session: the initial rest (3 s), the pivot calibration (6 s), the
/// rest after it (2 s), then some 20 s of the peg transfer.
const SESSION_S: f64 = 32.0;
const TASK: &str = "peg transfer";

async fn serve(state: AppState) -> String {
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app(state)).await });
    format!("http://{addr}/")
}

/// The simulator `serve --simulate` runs (two instruments), with `seed` and `skill`.
fn simulator(seed: u64, skill: Skill) -> Simulator {
    let mut config = laptrace_bridge::source::sim::config();
    config.seed = seed;
    config.task.skill = skill;
    Simulator::new(config)
}

/// Records `seconds` of `sim` as a session with `body` through the API: the devices' Info
/// first, then every sample period in 10 ms chunks as fast as the recorder takes them.
async fn record(
    url: &str,
    feed: &mut Feed,
    mut sim: Simulator,
    body: Value,
    seconds: f64,
) -> Value {
    let mut info = Vec::new();
    for i in sim.infos() {
        encode(&Message::Info(i), &mut info);
    }
    feed.push(&info);
    let created = post_json(url, "/api/sessions", &[], &body).await;
    assert_eq!(created.status, 201, "{}", created.text());
    let id = created.json()["id"].as_str().unwrap().to_owned();
    let periods = (seconds * 1000.0) as usize;
    let mut frames = Vec::new();
    let mut pushed = 0usize;
    for n in 0..periods {
        for _ in 0..sim.samples_per_period() {
            encode(&Message::Sample(sim.next_sample()), &mut frames);
        }
        if n % 10 == 9 {
            pushed += frames.len();
            feed.push(&frames);
            frames.clear();
        }
    }
    // Everything written before the stop (the recorder runs on its own thread).
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let current = get(url, "/api/sessions/current").await.json();
        if current["raw_bytes"].as_u64().unwrap() >= pushed as u64 {
            break;
        }
        assert!(Instant::now() < deadline, "recorder behind: {current}");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let stopped = stop_session(url, &id).await;
    assert_eq!(stopped.status, 200, "{}", stopped.text());
    stopped.json()
}

/// Waits until the library holds an assessment of `id` (read from its own read-only
/// connection, so nothing here asks the bridge to compute it); returns its metrics JSON.
async fn stored_assessment(dir: &Path, id: &str, timeout: Duration) -> Value {
    let id = laptrace_bridge::store::ids::SessionId::parse(id).unwrap();
    let deadline = Instant::now() + timeout;
    loop {
        let lib = Library::open_read_only(dir).unwrap();
        if let Some(stored) = lib.assessment(&id).unwrap() {
            return serde_json::from_str(&stored.metrics_json).unwrap();
        }
        drop(lib);
        assert!(
            Instant::now() < deadline,
            "no assessment of {id} stored within {timeout:?}"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
}

fn metric(instrument: &Value, name: &str) -> f64 {
    instrument["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == name)
        .unwrap_or_else(|| panic!("no {name} in {instrument}"))["value"]
        .as_f64()
        .unwrap_or_else(|| panic!("{name} is null"))
}

fn by_role<'a>(instruments: &'a Value, role: &str) -> &'a Value {
    instruments
        .as_array()
        .unwrap()
        .iter()
        .find(|i| i["role"] == role)
        .unwrap_or_else(|| panic!("no {role} instrument in {instruments}"))
}

/// Tip path length, depth path, task time (s) and movements of the simulator's ground truth
/// of instrument `index` between `from_s` and `to_s`, processed as core::metrics does (the
/// kinematics only: the same filter and segmentation, none of the costlier metrics).
fn truth_metrics(
    seed: u64,
    skill: Skill,
    index: usize,
    from_s: f64,
    to_s: f64,
) -> (f64, f64, f64, usize) {
    let sim = simulator(seed, skill);
    let samples: Vec<TrajectorySample> = (0..)
        .map(|k| k as f64 * 1e-3)
        .skip_while(|t| *t <= from_s)
        .take_while(|t| *t < to_s)
        .map(|t| {
            let truth = sim.truth_of(index, t);
            TrajectorySample::through_pivot(t, truth.tip_position_m, truth.pivot_m)
        })
        .collect();
    let k = kinematics(&samples, &MetricSettings::default()).unwrap();
    let path_m = k.tip_m.windows(2).map(|w| w[0].distance(w[1])).sum();
    let depth_m = k.depth_m.windows(2).map(|w| (w[1] - w[0]).abs()).sum();
    let (t0, t1) = k.task_span();
    (
        path_m,
        depth_m,
        (t1 - t0) as f64 * k.dt_s,
        k.movements.len(),
    )
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn metrics_at_close_expert_reference_progress_exports_and_access() {
    let dir = temp_dir("assessment");
    let relay = Relay::new();
    let (sessions, _) = Sessions::open(&dir, &relay).unwrap();
    let sessions = Arc::new(sessions);
    let url = serve(
        AppState::new(relay.clone())
            .with_sessions(sessions.clone())
            .with_loopback_hosts_only(),
    )
    .await;
    let mut feed = relay.add_source("test");
    let devices = json!([
        {"device_id": 0, "instrument": "grasper", "hand": "left", "mode": "instrument", "geometry": {"sensor_to_tip_m": 0.4}},
        {"device_id": 1, "instrument": "grasper", "hand": "right", "mode": "instrument", "geometry": {"sensor_to_tip_m": 0.4}}
    ]);
    let session = |trainee: &str, expert: bool, devices: &Value| json!({"trainee": trainee, "task": TASK, "notes": "private note", "expert": expert, "devices": devices});

    // Two experts and a novice-like trainee.
    let started = Instant::now();
    let expert_a = record(
        &url,
        &mut feed,
        simulator(21, Skill::of(Cohort::Expert, 1)),
        session("Expert A", true, &devices),
        SESSION_S,
    )
    .await;
    let recorded_s = started.elapsed().as_secs_f64();
    let expert_b = record(
        &url,
        &mut feed,
        simulator(22, Skill::of(Cohort::Expert, 2)),
        session("Expert B", true, &devices),
        SESSION_S,
    )
    .await;
    let novice_skill = Skill::of(Cohort::Novice, 3);
    let trainee = record(
        &url,
        &mut feed,
        simulator(23, novice_skill),
        session("Trainee T", false, &devices),
        SESSION_S,
    )
    .await;
    let stopped_at = Instant::now();
    let id = trainee["id"].as_str().unwrap().to_owned();

    // Stored at close, by the assessor alone.
    let a = stored_assessment(
        &dir,
        expert_a["id"].as_str().unwrap(),
        Duration::from_secs(600),
    )
    .await;
    let b = stored_assessment(
        &dir,
        expert_b["id"].as_str().unwrap(),
        Duration::from_secs(600),
    )
    .await;
    let t = stored_assessment(&dir, &id, Duration::from_secs(600)).await;
    eprintln!(
        "recorded one {SESSION_S} s two-instrument session in {recorded_s:.1} s; all three assessed {:.1} s after the last stop",
        stopped_at.elapsed().as_secs_f64()
    );
    for stored in [&a, &b, &t] {
        assert_eq!(stored["error"], Value::Null, "{stored}");
        assert_eq!(stored["instruments"].as_array().unwrap().len(), 2);
        for i in stored["instruments"].as_array().unwrap() {
            assert_eq!(i["error"], Value::Null, "{i}");
            assert!(i.get("traces").is_none(), "traces are kept apart");
            let c = &i["calibration"];
            assert!(
                c["ended_at_s"].as_f64().unwrap() > 9.0 && c["ended_at_s"].as_f64().unwrap() < 14.0,
                "{c}"
            );
        }
    }
    // The tracked metrics against the simulator's ground truth over the same span.
    for (index, role) in [(0, "left"), (1, "right")] {
        let mine = by_role(&t["instruments"], role);
        let from_s = mine["calibration"]["ended_at_s"].as_f64().unwrap();
        let (truth_path, truth_depth, truth_task, truth_movements) =
            truth_metrics(23, novice_skill, index, from_s, SESSION_S);
        let path = metric(mine, "path_length_m");
        let depth = metric(mine, "depth_path_m");
        let task = metric(mine, "task_time_s");
        eprintln!(
            "{role}: path {path:.3} m (truth {:.3}), depth path {depth:.3} m (truth {:.3}), task time {task:.2} s (truth {:.2}), movements {} (truth {})",
            truth_path, truth_depth, truth_task, metric(mine, "movements"), truth_movements
        );
        assert!(
            (path / truth_path - 1.0).abs() < 0.15,
            "{role} path {path} vs {truth_path}"
        );
        assert!(
            (task / truth_task - 1.0).abs() < 0.15,
            "{role} task time {task} vs {truth_task}"
        );
    }

    // Skill reaches both hands: over the same ~21 s of task the novice-like
    // trainee moves more slowly and less briskly than either expert, with either hand, as
    // tracked and stored. (In a fixed window a slower trainee gets less done, so the path is
    // shorter, not longer; over a whole fixed task it is longer: core's `bimanual_cohorts`
    // example.)
    for role in ["left", "right"] {
        let of = |stored: &Value, name: &str| metric(by_role(&stored["instruments"], role), name);
        for name in ["mean_speed_m_s", "mean_acceleration_m_s2"] {
            let (ea, eb, tv) = (of(&a, name), of(&b, name), of(&t, name));
            eprintln!("{role}: {name} trainee {tv:.4}, experts {ea:.4} and {eb:.4}");
            assert!(
                tv < 0.9 * ea.min(eb),
                "{role} {name}: trainee {tv} vs experts {ea}, {eb}"
            );
        }
    }

    // The report's data: each metric against the two experts.
    let r = get(&url, &format!("/api/sessions/{id}/assessment")).await;
    assert_eq!(r.status, 200, "{}", r.text());
    let report = r.json();
    assert_eq!(report["expert_sessions"], 2);
    assert_eq!(report["session"]["notes"], "private note");
    let expert_ids = [expert_a["id"].clone(), expert_b["id"].clone()];
    for role in ["left", "right"] {
        let inst = by_role(&report["instruments"], role);
        let views = inst["metrics"].as_array().unwrap();
        let view = |name: &str| views.iter().find(|m| m["name"] == name).unwrap().clone();
        let p = view("path_length_m");
        let (ea, eb) = (
            metric(by_role(&a["instruments"], role), "path_length_m"),
            metric(by_role(&b["instruments"], role), "path_length_m"),
        );
        let reference = &p["reference"];
        assert_eq!(reference["n"], 2);
        assert!((reference["median"].as_f64().unwrap() - 0.5 * (ea + eb)).abs() < 1e-12);
        assert_eq!(reference["min"].as_f64().unwrap(), ea.min(eb));
        assert_eq!(reference["max"].as_f64().unwrap(), ea.max(eb));
        let value = p["value"].as_f64().unwrap();
        let ratio = p["ratio"].as_f64().unwrap();
        assert!((ratio - value / (0.5 * (ea + eb))).abs() < 1e-12);
        let sentence = p["sentence"].as_str().unwrap();
        let (expected, words) = if ratio > 1.05 {
            (
                "worse",
                format!("was {ratio:.1}× the expert median — worse"),
            )
        } else if ratio < 0.95 {
            (
                "better",
                format!("was {ratio:.1}× the expert median — better"),
            )
        } else {
            ("similar", "was within 5 % of the expert median".to_owned())
        };
        assert!(
            sentence.starts_with(&format!("Your tip path length {words}")),
            "{sentence}"
        );
        assert_eq!(p["verdict"], expected, "{sentence}");
        eprintln!("{role}: {sentence}");
        // Every metric with a value has a reference of both experts.
        for m in views
            .iter()
            .filter(|m| m["name"] != "dtw_distance_m" && !m["value"].is_null())
        {
            assert_eq!(m["reference"]["n"], 2, "{m}");
        }
        // The closest expert, aligned: a distance, the overlay, monotone pairs.
        let dtw = view("dtw_distance_m");
        let d = dtw["value"].as_f64().unwrap();
        assert!(d > 1e-4 && d < 0.1, "dtw {d} m");
        let overlay = &inst["expert"];
        assert!(
            expert_ids.contains(&overlay["session_id"]),
            "{}",
            overlay["session_id"]
        );
        assert_eq!(overlay["dtw_distance_m"].as_f64().unwrap(), d);
        assert!(overlay["tip_m"].as_array().unwrap().len() > 50);
        let pairs = overlay["pairs_s"].as_array().unwrap();
        assert!(
            pairs.len() > 10 && pairs.len() <= 6000,
            "{} pairs",
            pairs.len()
        );
        let pair = |k: usize, j: usize| pairs[k][j].as_f64().unwrap();
        assert!(
            (1..pairs.len()).all(|k| pair(k, 0) >= pair(k - 1, 0) && pair(k, 1) >= pair(k - 1, 1))
        );
        // One expert-clock time per overlaid point, rising, spanning the pairs' expert times.
        let times: Vec<f64> = overlay["time_s"]
            .as_array()
            .unwrap()
            .iter()
            .map(|t| t.as_f64().unwrap())
            .collect();
        assert_eq!(times.len(), overlay["tip_m"].as_array().unwrap().len());
        assert!(times.windows(2).all(|w| w[1] > w[0]), "expert times rise");
        let (first, last) = (pair(0, 1), pair(pairs.len() - 1, 1));
        assert!(
            (times[0] - first).abs() < 0.5 && (times[times.len() - 1] - last).abs() < 0.5,
            "expert path {:.1}-{:.1} s, pairs {first:.1}-{last:.1} s",
            times[0],
            times[times.len() - 1]
        );
        let traces = &inst["traces"];
        assert!(traces["speed_m_s"].as_array().unwrap().len() > 100);
        eprintln!(
            "{role}: DTW to the closest expert {:.1} mm, heading {:.0}°",
            d * 1e3,
            overlay["heading_rad"].as_f64().unwrap().to_degrees()
        );
    }
    // The comparison is stored once per expert set: a second report reads it, and moving
    // an expert to the trash computes it again against the one left.
    let comparison_at = || {
        let db = rusqlite::Connection::open(dir.join("laptrace.sqlite")).unwrap();
        db.query_row(
            "SELECT computed_at_us, experts_key FROM comparisons WHERE session_id = ?1",
            [&id],
            |row| Ok((row.get::<_, i64>(0)?, row.get::<_, String>(1)?)),
        )
        .unwrap()
    };
    let (first_at, key) = comparison_at();
    assert_eq!(key.split(',').count(), 2, "{key}");
    let again = get(&url, &format!("/api/sessions/{id}/assessment"))
        .await
        .json();
    assert_eq!(again["instruments"], report["instruments"]);
    assert_eq!(comparison_at().0, first_at, "read, not computed again");
    let b_id = expert_b["id"].as_str().unwrap();
    let trashed = http(&url, "DELETE", &format!("/api/sessions/{b_id}"), &[], &[]).await;
    assert_eq!(trashed.status, 204, "{}", trashed.text());
    let one = get(&url, &format!("/api/sessions/{id}/assessment"))
        .await
        .json();
    assert_eq!(one["expert_sessions"], 1);
    assert_eq!(
        by_role(&one["instruments"], "right")["expert"]["experts_compared"],
        1
    );
    let (at, key) = comparison_at();
    assert!(
        at > first_at && key == expert_a["id"].as_str().unwrap(),
        "{key}"
    );
    let restored = http(
        &url,
        "POST",
        &format!("/api/trash/{b_id}/restore"),
        &[],
        &[],
    )
    .await;
    assert_eq!(restored.status, 200, "{}", restored.text());
    let both = get(&url, &format!("/api/sessions/{id}/assessment"))
        .await
        .json();
    assert_eq!(
        both["instruments"], report["instruments"],
        "the same as before"
    );

    let pair = report["pair"].as_array().unwrap();
    assert!(pair.iter().any(|m| m["name"] == "speed_correlation"));
    assert!(
        pair.iter().all(|m| m["name"] != "mean_tip_distance_m"),
        "the tips are in two frames"
    );

    // A calibration that fails (a wrong shaft axis on the left) is a sentence; the
    // recording is left as it was. Same trainee and task: it counts in the progress.
    let wrong_axis = json!([
        {"device_id": 0, "hand": "left", "geometry": {"shaft_axis": "z", "sensor_to_tip_m": 0.4}},
        {"device_id": 1, "hand": "right"}
    ]);
    let failed = record(
        &url,
        &mut feed,
        simulator(24, novice_skill),
        session("Trainee T", false, &wrong_axis),
        SESSION_S,
    )
    .await;
    let failed_id = failed["id"].as_str().unwrap().to_owned();
    let raw_path = dir.join("sessions").join(format!("{failed_id}.ltraw"));
    let raw_before = std::fs::read(&raw_path).unwrap();
    let f = stored_assessment(&dir, &failed_id, Duration::from_secs(600)).await;
    let left = by_role(&f["instruments"], "left");
    let why = left["error"].as_str().unwrap();
    assert!(
        why.starts_with("instrument tracking:") && why.contains("axis"),
        "{why}"
    );
    assert_eq!(left["metrics"], json!([]));
    assert_eq!(by_role(&f["instruments"], "right")["error"], Value::Null);
    assert_eq!(
        std::fs::read(&raw_path).unwrap(),
        raw_before,
        "the recording is never written"
    );
    eprintln!("a wrong shaft axis: {why}");

    // Progress: the trainee's two sessions of the task, oldest first.
    let p = get(
        &url,
        "/api/trainees/trainee%20t/progress?task=Peg%20Transfer",
    )
    .await;
    assert_eq!(p.status, 200, "{}", p.text());
    let p = p.json();
    assert_eq!(p["sessions"], 2);
    let series = p["series"].as_array().unwrap();
    let right_path = series
        .iter()
        .find(|s| s["role"] == "right" && s["name"] == "path_length_m")
        .unwrap();
    let points = right_path["points"].as_array().unwrap();
    assert_eq!(points.len(), 2);
    assert_eq!(points[0]["session_id"], id.as_str());
    assert_eq!(points[1]["session_id"], failed_id.as_str());
    let left_path = series
        .iter()
        .find(|s| s["role"] == "left" && s["name"] == "path_length_m")
        .unwrap();
    assert_eq!(
        left_path["points"].as_array().unwrap().len(),
        1,
        "the failed instrument has no point"
    );
    assert_eq!(
        get(&url, "/api/trainees/nobody/progress").await.json()["sessions"],
        0
    );
    assert_eq!(
        status_of(
            &url,
            "GET",
            &format!("/api/trainees/{}/progress", "x".repeat(201))
        )
        .await,
        400
    );

    // Exports.
    let csv = get(&url, &format!("/api/sessions/{id}/metrics.csv")).await;
    assert_eq!(csv.status, 200);
    assert_eq!(csv.header("content-type"), Some("text/csv; charset=utf-8"));
    assert!(csv
        .header("content-disposition")
        .unwrap()
        .contains(&format!("laptrace-{id}-metrics.csv")));
    let text = csv.text();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header[6..8], ["metric", "value"]);
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert!(rows.iter().all(|r| r.len() == header.len()), "{text}");
    let metric_count: usize = report["instruments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            // Then `withdrawals` and `out_of_port_s`, for an instrument with metrics.
            let port_rows = if i["error"].is_null() { 2 } else { 0 };
            i["metrics"].as_array().unwrap().len() + port_rows
        })
        .sum::<usize>()
        + pair.len();
    assert_eq!(rows.len(), metric_count);
    for role in ["left", "right"] {
        let withdrawals = rows
            .iter()
            .find(|r| r[4] == role && r[6] == "withdrawals")
            .unwrap();
        assert_eq!(withdrawals[7], "0", "{withdrawals:?}");
        let out = rows
            .iter()
            .find(|r| r[4] == role && r[6] == "out_of_port_s")
            .unwrap();
        assert_eq!(out[7], "0", "{out:?}");
    }
    let row = rows
        .iter()
        .find(|r| r[4] == "right" && r[6] == "path_length_m")
        .unwrap();
    let right = by_role(&report["instruments"], "right");
    let expected_path = right["metrics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "path_length_m")
        .unwrap();
    assert_eq!(
        row[7].parse::<f64>().unwrap(),
        expected_path["value"].as_f64().unwrap()
    );
    assert_eq!(row[11], "2");
    let exported = get(&url, &format!("/api/sessions/{id}/metrics.json")).await;
    assert_eq!(exported.status, 200);
    let exported = exported.json();
    assert_eq!(
        exported["instruments"][0]["traces"],
        Value::Null,
        "no plot data in the export"
    );
    assert_eq!(
        exported["instruments"][0]["metrics"],
        report["instruments"][0]["metrics"]
    );

    // The report page.
    let page = get(&url, &format!("/report/{id}")).await;
    assert_eq!(page.status, 200);
    assert_eq!(
        page.header("content-type"),
        Some("text/html; charset=utf-8")
    );
    let html = page.text();
    for needle in [
        "<table class=\"metrics\" id=\"metrics-left\"",
        "id=\"speed-right\"",
        "id=\"depth-left\"",
        "id=\"path-top-left\"",
        "id=\"path-side-right\"",
        "<path class=\"expert\"",
        "<rect class=\"idle\"",
        "id=\"progress\"",
        &format!("/api/sessions/{id}/metrics.csv"),
        "@media print",
    ] {
        assert!(html.contains(needle), "the page lacks {needle}");
    }
    assert!(!html.contains("<script"), "the report needs no script");

    // Access: a share link reads this one session, without the notes, the experts' names
    // and ids, or the progress over sessions that were not shared.
    let share = create_share(&url, &id).await;
    assert_eq!(share.status, 201);
    let token = share.json()["token"].as_str().unwrap().to_owned();
    let shared = get(&url, &format!("/api/shared/{token}/assessment")).await;
    assert_eq!(shared.status, 200, "{}", shared.text());
    let shared = shared.json();
    assert!(shared["session"].get("notes").is_none());
    assert_eq!(shared["progress"], Value::Null);
    assert_eq!(
        shared["instruments"][0]["expert"]["session_id"],
        Value::Null
    );
    assert_eq!(shared["instruments"][0]["expert"]["trainee"], Value::Null);
    assert_eq!(
        shared["instruments"][0]["metrics"],
        report["instruments"][0]["metrics"]
    );
    let shared_page = get(&url, &format!("/s/{token}/report")).await;
    assert_eq!(shared_page.status, 200);
    let shared_html = shared_page.text();
    assert!(shared_html.contains(&format!("/api/shared/{token}/metrics.csv")));
    assert!(
        !shared_html.contains("Expert A")
            && !shared_html.contains("private note")
            && !shared_html.contains("id=\"progress\"")
    );
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{token}/metrics.csv")).await,
        200
    );
    assert_eq!(
        status_of(&url, "DELETE", &format!("/api/shares/{token}")).await,
        204
    );
    assert_eq!(
        status_of(&url, "GET", &format!("/api/shared/{token}/assessment")).await,
        404
    );
    assert_eq!(
        status_of(&url, "GET", &format!("/s/{token}/report")).await,
        404
    );
    assert_eq!(
        status_of(&url, "GET", "/report/not-a-session-id").await,
        404
    );
    assert_eq!(
        status_of(
            &url,
            "GET",
            "/api/sessions/0123456789abcdef0123456789abcdef/assessment"
        )
        .await,
        404
    );
    let rebinding = http(
        &url,
        "GET",
        &format!("/report/{id}"),
        &[("Host", "evil.example")],
        &[],
    )
    .await;
    assert_eq!(rebinding.status, 421, "DNS rebinding: {}", rebinding.text());

    // An open session has no report yet.
    let open = post_json(&url, "/api/sessions", &[], &json!({"trainee": "Trainee T"})).await;
    let open_id = open.json()["id"].as_str().unwrap().to_owned();
    let r = get(&url, &format!("/api/sessions/{open_id}/assessment")).await;
    assert_eq!(r.status, 409, "{}", r.text());
    assert!(r.json()["error"]
        .as_str()
        .unwrap()
        .contains("still recording"));
    assert_eq!(
        status_of(&url, "GET", &format!("/report/{open_id}")).await,
        409
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Sessions closed before this bridge knew metrics (an older library) are assessed when
/// the bridge starts.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_closed_by_an_older_bridge_are_assessed_at_start_up() {
    let dir = temp_dir("assessment-backlog");
    let id = laptrace_bridge::store::ids::SessionId::random().unwrap();
    {
        let lib = Library::open(&dir).unwrap();
        let new = NewSession {
            trainee: "Old".into(),
            task: TASK.into(),
            ..NewSession::default()
        };
        lib.insert(&id, &new, 1_700_000_000_000_000).unwrap();
        let mut sim = simulator(31, Skill::default());
        let mut bytes = Vec::new();
        let mark = |kind, bytes: &mut Vec<u8>| {
            encode(
                &Message::Mark(Mark {
                    device_id: 255,
                    kind,
                    host_time_us: 1_700_000_000_000_000,
                }),
                bytes,
            )
        };
        mark(MarkKind::RecordingStarted, &mut bytes);
        for i in sim.infos() {
            encode(&Message::Info(i), &mut bytes);
        }
        for _ in 0..(20_000 * sim.samples_per_period()) {
            encode(&Message::Sample(sim.next_sample()), &mut bytes);
        }
        mark(MarkKind::RecordingStopped, &mut bytes);
        std::fs::write(lib.raw_path(&id), &bytes).unwrap();
        lib.close(
            &id,
            1_700_000_020_000_000,
            bytes.len() as u64,
            None,
            &StopReason::Requested,
        )
        .unwrap();
        assert!(lib.assessment(&id).unwrap().is_none());
    }
    let relay = Relay::new();
    let (_sessions, _) = Sessions::open(&dir, &relay).unwrap();
    let stored = stored_assessment(&dir, id.as_str(), Duration::from_secs(300)).await;
    assert_eq!(stored["instruments"].as_array().unwrap().len(), 2);
    for i in stored["instruments"].as_array().unwrap() {
        assert_eq!(i["error"], Value::Null, "{i}");
        assert!(metric(i, "path_length_m") > 0.05, "{i}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
