//! The validation of the motion metrics on the simulator:
//!
//! (a) each metric on the tracker's offline output against the same metric on the ground
//!     truth, 5-minute peg transfers, both sensor models;
//! (b) 1 mm of white noise (σ per axis, every 1 kHz sample) on the truth → path length;
//! (c) how well each metric separates simulated expert-like from novice-like trainees
//!     (Cohen's d, AUC), on truth and on the tracker's output.
//!
//! ```text
//! cargo run --release -p laptrace-core --example metrics_bench                 # all three
//! cargo run --release -p laptrace-core --example metrics_bench -- --quick      # fewer seeds
//! ```
//!
//! Seeds: the accuracy and noise cases use 11-14 (the instrument bench's held-out seeds);
//! cohort subjects are 101-110 (experts) and 201-210 (novices); the skill ranges were set
//! looking at subjects 1-4 only. Runs on two threads (`std::thread::scope`).

// A program, not the library: it reads its arguments, files and clocks (core/clippy.toml
// keeps those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::time::Instant;

use laptrace_core::instrument::bench::simulate;
use laptrace_core::metrics::eval::{
    accuracy_config, auc, cohen_d, cohort_config, evaluate, truth_trajectory, with_tip_noise,
    Paired, ACCURACY_TARGETS,
};
use laptrace_core::metrics::{instrument_metrics, MetricSettings, TrajectorySample};
use laptrace_core::sim::rng::Rng;
use laptrace_core::sim::{Cohort, SensorModel, SimConfig};
use laptrace_core::Pass;

/// Threads the runs share (the machines this runs on have two cores).
const THREADS: usize = 2;

#[path = "common/parallel.rs"]
mod parallel;
use parallel::parallel;

fn sensor_name(s: SensorModel) -> &'static str {
    match s {
        SensorModel::SeedAnalog => "analog",
        SensorModel::Mpu6050 => "MPU-6050",
    }
}

fn rel_error(tracked: f64, truth: f64) -> f64 {
    (tracked - truth) / truth.abs()
}

fn accuracy(seeds: &[u64], settings: &MetricSettings) {
    let sensors = [SensorModel::SeedAnalog, SensorModel::Mpu6050];
    let cases: Vec<SimConfig> = sensors
        .iter()
        .flat_map(|&s| {
            seeds
                .iter()
                .map(move |&seed| accuracy_config(s, 1000.0, seed))
        })
        .collect();
    let start = Instant::now();
    let results = parallel(&cases, THREADS, |c| evaluate(c, Pass::Offline, settings));
    println!(
        "## (a) Tracker output (offline) vs ground truth: 5-minute tasks at 1 kHz, seeds {:?}",
        seeds
    );
    println!();
    println!("Relative error (tracked − truth) / |truth|: mean | worst per sensor; target where the issue sets one.");
    println!();
    println!("| metric | truth (first seed, analog) | analog mean | analog worst | MPU-6050 mean | MPU-6050 worst | target | met on |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let names: Vec<&str> = laptrace_core::metrics::InstrumentMetrics::default()
        .named()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    for (k, name) in names.iter().enumerate() {
        let mut cells = Vec::new();
        let target = ACCURACY_TARGETS
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, t)| *t);
        let (mut met, mut total) = (0, 0);
        let first_truth = match &results[0] {
            Ok(p) => p.truth.named()[k].1,
            Err(_) => f64::NAN,
        };
        for (si, _) in sensors.iter().enumerate() {
            let errs: Vec<f64> = results[si * seeds.len()..(si + 1) * seeds.len()]
                .iter()
                .map(|r| match r {
                    Ok(p) => rel_error(p.tracked.named()[k].1, p.truth.named()[k].1),
                    Err(_) => f64::NAN,
                })
                .collect();
            if let Some(t) = target {
                met += errs.iter().filter(|e| e.abs() <= t).count();
                total += errs.len();
            }
            let mean = errs.iter().sum::<f64>() / errs.len() as f64;
            let worst = errs.iter().copied().fold(0.0f64, |a, e| {
                if e.abs() > a.abs() || e.is_nan() {
                    e
                } else {
                    a
                }
            });
            cells.push(format!("{:+.1} %", mean * 100.0));
            cells.push(format!("{:+.1} %", worst * 100.0));
        }
        let (t, m) = match target {
            Some(t) => (format!("±{:.0} %", t * 100.0), format!("{met}/{total}")),
            None => ("—".to_owned(), "—".to_owned()),
        };
        println!(
            "| `{name}` | {first_truth:.4} | {} | {t} | {m} |",
            cells.join(" | ")
        );
    }
    for (c, r) in cases.iter().zip(&results) {
        if let Err(e) = r {
            println!("{} seed {}: {e}", sensor_name(c.sensor), c.seed);
        }
    }
    print_timing(cases.len(), start);
}

/// A table's footer: how many runs took how long.
fn print_timing(runs: usize, start: Instant) {
    println!();
    println!(
        "({runs} runs in {:.1} s on {THREADS} threads)",
        start.elapsed().as_secs_f64()
    );
    println!();
}

fn noise(seeds: &[u64], settings: &MetricSettings) {
    println!("## (b) 1 mm white noise (σ per axis, every 1 kHz sample) on the truth → path length");
    println!();
    println!("| seed | path truth (m) | path with noise (m) | change | unfiltered Σ|Δ| change |");
    println!("| --- | --- | --- | --- | --- |");
    let rows = parallel(seeds, THREADS, |&seed| {
        let rec = simulate(&accuracy_config(SensorModel::SeedAnalog, 1000.0, seed));
        let clean = truth_trajectory(&rec);
        let mut rng = Rng::new(seed ^ 0xA015E);
        let noisy = with_tip_noise(&clean, 1e-3, &mut rng);
        let raw = |v: &[TrajectorySample]| -> f64 {
            v.windows(2)
                .map(|w| (w[1].tip_m - w[0].tip_m).length())
                .sum()
        };
        let a = instrument_metrics(&clean, settings).unwrap().path_length_m;
        let b = instrument_metrics(&noisy, settings).unwrap().path_length_m;
        (seed, a, b, raw(&noisy) / raw(&clean) - 1.0)
    });
    for (seed, a, b, raw) in rows {
        println!(
            "| {seed} | {a:.3} | {b:.3} | {:+.2} % | {:+.0} % |",
            (b / a - 1.0) * 100.0,
            raw * 100.0
        );
    }
    println!();
}

fn separation(
    experts: std::ops::Range<u64>,
    novices: std::ops::Range<u64>,
    sensor: SensorModel,
    rate_hz: f64,
    settings: &MetricSettings,
) {
    let mut cases = Vec::new();
    for (e, n) in experts.clone().zip(novices.clone()) {
        cases.push((
            Cohort::Expert,
            cohort_config(Cohort::Expert, sensor, rate_hz, e),
        ));
        cases.push((
            Cohort::Novice,
            cohort_config(Cohort::Novice, sensor, rate_hz, n),
        ));
    }
    let subjects = experts.clone().count();
    let start = Instant::now();
    let results: Vec<(Cohort, Paired)> = parallel(&cases, THREADS, |(cohort, c)| {
        (
            *cohort,
            evaluate(c, Pass::Offline, settings).expect("cohort run"),
        )
    });
    println!(
        "## (c) Expert vs novice, {subjects} + {subjects} subjects ({:?}, {:?}; 12-object peg transfer), {} at {rate_hz} Hz, tracker offline",
        experts,
        novices,
        sensor_name(sensor)
    );
    println!();
    println!("d: Cohen's d (novice − expert); AUC: P(novice > expert) (below 0.5: novices lower). Target AUC ≥ 0.95 (or ≤ 0.05) for task time, path length, depth path.");
    println!();
    println!("| metric | expert median (tracked) | novice median (tracked) | d truth | AUC truth | d tracked | AUC tracked |");
    println!("| --- | --- | --- | --- | --- | --- | --- |");
    let names: Vec<&str> = results[0]
        .1
        .truth
        .named()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (k, name) in names.iter().enumerate() {
        let pick = |cohort: Cohort, tracked: bool| -> Vec<f64> {
            results
                .iter()
                .filter(|(c, _)| *c == cohort)
                .map(|(_, p)| if tracked { p.tracked } else { p.truth }.named()[k].1)
                .collect()
        };
        let (et, nt) = (pick(Cohort::Expert, false), pick(Cohort::Novice, false));
        let (ek, nk) = (pick(Cohort::Expert, true), pick(Cohort::Novice, true));
        println!(
            "| `{name}` | {:.4} | {:.4} | {:+.2} | {:.3} | {:+.2} | {:.3} |",
            median(ek.clone()),
            median(nk.clone()),
            cohen_d(&et, &nt),
            auc(&et, &nt),
            cohen_d(&ek, &nk),
            auc(&ek, &nk),
        );
    }
    print_timing(cases.len(), start);
}

fn main() {
    let quick = std::env::args().any(|a| a == "--quick");
    if std::env::args().any(|a| a == "--dev") {
        // The subjects the skill ranges were set on (not the reported ones).
        separation(
            1..5,
            51..55,
            SensorModel::Mpu6050,
            250.0,
            &MetricSettings::default(),
        );
        return;
    }
    let settings = MetricSettings::default();
    let start = Instant::now();
    println!(
        "Motion metrics (core::metrics) on the simulator. Filtering: zero-phase 2nd-order Butterworth, −3 dB at {} Hz; grid {} Hz.",
        settings.lowpass_hz, settings.working_rate_hz
    );
    println!();
    let seeds: Vec<u64> = if quick {
        vec![11, 12]
    } else {
        vec![11, 12, 13, 14]
    };
    accuracy(&seeds, &settings);
    noise(&seeds, &settings);
    let subjects: u64 = if quick { 5 } else { 10 };
    separation(
        101..101 + subjects,
        201..201 + subjects,
        SensorModel::Mpu6050,
        1000.0,
        &settings,
    );
    if !quick {
        separation(
            101..101 + subjects,
            201..201 + subjects,
            SensorModel::SeedAnalog,
            1000.0,
            &settings,
        );
    }
    println!("total {:.1} s", start.elapsed().as_secs_f64());
}
