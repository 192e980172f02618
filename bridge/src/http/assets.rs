//! The web app embedded at build time (see `build.rs`): `index.html` and `web/dist/pkg/*`,
//! each with the brotli and gzip copies `cargo xtask build-web` made of it.
//!
//! A response carries the copy the request's `Accept-Encoding` prefers (RFC 9110 §12.5.3,
//! q-values honoured, brotli before gzip before none at equal weight), `Vary:
//! Accept-Encoding`, and a strong `ETag` per representation (the file's SHA-1, with `-br` or
//! `-gzip` for a copy: RFC 9110 §8.8.3 gives each content coding its own tag). A matching
//! `If-None-Match` (weak comparison, §13.1.2) answers 304. Every file is `Cache-Control:
//! no-cache`: the names carry no hash, so a browser revalidates (a 304 when nothing changed)
//! and a rebuilt app is picked up on the next visit.
//!
//! The embedded files and their handlers live here; `http::app` mounts [`index`] at `/` (and
//! for the page's own routes) and [`pkg`] at `/pkg/{*path}`.

use std::sync::Once;

use axum::extract::Path;
use axum::http::{header, HeaderMap, HeaderValue, StatusCode};
use axum::response::{IntoResponse, Response};

/// One embedded file: `index.html` or a file of `web/dist/pkg`.
#[derive(Debug)]
pub struct EmbeddedFile {
    /// Path relative to `pkg/`, with `/` separators (wasm-bindgen may write `snippets/...`);
    /// `index.html` for the page.
    pub path: &'static str,
    /// The `Content-Type` to serve it with.
    pub content_type: &'static str,
    /// The file's bytes.
    pub bytes: &'static [u8],
    /// Its brotli copy (RFC 7932), checked at build time to decompress to `bytes`.
    pub br: Option<&'static [u8]>,
    /// Its gzip copy (RFC 1952), checked the same way.
    pub gzip: Option<&'static [u8]>,
    /// SHA-1 of `bytes`, hex: the `ETag`'s opaque part.
    pub sha1: &'static str,
    /// Why a copy is missing (empty when both are there): logged once at run time.
    pub uncompressed_because: &'static str,
}

include!(concat!(env!("OUT_DIR"), "/assets.rs"));

/// Content type of HTML pages.
pub const HTML: &str = "text/html; charset=utf-8";

/// Shown instead of the app when the binary was built without `web/dist/pkg`
/// (a plain `cargo build` on a fresh clone).
const NOT_BUILT_HTML: &str = "<!doctype html>
<html lang=\"en\"><head><meta charset=\"utf-8\"><title>LapTrace: app not built</title></head>
<body style=\"font-family: sans-serif; max-width: 40em; margin: 3em auto\">
<h1>LapTrace</h1>
<p>The bridge is running, but the web app was not built into this binary
(<code>web/dist/pkg</code> was missing when <code>laptrace</code> was compiled).</p>
<p>Run <code>cargo xtask run</code> from the repository root: it builds the wasm app and then
the bridge with the app embedded.</p>
<p>The WebSocket stream is live at <code>/ws</code> and the bridge's state at
<a href=\"/api/health\"><code>/api/health</code></a>.</p>
</body></html>
";

/// Whether the wasm app was embedded.
pub fn app_built() -> bool {
    INDEX_HTML.is_some() && !PKG_FILES.is_empty()
}

/// The page served at `/` and for client-side routes (uncompressed).
pub fn index_html() -> &'static [u8] {
    match &INDEX_HTML {
        Some(file) if app_built() => file.bytes,
        _ => NOT_BUILT_HTML.as_bytes(),
    }
}

/// The embedded file at `path` under `pkg/`, if any.
pub fn pkg_file(path: &str) -> Option<&'static EmbeddedFile> {
    PKG_FILES.iter().find(|f| f.path == path)
}

/// `GET /` and the page's own routes (`/s/<token>`, ...): `index.html`.
pub async fn index(headers: HeaderMap) -> Response {
    page(&headers)
}

/// [`index`] for a handler that has the request's headers at hand.
pub fn page(headers: &HeaderMap) -> Response {
    match &INDEX_HTML {
        Some(file) if app_built() => serve(file, headers),
        _ => (
            [
                (header::CONTENT_TYPE, HTML),
                (header::CACHE_CONTROL, "no-cache"),
            ],
            NOT_BUILT_HTML,
        )
            .into_response(),
    }
}

/// `GET /pkg/{*path}`: a file of the app, or 404 naming it.
pub async fn pkg(Path(path): Path<String>, headers: HeaderMap) -> Response {
    match pkg_file(&path) {
        Some(file) => serve(file, &headers),
        None => super::AppError::NotFound(format!("/pkg/{path}")).into_response(),
    }
}

/// A content coding the bridge has a copy in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Coding {
    /// Brotli, `br`.
    Br,
    /// `gzip`.
    Gzip,
    /// None: the file itself.
    Identity,
}

impl Coding {
    /// The name in `Accept-Encoding` and `Content-Encoding`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Br => "br",
            Self::Gzip => "gzip",
            Self::Identity => "identity",
        }
    }
}

/// The coding to answer with, from the request's `Accept-Encoding` values (RFC 9110
/// §12.5.3), among those `available` (in order of preference at equal weight; identity is
/// always available): the highest q-value wins. A coding not named takes the weight of `*`,
/// else 0, except identity, which is acceptable (last) unless refused by `identity;q=0` or
/// by `*;q=0` without naming it. No header: identity. `None`: nothing acceptable (406).
pub fn negotiate<'a>(
    accept_encoding: impl IntoIterator<Item = &'a str>,
    available: &[Coding],
) -> Option<Coding> {
    let mut named: Vec<(String, f64)> = Vec::new();
    for value in accept_encoding {
        for element in value.split(',') {
            let mut parts = element.split(';');
            let coding = parts.next().unwrap_or("").trim().to_ascii_lowercase();
            if coding.is_empty() {
                continue;
            }
            let mut q = Some(1.0);
            for param in parts {
                if let Some((k, v)) = param.split_once('=') {
                    if k.trim().eq_ignore_ascii_case("q") {
                        q = parse_qvalue(v.trim());
                    }
                }
            }
            // An element with a malformed weight is ignored, as if not sent.
            if let Some(q) = q {
                named.push((coding, q));
            }
        }
    }
    let weight = |name: &str| {
        named
            .iter()
            .find(|(c, _)| c == name || (name == "gzip" && c == "x-gzip"))
            .map(|(_, q)| *q)
    };
    let star = weight("*");
    let q_of = |c: Coding| match c {
        // Acceptable, but after every coding the client named with a weight.
        Coding::Identity => weight("identity").or(star).unwrap_or(IMPLICIT_IDENTITY_Q),
        _ => weight(c.name()).or(star).unwrap_or(0.0),
    };
    let mut best: Option<(Coding, f64)> = None;
    for &c in available.iter().chain([&Coding::Identity]) {
        let q = q_of(c);
        if q > 0.0 && best.is_none_or(|(_, b)| q > b) {
            best = Some((c, q));
        }
    }
    best.map(|(c, _)| c)
}

/// The weight of identity when `Accept-Encoding` names neither it nor `*`: below the least
/// qvalue a client can give (0.001), so any coding it named is preferred.
const IMPLICIT_IDENTITY_Q: f64 = 1e-4;

/// A qvalue (RFC 9110 §12.4.2): `0` to `1` with up to three decimals.
fn parse_qvalue(text: &str) -> Option<f64> {
    let valid = match text.split_once('.') {
        None => text == "0" || text == "1",
        Some((int, frac)) => {
            frac.len() <= 3
                && frac.bytes().all(|b| b.is_ascii_digit())
                && (int == "0" || (int == "1" && frac.bytes().all(|b| b == b'0')))
        }
    };
    valid.then(|| text.parse().ok()).flatten()
}

/// Whether `If-None-Match` values match `etag` (RFC 9110 §13.1.2: `*`, or any listed tag by
/// weak comparison, i.e. ignoring `W/`).
pub fn none_match(if_none_match: &[&str], etag: &str) -> bool {
    if_none_match.iter().flat_map(|v| v.split(',')).any(|tag| {
        let tag = tag.trim();
        tag == "*" || tag.strip_prefix("W/").unwrap_or(tag) == etag
    })
}

/// Logs, once per run, the files that are served uncompressed because a copy was missing
/// or stale when the binary was built.
fn log_uncompressed_once() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if !app_built() {
            return;
        }
        for file in INDEX_HTML.iter().chain(PKG_FILES) {
            if !file.uncompressed_because.is_empty() {
                tracing::warn!(
                    "serving {} without a compressed copy: {} (at build time; run `cargo xtask build-web` and rebuild)",
                    file.path,
                    file.uncompressed_because
                );
            }
        }
    });
}

/// `file` as the request's headers ask: its copy in the preferred coding, or 304.
fn serve(file: &'static EmbeddedFile, headers: &HeaderMap) -> Response {
    log_uncompressed_once();
    let mut available = Vec::with_capacity(2);
    if file.br.is_some() {
        available.push(Coding::Br);
    }
    if file.gzip.is_some() {
        available.push(Coding::Gzip);
    }
    let values = |name| {
        headers
            .get_all(name)
            .iter()
            .filter_map(|v| v.to_str().ok())
            .collect::<Vec<_>>()
    };
    let accept = values(header::ACCEPT_ENCODING);
    let coding = if accept.is_empty() {
        Coding::Identity
    } else {
        match negotiate(accept.iter().copied(), &available) {
            Some(c) => c,
            None => {
                return (
                    StatusCode::NOT_ACCEPTABLE,
                    [(header::VARY, "Accept-Encoding")],
                    format!(
                    "{} is available as br, gzip or identity; Accept-Encoding refused all three",
                    file.path
                ),
                )
                    .into_response()
            }
        }
    };
    let (body, etag) = match coding {
        Coding::Br => (
            file.br.unwrap_or(file.bytes),
            format!("\"{}-br\"", file.sha1),
        ),
        Coding::Gzip => (
            file.gzip.unwrap_or(file.bytes),
            format!("\"{}-gzip\"", file.sha1),
        ),
        Coding::Identity => (file.bytes, format!("\"{}\"", file.sha1)),
    };
    let mut out = HeaderMap::new();
    out.insert(header::VARY, HeaderValue::from_static("Accept-Encoding"));
    out.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    if let Ok(v) = HeaderValue::from_str(&etag) {
        out.insert(header::ETAG, v);
    }
    if none_match(&values(header::IF_NONE_MATCH), &etag) {
        return (StatusCode::NOT_MODIFIED, out).into_response();
    }
    out.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(file.content_type),
    );
    if coding != Coding::Identity {
        out.insert(
            header::CONTENT_ENCODING,
            HeaderValue::from_static(coding.name()),
        );
    }
    (out, body).into_response()
}

#[cfg(test)]
mod tests {
    use super::{negotiate, none_match, Coding};

    const BOTH: &[Coding] = &[Coding::Br, Coding::Gzip];

    #[test]
    fn accept_encoding_by_q_value() {
        let pick = |h: &str| negotiate([h], BOTH);
        // What Chromium and Firefox send.
        assert_eq!(pick("gzip, deflate, br, zstd"), Some(Coding::Br));
        assert_eq!(pick("gzip, deflate, br"), Some(Coding::Br));
        assert_eq!(pick("gzip"), Some(Coding::Gzip));
        assert_eq!(pick("x-gzip"), Some(Coding::Gzip));
        assert_eq!(pick("GZIP;Q=1"), Some(Coding::Gzip));
        assert_eq!(pick("br;q=0.5, gzip;q=0.8"), Some(Coding::Gzip));
        assert_eq!(pick("br;q=0.8, gzip;q=0.8"), Some(Coding::Br));
        assert_eq!(pick("br;q=0, gzip;q=0"), Some(Coding::Identity));
        assert_eq!(pick("deflate"), Some(Coding::Identity));
        assert_eq!(pick(""), Some(Coding::Identity));
        assert_eq!(pick("*"), Some(Coding::Br));
        assert_eq!(pick("*;q=0.1, identity;q=0.5"), Some(Coding::Identity));
        assert_eq!(pick("identity;q=0.001, gzip;q=0.002"), Some(Coding::Gzip));
        assert_eq!(pick("identity"), Some(Coding::Identity));
        // A malformed weight: the element is ignored.
        assert_eq!(pick("br;q=2, gzip"), Some(Coding::Gzip));
        assert_eq!(pick("br;q=0.5000"), Some(Coding::Identity));
        // Nothing acceptable.
        assert_eq!(pick("identity;q=0"), None);
        assert_eq!(pick("identity;q=0, gzip"), Some(Coding::Gzip));
        assert_eq!(negotiate(["identity;q=0"], &[]), None);
        assert_eq!(negotiate(["*;q=0"], &[]), None);
        assert_eq!(negotiate(["*;q=0, identity"], &[]), Some(Coding::Identity));
        // Several header lines are one list.
        assert_eq!(
            negotiate(["gzip;q=0.5", "br;q=0.9"], BOTH),
            Some(Coding::Br)
        );
        // Without the copies only identity is left.
        assert_eq!(negotiate(["br, gzip"], &[]), Some(Coding::Identity));
        assert_eq!(negotiate(["br, gzip"], &[Coding::Gzip]), Some(Coding::Gzip));
    }

    #[test]
    fn if_none_match_weak_comparison() {
        let tag = "\"abc-br\"";
        assert!(none_match(&["\"abc-br\""], tag));
        assert!(none_match(&["W/\"abc-br\""], tag));
        assert!(none_match(&["\"x\", \"abc-br\""], tag));
        assert!(none_match(&["\"x\"", "\"abc-br\""], tag));
        assert!(none_match(&["*"], tag));
        assert!(!none_match(&["\"abc\""], tag));
        assert!(!none_match(&["\"abc-gzip\""], tag));
        assert!(!none_match(&[], tag));
    }
}
