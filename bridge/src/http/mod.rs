//! The HTTP side: the router, the embedded app, `/api/health`, sign-in, the guards every
//! request passes (body size, host allowlist, cross-site writes and WebSocket upgrades, the
//! lab's credential beyond loopback), the security headers, and the one error type.

pub mod access;
pub(crate) mod api;
pub mod assets;
pub mod lab_token;
pub mod poses;
pub mod server;
pub(crate) mod visible;
pub(crate) mod ws;

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use axum::body::Bytes;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{header, HeaderMap, HeaderValue, Method, StatusCode, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post};
use axum::{Json, Router};
use serde_json::{json, Value};

use crate::assessment::http as assess;
use crate::relay::Relay;
use crate::store::sessions::Sessions;

/// WebSocket clients (`/ws` and `/ws/poses` together) at once: a lab's screens with room to
/// spare; each costs the bridge a copy of the live stream (~50 kB/s). The next is refused
/// with 503 and `Retry-After`.
pub const MAX_VIEWERS: usize = 64;

/// Request bodies larger than this are refused with 413 (the API's bodies are small JSON).
pub const MAX_BODY_BYTES: usize = 64 * 1024;

/// What every handler shares; cheap to clone.
#[derive(Clone, Debug)]
pub struct AppState {
    /// The broadcast every source publishes to.
    pub relay: Relay,
    clients: Arc<AtomicUsize>,
    /// Permits of [`MAX_HEAVY_REQUESTS`].
    heavy: Arc<tokio::sync::Semaphore>,
    /// Recording and the session library; `None` without `--data-dir` (the API answers 503).
    pub(crate) sessions: Option<Arc<Sessions>>,
    /// Beyond loopback: the lab's credential, which every route but the public ones needs.
    pub(crate) lab: Option<Arc<access::Lab>>,
    /// When set, a request must name one of these hosts (DNS rebinding is then refused).
    pub(crate) hosts: Option<Arc<access::Hosts>>,
    /// The `Content-Security-Policy` of every answer.
    csp: HeaderValue,
    /// The bridge's own tracker (`--igtl-port`, `--track`); `None`: `/ws/poses` answers 503.
    pub(crate) tracking: Option<crate::tracking::Tracking>,
    /// The OpenIGTLink server's counters, when it runs.
    pub(crate) igtl: Option<Arc<crate::tracking::igtl::IgtlStats>>,
}

impl AppState {
    /// State around an existing relay (its sources may already be running).
    pub fn new(relay: Relay) -> Self {
        Self {
            relay,
            clients: Arc::default(),
            heavy: Arc::new(tokio::sync::Semaphore::new(MAX_HEAVY_REQUESTS)),
            sessions: None,
            lab: None,
            hosts: None,
            csp: HeaderValue::from_str(&access::content_security_policy(assets::index_html()))
                .unwrap_or_else(|_| HeaderValue::from_static("default-src 'self'")),
            tracking: None,
            igtl: None,
        }
    }

    /// Answers only requests for a loopback host name (for a bridge listening on loopback).
    #[must_use]
    pub fn with_loopback_hosts_only(self) -> Self {
        self.with_hosts(access::Hosts::new(
            std::net::Ipv4Addr::LOCALHOST.into(),
            &[],
            "",
        ))
    }

    /// Answers only requests for one of `hosts`.
    #[must_use]
    pub fn with_hosts(mut self, hosts: access::Hosts) -> Self {
        self.hosts = Some(Arc::new(hosts));
        self
    }

    /// With recording and the session API.
    #[must_use]
    pub fn with_sessions(mut self, sessions: Arc<Sessions>) -> Self {
        self.sessions = Some(sessions);
        self
    }

    /// With the tracking service (`/ws/poses`, `/api/tracking`) and, if it runs, the
    /// OpenIGTLink server's counters.
    #[must_use]
    pub fn with_tracking(
        mut self,
        tracking: crate::tracking::Tracking,
        igtl: Option<Arc<crate::tracking::igtl::IgtlStats>>,
    ) -> Self {
        self.tracking = Some(tracking);
        self.igtl = igtl;
        self
    }

    /// Every route but the public ones needs the lab's credential (the bridge listens beyond
    /// loopback).
    #[must_use]
    pub fn with_lab(mut self, lab: access::Lab) -> Self {
        self.lab = Some(Arc::new(lab));
        self
    }

    /// Whether this request may use the lab's routes: always on loopback, else with the
    /// lab's credential.
    pub(crate) fn admits_lab(&self, headers: &HeaderMap) -> bool {
        self.lab.as_ref().is_none_or(|lab| lab.admits(headers))
    }

    /// WebSocket clients connected now.
    pub fn clients(&self) -> usize {
        self.clients.load(Ordering::Relaxed)
    }

    /// Counts a WebSocket client for as long as the returned guard lives, unless
    /// [`MAX_VIEWERS`] are connected already.
    pub(crate) fn client_guard(&self) -> Result<ClientGuard, AppError> {
        self.clients
            .fetch_update(Ordering::Relaxed, Ordering::Relaxed, |n| {
                (n < MAX_VIEWERS).then_some(n + 1)
            })
            .map(|_| ClientGuard(self.clients.clone()))
            .map_err(|_| {
                AppError::Busy(format!(
                    "{MAX_VIEWERS} live views are open already; close one or try again in a few seconds"
                ))
            })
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

/// The bridge's routes; `main` serves it, tests call it directly. Two groups: the lab's
/// routes, which need the lab's credential beyond loopback (a route layer, so the
/// requirement is attached to the routes themselves), and the public ones: the page, its
/// files, the sign-in, a share link's page, report and API, the health check.
pub fn app(state: AppState) -> Router {
    // Reports, assessments and exports compute over a whole recording: a few at once.
    let heavy = || middleware::from_fn_with_state(state.clone(), at_most_a_few);
    let lab = Router::new()
        .route("/api/sessions", post(api::create).get(api::list))
        .route("/api/sessions/current", get(api::current))
        .route(
            "/api/sessions/{id}",
            get(api::get_one).delete(api::delete_one),
        )
        .route("/api/sessions/{id}/stop", post(api::stop))
        .route("/api/sessions/{id}/raw", get(api::raw))
        .route(
            "/api/sessions/{id}/export.csv",
            get(api::export_csv).route_layer(heavy()),
        )
        .route(
            "/api/sessions/{id}/export.json",
            get(api::export_json).route_layer(heavy()),
        )
        .route(
            "/api/sessions/{id}/shares",
            post(api::create_share).get(api::list_shares),
        )
        .route("/api/shares/{share}", delete(api::revoke))
        .route("/api/trash", get(api::trash))
        .route("/api/trash/{id}/restore", post(api::restore))
        .route("/api/trash/{id}", delete(api::purge))
        // Skill assessment: the handlers are in crate::assessment::http. Each read route
        // serves the lab (`{id}`) and a share link (`{token}`) through one handler
        // (crate::http::visible).
        .route(
            "/api/sessions/{id}/assessment",
            get(assess::assessment).route_layer(heavy()),
        )
        .route(
            "/api/sessions/{id}/metrics.csv",
            get(assess::csv).route_layer(heavy()),
        )
        .route(
            "/api/sessions/{id}/metrics.json",
            get(assess::json).route_layer(heavy()),
        )
        .route(
            "/api/trainees/{name}/progress",
            get(assess::trainee_progress),
        )
        .route("/report/{id}", get(assess::page).route_layer(heavy()))
        .route("/ws", get(ws::upgrade))
        .route("/ws/poses", get(crate::http::poses::upgrade))
        .route("/api/tracking", get(crate::http::poses::api_tracking))
        .route("/api/logout", post(sign_out))
        .route_layer(middleware::from_fn_with_state(state.clone(), lab_only));
    let public = Router::new()
        .route("/", get(assets::index))
        .route("/pkg/{*path}", get(assets::pkg))
        .route("/login", get(sign_in_page))
        .route("/api/login", post(sign_in))
        .route("/api/health", get(health))
        .route("/api/shared/{token}", get(api::get_one))
        .route("/api/shared/{token}/raw", get(api::raw))
        .route(
            "/api/shared/{token}/export.csv",
            get(api::export_csv).route_layer(heavy()),
        )
        .route(
            "/api/shared/{token}/assessment",
            get(assess::assessment).route_layer(heavy()),
        )
        .route(
            "/api/shared/{token}/metrics.csv",
            get(assess::csv).route_layer(heavy()),
        )
        .route(
            "/api/shared/{token}/metrics.json",
            get(assess::json).route_layer(heavy()),
        )
        .route("/s/{token}/report", get(assess::page).route_layer(heavy()));
    Router::new()
        .merge(lab)
        .merge(public)
        .fallback(fallback)
        .layer(DefaultBodyLimit::max(MAX_BODY_BYTES))
        .layer(middleware::from_fn_with_state(state.clone(), guard))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            security_headers,
        ))
        .with_state(state)
}

/// Reports, assessments and exports at once, over all clients: each may read and compute
/// over a whole recording, so more would only share the CPU and memory that recording needs.
pub const MAX_HEAVY_REQUESTS: usize = 4;

/// A heavy route's request waits for nothing: past [`MAX_HEAVY_REQUESTS`] it is answered
/// 503 with `Retry-After`, so reloads cannot pile up work.
async fn at_most_a_few(State(state): State<AppState>, request: Request, next: Next) -> Response {
    match state.heavy.clone().try_acquire_owned() {
        Ok(_permit) => next.run(request).await,
        Err(_) => AppError::Busy(format!(
            "{MAX_HEAVY_REQUESTS} reports or exports are being built already; try again in a few seconds"
        ))
        .into_response(),
    }
}

/// The lab's routes: beyond loopback, only with the lab's credential.
async fn lab_only(State(state): State<AppState>, request: Request, next: Next) -> Response {
    if state.admits_lab(request.headers()) {
        next.run(request).await
    } else {
        AppError::Unauthorized.into_response()
    }
}

/// Every answer, refusals included: the CSP, `nosniff`, `no-referrer`, no framing.
async fn security_headers(State(state): State<AppState>, request: Request, next: Next) -> Response {
    let mut response = next.run(request).await;
    let headers = response.headers_mut();
    headers.insert(header::CONTENT_SECURITY_POLICY, state.csp.clone());
    for (name, value) in access::FIXED_HEADERS {
        headers.insert(name, value);
    }
    response
}

/// Every request: refuses a host that is not ours, oversized bodies up front (chunked ones
/// are cut off by [`DefaultBodyLimit`] as they are read), and cross-site writes and
/// WebSocket upgrades.
async fn guard(State(state): State<AppState>, request: Request, next: Next) -> Response {
    match check(&state, request.method(), request.uri(), request.headers()) {
        Ok(()) => next.run(request).await,
        Err(e) => e.into_response(),
    }
}

fn check(
    state: &AppState,
    method: &Method,
    uri: &Uri,
    headers: &HeaderMap,
) -> Result<(), AppError> {
    if let Some(hosts) = &state.hosts {
        // HTTP/2 names the host in the URI's authority instead.
        let host = headers
            .get(header::HOST)
            .and_then(|v| v.to_str().ok())
            .map(str::to_owned)
            .or_else(|| uri.authority().map(|a| a.as_str().to_owned()))
            .unwrap_or_default();
        if !hosts.allows(&host) {
            let configured = if hosts.names().is_empty() {
                String::new()
            } else {
                format!(" ({})", hosts.names().join(", "))
            };
            return Err(AppError::MisdirectedHost(format!(
                "this bridge does not answer for host {host:?}: open it by this machine's name or address{configured}, or add the name you use with --allow-host NAME (allow-host in laptrace.toml)"
            )));
        }
    }
    let declared_len = headers
        .get(header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.parse::<u64>().ok());
    if declared_len.is_some_and(|n| n > MAX_BODY_BYTES as u64) {
        return Err(AppError::TooLarge);
    }
    let upgrade = headers
        .get(header::UPGRADE)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"websocket"));
    // A page of another site may send simple POSTs here, or open a WebSocket (which no
    // same-origin rule covers); a browser names the page's origin, so refuse both when the
    // origin is not this host.
    if upgrade || !matches!(*method, Method::GET | Method::HEAD) {
        access::origin_is_own(headers).map_err(AppError::Forbidden)?;
    }
    Ok(())
}

/// The body of `POST /api/login`: JSON `{"token": "..."}` or the sign-in form's fields.
#[derive(Debug, serde::Deserialize)]
struct SignIn {
    token: String,
}

/// `POST /api/login`: the lab token (JSON, or the form of `/login`) for a session cookie.
/// JSON is answered 204, the form with a redirect to the page.
async fn sign_in(State(state): State<AppState>, headers: HeaderMap, body: Bytes) -> Response {
    let form = headers
        .get(header::CONTENT_TYPE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.starts_with("application/x-www-form-urlencoded"));
    let given: Option<SignIn> = if form {
        form_field(&body, "token").map(|token| SignIn { token })
    } else {
        serde_json::from_slice(&body).ok()
    };
    let Some(given) = given else {
        return AppError::BadRequest(
            "send the lab token as JSON {\"token\": \"...\"} or as the form field token".into(),
        )
        .into_response();
    };
    let Some(lab) = &state.lab else {
        // On loopback there is nothing to sign in to.
        return StatusCode::NO_CONTENT.into_response();
    };
    if !lab.is_token(&given.token) {
        return AppError::Unauthorized.into_response();
    }
    let cookie = match lab.sign_in() {
        Ok(cookie) => cookie,
        Err(e) => return AppError::Internal(e.to_string()).into_response(),
    };
    if form {
        (
            StatusCode::SEE_OTHER,
            [
                (header::SET_COOKIE, cookie),
                (header::LOCATION, "/".to_owned()),
            ],
        )
            .into_response()
    } else {
        (StatusCode::NO_CONTENT, [(header::SET_COOKIE, cookie)]).into_response()
    }
}

/// One field of an `application/x-www-form-urlencoded` body (WHATWG URL §5.1).
fn form_field(body: &[u8], name: &str) -> Option<String> {
    let text = std::str::from_utf8(body).ok()?;
    text.split('&').find_map(|pair| {
        let (n, v) = pair.split_once('=')?;
        (n == name).then(|| percent_decode(&v.replace('+', " ")))
    })
}

fn percent_decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |b: u8| (b as char).to_digit(16);
        if bytes[i] == b'%' && i + 2 < bytes.len() {
            if let (Some(h), Some(l)) = (hex(bytes[i + 1]), hex(bytes[i + 2])) {
                out.push((h * 16 + l) as u8);
                i += 3;
                continue;
            }
        }
        out.push(bytes[i]);
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// `POST /api/logout`: forgets this browser's sign-in.
async fn sign_out(State(state): State<AppState>, headers: HeaderMap) -> Response {
    match &state.lab {
        Some(lab) => (
            StatusCode::NO_CONTENT,
            [(header::SET_COOKIE, lab.sign_out(&headers))],
        )
            .into_response(),
        None => StatusCode::NO_CONTENT.into_response(),
    }
}

/// `GET /login`: a form for the lab token, without script.
async fn sign_in_page() -> Response {
    (
        [
            (header::CONTENT_TYPE, assets::HTML),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        SIGN_IN_PAGE,
    )
        .into_response()
}

const SIGN_IN_PAGE: &str = r#"<!doctype html><html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1"><title>LapTrace · sign in</title><style>body{font:15px/1.5 system-ui,sans-serif;background:#1d2127;color:#d9dee5;display:grid;place-items:center;height:100vh;margin:0}form{display:grid;gap:.6em;min-width:22em}input{font:inherit;padding:.4em;background:#191d22;color:inherit;border:1px solid #363d47}button{font:inherit;padding:.4em;background:#4f8ff0;color:#0d1116;border:0}</style></head><body><form method="post" action="/api/login"><h1>LapTrace</h1><label for="token">Lab token (in DATA_DIR/lab-token, or the ?token= link laptrace printed at its first start)</label><input id="token" name="token" type="password" autocomplete="current-password" required><button type="submit">Sign in</button></form></body></html>"#;

/// The one error type of the handlers; answers `{"error": "..."}` with a sentence that says
/// what to do.
#[derive(Debug)]
pub enum AppError {
    /// Nothing at this path.
    NotFound(String),
    /// The request makes no sense; the sentence says why.
    BadRequest(String),
    /// Beyond loopback, a lab route without the lab's credential.
    Unauthorized,
    /// A `Host` this bridge does not answer for (DNS rebinding, or a name to allow).
    MisdirectedHost(String),
    /// A write from another site.
    Forbidden(String),
    /// The state forbids it now (a session is recording).
    Conflict(String),
    /// A body over [`MAX_BODY_BYTES`].
    TooLarge,
    /// Started without `--data-dir`.
    NoDataDir,
    /// Started without what this needs; the sentence says what to pass.
    Unavailable(String),
    /// At a limit for now (503 with `Retry-After`); the sentence says which.
    Busy(String),
    /// The disk is too full to record (507); the sentence says how full.
    InsufficientStorage(String),
    /// Our fault, or the disk's; logged where it is answered.
    Internal(String),
}

impl IntoResponse for AppError {
    fn into_response(self) -> Response {
        let (status, message) = match self {
            Self::NotFound(what) => (StatusCode::NOT_FOUND, format!("not found: {what}")),
            Self::BadRequest(why) => (StatusCode::BAD_REQUEST, why),
            Self::Unauthorized => (
                StatusCode::UNAUTHORIZED,
                "this bridge listens beyond loopback, so this needs the lab token: sign in at /login (or open the URL with ?token= that laptrace printed at its first start; the token is in DATA_DIR/lab-token); scripts send Authorization: Bearer <token>".to_owned(),
            ),
            Self::MisdirectedHost(why) => (StatusCode::MISDIRECTED_REQUEST, why),
            Self::Forbidden(why) => (StatusCode::FORBIDDEN, why),
            Self::Conflict(why) => (StatusCode::CONFLICT, why),
            Self::TooLarge => (
                StatusCode::PAYLOAD_TOO_LARGE,
                format!(
                    "the request body is larger than {} KiB; send less",
                    MAX_BODY_BYTES / 1024
                ),
            ),
            Self::NoDataDir => (
                StatusCode::SERVICE_UNAVAILABLE,
                "recording is off: start the bridge with --data-dir to record".to_owned(),
            ),
            Self::Unavailable(why) => (StatusCode::SERVICE_UNAVAILABLE, why),
            Self::InsufficientStorage(why) => (StatusCode::INSUFFICIENT_STORAGE, why),
            Self::Busy(why) => {
                let mut response =
                    (StatusCode::SERVICE_UNAVAILABLE, Json(json!({ "error": why }))).into_response();
                response
                    .headers_mut()
                    .insert(header::RETRY_AFTER, HeaderValue::from(server::RETRY_AFTER_S));
                return response;
            }
            Self::Internal(why) => {
                tracing::error!("{why}");
                (StatusCode::INTERNAL_SERVER_ERROR, why)
            }
        };
        (status, Json(json!({ "error": message }))).into_response()
    }
}

/// `GET /api/health`: beyond loopback and without the lab's credential, only that the
/// bridge runs and that it wants a sign-in (no paths, no counts, no devices).
async fn health(State(state): State<AppState>, headers: HeaderMap) -> Json<Value> {
    if !state.admits_lab(&headers) {
        return Json(json!({ "ok": true, "sign_in": true, "writes_need_token": true }));
    }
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
                "bridge_frames_dropped": s.bridge_frames_dropped,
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
    let recording = match &state.sessions {
        None => Value::Null,
        Some(sessions) => json!({
            "data_dir": sessions.data_dir().display().to_string(),
            "recorder": sessions.recorder_counts(),
        }),
    };
    Json(json!({
        "version": env!("CARGO_PKG_VERSION"),
        "app_built": assets::app_built(),
        "sources": sources,
        "clients": state.clients(),
        "devices": devices,
        "recording": recording,
        "ok": true,
        "sign_in": false,
        "writes_need_token": state.lab.is_some(),
    }))
}

/// Client-side routes (such as `/s/<token>`) get the app; `/pkg` and `/api` never do, so a
/// missing file or endpoint is a clear 404 rather than a page of HTML.
async fn fallback(method: Method, uri: Uri, headers: HeaderMap) -> Result<Response, AppError> {
    let path = uri.path();
    let reserved = ["/pkg", "/api", "/ws"]
        .iter()
        .any(|prefix| path == *prefix || path.starts_with(&format!("{prefix}/")));
    if (method == Method::GET || method == Method::HEAD) && !reserved {
        Ok(assets::page(&headers))
    } else {
        Err(AppError::NotFound(path.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tower::ServiceExt as _;

    async fn export_status(app: Router) -> (StatusCode, Option<HeaderValue>) {
        let request = axum::http::Request::get("/api/sessions/0123abcd/export.csv")
            .header(header::HOST, "127.0.0.1:8080")
            .body(axum::body::Body::empty())
            .unwrap();
        let response = app.oneshot(request).await.unwrap();
        (
            response.status(),
            response.headers().get(header::RETRY_AFTER).cloned(),
        )
    }

    #[tokio::test]
    async fn past_the_heavy_requests_cap_a_report_or_export_is_refused_with_retry_after() {
        let state = AppState::new(Relay::new());
        // Without --data-dir the export says so (503, no Retry-After): it ran.
        let (ran, retry) = export_status(app(state.clone())).await;
        assert_eq!((ran, retry), (StatusCode::SERVICE_UNAVAILABLE, None));
        let held: Vec<_> = (0..MAX_HEAVY_REQUESTS)
            .map(|_| state.heavy.clone().try_acquire_owned().unwrap())
            .collect();
        let (refused, retry) = export_status(app(state.clone())).await;
        assert_eq!(refused, StatusCode::SERVICE_UNAVAILABLE);
        assert_eq!(retry.as_ref().map(|v| v.as_bytes()), Some(&b"5"[..]));
        drop(held);
        assert_eq!(export_status(app(state)).await.1, None);
    }

    #[test]
    fn form_fields_are_decoded() {
        assert_eq!(
            form_field(b"a=1&token=x%2By+z", "token").as_deref(),
            Some("x+y z")
        );
        assert_eq!(
            form_field(b"token=%zz%4", "token").as_deref(),
            Some("%zz%4")
        );
        assert_eq!(form_field(b"tokens=1", "token"), None);
    }
}
