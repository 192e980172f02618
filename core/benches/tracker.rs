//! Per-sample cost of the live tracker (criterion): `Tracker::update` over one BROAD trial
//! (real motion, 285.7 Hz) when the trials are there, and over 20 s of the simulator's
//! 1 kHz stream (the seed's analog board) always. Instrument mode beside it:
//! `instrument::process_batch`, live (fixed-lag, as the browser and the bridge's native
//! tracker run it) and offline (RTS, as `laptrace process` and the assessment run it), over
//! a whole simulated task (rest, pivot calibration, 20 s of peg transfer).
//!
//! `cargo bench -p laptrace-core --bench tracker`. VQF's C++ throughput for comparison comes
//! from `cargo xtask bench` (its `updateBatch` over whole trials, in the same run).

#[path = "../tests/support/broad.rs"]
mod broad;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use laptrace_core::free::{Algorithm, Tracker, TrackerSettings};
use laptrace_core::instrument::{self, bench, InstrumentSettings, ShaftAxis};
use laptrace_core::profile::{ImuSample, SensorProfile};
use laptrace_core::protocol::ProfileId;
use laptrace_core::sim::{SimConfig, Simulator, TaskSettings};
use laptrace_core::Pass;

fn run(samples: &[ImuSample], dt_s: f64, settings: TrackerSettings) -> f64 {
    let mut tracker = Tracker::new(settings);
    let mut acc = 0.0;
    for s in samples {
        let pose = tracker.update(black_box(s), dt_s);
        acc += pose.position_m.x;
    }
    acc
}

fn bench(c: &mut Criterion) {
    let mut inputs: Vec<(String, Vec<ImuSample>, f64)> = Vec::new();
    let dir = broad::trials_dir();
    if let Ok(names) = broad::trial_names(&dir) {
        if let Some(name) = names.first() {
            if let Ok(trial) = broad::load(&dir, name) {
                inputs.push((format!("broad {name}"), trial.imu, trial.dt_s));
            }
        }
    }
    let mut sim = Simulator::new(SimConfig::default());
    let profile = SensorProfile::from_info(&sim.info());
    let simulated: Vec<ImuSample> = (0..20_000)
        .map(|_| profile.to_si(&sim.next_sample().raw))
        .collect();
    inputs.push(("simulated 1 kHz".to_string(), simulated, 1e-3));

    let mut group = c.benchmark_group("tracker_update");
    for (name, samples, dt_s) in &inputs {
        group.throughput(Throughput::Elements(samples.len() as u64));
        for algorithm in [Algorithm::LapTrace, Algorithm::Seed] {
            let settings = TrackerSettings {
                algorithm,
                ..TrackerSettings::default()
            };
            group.bench_function(format!("{algorithm:?} on {name}"), |b| {
                b.iter(|| run(samples, *dt_s, settings))
            });
        }
    }
    group.finish();

    let task = bench::simulate(&SimConfig {
        task: TaskSettings {
            task_s: 20.0,
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    });
    let settings =
        InstrumentSettings::new(ShaftAxis::PosX, task.sensor_to_tip_m, ProfileId::SeedAnalog);
    let mut group = c.benchmark_group("instrument_mode");
    group.throughput(Throughput::Elements(task.samples.len() as u64));
    for mode in [Pass::Live, Pass::Offline] {
        group.bench_function(format!("{mode:?} on a simulated task"), |b| {
            b.iter(|| {
                instrument::process_batch(black_box(&task.samples), task.dt_s, &settings, mode)
                    .map(|out| out.samples.len())
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
