//! The equality check of the offline pass: a simulated recording through
//! `instrument::process_batch` offline, every output field's bits hashed (FNV-1a 64), and
//! with `--out` written as 13 f64 a pose (little-endian) for `compare`, which prints the
//! max |Δ| of every field between two such files (from builds of two revisions).
//!
//! ```text
//! cargo run --release -p laptrace-core --example offline_digest -- \
//!     --sensor analog --minutes 1 --rate-hz 1000 --out a.bin    # prints the hash
//! cargo run --release -p laptrace-core --example offline_digest -- compare a.bin b.bin
//! ```
//!
//! `--minutes` is the task's length (the recording adds the initial rest and the
//! calibration); `--sensor analog|mpu6050`, `--seed S`.
//!
//! It then hashes the other trackers on the same recording, so that a refactoring can be
//! checked for bit-identical outputs: instrument mode's live tracker (one sample at a time,
//! then `finish`), `process_batch` live, and free mode: the live tracker (both algorithms,
//! its pose and its state's estimates after every sample) and the free-mode
//! `process_batch` live and offline (both algorithms).

// A program, not the library: it reads its arguments, files and clocks (core/clippy.toml
// keeps those out of `src/`).
#![allow(clippy::disallowed_methods, clippy::disallowed_types)]

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use laptrace_core::free::{self, Algorithm, Settings};
use laptrace_core::free::{Pose, Tracker, TrackerSettings, TrackerState};
use laptrace_core::instrument::bench::{settings_for, sim_config, simulate, BenchCase};
use laptrace_core::instrument::{process_batch, InstrumentPose, InstrumentTracker};
use laptrace_core::sim::{AnalogReads, SensorModel};
use laptrace_core::Pass;

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("compare") => compare(&args[1..]),
        _ => digest(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The fields of a pose, in the order of [`FIELDS`].
fn fields(p: &InstrumentPose) -> [f64; 13] {
    let q = p.world_from_sensor;
    [
        p.index as f64,
        q.w,
        q.x,
        q.y,
        q.z,
        p.sensor_position_m.x,
        p.sensor_position_m.y,
        p.sensor_position_m.z,
        p.tip_m.x,
        p.tip_m.y,
        p.tip_m.z,
        p.depth_m,
        f64::from(u8::from(p.at_rest) + 2 * u8::from(p.tracking)),
    ]
}

const FIELDS: [&str; 13] = [
    "index", "quat_w", "quat_x", "quat_y", "quat_z", "pos_x_m", "pos_y_m", "pos_z_m", "tip_x_m",
    "tip_y_m", "tip_z_m", "depth_m", "flags",
];

/// FNV-1a 64 over the little-endian bytes of f64s.
struct Fnv(u64);

impl Fnv {
    fn new() -> Self {
        Self(0xcbf2_9ce4_8422_2325)
    }

    fn add(&mut self, xs: &[f64]) {
        for x in xs {
            for b in x.to_le_bytes() {
                self.0 = (self.0 ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
}

/// A free-mode tracker's pose and its state's estimates after a sample.
fn free_fields(p: &Pose, s: &TrackerState) -> [f64; 30] {
    let flags = |a: bool, b: bool| f64::from(u8::from(a) + 2 * u8::from(b));
    [
        p.world_from_sensor.w,
        p.world_from_sensor.x,
        p.world_from_sensor.y,
        p.world_from_sensor.z,
        p.position_m.x,
        p.position_m.y,
        p.position_m.z,
        p.velocity_m_s.x,
        p.velocity_m_s.y,
        p.velocity_m_s.z,
        p.free_acc_m_s2.x,
        p.free_acc_m_s2.y,
        p.free_acc_m_s2.z,
        flags(p.at_rest, p.started),
        s.world_from_sensor().w,
        s.world_from_sensor().x,
        s.world_from_sensor().y,
        s.world_from_sensor().z,
        s.gyr_bias_rad_s().x,
        s.gyr_bias_rad_s().y,
        s.gyr_bias_rad_s().z,
        s.gravity_m_s2(),
        s.velocity_m_s().x,
        s.velocity_m_s().y,
        s.velocity_m_s().z,
        s.position_m().x,
        s.position_m().y,
        s.position_m().z,
        flags(s.started(), s.velocity_known()),
        s.elapsed_s(),
    ]
}

/// The other trackers' hashes on the same recording, one line each.
fn other_digests(
    samples: &[laptrace_core::profile::ImuSample],
    dt_s: f64,
    settings: &laptrace_core::instrument::InstrumentSettings,
) -> Result<(), String> {
    let mut h = Fnv::new();
    let mut n = 0usize;
    let mut tracker = InstrumentTracker::new(*settings, dt_s).map_err(|e| e.to_string())?;
    for s in samples {
        tracker.push(s, dt_s, |p| {
            h.add(&fields(&p));
            n += 1;
        });
    }
    tracker.finish(|p| {
        h.add(&fields(&p));
        n += 1;
    });
    println!("instrument live tracker: {n} poses, hash {:016x}", h.0);
    let live = process_batch(samples, dt_s, settings, Pass::Live).map_err(|e| e.to_string())?;
    let mut h = Fnv::new();
    for p in &live.samples {
        h.add(&fields(p));
    }
    println!(
        "instrument process_batch live: {} poses, hash {:016x}",
        live.samples.len(),
        h.0
    );
    for algorithm in [Algorithm::LapTrace, Algorithm::Seed] {
        let mut t = Tracker::new(TrackerSettings {
            algorithm,
            ..TrackerSettings::default()
        });
        let mut h = Fnv::new();
        for s in samples {
            let p = t.update(s, dt_s);
            h.add(&free_fields(&p, t.state()));
        }
        println!("free live tracker {algorithm:?}: hash {:016x}", h.0);
    }
    for (algorithm, mode) in [
        (Algorithm::LapTrace, Pass::Live),
        (Algorithm::LapTrace, Pass::Offline),
        (Algorithm::Seed, Pass::Live),
        (Algorithm::Seed, Pass::Offline),
    ] {
        let out = free::process_batch(samples, dt_s, mode, algorithm, &Settings::default());
        let mut h = Fnv::new();
        for o in &out {
            h.add(&o.to_array());
        }
        println!(
            "free process_batch {algorithm:?} {mode:?}: {} outputs, hash {:016x}",
            out.len(),
            h.0
        );
    }
    Ok(())
}

/// `digest`: a simulated recording through `process_batch` offline; every output field's
/// bits hashed (FNV-1a 64) and written to `--out` (13 f64 a pose, little-endian) for
/// `compare`.
fn digest(args: &[String]) -> Result<(), String> {
    let mut case = BenchCase {
        sensor: SensorModel::SeedAnalog,
        analog_reads: AnalogReads::Firmware,
        rate_hz: 1000.0,
        task_s: 60.0,
        seed: 5,
    };
    let mut out: Option<PathBuf> = None;
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let number = || -> Result<f64, String> {
            value
                .parse()
                .map_err(|_| format!("{flag}: `{value}` is not a number"))
        };
        match flag.as_str() {
            "--minutes" => case.task_s = number()? * 60.0,
            "--rate-hz" => case.rate_hz = number()?,
            "--seed" => case.seed = number()? as u64,
            "--sensor" => {
                case.sensor = match value.as_str() {
                    "analog" => SensorModel::SeedAnalog,
                    "mpu6050" => SensorModel::Mpu6050,
                    _ => return Err(format!("--sensor: `{value}`: analog or mpu6050")),
                }
            }
            "--out" => out = Some(value.into()),
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    let rec = simulate(&sim_config(&case));
    let settings = settings_for(&case, rec.sensor_to_tip_m);
    let start = Instant::now();
    let result = process_batch(&rec.samples, rec.dt_s, &settings, Pass::Offline)
        .map_err(|e| e.to_string())?;
    let took_s = start.elapsed().as_secs_f64();
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut bytes = Vec::with_capacity(result.samples.len() * 13 * 8);
    for p in &result.samples {
        for x in fields(p) {
            for b in x.to_le_bytes() {
                hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
                bytes.push(b);
            }
        }
    }
    if let Some(out) = out {
        std::fs::write(&out, &bytes).map_err(|e| format!("cannot write {}: {e}", out.display()))?;
    }
    println!(
        "{:?} {} Hz {:.0} s seed {}: {} poses, hash {hash:016x} ({took_s:.1} s)",
        case.sensor,
        case.rate_hz,
        rec.samples.len() as f64 * rec.dt_s,
        case.seed,
        result.samples.len()
    );
    other_digests(&rec.samples, rec.dt_s, &settings)
}

/// `compare A B`: max |Δ| of every field between two `digest` outputs.
fn compare(args: &[String]) -> Result<(), String> {
    let [a, b] = args else {
        return Err("compare needs two files written with --out".to_owned());
    };
    let read = |p: &String| -> Result<Vec<f64>, String> {
        let bytes = std::fs::read(p).map_err(|e| format!("cannot read {p}: {e}"))?;
        Ok(bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])))
            .collect())
    };
    let (a, b) = (read(a)?, read(b)?);
    if a.len() != b.len() {
        return Err(format!("{} vs {} values", a.len(), b.len()));
    }
    let mut max = [0.0f64; 13];
    let mut differing = 0usize;
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        if x.to_bits() != y.to_bits() {
            differing += 1;
        }
        max[i % 13] = max[i % 13].max((x - y).abs());
    }
    let listing: Vec<String> = FIELDS
        .iter()
        .zip(max)
        .map(|(f, m)| format!("{f} {m:.3e}"))
        .collect();
    println!(
        "{} poses, {differing} values not bit-identical; max |Δ|: {}",
        a.len() / 13,
        listing.join(", ")
    );
    Ok(())
}
