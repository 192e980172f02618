//! What the page's URL asks for: which graphics backend, and where the bridge's WebSocket is.

use thiserror::Error;

/// The graphics backend the app ended up with, named as the status line shows it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GraphicsBackend {
    WebGpu,
    WebGl2,
}

impl GraphicsBackend {
    /// Human-readable name for the status text.
    pub fn label(self) -> &'static str {
        match self {
            Self::WebGpu => "WebGPU",
            Self::WebGl2 => "WebGL2",
        }
    }

    /// Stable lower-case name, as used in `?backend=` and in `data-backend`.
    pub fn key(self) -> &'static str {
        match self {
            Self::WebGpu => "webgpu",
            Self::WebGl2 => "webgl2",
        }
    }
}

/// Which backend to try: the browser's best by default, or one forced by `?backend=`
/// (tests use it to cover both on one machine).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BackendRequest {
    #[default]
    Auto,
    Force(GraphicsBackend),
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum ConfigError {
    #[error("unknown graphics backend `{0}` in the URL: use ?backend=webgpu or ?backend=webgl2")]
    UnknownBackend(String),
}

/// The value of `key` in a `location.search` string such as `"?backend=webgl2&x=1"`
/// (`""` for a bare `?key`). Values here are plain words, so no percent-decoding.
pub(crate) fn query_value<'a>(search: &'a str, key: &str) -> Option<&'a str> {
    let query = search.strip_prefix('?').unwrap_or(search);
    query
        .split('&')
        .map(|pair| pair.split_once('=').unwrap_or((pair, "")))
        .find(|(k, _)| *k == key)
        .map(|(_, value)| value)
}

/// Whether to connect to the bridge: `?connect=0` shows the empty scene only, which is
/// what a test compares a live view against.
pub fn connect_from_query(search: &str) -> bool {
    !matches!(query_value(search, "connect"), Some("0" | "false" | "no"))
}

/// Whether the camera frames the path by itself: `?autoframe=0` keeps the default view, so
/// that a test can compare a live view with the empty scene pixel for pixel.
pub fn autoframe_from_query(search: &str) -> bool {
    !matches!(query_value(search, "autoframe"), Some("0" | "false" | "no"))
}

impl BackendRequest {
    /// Reads `backend=` from a `location.search` string.
    pub fn from_query(search: &str) -> Result<Self, ConfigError> {
        match query_value(search, "backend") {
            None | Some("") | Some("auto") => Ok(Self::Auto),
            Some("webgpu") => Ok(Self::Force(GraphicsBackend::WebGpu)),
            Some("webgl2") | Some("webgl") => Ok(Self::Force(GraphicsBackend::WebGl2)),
            Some(other) => Err(ConfigError::UnknownBackend(other.to_owned())),
        }
    }
}

/// The bridge's WebSocket on the host that served the page: `wss:` when the page came over
/// `https:` (browsers refuse mixed content), `ws:` otherwise.
pub fn websocket_url(page_protocol: &str, page_host: &str) -> String {
    let scheme = if page_protocol == "https:" {
        "wss"
    } else {
        "ws"
    };
    format!("{scheme}://{page_host}/ws")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backend_defaults_to_auto() {
        assert_eq!(BackendRequest::from_query(""), Ok(BackendRequest::Auto));
        assert_eq!(BackendRequest::from_query("?"), Ok(BackendRequest::Auto));
        assert_eq!(
            BackendRequest::from_query("?session=abc"),
            Ok(BackendRequest::Auto)
        );
        assert_eq!(
            BackendRequest::from_query("?backend=auto"),
            Ok(BackendRequest::Auto)
        );
    }

    #[test]
    fn backend_can_be_forced() {
        assert_eq!(
            BackendRequest::from_query("?backend=webgpu"),
            Ok(BackendRequest::Force(GraphicsBackend::WebGpu))
        );
        assert_eq!(
            BackendRequest::from_query("?x=1&backend=webgl2"),
            Ok(BackendRequest::Force(GraphicsBackend::WebGl2))
        );
    }

    #[test]
    fn unknown_backend_is_an_error_that_says_what_to_write() {
        let err = BackendRequest::from_query("?backend=vulkan").unwrap_err();
        assert_eq!(err, ConfigError::UnknownBackend("vulkan".into()));
        assert!(err.to_string().contains("?backend=webgl2"));
    }

    #[test]
    fn connects_unless_told_not_to() {
        assert!(connect_from_query(""));
        assert!(connect_from_query("?backend=webgpu"));
        assert!(connect_from_query("?connect=1"));
        assert!(!connect_from_query("?backend=webgpu&connect=0"));
        assert!(!connect_from_query("?connect=false"));
    }

    #[test]
    fn autoframes_unless_told_not_to() {
        assert!(autoframe_from_query("?backend=webgpu"));
        assert!(!autoframe_from_query("?backend=webgpu&autoframe=0"));
    }

    #[test]
    fn websocket_follows_page_scheme_and_host() {
        assert_eq!(
            websocket_url("http:", "127.0.0.1:8080"),
            "ws://127.0.0.1:8080/ws"
        );
        assert_eq!(
            websocket_url("https:", "lab.example"),
            "wss://lab.example/ws"
        );
    }

    #[test]
    fn backend_names() {
        assert_eq!(GraphicsBackend::WebGpu.label(), "WebGPU");
        assert_eq!(GraphicsBackend::WebGl2.key(), "webgl2");
    }
}
