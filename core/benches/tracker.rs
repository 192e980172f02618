//! Per-sample cost of the live tracker (criterion): `Tracker::update` over one BROAD trial
//! (real motion, 285.7 Hz) when the trials are there, and over 20 s of the simulator's
//! 1 kHz stream (the seed's analog board) always.
//!
//! `cargo bench -p laptrace-core --bench tracker`. VQF's C++ throughput for comparison comes
//! from `cargo xtask bench` (its `updateBatch` over whole trials, in the same run).

#[path = "../tests/support/broad.rs"]
mod broad;

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use laptrace_core::profile::{ImuSample, SensorProfile};
use laptrace_core::sim::{SimConfig, Simulator};
use laptrace_core::tracker::{Algorithm, Tracker, TrackerSettings};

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
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10);
    targets = bench
}
criterion_main!(benches);
