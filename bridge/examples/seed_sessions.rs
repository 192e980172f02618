//! Writes closed sessions of core's simulated two-instrument task into a data dir, as an
//! older bridge would have left them (a library row and a `.ltraw` each, no metrics): what
//! the report's browser test starts `laptrace serve --data-dir` on, so that it has expert
//! sessions to compare with and earlier sessions of the trainee to chart, without
//! recording each one in real time. The bridge computes their metrics at start-up.
//!
//! ```text
//! cargo run -p laptrace-bridge --example seed_sessions -- --data-dir DIR \
//!     --task "peg transfer" --experts 2 --trainee "Test Trainee" --earlier 2 --seconds 30
//! ```
//!
//! Experts are expert-like executions ([`Cohort::Expert`]), the trainee's earlier sessions
//! novice-like ([`Cohort::Novice`]), each with its own seed, dated a day apart before now.

use std::path::PathBuf;
use std::process::ExitCode;

use laptrace_bridge::store::ids::SessionId;
use laptrace_bridge::store::recorder::now_us;
use laptrace_bridge::store::{Library, NewSession, StopReason};
use laptrace_core::protocol::{encode, Mark, MarkKind, Message};
use laptrace_core::setup::{DeviceMode, DeviceSetup, InstrumentGeometry};
use laptrace_core::sim::{Cohort, Simulator, Skill};

struct Args {
    data_dir: PathBuf,
    task: String,
    experts: u32,
    trainee: String,
    earlier: u32,
    seconds: f64,
}

fn parse() -> Result<Args, String> {
    let mut a = Args {
        data_dir: PathBuf::new(),
        task: "peg transfer".into(),
        experts: 2,
        trainee: "Test Trainee".into(),
        earlier: 1,
        seconds: 30.0,
    };
    let mut args = std::env::args().skip(1);
    while let Some(flag) = args.next() {
        let value = args.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let number = |v: &str| {
            v.parse::<f64>()
                .map_err(|_| format!("{flag}: {v} is not a number"))
        };
        match flag.as_str() {
            "--data-dir" => a.data_dir = value.into(),
            "--task" => a.task = value,
            "--experts" => a.experts = number(&value)? as u32,
            "--trainee" => a.trainee = value,
            "--earlier" => a.earlier = number(&value)? as u32,
            "--seconds" => a.seconds = number(&value)?,
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    if a.data_dir.as_os_str().is_empty() {
        return Err("--data-dir DIR is missing".into());
    }
    Ok(a)
}

/// A recording of `seconds` of the two-instrument simulator, framed as the recorder frames
/// one: RecordingStarted, the Infos, every sample, RecordingStopped.
fn recording(seed: u64, skill: Skill, seconds: f64, started_at_us: u64) -> Vec<u8> {
    let mut config = laptrace_bridge::source::sim::config();
    config.seed = seed;
    config.task.skill = skill;
    let mut sim = Simulator::new(config);
    let mut bytes = Vec::new();
    let mark = |kind, at_us, bytes: &mut Vec<u8>| {
        encode(
            &Message::Mark(Mark {
                device_id: 255,
                kind,
                host_time_us: at_us,
            }),
            bytes,
        );
    };
    mark(MarkKind::RecordingStarted, started_at_us, &mut bytes);
    let periods = (seconds * 1000.0) as u64;
    sim.encode_periods(periods as usize, Some(1000), &mut bytes);
    mark(
        MarkKind::RecordingStopped,
        started_at_us + periods * 1000,
        &mut bytes,
    );
    bytes
}

fn device(id: u8, hand: &str) -> DeviceSetup {
    DeviceSetup {
        device_id: id,
        instrument: "grasper".into(),
        hand: hand.into(),
        mode: Some(DeviceMode::Instrument),
        geometry: Some(InstrumentGeometry {
            sensor_to_tip_m: Some(0.4),
            ..InstrumentGeometry::default()
        }),
    }
}

fn main() -> ExitCode {
    let args = match parse() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("seed_sessions: {e}");
            return ExitCode::from(2);
        }
    };
    let lib = match Library::open(&args.data_dir) {
        Ok(lib) => lib,
        Err(e) => {
            eprintln!("seed_sessions: {e}");
            return ExitCode::FAILURE;
        }
    };
    const DAY_US: u64 = 86_400_000_000;
    let now = now_us();
    let mut plan: Vec<(String, bool, Skill)> = Vec::new();
    for k in 0..args.experts {
        plan.push((
            format!("Expert {}", (b'A' + k as u8) as char),
            true,
            Skill::of(Cohort::Expert, u64::from(k) + 1),
        ));
    }
    for k in 0..args.earlier {
        plan.push((
            args.trainee.clone(),
            false,
            Skill::of(Cohort::Novice, u64::from(k) + 100),
        ));
    }
    let count = plan.len() as u64;
    for (k, (trainee, expert, skill)) in plan.into_iter().enumerate() {
        let started_at_us = now - (count - k as u64) * DAY_US;
        let raw = recording(40 + k as u64, skill, args.seconds, started_at_us);
        let result = (|| {
            let id = SessionId::random().map_err(|e| e.to_string())?;
            let new = NewSession {
                trainee: trainee.clone(),
                task: args.task.clone(),
                notes: "seeded from core's simulator".into(),
                expert,
                devices: vec![device(0, "left"), device(1, "right")],
            };
            lib.insert(&id, &new, started_at_us as i64)
                .map_err(|e| e.to_string())?;
            std::fs::write(lib.raw_path(&id), &raw).map_err(|e| e.to_string())?;
            let summary = laptrace_core::summary::summarize(&raw);
            let ended = started_at_us as i64 + (args.seconds * 1e6) as i64;
            lib.close(
                &id,
                ended,
                raw.len() as u64,
                Some(&summary),
                &StopReason::Requested,
            )
            .map_err(|e| e.to_string())?;
            Ok::<_, String>(id)
        })();
        match result {
            Ok(id) => println!(
                "{id} {trainee}{} ({} bytes)",
                if expert { " (expert)" } else { "" },
                raw.len()
            ),
            Err(e) => {
                eprintln!("seed_sessions: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    ExitCode::SUCCESS
}
