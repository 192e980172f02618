//! What the comparison with an expert costs, by session length: the alignment as it is
//! ([`CompareSettings::default`]: paths capped at 1000 points, headings tried on 250) beside
//! the same banded DTW without the caps (every 5 Hz point, headings at full resolution),
//! in the same run. Memory is the DTW's cost matrix (12 bytes a cell); before only the
//! band was stored, the whole `n × m` grid was.
//!
//! ```text
//! cargo run --release -p laptrace-core --example compare_bench
//! ```
//!
//! The paths: the same laps of a figure (one a minute) at two paces (the expert 20 % faster
//! on average, at a non-uniform pace),
//! turned by 70°, with 2 mm of noise; the found heading and distance are printed, so a
//! cap that lost the alignment would show.

// A program, not the library: it reads the clock (core/clippy.toml keeps it out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::time::Instant;

use glam::{DQuat, DVec3};
use laptrace_core::compare::{align, CompareSettings, TimedPath};

/// A tip path of `minutes` at 5 Hz: `laps` of a figure, time warped by `warp`.
fn path(minutes: f64, laps: f64, warp: impl Fn(f64) -> f64, seed: u64) -> (Vec<f64>, Vec<DVec3>) {
    let n = (minutes * 60.0 * 5.0) as usize + 1;
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 4e-3
    };
    let time_s: Vec<f64> = (0..n).map(|i| i as f64 / 5.0).collect();
    let tip_m = (0..n)
        .map(|i| {
            let u = warp(i as f64 / (n - 1) as f64) * laps * std::f64::consts::TAU;
            DVec3::new(
                0.05 * u.sin() + noise(),
                0.03 * (2.0 * u).sin() + noise(),
                -0.1 + 0.01 * u.cos() + noise(),
            )
        })
        .collect();
    (time_s, tip_m)
}

fn main() {
    let capped = CompareSettings::default();
    let uncapped = CompareSettings {
        max_points: usize::MAX,
        coarse_points: usize::MAX,
        ..capped
    };
    println!("| session | points (5 Hz) | DTW cells kept, capped | capped: time | uncapped band: time | ratio | full grid before (memory) | heading, distance (capped / uncapped) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for minutes in [5.0, 20.0, 60.0] {
        let (ta, pa) = path(minutes, minutes, |x| x, 1);
        let (tb, pb) = path(minutes / 1.2, minutes, |x| x * x * (3.0 - 2.0 * x), 2);
        let turn = DQuat::from_rotation_z(-70f64.to_radians());
        let pb: Vec<DVec3> = pb.iter().map(|p| turn * *p).collect();
        let a = TimedPath::new(&ta, &pa);
        let b = TimedPath::new(&tb, &pb);
        let timed = |s: &CompareSettings| {
            let t = Instant::now();
            let al = align(a, b, s).expect("valid paths");
            (t.elapsed().as_secs_f64(), al)
        };
        let (t_cap, al_cap) = timed(&capped);
        // Without the caps an hour is 18 001 × 15 001 points: 1.6 GB in the band alone.
        let uncapped_run = (minutes <= 20.0).then(|| timed(&uncapped));
        let n = ta.len().min(capped.max_points);
        let m = (tb.len() as f64 * n as f64 / ta.len() as f64) as usize;
        let band = (capped.band_fraction * n as f64).ceil() as usize;
        let cells = n * (2 * band + 1).min(m);
        let full_gb = ta.len() as f64 * tb.len() as f64 * 12.0 / 1e9;
        let (t_unc, ratio, unc_words) = match &uncapped_run {
            Some((t, al)) => (
                format!("{:.3} s", t),
                format!("{:.0}×", t / t_cap),
                format!(
                    "{:.1}° / {:.1}°, {:.2} / {:.2} mm",
                    al_cap.heading_rad.to_degrees(),
                    al.heading_rad.to_degrees(),
                    al_cap.distance_m * 1e3,
                    al.distance_m * 1e3
                ),
            ),
            None => (
                "not run (1.6 GB)".into(),
                "—".into(),
                format!(
                    "{:.1}°, {:.2} mm",
                    al_cap.heading_rad.to_degrees(),
                    al_cap.distance_m * 1e3
                ),
            ),
        };
        println!(
            "| {minutes:.0} min | {} × {} | ≤ {cells} ({:.1} MB) | {t_cap:.3} s | {t_unc} | {ratio} | {:.2} GB | {unc_words} |",
            ta.len(),
            tb.len(),
            cells as f64 * 12.0 / 1e6,
            full_gb
        );
    }
}
