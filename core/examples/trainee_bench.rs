//! What trainees do (issue #14 part 5) over many held-out seeds: the episodes of
//! `core/tests/trainee.rs` (withdrawal and reinsertion into the same port and into the
//! other one, a knock that clips the accelerometer, a bumped port, a slipped IMU) and
//! `Episode::trainee_set`'s mix of them, each seed's parameters drawn within the trainee
//! set's ranges, tracked live and offline on both sensors. Each run is compared with the
//! same seed without the episode, over the same span, so the table shows what the episode
//! costs and not what the seed costs. Worst case and 90th percentile over the seeds.
//!
//! ```text
//! cargo run --release -p laptrace-core --example trainee_bench                  # 16 seeds from 5000, 180-s tasks
//! cargo run --release -p laptrace-core --example trainee_bench -- --seeds 4 --task-s 120
//! #   options: --seeds N (default 16)  --first-seed S (default 5000)  --task-s T (default 180)
//! #            --threads N (default: the machine's cores, at most 2)
//! ```
//!
//! What is measured, per run (one sensor, one episode kind, one seed, one pass):
//!
//! - the span scored starts 10 s after the (last) episode ends and runs to the end of the
//!   task; only samples in the port, in the truth and in the estimate, count;
//! - Δtip, Δdepth: the tip and depth RMSE there minus the same span's without the episode
//!   (same seed, same pass); path after: the path-length error there (estimated / true − 1);
//!   Δpath: that minus the same span's without the episode;
//! - withdrawals (and mixes holding one): the share of the time truly out of the port that
//!   is flagged out (`InstrumentPose::in_port` false); "late": seconds flagged out while
//!   truly in after a reinsertion (until the next withdrawal or the end: the worst
//!   withdrawal of the run); "before": seconds flagged out while truly in before the
//!   (first) withdrawal, from the start of the recording to the tip leaving the port (no
//!   grace: `tests/trainee.rs` allows 0.1 s before it);
//! - the baseline runs (no episode) count their false withdrawal flags: flagged-out
//!   stretches in a run where the instrument never leaves the port.
//!
//! Episode parameters (per seed, kind and sensor the same draw): withdrawals pull out over
//! 0.6-1.2 s to 1-3 cm behind the pivot, stay out 2-6 s (same port) or 3-8 s (the other
//! port, 10 cm along world x), wander ±3 cm sideways and 1-5 cm up; knocks at
//! `TRAINEE_KNOCK_PEAK_M_S2` (10 g), 30-45 Hz, 50-80 ms decay; bumps 3-8 mm in a random
//! horizontal direction over 50-200 ms; slips 4-10° about a random axis over 50-300 ms. A
//! single episode starts at a random time between the calibration's end (+5 s, not before
//! 30 s) and 60 s before the task's end, moved later until clear of the plan's rests. The
//! mix is `Episode::trainee_set` with the other port 10 cm along x (a 180-s task has room
//! for some of its six episodes, not all: the table's note says how many).
//!
//! Time: the defaults (16 seeds, 448 tracker runs of 180-s tasks) took 23 min on two cores
//! shared with other builds (load 3-7; about 19 CPU-minutes), release build.
//!
//! Seeds: 5000 on, held out from every test (`tests/trainee.rs` uses 2001-2041) and from the
//! instrument benches (1000-1031).

// A program, not the library: it reads its arguments and clocks (core/clippy.toml keeps
// those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::time::Instant;

use glam::DVec3;
use laptrace_core::instrument::bench::{
    score_tips, settings_for, signed_worst_cell, sim_config, simulate, simulate_episodes, spread,
    BenchCase, SimRecording, TipErrors,
};
use laptrace_core::instrument::{process_batch, InstrumentPose};
use laptrace_core::sim::rng::Rng;
use laptrace_core::sim::{
    AnalogReads, Episode, MotionPlan, SensorModel, Simulator, TRAINEE_KNOCK_PEAK_M_S2,
};
use laptrace_core::Pass;

#[path = "common/parallel.rs"]
mod parallel;
use parallel::{default_threads, parallel};

/// The other port, relative to the one the instrument starts in (the hand swap).
const OTHER_PORT_M: DVec3 = DVec3::new(0.1, 0.0, 0.0);
/// Scoring starts this long after the episode ends, seconds.
const SETTLE_S: f64 = 10.0;
/// A single episode ends at least this long before the task does, seconds.
const TAIL_S: f64 = 60.0;

const SENSORS: [SensorModel; 2] = [SensorModel::Mpu6050, SensorModel::SeedAnalog];
const PASSES: [Pass; 2] = [Pass::Live, Pass::Offline];

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    SamePort,
    OtherPort,
    Knock,
    Bump,
    Slip,
    Mix,
}

const KINDS: [Kind; 6] = [
    Kind::SamePort,
    Kind::OtherPort,
    Kind::Knock,
    Kind::Bump,
    Kind::Slip,
    Kind::Mix,
];

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::SamePort => "withdrawal, same port",
            Kind::OtherPort => "withdrawal, other port (10 cm)",
            Kind::Knock => "knock (10 g, clips)",
            Kind::Bump => "port bump (3-8 mm)",
            Kind::Slip => "IMU slip (4-10°)",
            Kind::Mix => "trainee_set mix",
        }
    }

    fn withdraws(self) -> bool {
        matches!(self, Kind::SamePort | Kind::OtherPort | Kind::Mix)
    }
}

fn sensor_name(s: SensorModel) -> &'static str {
    match s {
        SensorModel::SeedAnalog => "analog (firmware reads)",
        SensorModel::Mpu6050 => "MPU-6050",
    }
}

fn pass_name(p: Pass) -> &'static str {
    match p {
        Pass::Live => "live",
        Pass::Offline => "offline",
    }
}

fn withdrawal(rng: &mut Rng, out_s: (f64, f64), port_shift_m: DVec3) -> Episode {
    Episode::Withdrawal {
        start_s: 0.0,
        pull_s: rng.range(0.6, 1.2),
        clearance_m: rng.range(0.01, 0.03),
        out_s: rng.range(out_s.0, out_s.1),
        port_shift_m,
        wander_m: DVec3::new(
            rng.range(-0.03, 0.03),
            rng.range(-0.03, 0.03),
            rng.range(0.01, 0.05),
        ),
    }
}

/// The episodes of one run: `kind`'s, drawn from `seed` (the same for both sensors).
fn episodes_for(kind: Kind, seed: u64, plan: &MotionPlan) -> Vec<Episode> {
    if kind == Kind::Mix {
        return Episode::trainee_set(seed, plan, OTHER_PORT_M);
    }
    let mut rng = Rng::new(seed ^ 0x7EA1_11EE_0000_0000 ^ ((kind as u64 + 1) << 40));
    let deg = std::f64::consts::PI / 180.0;
    let episode = match kind {
        Kind::SamePort => withdrawal(&mut rng, (2.0, 6.0), DVec3::ZERO),
        Kind::OtherPort => withdrawal(&mut rng, (3.0, 8.0), OTHER_PORT_M),
        Kind::Knock => {
            let freq_hz = rng.range(30.0, 45.0);
            let decay_s = rng.range(0.05, 0.08);
            Episode::knock(0.0, TRAINEE_KNOCK_PEAK_M_S2, freq_hz, decay_s)
        }
        Kind::Bump => {
            let heading = rng.range(0.0, std::f64::consts::TAU);
            let bump_m = rng.range(3e-3, 8e-3);
            Episode::PortBump {
                start_s: 0.0,
                duration_s: rng.range(0.05, 0.2),
                shift_m: bump_m * DVec3::new(heading.cos(), heading.sin(), 0.0),
            }
        }
        Kind::Slip => {
            let axis = rng.unit_vector();
            Episode::Slip {
                start_s: 0.0,
                duration_s: rng.range(0.05, 0.3),
                rotation_rad: rng.range(4.0, 10.0) * deg * axis,
            }
        }
        Kind::Mix => unreachable!(),
    };
    let length_s = episode.end_s() - episode.start_s();
    let earliest_s = 30.0f64.max(plan.calibration_end_s() + 5.0);
    let latest_s = (plan.duration_s() - TAIL_S - length_s).max(earliest_s);
    let mut start_s = rng.range(earliest_s, latest_s);
    while start_s < latest_s && !plan.is_clear_of_rests(start_s - 1.0, start_s + length_s + 1.0) {
        start_s += 0.5;
    }
    vec![episode.starting_at(start_s.min(latest_s))]
}

/// Scores `poses[from..]` against the truth, leaving out samples out of the port (in the
/// truth or in the estimate), as `tests/trainee.rs` does.
fn score_from(poses: &[InstrumentPose], rec: &SimRecording, from: usize) -> TipErrors {
    let keep: Vec<usize> = (from..poses.len().min(rec.truth.len()))
        .filter(|&i| poses[i].in_port && rec.truth[i].in_port)
        .collect();
    let tips: Vec<DVec3> = keep.iter().map(|&i| poses[i].tip_m).collect();
    let depths: Vec<f64> = keep.iter().map(|&i| poses[i].depth_m).collect();
    let truth: Vec<_> = keep.iter().map(|&i| rec.truth[i]).collect();
    score_tips(&tips, Some(&depths), &truth, 0)
}

/// One run's scores (NaN where they do not apply).
#[derive(Debug, Clone, Copy)]
struct RunScore {
    d_tip_m: f64,
    d_depth_m: f64,
    path_after: f64,
    d_path: f64,
    /// Share of the truly-out samples flagged out.
    flagged_share: f64,
    late_s: f64,
    before_s: f64,
}

impl RunScore {
    const FAILED: RunScore = RunScore {
        d_tip_m: f64::NAN,
        d_depth_m: f64::NAN,
        path_after: f64::NAN,
        d_path: f64::NAN,
        flagged_share: f64::NAN,
        late_s: f64::NAN,
        before_s: f64::NAN,
    };
}

/// Flagged-out stretches and seconds flagged out of a run.
fn flags(poses: &[InstrumentPose], dt_s: f64) -> (usize, f64) {
    let mut stretches = 0;
    let mut samples = 0;
    let mut was_out = false;
    for p in poses {
        let out = !p.in_port;
        stretches += usize::from(out && !was_out);
        samples += usize::from(out);
        was_out = out;
    }
    (stretches, samples as f64 * dt_s)
}

fn run_score(
    poses: &[InstrumentPose],
    rec: &SimRecording,
    base: &[InstrumentPose],
    plain: &SimRecording,
    episodes: &[Episode],
) -> RunScore {
    let end_s = episodes.iter().map(Episode::end_s).fold(0.0, f64::max);
    let from = ((end_s + SETTLE_S) / rec.dt_s) as usize;
    let e = score_from(poses, rec, from);
    let b = score_from(base, plain, from);
    let nan_if_empty = |x: f64, n: usize| if n == 0 { f64::NAN } else { x };
    let mut s = RunScore {
        d_tip_m: nan_if_empty(e.tip_rmse_m - b.tip_rmse_m, e.samples.min(b.samples)),
        d_depth_m: nan_if_empty(e.depth_rmse_m - b.depth_rmse_m, e.samples.min(b.samples)),
        path_after: nan_if_empty(e.path_length_error, e.samples),
        d_path: nan_if_empty(
            e.path_length_error - b.path_length_error,
            e.samples.min(b.samples),
        ),
        flagged_share: f64::NAN,
        late_s: f64::NAN,
        before_s: f64::NAN,
    };
    // The stretches truly out of the port: (first, last) sample.
    let n = poses.len().min(rec.truth.len());
    let mut outs: Vec<(usize, usize)> = Vec::new();
    for i in 0..n {
        if !rec.truth[i].in_port {
            match outs.last_mut() {
                Some((_, last)) if *last + 1 == i => *last = i,
                _ => outs.push((i, i)),
            }
        }
    }
    if outs.is_empty() {
        return s;
    }
    let out_count: usize = outs.iter().map(|(a, b)| b - a + 1).sum();
    let flagged_out = outs
        .iter()
        .flat_map(|&(a, b)| a..=b)
        .filter(|&i| !poses[i].in_port)
        .count();
    s.flagged_share = flagged_out as f64 / out_count as f64;
    let flagged_in = |range: std::ops::Range<usize>| {
        range
            .filter(|&i| !poses[i].in_port && rec.truth[i].in_port)
            .count() as f64
            * rec.dt_s
    };
    s.before_s = flagged_in(0..outs[0].0);
    s.late_s = outs
        .iter()
        .enumerate()
        .map(|(k, &(_, last))| {
            let next = outs.get(k + 1).map_or(n, |o| o.0);
            flagged_in(last + 1..next)
        })
        .fold(0.0, f64::max);
    s
}

/// One seed on one sensor: the baseline's flags per pass, and per kind the scores per pass
/// and the number of episodes.
struct SeedResult {
    base_flags: [Option<(usize, f64)>; 2],
    runs: Vec<([RunScore; 2], usize)>,
}

fn case(sensor: SensorModel, seed: u64, task_s: f64) -> BenchCase {
    BenchCase {
        sensor,
        analog_reads: AnalogReads::Firmware,
        rate_hz: 1000.0,
        task_s,
        seed,
    }
}

fn track(rec: &SimRecording, c: &BenchCase, pass: Pass) -> Option<Vec<InstrumentPose>> {
    let settings = settings_for(c, rec.sensor_to_tip_m);
    process_batch(&rec.samples, rec.dt_s, &settings, pass)
        .ok()
        .map(|o| o.samples)
}

fn one_seed(sensor: SensorModel, seed: u64, task_s: f64) -> SeedResult {
    let c = case(sensor, seed, task_s);
    let config = sim_config(&c);
    let plan = Simulator::new(config).plan().clone();
    let plain = simulate(&config);
    let base = PASSES.map(|pass| track(&plain, &c, pass));
    let base_flags = [0, 1].map(|p| base[p].as_ref().map(|poses| flags(poses, plain.dt_s)));
    let runs = KINDS
        .iter()
        .map(|&kind| {
            let episodes = episodes_for(kind, seed, &plan);
            let rec = simulate_episodes(&config, &episodes);
            let scores = [0, 1].map(|p| match (track(&rec, &c, PASSES[p]), base[p].as_ref()) {
                (Some(poses), Some(b)) => run_score(&poses, &rec, b, &plain, &episodes),
                _ => RunScore::FAILED,
            });
            (scores, episodes.len())
        })
        .collect();
    SeedResult { base_flags, runs }
}

/// "worst / p90" of `values` scaled by `k`, the worst the largest (signed values: the
/// largest increase, shown with its sign when `signed`); "failed (n)" when some run failed.
fn cell_max(values: &[f64], k: f64, digits: usize, signed: bool) -> String {
    let s = spread(values);
    if s.worst.is_infinite() {
        return format!("failed ({})", values.iter().filter(|v| v.is_nan()).count());
    }
    if signed {
        format!("{:+.*} / {:+.*}", digits, s.worst * k, digits, s.p90 * k)
    } else {
        format!("{:.*} / {:.*}", digits, s.worst * k, digits, s.p90 * k)
    }
}

/// The flagged share, lower is worse: "lowest / 10th percentile", per cent.
fn cell_share(values: &[f64]) -> String {
    let missed: Vec<f64> = values.iter().map(|v| 1.0 - v).collect();
    let s = spread(&missed);
    if s.worst.is_infinite() {
        return format!("failed ({})", values.iter().filter(|v| v.is_nan()).count());
    }
    format!(
        "{:.1} / {:.1}",
        100.0 * (1.0 - s.worst),
        100.0 * (1.0 - s.p90)
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| -> Option<f64> {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1))
            .map(|v| {
                v.parse::<f64>()
                    .unwrap_or_else(|_| panic!("{flag} takes a number, not `{v}`"))
            })
    };
    let count = value("--seeds").unwrap_or(16.0) as usize;
    let first = value("--first-seed").unwrap_or(5000.0) as u64;
    let task_s = value("--task-s").unwrap_or(180.0);
    let threads = value("--threads").map_or_else(|| default_threads(2), |t| t as usize);
    let seeds: Vec<u64> = (first..).take(count.max(1)).collect();

    let shown: Vec<&str> = args.iter().skip(1).map(String::as_str).collect();
    println!(
        "Command: `cargo run --release -p laptrace-core --example trainee_bench{}{}`",
        if shown.is_empty() { "" } else { " -- " },
        shown.join(" ")
    );
    println!();

    let jobs: Vec<(SensorModel, u64)> = SENSORS
        .iter()
        .flat_map(|&s| seeds.iter().map(move |&seed| (s, seed)))
        .collect();
    let start = Instant::now();
    let results = parallel(&jobs, threads, |&(sensor, seed)| {
        one_seed(sensor, seed, task_s)
    });

    println!(
        "## Trainee episodes, {} held-out seeds ({}-{}), {task_s:.0}-s tasks at 1 kHz: worst / 90th percentile over the seeds",
        seeds.len(),
        seeds[0],
        seeds[seeds.len() - 1]
    );
    println!();
    println!("Scored from {SETTLE_S:.0} s after the (last) episode ends to the task's end, samples in the port only (truth and estimate); Δ: minus the same span of the same seed without the episode. Path: estimated / true − 1 there, worst with its sign / p90 of |·|. Flagged: share of the time truly out flagged out, lowest / 10th percentile. Late: seconds flagged out while truly in after a reinsertion (worst withdrawal of the run). Before: seconds flagged out while truly in before the (first) withdrawal. \"failed\": runs the tracker refused (counted, never averaged).");
    println!();
    println!("| sensor | episode | pass | Δtip, mm | Δdepth, mm | path after, % | Δpath, pp | out flagged, % | late, s | before (false), s |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    let mut mix_counts: Vec<usize> = Vec::new();
    let mut mix_withdrawals = 0;
    for &sensor in &SENSORS {
        let here: Vec<&SeedResult> = jobs
            .iter()
            .zip(&results)
            .filter(|((s, _), _)| *s == sensor)
            .map(|(_, r)| r)
            .collect();
        for (k, &kind) in KINDS.iter().enumerate() {
            if kind == Kind::Mix && sensor == SENSORS[0] {
                mix_counts = here.iter().map(|r| r.runs[k].1).collect();
                mix_withdrawals = here
                    .iter()
                    .filter(|r| !r.runs[k].0[0].flagged_share.is_nan())
                    .count();
            }
            for (p, &pass) in PASSES.iter().enumerate() {
                let scores: Vec<RunScore> = here.iter().map(|r| r.runs[k].0[p]).collect();
                let pick = |f: fn(&RunScore) -> f64| scores.iter().map(f).collect::<Vec<f64>>();
                // A mix without a withdrawal has none to score.
                let withdrawn = |f: fn(&RunScore) -> f64| -> Vec<f64> {
                    scores
                        .iter()
                        .filter(|s| {
                            kind != Kind::Mix || !s.flagged_share.is_nan() || s.d_tip_m.is_nan()
                        })
                        .map(f)
                        .collect()
                };
                let (share, late, before) = if kind.withdraws() {
                    (
                        cell_share(&withdrawn(|s| s.flagged_share)),
                        cell_max(&withdrawn(|s| s.late_s), 1.0, 2, false),
                        cell_max(&withdrawn(|s| s.before_s), 1.0, 3, false),
                    )
                } else {
                    ("—".into(), "—".into(), "—".into())
                };
                println!(
                    "| {} | {} | {} | {} | {} | {} | {} | {share} | {late} | {before} |",
                    sensor_name(sensor),
                    kind.name(),
                    pass_name(pass),
                    cell_max(&pick(|s| s.d_tip_m), 1e3, 2, true),
                    cell_max(&pick(|s| s.d_depth_m), 1e3, 2, true),
                    signed_worst_cell(&pick(|s| s.path_after), 100.0, 1),
                    signed_worst_cell(&pick(|s| s.d_path), 100.0, 1),
                );
            }
        }
    }
    println!();
    if !mix_counts.is_empty() {
        println!(
            "The mix: {}-{} of `trainee_set`'s six episodes fit a {task_s:.0}-s task (mean {:.1}); {} of {} mixes hold a withdrawal (the withdrawal columns score those). The other port's and the bump's Δtip include the shift itself: the tip is tracked about the port it started in.",
            mix_counts.iter().min().unwrap_or(&0),
            mix_counts.iter().max().unwrap_or(&0),
            mix_counts.iter().sum::<usize>() as f64 / mix_counts.len() as f64,
            mix_withdrawals,
            mix_counts.len()
        );
        println!();
    }

    println!(
        "## False withdrawal flags in the baseline runs (no episode), {} seeds",
        seeds.len()
    );
    println!();
    println!("| sensor | pass | false flags (stretches flagged out), all seeds | seeds with one | worst seed, s flagged | failed runs |");
    println!("| --- | --- | --- | --- | --- | --- |");
    for &sensor in &SENSORS {
        for (p, &pass) in PASSES.iter().enumerate() {
            let flags: Vec<Option<(usize, f64)>> = jobs
                .iter()
                .zip(&results)
                .filter(|((s, _), _)| *s == sensor)
                .map(|(_, r)| r.base_flags[p])
                .collect();
            let ok: Vec<(usize, f64)> = flags.iter().flatten().copied().collect();
            println!(
                "| {} | {} | {} | {} | {:.3} | {} |",
                sensor_name(sensor),
                pass_name(pass),
                ok.iter().map(|f| f.0).sum::<usize>(),
                ok.iter().filter(|f| f.0 > 0).count(),
                ok.iter().map(|f| f.1).fold(0.0, f64::max),
                flags.len() - ok.len()
            );
        }
    }
    println!();
    println!(
        "({} seeds × 2 sensors × (1 baseline + {} episode kinds) × 2 passes in {:.1} s on {threads} threads)",
        seeds.len(),
        KINDS.len(),
        start.elapsed().as_secs_f64()
    );
}
