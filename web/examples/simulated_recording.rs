//! Writes a synthetic recording (`.ltraw`, the PROTOCOL.md stream a session file holds) of
//! core's simulated instrument, as fast as the encoder runs: what the browser test uses to
//! time the replay of a long session without recording one for ten minutes.
//!
//! ```text
//! cargo run -p laptrace-web --example simulated_recording -- --minutes 10 --out long.ltraw
//! ```
//!
//! Like a recording made by `laptrace serve --simulate --data-dir`: a RecordingStarted mark,
//! the device's Info once a second, its samples at 1 kHz, a RecordingStopped mark.

use std::process::ExitCode;

use laptrace_core::protocol::{encode, Mark, MarkKind, Message};
use laptrace_core::sim::{SimConfig, Simulator};

fn main() -> ExitCode {
    let mut minutes = 10.0_f64;
    let mut out = None;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match (arg.as_str(), args.next()) {
            ("--minutes", Some(value)) => match value.parse() {
                Ok(m) if m > 0.0 => minutes = m,
                _ => return usage(&format!("--minutes wants a positive number, not {value}")),
            },
            ("--out", Some(path)) => out = Some(path),
            _ => return usage(&format!("unexpected argument {arg}")),
        }
    }
    let Some(out) = out else {
        return usage("--out FILE is missing");
    };

    let mut sim = Simulator::new(SimConfig::default());
    let info = sim.info();
    let rate_hz = u64::from(info.sample_rate_hz.max(1));
    let samples = (minutes * 60.0 * rate_hz as f64).round() as u64;
    let start_us: u64 = 1_700_000_000_000_000;
    let mark = |kind, host_time_us, bytes: &mut Vec<u8>| {
        encode(
            &Message::Mark(Mark {
                device_id: info.device_id,
                kind,
                host_time_us,
            }),
            bytes,
        );
    };
    let mut bytes = Vec::with_capacity(samples as usize * 26);
    mark(MarkKind::RecordingStarted, start_us, &mut bytes);
    for n in 0..samples {
        if n % rate_hz == 0 {
            encode(&Message::Info(info), &mut bytes);
        }
        encode(&Message::Sample(sim.next_sample()), &mut bytes);
    }
    mark(
        MarkKind::RecordingStopped,
        start_us + samples * 1_000_000 / rate_hz,
        &mut bytes,
    );
    if let Err(error) = std::fs::write(&out, &bytes) {
        eprintln!("simulated_recording: cannot write {out}: {error}");
        return ExitCode::FAILURE;
    }
    println!(
        "{out}: {samples} samples ({minutes} min at {rate_hz} Hz), {} bytes",
        bytes.len()
    );
    ExitCode::SUCCESS
}

fn usage(problem: &str) -> ExitCode {
    eprintln!(
        "simulated_recording: {problem}\nusage: simulated_recording [--minutes M] --out FILE"
    );
    ExitCode::from(2)
}
