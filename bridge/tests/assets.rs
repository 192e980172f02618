//! The embedded web app over real HTTP from the real `laptrace serve`: the copy each
//! `Accept-Encoding` gets (brotli, gzip, none), its bytes decompressed against the file in
//! `web/dist/pkg` (and `index.html`), `ETag` and `If-None-Match` → 304, `Vary` and
//! `Cache-Control`.
//!
//! Needs the app built into the binary (`cargo xtask build-web` before the bridge is built,
//! as `cargo xtask test` does); without it, it checks the page that says how to build it,
//! and fails in CI, where the app must have been built.

mod common;

use std::io::Read as _;
use std::path::PathBuf;

use common::{http, Bridge, HttpResponse};
use laptrace_bridge::http::assets;

/// The repository's root.
fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

async fn get(base: &str, path: &str, headers: &[(&str, &str)]) -> HttpResponse {
    http(base, "GET", path, headers, &[]).await
}

fn decoded(response: &HttpResponse) -> Vec<u8> {
    let mut out = Vec::new();
    match response.header("content-encoding") {
        None => out.clone_from(&response.body),
        Some("br") => {
            brotli_decompressor::Decompressor::new(&response.body[..], 64 * 1024)
                .read_to_end(&mut out)
                .unwrap();
        }
        Some("gzip") => {
            flate2::read::GzDecoder::new(&response.body[..])
                .read_to_end(&mut out)
                .unwrap();
        }
        Some(other) => panic!("unexpected content-encoding {other}"),
    }
    out
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn assets_are_served_precompressed_by_accept_encoding_with_etags() {
    let bridge = Bridge::serve(&[]);
    let base = bridge.url.clone();
    if !assets::app_built() {
        assert!(
            std::env::var_os("CI").is_none(),
            "the web app is not embedded: CI must run `cargo xtask build-web` before the bridge is built"
        );
        eprintln!("web/dist/pkg was not built: checking the not-built page only");
        let page = get(&base, "/", &[("Accept-Encoding", "br")]).await;
        assert_eq!(page.status, 200);
        assert!(page.text().contains("cargo xtask run"), "{}", page.text());
        return;
    }

    let dist = root().join("web/dist/pkg");
    let mut files: Vec<(String, PathBuf)> = assets::PKG_FILES
        .iter()
        .map(|f| (format!("/pkg/{}", f.path), dist.join(f.path)))
        .collect();
    files.push(("/".to_owned(), root().join("index.html")));
    files.push(("/s/0123456789abcdef".to_owned(), root().join("index.html")));
    assert!(files.iter().any(|(p, _)| p.ends_with(".wasm")), "{files:?}");

    let mut wasm_sizes = Vec::new();
    for (path, source) in &files {
        let source_bytes = std::fs::read(source).unwrap();
        let mut tags = Vec::new();
        for (accept, want) in [
            (Some("gzip, deflate, br"), Some("br")),
            (Some("br;q=0.5, gzip;q=0.9"), Some("gzip")),
            (Some("gzip"), Some("gzip")),
            (Some("deflate"), None),
            (Some("br;q=0, gzip;q=0"), None),
            (None, None),
        ] {
            let headers: Vec<(&str, &str)> =
                accept.map(|a| ("Accept-Encoding", a)).into_iter().collect();
            let r = get(&base, path, &headers).await;
            let what = format!("GET {path} with Accept-Encoding {accept:?}");
            assert_eq!(r.status, 200, "{what}: {}", r.text());
            assert_eq!(r.header("content-encoding"), want, "{what}");
            assert_eq!(r.header("vary"), Some("Accept-Encoding"), "{what}");
            assert_eq!(r.header("cache-control"), Some("no-cache"), "{what}");
            assert_eq!(
                r.header("content-length"),
                Some(r.body.len().to_string().as_str()),
                "{what}"
            );
            assert!(
                decoded(&r) == source_bytes,
                "{what}: the body does not decode to {}",
                source.display()
            );
            if want.is_some() {
                assert!(r.body.len() < source_bytes.len(), "{what}: not smaller");
            }
            let etag = r
                .header("etag")
                .unwrap_or_else(|| panic!("{what}: no ETag"));
            assert!(
                etag.starts_with('"') && etag.ends_with('"'),
                "{what}: a strong ETag, not {etag}"
            );
            // The same representation, asked for again with its tag: 304, no body.
            let mut again = headers.clone();
            again.push(("If-None-Match", etag));
            let r304 = get(&base, path, &again).await;
            assert_eq!(r304.status, 304, "{what} and If-None-Match {etag}");
            assert!(r304.body.is_empty(), "{what}: a 304 has no body");
            assert_eq!(r304.header("etag"), Some(etag), "{what}: 304's ETag");
            assert_eq!(r304.header("vary"), Some("Accept-Encoding"));
            if path.ends_with(".wasm") {
                wasm_sizes.push((want.unwrap_or("identity"), r.body.len()));
            }
            tags.push((want, etag.to_owned()));
        }
        // Each coding has its own tag; a tag of another coding or an old build is no match.
        let tag_of = |c| tags.iter().find(|(w, _)| *w == c).unwrap().1.clone();
        let (br, gz, id) = (tag_of(Some("br")), tag_of(Some("gzip")), tag_of(None));
        assert!(br != gz && gz != id && br != id, "{path}: {br} {gz} {id}");
        let other = get(
            &base,
            path,
            &[("Accept-Encoding", "br"), ("If-None-Match", &gz)],
        )
        .await;
        assert_eq!(other.status, 200, "{path}: the gzip tag for the br copy");
        let stale = get(&base, path, &[("If-None-Match", "\"0123\", W/\"x\"")]).await;
        assert_eq!(stale.status, 200, "{path}: an unknown tag");
        let weak = get(&base, path, &[("If-None-Match", &format!("\"0\", W/{id}"))]).await;
        assert_eq!(weak.status, 304, "{path}: If-None-Match compares weakly");
        // Nothing acceptable at all.
        let refused = get(&base, path, &[("Accept-Encoding", "identity;q=0, zstd")]).await;
        assert_eq!(refused.status, 406, "{path}: {}", refused.text());
        // HEAD: the headers of GET, no body.
        let head = http(&base, "HEAD", path, &[("Accept-Encoding", "br")], &[]).await;
        assert_eq!(head.status, 200);
        assert_eq!(head.header("content-encoding"), Some("br"));
        assert_eq!(head.header("etag"), Some(br.as_str()));
        assert!(head.body.is_empty());
    }
    eprintln!("wasm over the wire: {wasm_sizes:?}");
    assert_eq!(
        get(&base, "/pkg/laptrace_web_bg.wasm.br", &[]).await.status,
        404,
        "a copy is not a file of its own"
    );
    assert!(
        !bridge.stderr().contains("without a compressed copy"),
        "{}",
        bridge.stderr()
    );
}
