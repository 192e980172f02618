//! The HTTP side: the router, the embedded app, `/api/health`, and the one error type.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use axum::extract::{Path, State};
use axum::http::{header, Method, StatusCode, Uri};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde_json::{json, Value};

use crate::assets;
use crate::relay::Relay;
use crate::ws;

/// What every handler shares; cheap to clone.
#[derive(Clone, Debug)]
pub struct AppState {
    /// The broadcast every source publishes to.
    pub relay: Relay,
    clients: Arc<AtomicUsize>,
}

impl AppState {
    /// State around an existing relay (its sources may already be running).
    pub fn new(relay: Relay) -> Self {
        Self {
            relay,
            clients: Arc::default(),
        }
    }

    /// WebSocket clients connected now.
    pub fn clients(&self) -> usize {
        self.clients.load(Ordering::Relaxed)
    }

    /// Counts a client for as long as the returned guard lives.
    pub(crate) fn client_guard(&self) -> ClientGuard {
        self.clients.fetch_add(1, Ordering::Relaxed);
        ClientGuard(self.clients.clone())
    }
}

/// Decrements the client count when a socket's handler ends, however it ends.
#[derive(Debug)]
pub(crate) struct ClientGuard(Arc<AtomicUsize>);

impl Drop for ClientGuard {
    fn drop(&mut self) {
        self.0.fetch_sub(1, Ordering::Relaxed);
    }
}

/// The bridge's routes; `main` serves it, tests call it directly.
pub fn app(state: AppState) -> Router {
    Router::new()
        .route("/", get(index))
        .route("/pkg/{*path}", get(pkg_file))
        .route("/ws", get(ws::upgrade))
        .route("/api/health", get(health))
        .fallback(fallback)
        .with_state(state)
}

/// The one error type of the handlers.
#[derive(Debug)]
pub enum AppError {
    /// Nothing at this path.
    NotFound(String),
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        match self {
            Self::NotFound(path) => (
                StatusCode::NOT_FOUND,
                [(header::CONTENT_TYPE, "text/plain; charset=utf-8")],
                format!("not found: {path}\n"),
            )
                .into_response(),
        }
    }
}

async fn index() -> Response {
    html_page()
}

fn html_page() -> Response {
    (
        [
            (header::CONTENT_TYPE, assets::HTML),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        assets::index_html(),
    )
        .into_response()
}

async fn pkg_file(Path(path): Path<String>) -> Result<Response, AppError> {
    let file = assets::pkg_file(&path).ok_or_else(|| AppError::NotFound(format!("/pkg/{path}")))?;
    // The file names carry no hash: make browsers revalidate so a rebuilt app is picked up.
    Ok((
        [
            (header::CONTENT_TYPE, file.content_type),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        file.bytes,
    )
        .into_response())
}

async fn health(State(state): State<AppState>) -> Json<Value> {
    let sources: Vec<Value> = state
        .relay
        .sources()
        .into_iter()
        .map(|s| {
            json!({
                "name": s.name,
                "state": s.state.as_str(),
                "bytes_received": s.bytes_received,
                "reconnects": s.reconnects,
                "frames_ok": s.decoder.frames_ok,
                "crc_errors": s.decoder.crc_errors,
                "malformed": s.decoder.malformed,
                "bytes_discarded": s.decoder.bytes_discarded,
                "gaps": s.decoder.gaps,
                "samples_missing": s.decoder.samples_missing,
            })
        })
        .collect();
    let devices: Vec<Value> = state
        .relay
        .devices()
        .into_iter()
        .map(|d| {
            let [major, minor, patch] = d.firmware_version;
            json!({
                "device_id": d.device_id,
                "firmware_version": format!("{major}.{minor}.{patch}"),
                "profile": d.profile,
                "sample_rate_hz": d.sample_rate_hz,
                "adc_ref_mv": d.adc_ref_mv,
                "adc_bits": d.adc_bits,
                "oversampling": d.oversampling,
            })
        })
        .collect();
    Json(json!({
        "version": env!("CARGO_PKG_VERSION"),
        "app_built": assets::app_built(),
        "sources": sources,
        "clients": state.clients(),
        "devices": devices,
    }))
}

/// Client-side routes (such as `/s/<token>`) get the app; `/pkg` and `/api` never do, so a
/// missing file or endpoint is a clear 404 rather than a page of HTML.
async fn fallback(method: Method, uri: Uri) -> Result<Response, AppError> {
    let path = uri.path();
    let reserved = ["/pkg", "/api", "/ws"]
        .iter()
        .any(|prefix| path == *prefix || path.starts_with(&format!("{prefix}/")));
    if (method == Method::GET || method == Method::HEAD) && !reserved {
        Ok(html_page())
    } else {
        Err(AppError::NotFound(path.to_owned()))
    }
}
