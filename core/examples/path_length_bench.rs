//! Path length and depth path: the plain polyline on the filtered grid ("before") against
//! the noise-floor rule of `core::metrics` ("after", `metrics/path.rs`), worst case and 90th
//! percentile over held-out seeds:
//!
//! (a) the truth with 1 mm of white noise per axis on the tip, per task (the default peg
//!     transfer, `long_holds`, `fastest_moves`) and input rate (100-1000 Hz), against the
//!     clean truth's metric; beside it what the rule takes off the clean truth's path and
//!     how far the clean path at each rate is from the one at 1 kHz;
//! (b) the tracker's output (offline and live) against the truth, per sensor, error model
//!     and rate.
//!
//! ```text
//! cargo run --release -p laptrace-core --example path_length_bench             # (a) + (b) at 1 kHz, today's errors, 1-min tasks
//! cargo run --release -p laptrace-core --example path_length_bench -- --full   # + datasheet-wide, rates, 5-min tasks
//! #   options: --seeds N (from 1000; default 32)  --threads N  --no-tracker  --floor K (σ; default 3)
//! #            --minutes M (the tracker's task length)
//! #            --tuning (seeds from 1: the ones the floor was chosen on)
//! ```
//!
//! Time: the noise table is 384 runs, the default tracker table 64 (1-minute tasks);
//! `--full` is 512 tracker runs. Measured on two cores shared with four other builds
//! (load ~9), dev profile: 389 s and 1005 s (`--full --minutes 1`).
//!
//! Seeds: the held-out 1000-1031 (`instrument::bench::HELD_OUT_SEEDS`); the noise floor
//! was chosen on the tuning seeds 1-10 (`--tuning --seeds 10`).

// A program, not the library: it reads its arguments and clocks (core/clippy.toml keeps
// those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::time::Instant;

use glam::DVec3;
use laptrace_core::instrument::bench::{
    settings_for, signed_worst_cell, sim_config_with, simulate, BenchCase, ErrorModel,
    HELD_OUT_SEEDS, TUNING_SEEDS,
};
use laptrace_core::instrument::process_batch;
use laptrace_core::metrics::eval::{
    tracked_trajectory, truth_trajectory, with_tip_noise_through_pivot,
};
use laptrace_core::metrics::{kinematics, InstrumentMetrics, MetricSettings, TrajectorySample};
use laptrace_core::sim::rng::Rng;
use laptrace_core::sim::{Activity, AnalogReads, SensorModel, SimConfig, Simulator, TaskSettings};
use laptrace_core::Pass;

#[path = "common/parallel.rs"]
mod parallel;
use parallel::parallel;

/// `(tip path, depth path)` before (plain polyline) and after (noise floor), metres.
type Paths = [(f64, f64); 2];

/// The "after" settings: the defaults, or `--floor K` for another noise floor.
fn after_settings() -> MetricSettings {
    let args: Vec<String> = std::env::args().collect();
    let floor = args
        .iter()
        .position(|a| a == "--floor")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse::<f64>().ok());
    let s = MetricSettings::default();
    MetricSettings {
        path_noise_floor: floor.unwrap_or(s.path_noise_floor),
        ..s
    }
}

fn both(samples: &[TrajectorySample]) -> Paths {
    let after = after_settings();
    let before = MetricSettings {
        path_noise_floor: 0.0,
        ..after
    };
    let k = kinematics(samples, &after).expect("metrics");
    let pick = |m: InstrumentMetrics| (m.path_length_m, m.depth_path_m);
    [pick(k.metrics(&before)), pick(k.metrics(&after))]
}

fn task(name: &str) -> TaskSettings {
    if name == "default" {
        return TaskSettings {
            task_s: 300.0,
            ..TaskSettings::default()
        };
    }
    TaskSettings::stress_cases()
        .into_iter()
        .find(|(n, _)| *n == name)
        .expect("a stress case")
        .1
}

/// The truth of one instrument from the end of its pivot calibration on, at `rate_hz`.
fn truth_at(seed: u64, task_name: &str, rate_hz: f64) -> Vec<TrajectorySample> {
    let sim = Simulator::new(SimConfig {
        seed,
        task: task(task_name),
        ..SimConfig::default()
    });
    let plan = sim.plan();
    let end_s = plan.duration_s();
    let (mut from_s, mut seen) = (0.0, false);
    while from_s < end_s {
        let a = plan.activity_at(from_s);
        seen |= a == Activity::Calibration;
        if seen && a != Activity::Calibration {
            break;
        }
        from_s += 0.01;
    }
    let n = ((end_s - from_s) * rate_hz) as usize;
    (0..n)
        .map(|k| {
            let t = from_s + k as f64 / rate_hz;
            TrajectorySample::through_pivot(t, sim.truth_of(0, t).tip_position_m, DVec3::ZERO)
        })
        .collect()
}

/// "worst / p90" of |values| in per cent, the worst with its sign.
fn cell(values: &[f64]) -> String {
    signed_worst_cell(values, 100.0, 1)
}

const NOISE_TASKS: [&str; 3] = ["default", "long_holds", "fastest_moves"];
const RATES_HZ: [f64; 4] = [100.0, 200.0, 500.0, 1000.0];

/// "held-out" or "tuning", for the table's title.
fn seed_kind() -> &'static str {
    if std::env::args().any(|a| a == "--tuning") {
        "tuning"
    } else {
        "held-out"
    }
}

fn noise_table(seeds: &[u64], threads: usize) {
    let mut jobs = Vec::new();
    for task in NOISE_TASKS {
        for rate in RATES_HZ {
            for &seed in seeds {
                jobs.push((task, rate, seed));
            }
        }
    }
    let start = Instant::now();
    let rows = parallel(&jobs, threads, |&(task, rate, seed)| {
        let clean = truth_at(seed, task, rate);
        let mut rng = Rng::new(seed ^ 0xA015E ^ (rate as u64) << 20);
        (
            both(&clean),
            both(&with_tip_noise_through_pivot(
                &clean,
                1e-3,
                DVec3::ZERO,
                &mut rng,
            )),
        )
    });
    println!(
        "## (a) 1 mm white noise per axis on the true tip, {} {} seeds ({}-{}): worst / p90 of the error against the clean truth's metric, per cent",
        seeds.len(),
        seed_kind(),
        seeds[0],
        seeds[seeds.len() - 1]
    );
    println!();
    println!("Reproduce: `cargo run --release -p laptrace-core --example path_length_bench`. \"taken off\": the noise-floor rule on the clean truth against its plain polyline; \"vs 1 kHz\": the clean truth's metric (after) at this rate against 1 kHz.");
    println!();
    println!("| task | input | path before | path after | depth path before | depth path after | path taken off (clean) | depth taken off (clean) | path vs 1 kHz | depth vs 1 kHz |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for task in NOISE_TASKS {
        let at = |rate: f64| -> Vec<&(Paths, Paths)> {
            jobs.iter()
                .zip(&rows)
                .filter(|((t, r, _), _)| *t == task && *r == rate)
                .map(|(_, x)| x)
                .collect()
        };
        let reference = at(1000.0);
        for rate in RATES_HZ {
            let here = at(rate);
            let err = |m: usize, depth: bool| -> Vec<f64> {
                here.iter()
                    .map(|(c, n)| {
                        let (a, b) = if depth {
                            (n[m].1, c[m].1)
                        } else {
                            (n[m].0, c[m].0)
                        };
                        a / b - 1.0
                    })
                    .collect()
            };
            let off = |depth: bool| -> Vec<f64> {
                here.iter()
                    .map(|(c, _)| if depth { c[1].1 / c[0].1 } else { c[1].0 / c[0].0 } - 1.0)
                    .collect()
            };
            let vs = |depth: bool| -> Vec<f64> {
                here.iter()
                    .zip(&reference)
                    .map(|(here, reference)| {
                        let (c, r) = (&here.0[1], &reference.0[1]);
                        (if depth { c.1 / r.1 } else { c.0 / r.0 }) - 1.0
                    })
                    .collect()
            };
            println!(
                "| {task} | {rate:.0} Hz | {} | {} | {} | {} | {} | {} | {} | {} |",
                cell(&err(0, false)),
                cell(&err(1, false)),
                cell(&err(0, true)),
                cell(&err(1, true)),
                cell(&off(false)),
                cell(&off(true)),
                cell(&vs(false)),
                cell(&vs(true)),
            );
        }
    }
    println!();
    println!(
        "({} runs in {:.1} s on {threads} threads)",
        jobs.len(),
        start.elapsed().as_secs_f64()
    );
    println!();
}

fn sensor_name(s: SensorModel) -> &'static str {
    match s {
        SensorModel::SeedAnalog => "analog (firmware oversampling)",
        SensorModel::Mpu6050 => "MPU-6050",
    }
}

fn model_name(m: ErrorModel) -> &'static str {
    match m {
        ErrorModel::Today => "today's",
        ErrorModel::DatasheetWide => "datasheet-wide",
        ErrorModel::DatasheetWideZeroGCalibrated => "datasheet-wide, zero-g calibrated",
    }
}

fn tracker_table(seeds: &[u64], threads: usize, models: &[ErrorModel], rates: &[f64], task_s: f64) {
    let sensors = [SensorModel::SeedAnalog, SensorModel::Mpu6050];
    let mut jobs = Vec::new();
    for &seed in seeds {
        for &model in models {
            for &sensor in &sensors {
                for &rate_hz in rates {
                    let case = BenchCase {
                        sensor,
                        analog_reads: AnalogReads::Firmware,
                        rate_hz,
                        task_s,
                        seed,
                    };
                    jobs.push((model, case));
                }
            }
        }
    }
    let start = Instant::now();
    // Per job: truth's paths, then offline's and live's (None: the tracker failed).
    let rows = parallel(&jobs, threads, |(model, case)| {
        let rec = simulate(&sim_config_with(case, *model));
        let settings = settings_for(case, rec.sensor_to_tip_m);
        let truth = both(&truth_trajectory(&rec));
        let tracked = [Pass::Offline, Pass::Live].map(|mode| {
            process_batch(&rec.samples, rec.dt_s, &settings, mode)
                .ok()
                .map(|out| both(&tracked_trajectory(&out.samples, &rec)))
        });
        (truth, tracked)
    });
    println!(
        "## (b) Tracker output against the truth, {:.0}-minute tasks, {} {} seeds ({}-{}): worst / p90 of the error, per cent (targets ±3 % offline, ±5 % live)",
        task_s / 60.0,
        seeds.len(),
        seed_kind(),
        seeds[0],
        seeds[seeds.len() - 1]
    );
    println!();
    println!("Reproduce: `cargo run --release -p laptrace-core --example path_length_bench -- {}`. Both sides use the same metric (before: plain polyline; after: the noise floor). \"failed\": runs whose pivot calibration failed, left out of the spread.", std::env::args().skip(1).collect::<Vec<_>>().join(" "));
    println!();
    println!("| sensor | error model | rate | mode | path before | path after | depth path before | depth path after |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for &model in models {
        for &sensor in &sensors {
            for &rate in rates {
                for (mi, mode) in ["offline", "live"].iter().enumerate() {
                    let mut failed = 0;
                    let mut errs: [Vec<f64>; 4] = Default::default();
                    for ((m, c), (truth, tracked)) in jobs.iter().zip(&rows) {
                        if *m != model || c.sensor != sensor || c.rate_hz != rate {
                            continue;
                        }
                        let Some(t) = tracked[mi] else {
                            failed += 1;
                            continue;
                        };
                        for k in 0..2 {
                            errs[k].push(t[k].0 / truth[k].0 - 1.0);
                            errs[2 + k].push(t[k].1 / truth[k].1 - 1.0);
                        }
                    }
                    let fail = if failed > 0 {
                        format!(" ({failed} failed)")
                    } else {
                        String::new()
                    };
                    println!(
                        "| {} | {} | {rate:.0} Hz | {mode}{fail} | {} | {} | {} | {} |",
                        sensor_name(sensor),
                        model_name(model),
                        cell(&errs[0]),
                        cell(&errs[1]),
                        cell(&errs[2]),
                        cell(&errs[3]),
                    );
                }
            }
        }
    }
    println!();
    println!(
        "({} runs in {:.1} s on {threads} threads)",
        jobs.len(),
        start.elapsed().as_secs_f64()
    );
    println!();
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse::<u64>().ok())
    };
    let full = args.iter().any(|a| a == "--full");
    let count = value("--seeds").unwrap_or(32);
    let threads = value("--threads").unwrap_or(2) as usize;
    // `--tuning`: the seeds the noise floor was chosen on, instead of the held-out ones.
    let first = if args.iter().any(|a| a == "--tuning") {
        *TUNING_SEEDS.start()
    } else {
        *HELD_OUT_SEEDS.start()
    };
    let seeds: Vec<u64> = (first..).take(count as usize).collect();
    let start = Instant::now();
    let s = after_settings();
    println!(
        "Path length and depth path (core::metrics): zero-phase 2nd-order Butterworth at {} Hz, {} Hz grid; after: steps beyond {} σ of the estimated filtered white noise (metrics/path.rs).",
        s.lowpass_hz, s.working_rate_hz, s.path_noise_floor
    );
    println!();
    noise_table(&seeds, threads);
    if !args.iter().any(|a| a == "--no-tracker") {
        // Default: today's error model, 1 kHz, 1-minute tasks (the bench's time); `--full`:
        // both error models, every rate, 5-minute tasks; `--minutes M` sets the length.
        let (models, rates, minutes): (&[ErrorModel], &[f64], u64) = if full {
            (
                &[ErrorModel::Today, ErrorModel::DatasheetWide],
                &RATES_HZ,
                5,
            )
        } else {
            (&[ErrorModel::Today], &[1000.0], 1)
        };
        let minutes = value("--minutes").unwrap_or(minutes);
        tracker_table(&seeds, threads, models, rates, minutes as f64 * 60.0);
    }
    println!("total {:.1} s", start.elapsed().as_secs_f64());
}
