//! The bridge's sessions API over `fetch` (docs/SESSIONS-API.md), and the sign-in with the
//! lab token (docs/ACCESS.md): the token from `?token=` is exchanged once for the bridge's
//! `HttpOnly` session cookie, which every later request and the WebSocket carry by
//! themselves; the page keeps no token.

use js_sys::{ArrayBuffer, Promise, Uint8Array};
use serde::de::DeserializeOwned;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;
use web_sys::{Headers, RequestInit, Response};

use super::dom;
use crate::route::take_query_param;
use crate::sessions::error_message;

/// Where older pages kept the lab token: read once to sign in, then removed.
const OLD_TOKEN_KEY: &str = "laptrace.labToken";

/// A failed call: the HTTP status (0 when the bridge did not answer) and a sentence.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ApiError {
    pub status: u16,
    pub message: String,
}

impl ApiError {
    fn unreachable(error: &JsValue) -> Self {
        web_sys::console::warn_1(
            &format!("LapTrace: request failed: {}", dom::js_error_text(error)).into(),
        );
        Self {
            status: 0,
            message: error_message(0, ""),
        }
    }

    pub fn not_found(&self) -> bool {
        self.status == 404
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.message)
    }
}

/// Takes `?token=` out of the address bar at once, so that it stays in no history entry, no
/// bookmark and no link someone copies; returns it (or a token an older page kept in
/// localStorage, which is removed).
pub fn take_token_from_url() -> Option<String> {
    let window = web_sys::window()?;
    let from_storage = window.local_storage().ok().flatten().and_then(|storage| {
        let token = storage.get_item(OLD_TOKEN_KEY).ok().flatten();
        let _ = storage.remove_item(OLD_TOKEN_KEY);
        token
    });
    let location = window.location();
    let search = location.search().ok()?;
    let (token, rest) = take_query_param(&search, "token");
    let Some(token) = token.filter(|t| !t.is_empty()) else {
        return from_storage.filter(|t| !t.is_empty());
    };
    let path = location.pathname().unwrap_or_else(|_| "/".into());
    let hash = location.hash().unwrap_or_default();
    if let Ok(history) = window.history() {
        let _ = history.replace_state_with_url(
            &JsValue::NULL,
            "",
            Some(&format!("{path}{rest}{hash}")),
        );
    }
    Some(token)
}

/// Signs in with the lab token: the bridge answers with its session cookie. A wrong token
/// is said on the console; the page then works as far as it may without one.
pub async fn sign_in(token: &str) {
    let body = serde_json::json!({ "token": token }).to_string();
    let result = match start("POST", "/api/login", Some(body)) {
        Ok(request) => response(request).await.map(|_| ()),
        Err(e) => Err(e),
    };
    if let Err(error) = result {
        web_sys::console::warn_1(
            &format!("LapTrace: signing in with the ?token= link failed: {error}").into(),
        );
    }
}

/// Starts a request (it runs while the caller does other things); `body` is JSON. The
/// session cookie goes with it by itself (fetch's default: same-origin credentials).
pub fn start(method: &str, url: &str, body: Option<String>) -> Result<Promise, ApiError> {
    let window = web_sys::window().ok_or_else(|| ApiError::unreachable(&"no window".into()))?;
    let init = RequestInit::new();
    init.set_method(method);
    let headers = Headers::new().map_err(|e| ApiError::unreachable(&e))?;
    if let Some(body) = body {
        let _ = headers.set("Content-Type", "application/json");
        init.set_body(&JsValue::from_str(&body));
    }
    init.set_headers(&headers);
    Ok(window.fetch_with_str_and_init(url, &init))
}

/// Waits for a started request; an answer that is not 2xx becomes an [`ApiError`] with
/// the bridge's own sentence.
pub async fn response(request: Promise) -> Result<Response, ApiError> {
    let response: Response = JsFuture::from(request)
        .await
        .map_err(|e| ApiError::unreachable(&e))?
        .unchecked_into();
    if response.ok() {
        return Ok(response);
    }
    let status = response.status();
    let body = text_of(&response).await.unwrap_or_default();
    Err(ApiError {
        status,
        message: error_message(status, &body),
    })
}

async fn text_of(response: &Response) -> Result<String, ApiError> {
    let promise = response.text().map_err(|e| ApiError::unreachable(&e))?;
    Ok(JsFuture::from(promise)
        .await
        .map_err(|e| ApiError::unreachable(&e))?
        .as_string()
        .unwrap_or_default())
}

/// Parses a JSON answer.
pub async fn json_of<T: DeserializeOwned>(response: &Response) -> Result<T, ApiError> {
    let text = text_of(response).await?;
    serde_json::from_str(&text).map_err(|error| ApiError {
        status: response.status(),
        message: format!("the bridge sent an answer this page cannot read ({error})"),
    })
}

/// The bytes of an answer.
pub async fn bytes_of(response: &Response) -> Result<Vec<u8>, ApiError> {
    let promise = response
        .array_buffer()
        .map_err(|e| ApiError::unreachable(&e))?;
    let buffer: ArrayBuffer = JsFuture::from(promise)
        .await
        .map_err(|e| ApiError::unreachable(&e))?
        .unchecked_into();
    Ok(Uint8Array::new(&buffer).to_vec())
}

/// `GET url` as JSON.
pub async fn get_json<T: DeserializeOwned>(url: &str) -> Result<T, ApiError> {
    let response = response(start("GET", url, None)?).await?;
    json_of(&response).await
}

/// A write (`POST`, `DELETE`) with an optional JSON body; the answer's JSON, if any.
pub async fn write(method: &str, url: &str, body: Option<String>) -> Result<String, ApiError> {
    let response = response(start(method, url, body)?).await?;
    text_of(&response).await
}
