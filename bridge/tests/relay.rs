//! The router and the relay in this process, on a real TCP port, with real WebSocket clients.

mod common;

use std::time::Duration;

use axum::body::Body;
use axum::http::{header, Request, StatusCode};
use common::{addr_of, connect_ws, read_until, sample_frames, wait_for_health, Received};
use futures_util::StreamExt as _;
use laptrace_bridge::http::assets;
use laptrace_bridge::{app, AppState, Relay};
use laptrace_core::protocol::{encode, Event, Info, Message, ProfileId};
use tokio::net::{TcpListener, TcpSocket};
use tokio_tungstenite::tungstenite::Message as WsMessage;
use tower::ServiceExt as _;

/// Serves `app` on a free loopback port; returns its base URL.
async fn serve(relay: Relay) -> String {
    serve_on(TcpListener::bind("127.0.0.1:0").await.unwrap(), relay)
}

fn serve_on(listener: TcpListener, relay: Relay) -> String {
    let addr = listener.local_addr().unwrap();
    tokio::spawn(async move { axum::serve(listener, app(AppState::new(relay))).await });
    format!("http://{addr}/")
}

fn assert_contiguous(seqs: &[u16]) {
    for pair in seqs.windows(2) {
        assert_eq!(
            pair[1],
            pair[0].wrapping_add(1),
            "sequence jumps from {} to {}",
            pair[0],
            pair[1]
        );
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn simulator_sends_info_first_then_contiguous_samples() {
    let relay = Relay::new();
    laptrace_bridge::source::sim::spawn(&relay, false);
    let url = serve(relay).await;

    let mut ws = connect_ws(&url).await;
    let mut received = Received::default();
    read_until(&mut ws, &mut received, Duration::from_millis(1500), |_| {
        false
    })
    .await;

    match received.events.first() {
        Some(Event::Message(Message::Info(info))) => {
            assert_eq!(info.sample_rate_hz, 1000);
        }
        other => panic!("first event should be the simulator's Info, was {other:?}"),
    }
    let seqs = received.seqs(0);
    // Loose on purpose: the rate itself (1000 ± 50 per second) is the browser test's job.
    assert!(seqs.len() >= 500, "only {} samples in 1.5 s", seqs.len());
    assert_contiguous(&seqs);
    received.assert_intact();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_never_reads_does_not_hold_up_another() {
    const DEVICE: u8 = 7;
    const TOTAL_SAMPLES: usize = 240_000; // 6 MB of frames, more than the stuck client buffers
    const FRAMES_PER_CHUNK: usize = 20;

    let relay = Relay::new();
    // Accepted sockets inherit the listener's send buffer: keep it small so that the stuck
    // client's backlog piles up in the relay, not in the kernel.
    let listening = TcpSocket::new_v4().unwrap();
    listening.set_send_buffer_size(16 * 1024).unwrap();
    listening.bind("127.0.0.1:0".parse().unwrap()).unwrap();
    let url = serve_on(listening.listen(16).unwrap(), relay.clone());
    let addr = addr_of(&url).parse().unwrap();

    // The stuck client: a tiny receive buffer, and it never reads.
    let socket = TcpSocket::new_v4().unwrap();
    socket.set_recv_buffer_size(4096).unwrap();
    let stream = socket.connect(addr).await.unwrap();
    let (mut stuck, _) = tokio_tungstenite::client_async(format!("ws://{addr}/ws"), stream)
        .await
        .unwrap();
    let mut reader = connect_ws(&url).await;
    wait_for_health(&url, Duration::from_secs(5), "two clients", |h| {
        h["clients"] == 2
    })
    .await;

    let mut feed = relay.add_source("burst");
    let producer = tokio::spawn(async move {
        let started = tokio::time::Instant::now();
        for (i, first) in (0..TOTAL_SAMPLES).step_by(FRAMES_PER_CHUNK).enumerate() {
            let seqs = (first..first + FRAMES_PER_CHUNK).map(|n| n as u16);
            feed.push(&sample_frames(DEVICE, seqs));
            if i % 6 == 5 {
                tokio::time::sleep(Duration::from_millis(1)).await;
            }
        }
        started.elapsed()
    });

    let mut received = Received::default();
    let all = read_until(&mut reader, &mut received, Duration::from_secs(60), |r| {
        r.samples >= TOTAL_SAMPLES
    })
    .await;
    let produce_time = producer.await.unwrap();
    assert!(
        all,
        "the reading client got {} of {TOTAL_SAMPLES} samples",
        received.samples
    );
    let seqs = received.seqs(DEVICE);
    assert_eq!(seqs.len(), TOTAL_SAMPLES);
    assert_eq!(seqs[0], 0);
    assert_contiguous(&seqs);
    received.assert_intact();

    // The stuck client fell behind and skipped ahead: what it reads now is intact frames
    // with sequence gaps, never torn ones. (Had it stayed stuck past the send timeout, the
    // bridge would have closed it instead: that is fine too.)
    let mut late = Received::default();
    let late_end = tokio::time::Instant::now() + Duration::from_secs(3);
    while let Ok(Some(Ok(message))) = tokio::time::timeout_at(late_end, stuck.next()).await {
        if let WsMessage::Binary(bytes) = message {
            late.push(&bytes);
        }
    }
    let late_stats = late.stats();
    eprintln!(
        "produced in {produce_time:?}; the stuck client later read {} of {TOTAL_SAMPLES} samples, {late_stats:?}",
        late.samples
    );
    assert_eq!(
        (late_stats.crc_errors, late_stats.malformed),
        (0, 0),
        "{late_stats:?}"
    );
    if late.samples > 0 {
        assert!(
            late.samples < TOTAL_SAMPLES && late_stats.gaps > 0,
            "{late_stats:?}"
        );
    }
}

async fn get(app: &axum::Router, path: &str) -> (StatusCode, String, String) {
    let request = Request::get(path).body(Body::empty()).unwrap();
    let response = app.clone().oneshot(request).await.unwrap();
    let status = response.status();
    let content_type = response
        .headers()
        .get(header::CONTENT_TYPE)
        .map(|v| v.to_str().unwrap().to_owned())
        .unwrap_or_default();
    let body = axum::body::to_bytes(response.into_body(), usize::MAX)
        .await
        .unwrap();
    (
        status,
        content_type,
        String::from_utf8_lossy(&body).into_owned(),
    )
}

#[tokio::test]
async fn http_routes() {
    let relay = Relay::new();
    let mut info_frame = Vec::new();
    let info = Info {
        device_id: 3,
        firmware_version: [1, 2, 3],
        profile: ProfileId::SeedAnalog,
        sample_rate_hz: 1000,
        adc_ref_mv: 3300,
        adc_bits: 10,
        oversampling: 4,
    };
    encode(&Message::Info(info), &mut info_frame);
    relay.add_source("test").push(&info_frame);
    let app = app(AppState::new(relay));

    let (status, content_type, body) = get(&app, "/").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(content_type, "text/html; charset=utf-8");
    assert!(body.contains("<html"), "{body}");
    if !assets::app_built() {
        assert!(body.contains("cargo xtask run"), "{body}");
    }

    // Client-side routes get the page; /pkg and /api never do.
    let (status, _, spa) = get(&app, "/s/0123456789abcdef").await;
    assert_eq!((status, spa), (StatusCode::OK, body));
    assert_eq!(get(&app, "/pkg/missing.js").await.0, StatusCode::NOT_FOUND);
    assert_eq!(get(&app, "/pkg/").await.0, StatusCode::NOT_FOUND);
    assert_eq!(get(&app, "/api/missing").await.0, StatusCode::NOT_FOUND);

    for file in assets::PKG_FILES {
        let (status, content_type, _) = get(&app, &format!("/pkg/{}", file.path)).await;
        assert_eq!(
            (status, content_type.as_str()),
            (StatusCode::OK, file.content_type)
        );
    }

    let (status, content_type, body) = get(&app, "/api/health").await;
    assert_eq!(status, StatusCode::OK);
    assert_eq!(content_type, "application/json");
    let health: serde_json::Value = serde_json::from_str(&body).unwrap();
    assert_eq!(health["version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(health["clients"], 0);
    assert_eq!(health["sources"][0]["name"], "test");
    assert_eq!(health["sources"][0]["frames_ok"], 1);
    assert_eq!(health["devices"][0]["device_id"], 3);
    assert_eq!(health["devices"][0]["firmware_version"], "1.2.3");
    assert_eq!(health["devices"][0]["profile"], "SeedAnalog");
}
