//! How well the motion metrics separate simulated expert-like from novice-like trainees
//! doing the two-instrument (bimanual) peg transfer, as `laptrace serve --simulate` and the
//! bridge's assessment record it: per hand, on the ground truth and on the tracker's
//! offline output (each hand's device tracked on its own, as the bridge does).
//!
//! ```text
//! cargo run --release -p laptrace-core --example bimanual_cohorts                 # 10 + 10, MPU-6050 250 Hz
//! cargo run --release -p laptrace-core --example bimanual_cohorts -- --truth      # truth only (quick)
//! cargo run --release -p laptrace-core --example bimanual_cohorts -- --rate 1000
//! ```
//!
//! Subjects 101-110 (experts) and 201-210 (novices), as `metrics_bench`'s one-hand cohorts:
//! the subject's seed fixes both the task's targets and its [`Skill`]; the task is
//! [`COHORT_OBJECTS`] objects. Cohen's d and the AUC as in `metrics::eval`.

// A program, not the library: it reads its arguments, files and clocks (core/clippy.toml
// keeps those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::time::Instant;

use laptrace_core::instrument::bench::{settings_for, BenchCase};
use laptrace_core::instrument::process_batch;
use laptrace_core::metrics::eval::{auc, cohen_d, COHORT_OBJECTS};
use laptrace_core::metrics::{
    instrument_metrics, InstrumentMetrics, MetricSettings, TrajectorySample,
};
use laptrace_core::profile::SensorProfile;
use laptrace_core::sim::{
    Activity, AnalogReads, Cohort, Instruments, SensorModel, SimConfig, Simulator, Skill,
    TaskSettings,
};
use laptrace_core::Pass;

/// Threads the runs share (the machines this runs on have two cores).
const THREADS: usize = 2;

#[path = "common/parallel.rs"]
mod parallel;
use parallel::parallel;

/// Per hand (left, right): metrics on truth, and on the tracker's output if asked.
type Hands = [(InstrumentMetrics, Option<InstrumentMetrics>); 2];

fn config(cohort: Cohort, subject: u64, sensor: SensorModel, rate_hz: f64) -> SimConfig {
    SimConfig {
        seed: subject,
        sample_rate_hz: rate_hz,
        sensor,
        analog_reads: AnalogReads::Firmware,
        instruments: Instruments::Two {
            pivot_spacing_m: 0.1,
        },
        task: TaskSettings {
            objects: COHORT_OBJECTS,
            skill: Skill::of(cohort, subject),
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    }
}

fn run(config: &SimConfig, tracked: bool, settings: &MetricSettings) -> Hands {
    let mut sim = Simulator::new(*config);
    let profiles: Vec<SensorProfile> = sim.infos().iter().map(SensorProfile::from_info).collect();
    let dt_s = 1.0 / config.sample_rate_hz;
    let n = (sim.plan().duration_s() * config.sample_rate_hz).floor() as usize;
    let mut samples = [Vec::with_capacity(n), Vec::with_capacity(n)];
    let mut truth: [Vec<TrajectorySample>; 2] = [Vec::with_capacity(n), Vec::with_capacity(n)];
    let mut task_start = None;
    let mut seen_calibration = false;
    for i in 0..n {
        let t_s = i as f64 * dt_s;
        for (hand, hand_samples) in samples.iter_mut().enumerate() {
            let s = sim.next_sample();
            hand_samples.push(profiles[hand].to_si(&s.raw));
            let t = sim.truth_of(hand, t_s);
            truth[hand].push(TrajectorySample::through_pivot(
                t_s,
                t.tip_position_m,
                t.pivot_m,
            ));
            if hand == 0 {
                seen_calibration |= t.activity == Activity::Calibration;
                if task_start.is_none() && seen_calibration && t.activity != Activity::Calibration {
                    task_start = Some(i);
                }
            }
        }
    }
    let start = task_start.unwrap_or(0);
    std::array::from_fn(|hand| {
        let on_truth = instrument_metrics(&truth[hand][start..], settings).expect("truth metrics");
        let on_tracked = tracked.then(|| {
            let case = BenchCase::of(config);
            let out = process_batch(
                &samples[hand],
                dt_s,
                &settings_for(&case, config.geometry.sensor_to_tip_m),
                Pass::Offline,
            )
            .expect("tracker");
            let trajectory: Vec<TrajectorySample> = out.samples[start..]
                .iter()
                .enumerate()
                .map(|(k, p)| TrajectorySample {
                    t_s: (start + k) as f64 * dt_s,
                    tip_m: p.tip_m,
                    depth_m: p.depth_m,
                    shaft_unit: p.tip_m.normalize_or_zero(),
                })
                .collect();
            instrument_metrics(&trajectory, settings).expect("tracked metrics")
        });
        (on_truth, on_tracked)
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let tracked = !args.iter().any(|a| a == "--truth");
    let rate_hz: f64 = args
        .iter()
        .position(|a| a == "--rate")
        .and_then(|i| args.get(i + 1))
        .and_then(|r| r.parse().ok())
        .unwrap_or(250.0);
    let sensor = SensorModel::Mpu6050;
    let settings = MetricSettings::default();
    let (experts, novices) = (101..111u64, 201..211u64);
    let mut cases = Vec::new();
    for (e, n) in experts.clone().zip(novices.clone()) {
        cases.push((Cohort::Expert, config(Cohort::Expert, e, sensor, rate_hz)));
        cases.push((Cohort::Novice, config(Cohort::Novice, n, sensor, rate_hz)));
    }
    let start = Instant::now();
    let results: Vec<(Cohort, Hands)> = parallel(&cases, THREADS, |(cohort, c)| {
        (*cohort, run(c, tracked, &settings))
    });
    println!(
        "## Two instruments: expert {experts:?} vs novice {novices:?}, {COHORT_OBJECTS}-object bimanual peg transfer, MPU-6050 at {rate_hz} Hz{}",
        if tracked { ", tracker offline per hand" } else { ", truth only" }
    );
    println!();
    println!("d: Cohen's d (novice − expert); AUC: P(novice > expert).");
    println!();
    println!("| hand | metric | expert median (truth) | novice median (truth) | d truth | AUC truth | d tracked | AUC tracked |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    let names: Vec<&str> = results[0].1[0]
        .0
        .named()
        .into_iter()
        .map(|(n, _)| n)
        .collect();
    // Working volumes are ~1e-4 m³.
    let value = |x: f64| {
        if x != 0.0 && x.abs() < 0.01 {
            format!("{x:.3e}")
        } else {
            format!("{x:.4}")
        }
    };
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    for (hand, hand_name) in ["left", "right"].iter().enumerate() {
        for (k, name) in names.iter().enumerate() {
            let pick = |cohort: Cohort, on_tracked: bool| -> Option<Vec<f64>> {
                results
                    .iter()
                    .filter(|(c, _)| *c == cohort)
                    .map(|(_, h)| {
                        let m = if on_tracked {
                            h[hand].1
                        } else {
                            Some(h[hand].0)
                        };
                        m.map(|m| m.named()[k].1)
                    })
                    .collect()
            };
            let (et, nt) = (
                pick(Cohort::Expert, false).unwrap(),
                pick(Cohort::Novice, false).unwrap(),
            );
            let tracked_cols = match (pick(Cohort::Expert, true), pick(Cohort::Novice, true)) {
                (Some(ek), Some(nk)) => {
                    format!("{:+.2} | {:.3}", cohen_d(&ek, &nk), auc(&ek, &nk))
                }
                _ => "– | –".to_owned(),
            };
            println!(
                "| {hand_name} | `{name}` | {} | {} | {:+.2} | {:.3} | {tracked_cols} |",
                value(median(et.clone())),
                value(median(nt.clone())),
                cohen_d(&et, &nt),
                auc(&et, &nt),
            );
        }
    }
    println!();
    println!(
        "({} runs in {:.1} s on {THREADS} threads)",
        cases.len(),
        start.elapsed().as_secs_f64()
    );
}
