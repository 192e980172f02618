//! The tracking service over HTTP: `GET /ws/poses` (a WebSocket of JSON poses, the same
//! ones the OpenIGTLink clients get) and `GET /api/tracking` (latest poses and counters).

use std::sync::atomic::Ordering;
use std::time::Duration;

use axum::extract::ws::{Message, WebSocket, WebSocketUpgrade};
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use axum::Json;
use futures_util::{SinkExt, StreamExt};
use serde_json::{json, Value};
use tokio::sync::broadcast::error::RecvError;

use crate::http::AppState;
use crate::tracking::{Calibration, TrackedPose, Tracking};
use crate::AppError;

/// A client that accepts nothing for this long is dropped.
const SEND_TIMEOUT: Duration = Duration::from_secs(10);

/// One pose as JSON: frame = the instrument's pivot; `quaternion` `[x, y, z, w]` is
/// pivot-from-sensor; `timestamp_s` is the OpenIGTLink header's time of the same pose.
pub fn pose_json(tracking: &Tracking, p: &TrackedPose) -> Value {
    let q = p.pivot_from_sensor;
    let mut v = json!({
        "device": p.device_id,
        "name": tracking.config().name(p.device_id),
        "t_s": p.t_s,
        "timestamp_s": p.host_time_s,
        "tip_m": p.tip_m.to_array(),
        "sensor_m": p.sensor_m.to_array(),
        "depth_m": p.depth_m,
        "quaternion": [q.x, q.y, q.z, q.w],
        "at_rest": p.at_rest,
        "in_port": p.in_port,
        "lag_s": p.lag_s,
        "calibration": p.calibration.as_str(),
    });
    if let Calibration::Calibrated {
        sensor_to_pivot_m,
        sigma_m,
    } = p.calibration
    {
        v["sensor_to_pivot_m"] = json!(sensor_to_pivot_m);
        v["sensor_to_pivot_sigma_m"] = json!(sigma_m);
    }
    v
}

fn tracking_of(state: &AppState) -> Result<Tracking, AppError> {
    state.tracking.clone().ok_or_else(|| {
        AppError::Unavailable(
            "the bridge is not tracking; start it with --igtl-port PORT or --track".to_owned(),
        )
    })
}

pub(crate) async fn upgrade(ws: WebSocketUpgrade, State(state): State<AppState>) -> Response {
    match tracking_of(&state).and_then(|t| Ok((t, state.client_guard()?))) {
        Ok((tracking, client)) => ws
            .max_message_size(crate::http::ws::MAX_INBOUND_BYTES)
            .max_frame_size(crate::http::ws::MAX_INBOUND_BYTES)
            .on_upgrade(move |socket| serve_socket(socket, tracking, client)),
        Err(e) => e.into_response(),
    }
}

async fn serve_socket(socket: WebSocket, tracking: Tracking, _client: crate::http::ClientGuard) {
    let mut poses = tracking.subscribe();
    let (mut sink, mut stream) = socket.split();
    let send = async {
        loop {
            let pose = match poses.recv().await {
                Ok(p) => p,
                // Lossy: a slow client skips poses.
                Err(RecvError::Lagged(_)) => continue,
                Err(RecvError::Closed) => return,
            };
            let text = pose_json(&tracking, &pose).to_string();
            match tokio::time::timeout(SEND_TIMEOUT, sink.send(Message::Text(text.into()))).await {
                Ok(Ok(())) => {}
                Ok(Err(_)) => return,
                Err(_) => {
                    tracing::info!("/ws/poses: dropping a client that accepted nothing for 10 s");
                    return;
                }
            }
        }
    };
    let receive = async { while let Some(Ok(_)) = stream.next().await {} };
    tokio::select! {
        () = send => {},
        () = receive => {},
    }
}

pub(crate) async fn api_tracking(State(state): State<AppState>) -> Result<Json<Value>, AppError> {
    let tracking = tracking_of(&state)?;
    let s = tracking.stats();
    let devices: Vec<Value> = tracking
        .latest()
        .iter()
        .map(|p| pose_json(&tracking, p))
        .collect();
    let igtl = match &state.igtl {
        None => Value::Null,
        Some(stats) => {
            let (n, p50, p99) = stats.latency_percentiles_us();
            json!({
                "clients": stats.clients.load(Ordering::Relaxed),
                "connections": stats.connections.load(Ordering::Relaxed),
                "dropped_slow": stats.dropped_slow.load(Ordering::Relaxed),
                "refused": stats.refused.load(Ordering::Relaxed),
                "closed_idle": stats.closed_idle.load(Ordering::Relaxed),
                "skipped_poses": stats.skipped_poses.load(Ordering::Relaxed),
                "transforms_sent": stats.transforms_sent.load(Ordering::Relaxed),
                "tdata_sent": stats.tdata_sent.load(Ordering::Relaxed),
                "latency_us": {"count": n, "p50": p50, "p99": p99},
            })
        }
    };
    Ok(Json(json!({
        "rate_hz": tracking.config().rate_hz,
        "chunks": s.chunks.load(Ordering::Relaxed),
        "lagged_chunks": s.lagged_chunks.load(Ordering::Relaxed),
        "poses": s.poses.load(Ordering::Relaxed),
        "published": s.published.load(Ordering::Relaxed),
        "devices": devices,
        "igtl": igtl,
    })))
}
