//! The web app embedded at build time (see `build.rs`): `index.html` and `web/dist/pkg/*`.

/// One embedded file of `web/dist/pkg`.
#[derive(Debug)]
pub struct EmbeddedFile {
    /// Path relative to `pkg/`, with `/` separators (wasm-bindgen may write `snippets/...`).
    pub path: &'static str,
    /// The `Content-Type` to serve it with.
    pub content_type: &'static str,
    /// The file's bytes.
    pub bytes: &'static [u8],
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

/// The page served at `/` and for client-side routes.
pub fn index_html() -> &'static [u8] {
    match INDEX_HTML {
        Some(bytes) if app_built() => bytes,
        _ => NOT_BUILT_HTML.as_bytes(),
    }
}

/// The embedded file at `path` under `pkg/`, if any.
pub fn pkg_file(path: &str) -> Option<&'static EmbeddedFile> {
    PKG_FILES.iter().find(|f| f.path == path)
}
