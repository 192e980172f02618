//! Instrument mode on simulated training tasks: tip, depth and path-length errors per
//! sensor model, task length and sample rate, beside free mode, and the
//! worst-case bench over many seeds and both sensor error models.
//!
//! ```text
//! cargo run --release -p laptrace-core --example instrument_bench               # the table
//! cargo run --release -p laptrace-core --example instrument_bench -- --seed 7   # other tasks
//! cargo run --release -p laptrace-core --example instrument_bench -- --only analog --rate 1000 --minutes 5
//! cargo run --release -p laptrace-core --example instrument_bench -- --held-out  # 5-min tasks, seeds 11-18
//! cargo run --release -p laptrace-core --example instrument_bench -- --worst-case # seeds 1000-1031
//! #   options: --seeds tuning|held-out|A-B  --models today,wide,wide-zero-g-calibrated  --sensors analog,single,mpu
//! #            --threads N  --per-seed (a row per seed)  --priors (also the datasheet priors)
//! cargo run --release -p laptrace-core --example instrument_bench -- --ablate --sensors analog --seeds 1000-1003
//! cargo run --release -p laptrace-core --example instrument_bench -- --trace 1007 --sensors analog
//! ```
//!
//! The numbers come from `laptrace_core::instrument::bench` (pure); this prints them and
//! spreads the seeds over threads.

// A program, not the library: it reads its arguments, files and clocks (core/clippy.toml
// keeps those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use laptrace_core::instrument::bench::{
    bench_cases, datasheet_priors, run_case, run_config_with, run_recording_with, settings_for,
    sim_config_with, simulate, summarize, worst_case_cases, BenchCase, BenchRow, ErrorModel,
    Summary, Targets, HELD_OUT_SEEDS, TUNING_SEEDS,
};
use laptrace_core::instrument::process_batch;
use laptrace_core::sim::{
    AnalogRanges, AnalogReads, MpuRanges, SensorModel, SimConfig, TaskSettings,
};
use laptrace_core::Pass;

#[path = "common/parallel.rs"]
mod parallel;
use parallel::{default_threads, parallel};

fn sensor_name(row: &BenchRow) -> String {
    match row.case.sensor {
        SensorModel::SeedAnalog => match row.case.analog_reads {
            AnalogReads::Single => "analog 10-bit single reads".to_owned(),
            _ => format!("analog {}-bit (firmware oversampling)", row.bits),
        },
        SensorModel::Mpu6050 => "MPU-6050".to_owned(),
    }
}

fn case_name(case: &BenchCase) -> &'static str {
    match (case.sensor, case.analog_reads) {
        (SensorModel::SeedAnalog, AnalogReads::Single) => "analog single reads",
        (SensorModel::SeedAnalog, _) => "analog oversampled",
        (SensorModel::Mpu6050, _) => "MPU-6050",
    }
}

fn model_name(model: ErrorModel) -> &'static str {
    match model {
        ErrorModel::Today => "today's",
        ErrorModel::DatasheetWide => "datasheet-wide",
        ErrorModel::DatasheetWideZeroGCalibrated => "datasheet-wide, zero-g calibrated",
    }
}

fn mm(x: f64) -> String {
    if x.is_nan() || x.is_infinite() {
        "failed".to_owned()
    } else if x >= 1.0 {
        format!("{:.1} m", x)
    } else {
        format!("{:.2}", x * 1e3)
    }
}

fn pct(x: f64) -> String {
    if x.is_nan() || x.is_infinite() {
        "—".to_owned()
    } else if x.abs() >= 10.0 {
        format!("{:+.0}×", x)
    } else {
        format!("{:+.1} %", x * 100.0)
    }
}

/// The issue's 5-minute targets per sensor (tip RMSE, m); depth 3 mm and path 3 % for both.
fn tip_target_m(sensor: SensorModel) -> f64 {
    match sensor {
        SensorModel::SeedAnalog => 5e-3,
        SensorModel::Mpu6050 => 3e-3,
    }
}

/// 5-minute tasks at 1 kHz on the seeds not used for tuning, with how many meet the targets.
fn held_out() {
    println!("5-minute tasks at 1 kHz, seeds 11-18 (not used for tuning), offline | live. mm.");
    println!();
    println!("| sensor | seed | tip offline | tip live | depth offline | depth live | path offline | path live |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- |");
    for sensor in [SensorModel::SeedAnalog, SensorModel::Mpu6050] {
        let mut met = [0usize; 2];
        let mut worst = [[0.0f64; 3]; 2];
        let seeds = 11..=18u64;
        for seed in seeds.clone() {
            let row = run_case(&BenchCase {
                sensor,
                analog_reads: AnalogReads::Firmware,
                rate_hz: 1000.0,
                task_s: 300.0,
                seed,
            });
            println!(
                "| {} | {seed} | {} | {} | {} | {} | {} | {} |",
                sensor_name(&row),
                mm(row.offline.tip_rmse_m),
                mm(row.live.tip_rmse_m),
                mm(row.offline.depth_rmse_m),
                mm(row.live.depth_rmse_m),
                pct(row.offline.path_length_error),
                pct(row.live.path_length_error),
            );
            for (k, e) in [row.offline, row.live].iter().enumerate() {
                let ok = e.tip_rmse_m <= tip_target_m(sensor)
                    && e.depth_rmse_m <= 3e-3
                    && e.path_length_error.abs() <= 0.03;
                met[k] += usize::from(ok);
                worst[k][0] = worst[k][0].max(e.tip_rmse_m);
                worst[k][1] = worst[k][1].max(e.depth_rmse_m);
                worst[k][2] = worst[k][2].max(e.path_length_error.abs());
            }
        }
        let n = seeds.count();
        for (k, mode) in ["offline", "live"].iter().enumerate() {
            println!(
                "| {sensor:?} {mode}: all three targets met on {} of {n} | worst tip {} | | worst depth {} | | worst path ±{:.1} % | |",
                met[k],
                mm(worst[k][0]),
                mm(worst[k][1]),
                worst[k][2] * 100.0
            );
        }
    }
}

struct Options {
    seeds: Vec<u64>,
    models: Vec<ErrorModel>,
    sensors: Vec<usize>,
    threads: usize,
    per_seed: bool,
    priors: bool,
    /// The motions of the worst-case bench: the 5-minute peg transfer, and the stress
    /// presets (`TaskSettings::stress_cases`) by name.
    tasks: Vec<(&'static str, TaskSettings)>,
}

/// The worst-case bench's default motion: the 5-minute peg transfer of every other table.
const PEG_TRANSFER: &str = "peg_transfer_5min";

/// The motions `--tasks` names, comma-separated: `peg_transfer_5min` or a stress preset.
/// An unknown name stops the bench with the list of known ones.
fn parse_tasks(list: &str) -> Vec<(&'static str, TaskSettings)> {
    let mut known = vec![(
        PEG_TRANSFER,
        TaskSettings {
            task_s: 300.0,
            ..TaskSettings::default()
        },
    )];
    known.extend(TaskSettings::stress_cases());
    list.split(',')
        .map(|name| {
            known
                .iter()
                .find(|(n, _)| *n == name)
                .copied()
                .unwrap_or_else(|| {
                    let names: Vec<&str> = known.iter().map(|(n, _)| *n).collect();
                    eprintln!("unknown task {name:?}: use one of {}", names.join(", "));
                    std::process::exit(2);
                })
        })
        .collect()
}

fn parse_seeds(s: &str) -> Vec<u64> {
    match s {
        "tuning" => TUNING_SEEDS.collect(),
        "held-out" => HELD_OUT_SEEDS.collect(),
        _ => {
            let mut out = Vec::new();
            for part in s.split(',') {
                if let Some((a, b)) = part.split_once('-') {
                    if let (Ok(a), Ok(b)) = (a.parse::<u64>(), b.parse::<u64>()) {
                        out.extend(a..=b);
                    }
                } else if let Ok(x) = part.parse() {
                    out.push(x);
                }
            }
            out
        }
    }
}

fn options(args: &[String]) -> Options {
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let seeds = parse_seeds(&value("--seeds").unwrap_or_else(|| "held-out".into()));
    let models = value("--models")
        .unwrap_or_else(|| "today,wide".into())
        .split(',')
        .filter_map(|m| match m {
            "today" => Some(ErrorModel::Today),
            "wide" => Some(ErrorModel::DatasheetWide),
            "wide-zero-g-calibrated" => Some(ErrorModel::DatasheetWideZeroGCalibrated),
            _ => None,
        })
        .collect();
    let sensors = value("--sensors")
        .unwrap_or_else(|| "analog,single,mpu".into())
        .split(',')
        .filter_map(|m| match m {
            "analog" => Some(0),
            "single" => Some(1),
            "mpu" => Some(2),
            _ => None,
        })
        .collect();
    let threads = value("--threads")
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| default_threads(usize::MAX));
    Options {
        seeds,
        models,
        sensors,
        threads,
        per_seed: args.iter().any(|a| a == "--per-seed"),
        priors: args.iter().any(|a| a == "--priors"),
        tasks: parse_tasks(&value("--tasks").unwrap_or_else(|| PEG_TRANSFER.into())),
    }
}

fn summary_cells(s: &Summary) -> String {
    format!(
        "{} / {} | {} / {} | {:.1} / {:.1} % | {} of {}",
        mm(s.tip_rmse_m.worst),
        mm(s.tip_rmse_m.p90),
        mm(s.depth_rmse_m.worst),
        mm(s.depth_rmse_m.p90),
        s.path_length_error.worst * 100.0,
        s.path_length_error.p90 * 100.0,
        s.met,
        s.seeds
    )
}

/// Worst case and 90th percentile per sensor, error model and mode.
fn worst_case(opts: &Options) {
    let filters: &[&str] = if opts.priors {
        &["today's priors", "datasheet priors v2"]
    } else {
        &["today's priors"]
    };
    // Seeds outermost: stopped early, every configuration has the same seeds so far.
    let mut jobs = Vec::new();
    for &seed in &opts.seeds {
        for &model in &opts.models {
            for (t, (_, task)) in opts.tasks.iter().enumerate() {
                for &k in &opts.sensors {
                    let case = BenchCase {
                        task_s: task.task_s,
                        ..worst_case_cases(seed)[k]
                    };
                    jobs.push((model, t, k, case));
                }
            }
        }
    }
    let t0 = std::time::Instant::now();
    let rows = parallel(&jobs, opts.threads, |(model, t, _, case)| {
        let mut config = sim_config_with(case, *model);
        config.task = opts.tasks[*t].1;
        let rec = simulate(&config);
        let settings = settings_for(case, rec.sensor_to_tip_m);
        let mut out = vec![run_recording_with(case, &rec, &settings, |s| s)];
        if opts.priors {
            let mut s = settings;
            datasheet_priors(&mut s, case.sensor);
            out.push(run_recording_with(case, &rec, &s, |s| s));
        }
        // Streamed as it comes (stderr), for a run stopped early.
        for (f, r) in out.iter().enumerate() {
            eprintln!(
                "seed-row\t{}\t{}\t{}\t{}\t{}\t{:.6e}\t{:.6e}\t{:.6e}\t{:.6e}\t{:.6e}\t{:.6e}",
                opts.tasks[*t].0,
                case_name(case),
                model_name(*model),
                filters[f],
                case.seed,
                r.offline.tip_rmse_m,
                r.live.tip_rmse_m,
                r.offline.depth_rmse_m,
                r.live.depth_rmse_m,
                r.offline.path_length_error,
                r.live.path_length_error,
            );
        }
        out
    });
    let seeds = &opts.seeds;
    let task_names: Vec<&str> = opts.tasks.iter().map(|(n, _)| *n).collect();
    println!(
        "Tasks {} at 1 kHz, {} seeds ({}-{}), worst / p90 over the seeds; \"met\": all three \
         targets (tip ≤ 5 mm analog, 3 mm MPU offline, ×1.5 live; depth ≤ 3 mm; path ±3 % \
         offline, ±5 % live). mm. {:.0} s on {} threads.",
        task_names.join(", "),
        seeds.len(),
        seeds.first().copied().unwrap_or(0),
        seeds.last().copied().unwrap_or(0),
        t0.elapsed().as_secs_f64(),
        opts.threads
    );
    println!();
    println!("| task | sensor | error model | filter | mode | tip worst / p90 | depth worst / p90 | |path| worst / p90 | met |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for &model in &opts.models {
        for (t, (task_name, _)) in opts.tasks.iter().enumerate() {
            for &k in &opts.sensors {
                for (f, filter) in filters.iter().enumerate() {
                    let mine: Vec<&BenchRow> = jobs
                        .iter()
                        .zip(&rows)
                        .filter(|((m, jt, jk, _), _)| *m == model && *jt == t && *jk == k)
                        .map(|(_, r)| &r[f])
                        .collect();
                    let Some(first) = mine.first() else { continue };
                    for (mode, name) in [(Pass::Offline, "offline"), (Pass::Live, "live")] {
                        let errors: Vec<_> = mine
                            .iter()
                            .map(|r| match mode {
                                Pass::Live => r.live,
                                Pass::Offline => r.offline,
                            })
                            .collect();
                        let s = summarize(&errors, &Targets::for_sensor(first.case.sensor, mode));
                        println!(
                            "| {task_name} | {} | {} | {filter} | {name} | {} |",
                            case_name(&first.case),
                            model_name(model),
                            summary_cells(&s)
                        );
                    }
                }
            }
        }
    }
    if opts.per_seed {
        println!();
        println!("| task | sensor | error model | filter | seed | tip offline | tip live | depth offline | depth live | path offline | path live |");
        println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
        for ((model, t, _, case), r) in jobs.iter().zip(&rows) {
            for (f, filter) in filters.iter().enumerate() {
                let r = &r[f];
                println!(
                    "| {} | {} | {} | {filter} | {} | {} | {} | {} | {} | {} | {} |",
                    opts.tasks[*t].0,
                    case_name(case),
                    model_name(*model),
                    case.seed,
                    mm(r.offline.tip_rmse_m),
                    mm(r.live.tip_rmse_m),
                    mm(r.offline.depth_rmse_m),
                    mm(r.live.depth_rmse_m),
                    pct(r.offline.path_length_error),
                    pct(r.live.path_length_error),
                );
            }
        }
    }
}

/// An error term of the ablation: its name, and how to copy it from the wide ranges.
type Term<R> = (&'static str, fn(&mut R, &R));

/// The datasheet-wide model with one term switched off at a time, and with only that term.
fn analog_ablations() -> Vec<(&'static str, AnalogRanges)> {
    let wide = AnalogRanges::datasheet();
    let none = AnalogRanges::none();
    let terms: [Term<AnalogRanges>; 10] = [
        ("acc zero-g offset", |r, w| r.acc_zero_v = w.acc_zero_v),
        ("acc sensitivity", |r, w| r.acc_scale = w.acc_scale),
        ("acc cross-axis + alignment", |r, w| {
            r.acc_cross_axis = w.acc_cross_axis;
            r.acc_alignment_rad = w.acc_alignment_rad;
        }),
        ("acc nonlinearity", |r, w| {
            r.acc_nonlinearity_fs = w.acc_nonlinearity_fs
        }),
        ("gyro zero-rate offset", |r, w| r.gyr_zero_v = w.gyr_zero_v),
        ("gyro sensitivity", |r, w| r.gyr_scale = w.gyr_scale),
        ("gyro cross-axis + chip alignment", |r, w| {
            r.gyr_cross_axis = w.gyr_cross_axis;
            r.gyr_alignment_rad = w.gyr_alignment_rad;
        }),
        ("gyro nonlinearity", |r, w| {
            r.gyr_nonlinearity_fs = w.gyr_nonlinearity_fs
        }),
        ("warm-up (both tempcos)", |r, w| {
            r.acc_zero_tempco_v_per_c = w.acc_zero_tempco_v_per_c;
            r.gyr_zero_tempco_v_per_c = w.gyr_zero_tempco_v_per_c;
            r.warmup_delta_c = w.warmup_delta_c;
            r.warmup_tau_s = w.warmup_tau_s;
        }),
        ("ADC noise, offset, gain", |r, w| {
            r.adc_noise_lsb = w.adc_noise_lsb;
            r.adc_offset_lsb = w.adc_offset_lsb;
            r.adc_gain_lsb = w.adc_gain_lsb;
        }),
    ];
    ablations(wide, none, &terms)
}

fn mpu_ablations() -> Vec<(&'static str, MpuRanges)> {
    let wide = MpuRanges::datasheet();
    let none = MpuRanges::none();
    let terms: [Term<MpuRanges>; 7] = [
        ("acc zero-g offset", |r, w| {
            r.acc_offset_m_s2 = w.acc_offset_m_s2
        }),
        ("acc sensitivity + cross-axis + nonlinearity", |r, w| {
            r.acc_scale = w.acc_scale;
            r.acc_cross_axis = w.acc_cross_axis;
            r.acc_nonlinearity_fs = w.acc_nonlinearity_fs;
        }),
        ("gyro ZRO offset", |r, w| {
            r.gyr_offset_rad_s = w.gyr_offset_rad_s
        }),
        ("gyro sensitivity + cross-axis + nonlinearity", |r, w| {
            r.gyr_scale = w.gyr_scale;
            r.gyr_cross_axis = w.gyr_cross_axis;
            r.gyr_nonlinearity_fs = w.gyr_nonlinearity_fs;
        }),
        ("package alignment", |r, w| {
            r.package_alignment_rad = w.package_alignment_rad
        }),
        ("acc warm-up", |r, w| {
            r.acc_zero_tempco_m_s2_per_c = w.acc_zero_tempco_m_s2_per_c;
            r.warmup_delta_c = w.warmup_delta_c;
            r.warmup_tau_s = w.warmup_tau_s;
        }),
        ("gyro warm-up", |r, w| {
            r.gyr_zero_tempco_rad_s_per_c = w.gyr_zero_tempco_rad_s_per_c;
            r.warmup_delta_c = w.warmup_delta_c;
            r.warmup_tau_s = w.warmup_tau_s;
        }),
    ];
    ablations(wide, none, &terms)
}

/// All terms, none, and each term without (all the others on) and alone.
fn ablations<R: Copy>(wide: R, none: R, terms: &[Term<R>]) -> Vec<(&'static str, R)> {
    let mut v = vec![("all terms", wide), ("no terms", none)];
    for (name, set) in terms {
        // "without": start from all terms, put this one back to none.
        let mut off = wide;
        let mut only = none;
        set(&mut only, &wide);
        set(&mut off, &none);
        v.push((leak(format!("without {name}")), off));
        v.push((leak(format!("only {name}")), only));
    }
    v
}

fn leak(s: String) -> &'static str {
    Box::leak(s.into_boxed_str())
}

/// Which error term drives the failures: each term off (and alone), worst over the seeds.
fn ablate(opts: &Options) {
    let mut jobs: Vec<(&'static str, BenchCase, SimConfig)> = Vec::new();
    for &k in &opts.sensors {
        for &seed in &opts.seeds {
            let case = worst_case_cases(seed)[k];
            let base = sim_config_with(&case, ErrorModel::DatasheetWide);
            if case.sensor == SensorModel::SeedAnalog {
                for (name, ranges) in analog_ablations() {
                    let mut c = base;
                    c.errors.ranges = Some(ranges);
                    jobs.push((name, case, c));
                }
            } else {
                for (name, ranges) in mpu_ablations() {
                    let mut c = base;
                    c.mpu_errors.ranges = Some(ranges);
                    jobs.push((name, case, c));
                }
            }
        }
    }
    let rows = parallel(&jobs, opts.threads, |(_, case, config)| {
        run_config_with(case, config, |s| s, |_| {})
    });
    println!(
        "Datasheet-wide model with one term switched off / alone; seeds {:?}. Offline | live, mm.",
        opts.seeds
    );
    println!();
    print!("| sensor | terms |");
    for seed in &opts.seeds {
        print!(" {seed} tip off / live | depth off |");
    }
    println!();
    println!("| --- | --- |{}", " --- | --- |".repeat(opts.seeds.len()));
    let mut names: Vec<(&str, &str)> = Vec::new();
    for (name, case, _) in &jobs {
        let key = (case_name(case), *name);
        if !names.contains(&key) {
            names.push(key);
        }
    }
    for (sensor, name) in names {
        print!("| {sensor} | {name} |");
        for seed in &opts.seeds {
            if let Some((_, r)) = jobs
                .iter()
                .zip(&rows)
                .find(|((n, c, _), _)| *n == name && case_name(c) == sensor && c.seed == *seed)
            {
                print!(
                    " {} / {} | {} |",
                    mm(r.offline.tip_rmse_m),
                    mm(r.live.tip_rmse_m),
                    mm(r.offline.depth_rmse_m)
                );
            }
        }
        println!();
    }
}

/// Depth error over time for one seed (datasheet-wide model), 5-s means, offline.
fn trace(seed: u64, opts: &Options) {
    for &k in &opts.sensors {
        let case = worst_case_cases(seed)[k];
        let rec = simulate(&sim_config_with(&case, ErrorModel::DatasheetWide));
        let mut settings = settings_for(&case, rec.sensor_to_tip_m);
        if opts.priors {
            datasheet_priors(&mut settings, case.sensor);
        }
        let out = match process_batch(&rec.samples, rec.dt_s, &settings, Pass::Offline) {
            Ok(out) => out,
            Err(e) => {
                println!("{} seed {seed}: {e}", case_name(&case));
                continue;
            }
        };
        let live = process_batch(&rec.samples, rec.dt_s, &settings, Pass::Live).ok();
        println!(
            "{} seed {seed}: depth error (mm), 5-s means, offline | live; true depth; activity",
            case_name(&case)
        );
        let step = (5.0 / rec.dt_s) as usize;
        let mut i = rec.task_start;
        while i + step <= out.samples.len().min(rec.truth.len()) {
            let mean = |f: &dyn Fn(usize) -> f64| (i..i + step).map(f).sum::<f64>() / step as f64;
            let off = mean(&|j| out.samples[j].depth_m - rec.truth[j].depth_m);
            let lv = live.as_ref().map_or(f64::NAN, |l| {
                mean(&|j| l.samples[j].depth_m - rec.truth[j].depth_m)
            });
            let depth = mean(&|j| rec.truth[j].depth_m);
            println!(
                "t {:6.1} s  offline {:+7.2}  live {:+7.2}  depth {:6.1}  {:?}",
                i as f64 * rec.dt_s,
                off * 1e3,
                lv * 1e3,
                depth * 1e3,
                rec.truth[i + step / 2].activity
            );
            i += step;
        }
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.iter().any(|a| a == "--held-out") {
        held_out();
        return;
    }
    if args.iter().any(|a| a == "--worst-case") {
        worst_case(&options(&args));
        return;
    }
    if args.iter().any(|a| a == "--ablate") {
        ablate(&options(&args));
        return;
    }
    let value = |name: &str| {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    if let Some(seed) = value("--trace").and_then(|s| s.parse().ok()) {
        trace(seed, &options(&args));
        return;
    }
    let seed: u64 = value("--seed").and_then(|s| s.parse().ok()).unwrap_or(1);
    let only = value("--only");
    let rate: Option<f64> = value("--rate").and_then(|s| s.parse().ok());
    let minutes: Option<f64> = value("--minutes").and_then(|s| s.parse().ok());
    let cases: Vec<_> = bench_cases(seed)
        .into_iter()
        .filter(|c| match only.as_deref() {
            Some("analog") => c.sensor == SensorModel::SeedAnalog,
            Some("mpu") => c.sensor == SensorModel::Mpu6050,
            _ => true,
        })
        .filter(|c| rate.is_none_or(|r| c.rate_hz == r))
        .filter(|c| minutes.is_none_or(|m| (c.task_s - m * 60.0).abs() < 1e-9))
        .collect();

    println!(
        "Instrument mode on simulated FLS-like peg transfers (seed {seed}); scored over the task"
    );
    println!(
        "(after the pivot calibration), one constant heading removed. Errors in mm unless marked."
    );
    println!();
    println!("| sensor | rate (Hz) | task (min) | tip RMSE offline | tip RMSE live | depth RMSE offline | depth RMSE live | path length offline | path length live | free mode tip RMSE | free mode path | calibration error (σ) |");
    println!("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |");
    for case in &cases {
        let row = run_case(case);
        println!(
            "| {} | {:.0} | {:.0} | {} | {} | {} | {} | {} | {} | {} | {} | {} ({}) |",
            sensor_name(&row),
            case.rate_hz,
            case.task_s / 60.0,
            mm(row.offline.tip_rmse_m),
            mm(row.live.tip_rmse_m),
            mm(row.offline.depth_rmse_m),
            mm(row.live.depth_rmse_m),
            pct(row.offline.path_length_error),
            pct(row.live.path_length_error),
            mm(row.free.tip_rmse_m),
            pct(row.free.path_length_error),
            mm(row.calibration_error_m),
            mm(row.calibration_sigma_m),
        );
    }
}
