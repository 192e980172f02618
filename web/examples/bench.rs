//! The live tracker's throughput natively, on the input the browser's wasm build gets
//! (`laptrace_web::bench`): one line of JSON, `{"samples":…,"samples_per_s":…,"checksum":…}`.
//!
//! ```text
//! cargo run --release -p laptrace-web --example bench -- [SAMPLES] [RUNS]   # default 1000000 5
//! ```
//!
//! `cargo xtask bench` compares it with `tests/browser/bench.mjs` (the same code as wasm in
//! headless Chromium); the browser tests compare the checksums.

use std::process::ExitCode;
use std::time::Instant;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let parse = |i: usize, default: u64| -> Option<u64> {
        args.get(i).map_or(Some(default), |a| a.parse().ok())
    };
    let (Some(samples), Some(runs)) = (parse(0, 1_000_000), parse(1, 5)) else {
        eprintln!("usage: bench [SAMPLES] [RUNS] (whole numbers)");
        return ExitCode::FAILURE;
    };
    let t0 = Instant::now();
    let result =
        laptrace_web::bench::run(samples as usize, runs as u32, || t0.elapsed().as_secs_f64());
    println!("{}", result.to_json());
    ExitCode::SUCCESS
}
