//! Building the browser app: cargo for wasm32, wasm-bindgen into `web/dist/pkg`, binaryen's
//! `wasm-opt` over the module, then a brotli and a gzip copy beside every file the bridge
//! embeds (`web/dist/pkg/*` and `index.html`), so it serves them precompressed.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use anyhow::{bail, Context, Result};

use crate::sh;

/// The wasm-bindgen CLI must match the `wasm-bindgen` crate exactly (pinned in web/Cargo.toml).
pub const WASM_BINDGEN_VERSION: &str = "0.2.130";

/// `wasm-opt`'s optimisation level. Measured on this app (binaryen 132, December 2026):
/// `-Oz` takes the module from 3.96 MB to 2.75 MB (0.84 MB brotli, 1.10 MB gzip), with the
/// same poses (`bench.mjs`'s checksums) and instrument-mode throughput as wasm within the
/// noise of a loaded two-core machine of the unoptimised module's (10-14 k samples/s
/// both); the page ships `-Oz`. `LAPTRACE_WASM_OPT` overrides it (`-O3`, or `none` to skip
/// wasm-opt) for measuring.
const WASM_OPT_LEVEL: &str = "-Oz";

/// The features rustc's wasm32 target emits by default (Rust 1.82+): wasm-opt must accept
/// them in its input and may use them, and no others, in its output.
const WASM_FEATURES: &[&str] = &[
    "--enable-bulk-memory",
    "--enable-mutable-globals",
    "--enable-nontrapping-float-to-int",
    "--enable-sign-ext",
    "--enable-reference-types",
    "--enable-multivalue",
];

/// Builds `web/` for wasm32 (profile `wasm-release`), writes the JS glue and the wasm
/// module to `web/dist/pkg`, optimises the module and precompresses what the bridge serves.
pub fn build_web() -> Result<()> {
    sh::cargo(&[
        "build",
        "--locked",
        "-p",
        "laptrace-web",
        "--target",
        "wasm32-unknown-unknown",
        "--profile",
        "wasm-release",
    ])?;
    let wasm = sh::target_dir().join("wasm32-unknown-unknown/wasm-release/laptrace_web.wasm");
    let out_dir = sh::root().join("web/dist/pkg");
    let mut cmd = Command::new(crate::setup::wasm_bindgen_path());
    cmd.args([
        "--target",
        "web",
        "--no-typescript",
        "--out-name",
        "laptrace_web",
        "--out-dir",
    ])
    .arg(&out_dir)
    .arg(&wasm);
    sh::exec(cmd)?;
    let wasm_out = out_dir.join("laptrace_web_bg.wasm");
    let raw_len = file_len(&wasm_out)?;
    let level = std::env::var("LAPTRACE_WASM_OPT").unwrap_or_else(|_| WASM_OPT_LEVEL.to_owned());
    if level == "none" {
        eprintln!("web app: wasm-opt skipped (LAPTRACE_WASM_OPT=none)");
    } else {
        wasm_opt(&wasm_out, &level)?;
    }
    let opt_len = file_len(&wasm_out)?;
    let dist = sh::root().join("web/dist");
    precompress_all(&out_dir, &sh::root().join("index.html"), &dist)?;
    let br = file_len(&with_suffix(&wasm_out, "br"))?;
    let gz = file_len(&with_suffix(&wasm_out, "gz"))?;
    eprintln!(
        "web app: {}: {raw_len} bytes from wasm-bindgen, {opt_len} after wasm-opt {level}, \
         {br} brotli, {gz} gzip",
        wasm_out.display()
    );
    Ok(())
}

fn file_len(path: &Path) -> Result<u64> {
    Ok(std::fs::metadata(path)
        .with_context(|| format!("cannot read {}", path.display()))?
        .len())
}

/// `path` with `.suffix` appended to its file name (`a.wasm` → `a.wasm.br`).
fn with_suffix(path: &Path, suffix: &str) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".");
    name.push(suffix);
    path.with_file_name(name)
}

/// Runs npm binaryen's `wasm-opt` over `wasm` in place (through a temporary file, so a
/// failure leaves the unoptimised module, never a half-written one).
fn wasm_opt(wasm: &Path, level: &str) -> Result<()> {
    let tool = crate::setup::ensure_wasm_opt()?;
    let tmp = with_suffix(wasm, "opt.tmp");
    let started = Instant::now();
    let mut cmd = Command::new("node");
    cmd.arg(&tool)
        .arg(level)
        .args(WASM_FEATURES)
        .arg(wasm)
        .arg("-o")
        .arg(&tmp);
    sh::exec(cmd).context("wasm-opt failed")?;
    std::fs::rename(&tmp, wasm)
        .with_context(|| format!("cannot replace {} with {}", wasm.display(), tmp.display()))?;
    eprintln!(
        "web app: wasm-opt {level} in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// Writes `F.br` (brotli) and `F.gz` (gzip) beside every file `F` under `pkg_dir`, and
/// `index.html`'s as `dist_dir/index.html.{br,gz}`; old ones are removed first, so none is
/// left from a file that is gone.
fn precompress_all(pkg_dir: &Path, index_html: &Path, dist_dir: &Path) -> Result<()> {
    let mut sources = Vec::new();
    collect(pkg_dir, &mut sources)?;
    sources.retain(|p| {
        let is_copy = p.extension().is_some_and(|e| e == "br" || e == "gz");
        if is_copy {
            let _ = std::fs::remove_file(p);
        }
        !is_copy
    });
    let started = Instant::now();
    for source in &sources {
        precompress(source, source)?;
    }
    if index_html.is_file() {
        precompress(index_html, &dist_dir.join("index.html"))?;
    }
    eprintln!(
        "web app: {} files precompressed (brotli, gzip) in {:.1} s",
        sources.len() + 1,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}

fn collect(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    for entry in std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))? {
        let path = entry?.path();
        if path.is_dir() {
            collect(&path, out)?;
        } else if path.is_file() {
            out.push(path);
        }
    }
    Ok(())
}

/// `source` compressed to `beside.br` and `beside.gz`, each written to a temporary name
/// and renamed, so the bridge's build never embeds a half-written copy.
fn precompress(source: &Path, beside: &Path) -> Result<()> {
    let bytes =
        std::fs::read(source).with_context(|| format!("cannot read {}", source.display()))?;
    let br = brotli_bytes(&bytes)?;
    let gz = gzip_bytes(&bytes)?;
    for (suffix, data) in [("br", br), ("gz", gz)] {
        let out = with_suffix(beside, suffix);
        let tmp = with_suffix(&out, "tmp");
        std::fs::write(&tmp, &data).with_context(|| format!("cannot write {}", tmp.display()))?;
        std::fs::rename(&tmp, &out)
            .with_context(|| format!("cannot rename {} to {}", tmp.display(), out.display()))?;
    }
    Ok(())
}

/// Brotli (RFC 7932) at its densest: quality 11, a 16 MiB window (`lgwin` 24, the format's
/// largest; every module here is smaller, so the whole file is in reach).
fn brotli_bytes(bytes: &[u8]) -> Result<Vec<u8>> {
    let params = brotli::enc::BrotliEncoderParams {
        quality: 11,
        lgwin: 24,
        size_hint: bytes.len(),
        ..Default::default()
    };
    let mut out = Vec::with_capacity(bytes.len() / 3);
    brotli::BrotliCompress(&mut &bytes[..], &mut out, &params).context("brotli")?;
    if out.is_empty() && !bytes.is_empty() {
        bail!("brotli wrote nothing");
    }
    Ok(out)
}

/// Gzip (RFC 1952) at deflate's best level.
fn gzip_bytes(bytes: &[u8]) -> Result<Vec<u8>> {
    let mut enc = flate2::write::GzEncoder::new(
        Vec::with_capacity(bytes.len() / 3),
        flate2::Compression::best(),
    );
    enc.write_all(bytes)?;
    Ok(enc.finish()?)
}
