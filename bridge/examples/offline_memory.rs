//! The memory bench of `laptrace process --instrument --mode offline`: writes a
//! long simulated recording, then runs `laptrace process` on it in this process and prints
//! its peak resident memory (`VmHWM` of `/proc/self/status`, Linux) and wall time.
//!
//! ```text
//! # 60 minutes of one instrument (analog board, 1 kHz), then its offline pass:
//! cargo run --release -p laptrace-bridge --example offline_memory -- \
//!     record --minutes 60 --out /tmp/one.ltraw
//! cargo run --release -p laptrace-bridge --example offline_memory -- \
//!     --memory /tmp/one.ltraw --out /tmp/one.csv --instrument --shaft-axis x --sensor-to-tip-m 0.3
//! # two instruments in one recording (device ids 0 and 1; --device picks one):
//! cargo run --release -p laptrace-bridge --example offline_memory -- \
//!     record --minutes 60 --instruments 2 --out /tmp/two.ltraw
//! ```
//!
//! `record` options: `--minutes M` (task length; the recording adds the initial rest and
//! the calibration), `--instruments 1|2`, `--sensor analog|mpu6050`, `--rate-hz R`,
//! `--seed S`. `--memory` takes exactly the arguments of `laptrace process`. The numbers are
//! a bench, not a test: they depend on the allocator and the machine.

use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::{bail, Context as _};
use clap::Parser;
use laptrace_bridge::cmd::process::ProcessArgs;
use laptrace_core::protocol::{encode, Message};
use laptrace_core::sim::{Instruments, SensorModel, SimConfig, Simulator, TaskSettings};

/// `--memory`'s arguments: those of `laptrace process`.
#[derive(Parser)]
struct MemoryCli {
    #[command(flatten)]
    args: ProcessArgs,
}

/// Peak and current resident memory, kB (`VmHWM`, `VmRSS`).
fn memory_kb() -> anyhow::Result<(u64, u64)> {
    let status = std::fs::read_to_string("/proc/self/status")
        .context("cannot read /proc/self/status (the memory bench needs Linux)")?;
    let field = |name: &str| -> anyhow::Result<u64> {
        let line = status
            .lines()
            .find(|l| l.starts_with(name))
            .with_context(|| format!("/proc/self/status has no {name}"))?;
        line[name.len()..]
            .trim()
            .trim_end_matches("kB")
            .trim()
            .parse()
            .with_context(|| format!("/proc/self/status: cannot read `{line}`"))
    };
    Ok((field("VmHWM:")?, field("VmRSS:")?))
}

fn record(args: &[String]) -> anyhow::Result<()> {
    let mut minutes = 60.0;
    let mut instruments = 1;
    let mut sensor = SensorModel::SeedAnalog;
    let mut rate_hz = 1000.0;
    let mut seed = 21;
    let mut out: Option<PathBuf> = None;
    let mut it = args.iter();
    while let Some(flag) = it.next() {
        let value = it
            .next()
            .with_context(|| format!("{flag} needs a value"))?
            .as_str();
        let number = || -> anyhow::Result<f64> {
            value
                .parse()
                .with_context(|| format!("{flag}: `{value}` is not a number"))
        };
        match flag.as_str() {
            "--minutes" => minutes = number()?,
            "--instruments" => instruments = number()? as u32,
            "--rate-hz" => rate_hz = number()?,
            "--seed" => seed = number()? as u64,
            "--sensor" => {
                sensor = match value {
                    "analog" => SensorModel::SeedAnalog,
                    "mpu6050" => SensorModel::Mpu6050,
                    _ => bail!("--sensor: `{value}`: analog or mpu6050"),
                }
            }
            "--out" => out = Some(value.into()),
            _ => bail!("record: unknown flag {flag}"),
        }
    }
    let out = out.context("record needs --out FILE.ltraw")?;
    let config = SimConfig {
        seed,
        sample_rate_hz: rate_hz,
        sensor,
        instruments: match instruments {
            1 => Instruments::One,
            2 => Instruments::Two {
                pivot_spacing_m: 0.1,
            },
            n => bail!("--instruments {n}: 1 or 2"),
        },
        task: TaskSettings {
            task_s: minutes * 60.0,
            ..TaskSettings::default()
        },
        ..SimConfig::default()
    };
    let mut sim = Simulator::new(config);
    let periods = (sim.plan().duration_s() * rate_hz).floor() as usize;
    let file =
        std::fs::File::create(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let mut w = std::io::BufWriter::new(file);
    // The Infos once, at the start, as a recording of `laptrace serve` begins.
    let mut bytes = Vec::new();
    for info in sim.infos() {
        encode(&Message::Info(info), &mut bytes);
    }
    let per_period = sim.samples_per_period();
    for period in 0..periods {
        for _ in 0..per_period {
            encode(&Message::Sample(sim.next_sample()), &mut bytes);
        }
        if bytes.len() > 1 << 20 || period + 1 == periods {
            w.write_all(&bytes)
                .with_context(|| format!("cannot write {}", out.display()))?;
            bytes.clear();
        }
    }
    w.flush()
        .with_context(|| format!("cannot write {}", out.display()))?;
    eprintln!(
        "wrote {} ({periods} periods, {:.1} min, {instruments} instrument(s), {rate_hz} Hz)",
        out.display(),
        periods as f64 / rate_hz / 60.0
    );
    Ok(())
}

fn memory(args: &[String]) -> anyhow::Result<()> {
    let cli = MemoryCli::try_parse_from(
        std::iter::once("offline_memory").chain(args.iter().map(String::as_str)),
    )?;
    let (before_kb, _) = memory_kb()?;
    let start = Instant::now();
    laptrace_bridge::tracking::process::run(&cli.args)?;
    let wall_s = start.elapsed().as_secs_f64();
    let (peak_kb, now_kb) = memory_kb()?;
    println!(
        "peak RSS {:.1} MB (before processing {:.1} MB, after {:.1} MB), wall {wall_s:.1} s",
        peak_kb as f64 / 1e3,
        before_kb as f64 / 1e3,
        now_kb as f64 / 1e3
    );
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let result = match args.first().map(String::as_str) {
        Some("record") => record(&args[1..]),
        Some("--memory") => memory(&args[1..]),

        _ => Err(anyhow::anyhow!(
            "usage: offline_memory record --minutes M [--instruments 1|2] [--sensor analog|mpu6050] \
             [--rate-hz R] [--seed S] --out FILE.ltraw\n       offline_memory --memory \
             <the arguments of laptrace process>"
        )),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
