//! The analog firmware in a simulated ATmega328P (libsimavr, 16 MHz), end to end:
//! ground truth → ADC voltages → firmware → UART → pty → `laptrace serve` → WebSocket →
//! core's decoder → core's tracker → compared with the truth.
//!
//! Also: the firmware's commands over the pty (start, stop, set rate, request info, garbage).
//! Results are printed and written to `target/laptrace-system-tests/firmware_in_simavr/`.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use glam::DVec3;
use laptrace_core::free::{Tracker, TrackerSettings};
use laptrace_core::profile::SensorProfile;
use laptrace_core::protocol::{Command, Event, Info, Message, ProfileId, Sample};
use laptrace_system_tests::analog::{expected_raw, expected_raw_constant, Session};
use laptrace_system_tests::board::{Bridge, Harness, HarnessOptions, PtyLink};
use laptrace_system_tests::{build, out_dir, wire, ws};

const RATE_HZ: f64 = 1000.0;
/// Simulated run: a little over 60 s, so at least 60 000 samples arrive.
const SIM_SECONDS: f64 = 60.5;
/// Reads per channel and period at 1000 Hz (firmware/README.md).
const READS_PER_SAMPLE: usize = 4;
const AREF_MV: u16 = 3300;
const SEED: u64 = 5;

/// The analog sketch's Info at its default settings (PROTOCOL.md, firmware/README.md).
fn assert_default_info(info: &Info) {
    assert_eq!(info.device_id, 0);
    assert_eq!(info.profile, ProfileId::SeedAnalog);
    assert_eq!(info.sample_rate_hz, 1000);
    assert_eq!(info.adc_ref_mv, AREF_MV);
    assert_eq!((info.adc_bits, info.oversampling), (11, 4), "{info:?}");
}

fn angle_between_ups_deg(a: glam::DQuat, b: glam::DQuat) -> f64 {
    let up_a = a.inverse() * DVec3::Z;
    let up_b = b.inverse() * DVec3::Z;
    up_a.angle_between(up_b).to_degrees()
}

/// Worst and RMS tilt error of the live tracker over `samples` against `session`'s truth,
/// from the moment it has started. `to_si` converts a sample to SI units.
fn tilt_errors(
    samples: &[(u64, Sample)],
    session: &Session,
    to_si: impl Fn(&Sample, u64) -> laptrace_core::profile::ImuSample,
) -> (f64, f64) {
    let mut tracker = Tracker::new(TrackerSettings::default());
    let (mut worst, mut sq, mut n) = (0.0f64, 0.0, 0usize);
    let mut last_t: Option<u32> = None;
    for &(seq, s) in samples {
        let dt_s = last_t.map_or(1.0 / RATE_HZ, |t| f64::from(s.t_us.wrapping_sub(t)) * 1e-6);
        last_t = Some(s.t_us);
        let pose = tracker.update(&to_si(&s, seq), dt_s);
        if !pose.started {
            continue;
        }
        let err = angle_between_ups_deg(
            pose.world_from_sensor,
            session.truths[seq as usize].world_from_sensor,
        );
        worst = worst.max(err);
        sq += err * err;
        n += 1;
    }
    (worst, (sq / n.max(1) as f64).sqrt())
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn analog_firmware_streams_60_s_at_1_khz_through_the_bridge() {
    let started = Instant::now();
    let sketch = build::sketch("laptrace_analog", &[]);
    let harness_exe = build::harness();
    let bridge_exe = build::bridge();
    let dir = out_dir("firmware_in_simavr");

    // Ground truth and the voltages it puts on A0..A5, one row per read: 4 per 1 ms period.
    let session = Session::simulate(SEED, RATE_HZ, READS_PER_SAMPLE, SIM_SECONDS + 1.0);
    let voltages = dir.join("voltages.txt");
    session.write_voltage_file(&voltages);
    let prepared_s = started.elapsed().as_secs_f64();

    let mut harness = Harness::start(
        &harness_exe,
        &sketch.elf,
        &HarnessOptions {
            voltages: Some(voltages),
            seconds: SIM_SECONDS,
            aref_mv: AREF_MV,
            ..HarnessOptions::default()
        },
    );

    // The real bridge on the harness's pty.
    let bridge = Bridge::start(&bridge_exe, harness.pty());
    let addr = bridge.addr.clone();

    // The firmware boots only once the bridge counts the WebSocket client, so nothing it
    // sends is missed; the capture ends when all but a last, perhaps torn, frame is in.
    let ws::Capture {
        bytes,
        done,
        health,
    } = ws::capture(&mut harness, &addr).await;
    let streamed_s = started.elapsed().as_secs_f64() - prepared_s;
    tokio::task::block_in_place(move || harness.finish());
    drop(bridge);

    // ---- The stream itself ----
    let (events, stats) = wire::decode(&bytes);
    let whole = wire::complete_frames(&bytes);
    assert_eq!(stats.crc_errors, 0, "{stats:?}");
    assert_eq!(stats.malformed, 0, "{stats:?}");
    assert_eq!(stats.bytes_discarded, 0, "{stats:?}");
    assert_eq!(
        (stats.gaps, stats.samples_missing, stats.seq_resets),
        (0, 0, 0)
    );
    assert_eq!(
        wire::reencode(&events),
        whole,
        "the firmware's frames differ from core's encoding of the same messages"
    );
    assert!(
        done.tx_bytes >= whole.len() as u64 && done.tx_bytes - (whole.len() as u64) < 25,
        "the firmware sent {} bytes, {} came through the WebSocket; the bridge says: {health}",
        done.tx_bytes,
        whole.len()
    );

    let infos = wire::infos(&events);
    assert_eq!(infos.len(), 1, "one Info, at start-up: {infos:?}");
    let info = infos[0];
    assert_default_info(&info);
    assert!(
        matches!(events[0], Event::Message(Message::Info(_))),
        "Info comes first"
    );
    let statuses = wire::statuses(&events);
    assert!(statuses.len() >= 60, "{} Status messages", statuses.len());
    assert!(statuses.iter().all(|s| s.streaming && s.overruns == 0));

    let samples = wire::samples(&events);
    let seqs = wire::unwrapped_seqs(&samples);
    assert!(samples.len() >= 60_000, "{} samples", samples.len());
    for (i, &seq) in seqs.iter().enumerate() {
        assert_eq!(
            seq, i as u64,
            "sequence numbers must run 0, 1, 2, ... without a gap"
        );
    }

    // ---- Timing, from the frames' own timestamps ----
    let dts: Vec<i64> = samples
        .windows(2)
        .map(|w| i64::from(w[1].t_us.wrapping_sub(w[0].t_us)))
        .collect();
    let (dt_min, dt_max) = (*dts.iter().min().unwrap(), *dts.iter().max().unwrap());
    let span_us = dts.iter().sum::<i64>();
    let mean_period_us = span_us as f64 / dts.len() as f64;
    assert!(
        (990..=1010).contains(&dt_min) && (990..=1010).contains(&dt_max),
        "every period within 1000 µs ± 1 %: min {dt_min}, max {dt_max}"
    );
    assert!(
        (mean_period_us - 1000.0).abs() < 1.0,
        "mean period {mean_period_us} µs"
    );

    // ---- Counts against the injected voltages ----
    let shift = info.adc_bits - 10;
    assert_eq!(usize::from(info.oversampling), session.rows_per_sample);
    assert_eq!(u32::from(info.oversampling), 1 << (2 * shift));
    let mut max_diff = 0i32;
    let mut exact = 0usize;
    for (&seq, s) in seqs.iter().zip(&samples) {
        let rows = session.rows_of(seq as usize);
        let mut all_exact = true;
        for ch in 0..6 {
            let want = expected_raw(rows, ch, AREF_MV, shift);
            let diff = (i32::from(s.raw[ch]) - i32::from(want)).abs();
            max_diff = max_diff.max(diff);
            all_exact &= diff == 0;
        }
        exact += usize::from(all_exact);
    }
    assert!(
        max_diff <= 1,
        "counts must match the injected voltages within one count; worst {max_diff}"
    );
    assert_eq!(done.rows_past_end, 0);
    assert_eq!(done.clipped, 0);

    // ---- The tracker on what came through, against the truth ----
    let profile = SensorProfile::from_info(&info);
    let numbered: Vec<(u64, Sample)> = seqs.iter().copied().zip(samples.iter().copied()).collect();
    let (tilt_worst_deg, tilt_rms_deg) =
        tilt_errors(&numbered, &session, |s, _| profile.to_si(&s.raw));
    // Reference: the same tracker fed the mean of the same injected millivolts through an
    // ideal 14-bit ADC, to tell what the firmware and its 11-bit values add.
    let ideal = SensorProfile::seed_analog(AREF_MV, 14);
    let (ideal_worst_deg, ideal_rms_deg) = tilt_errors(&numbered, &session, |_, seq| {
        let rows = session.rows_of(seq as usize);
        ideal.to_si(&std::array::from_fn(|ch| {
            let mean_mv = rows.iter().map(|r| f64::from(r[ch])).sum::<f64>() / rows.len() as f64;
            (mean_mv * f64::from(1u32 << 14) / f64::from(AREF_MV)).round() as i16
        }))
    });

    let mut report = String::new();
    let duration_s = span_us as f64 * 1e-6;
    writeln!(
        report,
        "analog firmware in simavr, end to end through laptrace serve"
    )
    .unwrap();
    writeln!(
        report,
        "  flash {} B of {} ({:.1} %), static RAM {} B of {} ({:.1} %)",
        sketch.flash_bytes,
        build::FLASH_BYTES,
        100.0 * f64::from(sketch.flash_bytes) / f64::from(build::FLASH_BYTES),
        sketch.ram_bytes,
        build::RAM_BYTES,
        100.0 * f64::from(sketch.ram_bytes) / f64::from(build::RAM_BYTES)
    )
    .unwrap();
    writeln!(
        report,
        "  simulated {:.3} s; {} samples over {:.3} s: {:.3} samples/s; mean period {:.4} µs (min {} max {})",
        done.seconds,
        samples.len(),
        duration_s,
        (samples.len() - 1) as f64 / duration_s,
        mean_period_us,
        dt_min,
        dt_max
    )
    .unwrap();
    writeln!(
        report,
        "  overruns {} (last Status), sequence gaps {}, CRC errors {}, malformed {}, bytes discarded {}",
        statuses.last().unwrap().overruns,
        stats.gaps,
        stats.crc_errors,
        stats.malformed,
        stats.bytes_discarded
    )
    .unwrap();
    writeln!(
        report,
        "  {} bytes relayed = core's encoding of the {} decoded messages, byte for byte",
        whole.len(),
        stats.frames_ok
    )
    .unwrap();
    writeln!(
        report,
        "  ADC: {} bits, {} reads per value; counts vs injected voltages: worst |diff| {} count, {} of {} samples exact",
        info.adc_bits,
        info.oversampling,
        max_diff,
        exact,
        samples.len()
    )
    .unwrap();
    writeln!(
        report,
        "  tracker tilt error vs truth: worst {tilt_worst_deg:.2}°, RMS {tilt_rms_deg:.2}° \
         (same tracker, ideal ADC on the same voltages: worst {ideal_worst_deg:.2}°, RMS {ideal_rms_deg:.2}°)"
    )
    .unwrap();
    writeln!(
        report,
        "  wall time {:.1} s (builds and ground truth {prepared_s:.1} s, simulated run {streamed_s:.1} s)",
        started.elapsed().as_secs_f64()
    )
    .unwrap();
    eprintln!("{report}");
    std::fs::write(dir.join("summary.txt"), &report).unwrap();
    assert!(
        tilt_worst_deg < 3.0,
        "worst tilt error {tilt_worst_deg:.2}°"
    );
}

/// Waits for the next sample after event `from` and returns it with its index.
fn next_sample(link: &mut PtyLink, from: usize) -> (usize, Sample) {
    let i = link
        .wait_for(from, Duration::from_secs(20), |e| {
            matches!(e, Event::Message(Message::Sample(_)))
        })
        .expect("a sample");
    match link.events[i] {
        Event::Message(Message::Sample(s)) => (i, s),
        _ => unreachable!(),
    }
}

fn wait_info(link: &mut PtyLink, from: usize) -> (usize, Info) {
    let i = link
        .wait_for(from, Duration::from_secs(20), |e| {
            matches!(e, Event::Message(Message::Info(_)))
        })
        .expect("an Info");
    match link.events[i] {
        Event::Message(Message::Info(info)) => (i, info),
        _ => unreachable!(),
    }
}

fn wait_status(link: &mut PtyLink, from: usize, streaming: bool) -> usize {
    link.wait_for(
        from,
        Duration::from_secs(20),
        |e| matches!(e, Event::Message(Message::Status(s)) if s.streaming == streaming),
    )
    .unwrap_or_else(|| panic!("a Status with streaming = {streaming}"))
}

/// The samples at or after event index `from`.
fn samples_after(link: &PtyLink, from: usize) -> Vec<Sample> {
    wire::samples(&link.events[from..])
}

#[test]
fn analog_firmware_obeys_commands() {
    let sketch = build::sketch("laptrace_analog", &[]);
    let mut harness = Harness::start(
        &build::harness(),
        &sketch.elf,
        &HarnessOptions {
            // Every input at 1650 mV; the run ends when the test closes the harness.
            seconds: 600.0,
            ..HarnessOptions::default()
        },
    );
    let mut link = PtyLink::open(harness.pty());
    harness.go();
    // simavr: 1650 mV → code 1650 · 1023 / 3300 = 511.
    let raw_at = |shift: u8| expected_raw_constant(1650, AREF_MV, shift);

    // Start-up: Info, Status (streaming), then samples at 11 bits.
    let (_, info) = wait_info(&mut link, 0);
    assert_default_info(&info);
    let (_, first) = next_sample(&mut link, 0);
    assert_eq!(first.seq, 0);
    assert_eq!(first.raw, [raw_at(1); 6]);

    // Stop: a Status says so, and the samples stop (the few already taken still come).
    link.send(Command::Stop);
    let stopped = wait_status(&mut link, 0, false);
    link.drain(Duration::from_millis(100), Duration::from_secs(2));
    let settled = link.events.len();
    std::thread::sleep(Duration::from_millis(500)); // about 1.5 simulated seconds
    link.drain(Duration::from_millis(100), Duration::from_secs(2));
    assert!(
        samples_after(&link, stopped).len() <= 8,
        "at most the ring's samples"
    );
    assert_eq!(
        samples_after(&link, settled).len(),
        0,
        "no samples while stopped"
    );

    // Info on request.
    link.send(Command::RequestInfo);
    let (i, info) = wait_info(&mut link, settled);
    assert_default_info(&info);

    // A slower rate buys more reads: 250 Hz → 16 reads, 12 bits. Set while stopped, it
    // answers with an Info and still sends nothing.
    link.send(Command::SetRate { hz: 250 });
    let (i, info) = wait_info(&mut link, i + 1);
    assert_eq!(info.sample_rate_hz, 250);
    assert_eq!((info.adc_bits, info.oversampling), (12, 16));
    assert_eq!(samples_after(&link, settled).len(), 0);

    // Start: Status, then samples every 4000 µs at 12 bits, numbered on from before.
    let last_seq_before = wire::samples(&link.events).last().unwrap().seq;
    link.send(Command::Start);
    let started = wait_status(&mut link, i, true);
    let (_, s) = next_sample(&mut link, started);
    assert_eq!(
        s.seq,
        last_seq_before.wrapping_add(1),
        "no seq gap across stop/start"
    );
    while samples_after(&link, started).len() < 20 {
        link.pump(Duration::from_millis(100));
    }
    let slow = samples_after(&link, started);
    assert!(
        slow.iter().all(|s| s.raw == [raw_at(2); 6]),
        "{:?}",
        slow[0]
    );
    assert!(slow
        .windows(2)
        .all(|w| (3990..=4010).contains(&w[1].t_us.wrapping_sub(w[0].t_us))));

    // A fast rate while streaming: 1600 Hz leaves time for single reads only (10 bits).
    // Every sample before the new Info is still at 12 bits, every one after it at 10.
    link.send(Command::SetRate { hz: 1600 });
    let (fast_info_at, info) = wait_info(&mut link, started);
    assert_eq!(info.sample_rate_hz, 1600);
    assert_eq!((info.adc_bits, info.oversampling), (10, 1));
    assert!(wire::samples(&link.events[started..fast_info_at])
        .iter()
        .all(|s| s.raw == [raw_at(2); 6]));
    while samples_after(&link, fast_info_at).len() < 200 {
        link.pump(Duration::from_millis(100));
    }
    let fast = samples_after(&link, fast_info_at);
    assert!(fast.iter().all(|s| s.raw == [raw_at(0); 6]));
    assert!(fast
        .windows(2)
        .all(|w| (619..=631).contains(&w[1].t_us.wrapping_sub(w[0].t_us))));

    // Refused rates and garbage change nothing; the parser is in step again at once.
    link.send(Command::SetRate { hz: 20 });
    let (i, info) = wait_info(&mut link, fast_info_at + 1);
    assert_eq!(
        info.sample_rate_hz, 1600,
        "a refused rate keeps the one in effect"
    );
    let mut bad = wire::command_bytes(Command::Stop);
    bad[3] ^= 0x01;
    link.send_raw(&bad);
    link.send_raw(&[0x42; 30]);
    link.send_raw(&[0x00]);
    link.send(Command::RequestInfo);
    let (i, _) = wait_info(&mut link, i + 1);
    let (_, after) = next_sample(&mut link, i);
    assert_eq!(
        after.raw,
        [raw_at(0); 6],
        "still streaming after the garbage"
    );

    // Everything the firmware sent in all this was intact and in sequence.
    let stats = link.stats();
    assert_eq!(
        (stats.crc_errors, stats.malformed, stats.gaps),
        (0, 0, 0),
        "{stats:?}"
    );
    drop(link);
    harness.finish();
}
