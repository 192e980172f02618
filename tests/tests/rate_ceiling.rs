//! How fast the analog firmware can sample with zero overruns, in the simulated ATmega328P,
//! and how busy the serial line is at each rate (firmware/README.md has the table).
//!
//! Each point boots the firmware, sets the rate with a Command, lets it settle, and counts
//! over a window of simulated time: samples, sequence gaps, the overruns that Status
//! reports, and the bytes on the line. The normal run checks the documented boundary (the
//! ceiling runs clean, the next step up does not); `LAPTRACE_RATE_SWEEP=1` measures the
//! whole grid and prints the table.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use laptrace_core::protocol::{encode, Command, Event, Message, SAMPLE_WIRE_LEN};
use laptrace_system_tests::board::{Harness, HarnessOptions, PtyLink};
use laptrace_system_tests::build::{self, Sketch};
use laptrace_system_tests::{out_dir, wire};

/// Simulated seconds after the new rate's Info before counting starts.
const SETTLE_S: f64 = 0.5;
/// Simulated seconds counted.
const WINDOW_S: f64 = 2.0;

/// The documented ceilings (firmware/README.md): the highest rate of the sweep with zero
/// overruns, and the next rate of the sweep, which has some.
const CEILINGS: &[(u32, u16, u16)] = &[(500_000, 1800, 1850), (1_000_000, 3100, 3200)];

/// Wire bytes of a message, as core encodes it.
fn wire_len(m: &Message) -> usize {
    let mut out = Vec::with_capacity(SAMPLE_WIRE_LEN);
    encode(m, &mut out);
    out.len()
}

#[derive(Debug, Clone)]
struct Point {
    baud: u32,
    rate_hz: u16,
    adc_bits: u8,
    reads: u8,
    samples: usize,
    missing: u64,
    overruns: u32,
    bytes_per_s: f64,
    mean_period_us: f64,
}

impl Point {
    fn clean(&self) -> bool {
        self.missing == 0 && self.overruns == 0
    }
    /// Share of the line's capacity in use: 10 bits per byte (8N1).
    fn load_pct(&self) -> f64 {
        100.0 * self.bytes_per_s * 10.0 / f64::from(self.baud)
    }
}

fn sketch_for(baud: u32) -> Sketch {
    if baud == 500_000 {
        build::sketch("laptrace_analog", &[])
    } else {
        build::sketch("laptrace_analog", &[("LAPTRACE_BAUD", &baud.to_string())])
    }
}

fn measure(baud: u32, rate_hz: u16) -> Point {
    let sketch = sketch_for(baud);
    let mut harness = Harness::start(
        &build::harness(),
        &sketch.elf,
        &HarnessOptions {
            seconds: 600.0, // ends when the test closes the harness
            ..HarnessOptions::default()
        },
    );
    let mut link = PtyLink::open(harness.pty());
    harness.go();
    let is_info = |e: &Event| matches!(e, Event::Message(Message::Info(_)));
    let boot = link
        .wait_for(0, Duration::from_secs(20), is_info)
        .expect("Info at start-up");
    link.send(Command::SetRate { hz: rate_hz });
    let set = link
        .wait_for(
            boot + 1,
            Duration::from_secs(20),
            |e| matches!(e, Event::Message(Message::Info(i)) if i.sample_rate_hz == rate_hz),
        )
        .unwrap_or_else(|| panic!("no Info for the new rate {rate_hz} Hz"));
    let Event::Message(Message::Info(info)) = link.events[set] else {
        unreachable!()
    };

    // Receive until the window is over and a Status has followed it. Times are relative
    // to the first sample at the new rate, in µs.
    let window_us = (SETTLE_S * 1e6) as u32..((SETTLE_S + WINDOW_S) * 1e6) as u32;
    let started = Instant::now();
    let t0 = loop {
        link.pump(Duration::from_millis(50));
        if let Some(first) = wire::samples(&link.events[set..]).first() {
            let t0 = first.t_us;
            let end = link.events[set..].iter().position(|e| {
                matches!(e, Event::Message(Message::Sample(s))
                    if s.t_us.wrapping_sub(t0) >= window_us.end)
            });
            let status_after = end.is_some_and(|end| {
                link.events[set + end..]
                    .iter()
                    .any(|e| matches!(e, Event::Message(Message::Status(_))))
            });
            if status_after {
                break t0;
            }
        }
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "{rate_hz} Hz at {baud} baud: the window never completed"
        );
    };
    let events = link.events.clone();
    drop(link);
    harness.finish();

    let idx: Vec<usize> = (set..events.len())
        .filter(|&i| {
            matches!(events[i], Event::Message(Message::Sample(s))
                if window_us.contains(&s.t_us.wrapping_sub(t0)))
        })
        .collect();
    let (first, last) = (idx[0], *idx.last().unwrap());
    let window_samples = wire::samples(&events[first..=last]);
    let seqs = wire::unwrapped_seqs(&window_samples);
    let missing = (seqs.last().unwrap() - seqs[0] + 1) - seqs.len() as u64;
    let overruns_of = |i: usize| match events[i] {
        Event::Message(Message::Status(s)) => Some(s.overruns),
        _ => None,
    };
    // The last Status before the window and the first after it bracket its overruns.
    let before = (0..first).rev().find_map(overruns_of).unwrap_or(0);
    let after = (last..events.len()).find_map(overruns_of).unwrap_or(0);
    let bytes: usize = events[first + 1..=last]
        .iter()
        .filter_map(|e| match e {
            Event::Message(m) => Some(wire_len(m)),
            _ => None,
        })
        .sum();
    let span_us = f64::from(
        window_samples
            .last()
            .unwrap()
            .t_us
            .wrapping_sub(window_samples[0].t_us),
    );
    Point {
        baud,
        rate_hz,
        adc_bits: info.adc_bits,
        reads: info.oversampling,
        samples: window_samples.len(),
        missing,
        overruns: after - before,
        bytes_per_s: bytes as f64 / (span_us * 1e-6),
        mean_period_us: span_us / (seqs.last().unwrap() - seqs[0]) as f64,
    }
}

/// Measures `points` on all cores, in order.
fn measure_all(points: &[(u32, u16)]) -> Vec<Point> {
    // Build every variant first, once, outside the threads.
    for &(baud, _) in points {
        sketch_for(baud);
    }
    build::harness();
    let workers = std::thread::available_parallelism().map_or(2, |n| n.get());
    let mut out = Vec::new();
    for chunk in points.chunks(workers) {
        let handles: Vec<_> = chunk
            .iter()
            .map(|&(baud, rate)| std::thread::spawn(move || measure(baud, rate)))
            .collect();
        out.extend(handles.into_iter().map(|h| h.join().unwrap()));
    }
    out
}

fn table(points: &[Point]) -> String {
    let mut t = String::new();
    writeln!(
        t,
        "| baud | rate (Hz) | reads × bits | samples in {WINDOW_S} s | missing | overruns | mean period (µs) | line load |"
    )
    .unwrap();
    writeln!(t, "| --- | --- | --- | --- | --- | --- | --- | --- |").unwrap();
    for p in points {
        writeln!(
            t,
            "| {} | {} | {} × {} | {} | {} | {} | {:.1} | {:.1} % |",
            p.baud,
            p.rate_hz,
            p.reads,
            p.adc_bits,
            p.samples,
            p.missing,
            p.overruns,
            p.mean_period_us,
            p.load_pct()
        )
        .unwrap();
    }
    t
}

#[test]
fn analog_rate_ceiling_is_where_the_readme_says() {
    let sweep = std::env::var_os("LAPTRACE_RATE_SWEEP").is_some();
    let mut points: Vec<(u32, u16)> = Vec::new();
    if sweep {
        for rate in [1000, 1250, 1500, 1700, 1750, 1800, 1850, 1900, 2000] {
            points.push((500_000, rate));
        }
        for rate in [2000, 2500, 2800, 3000, 3100, 3200, 3400, 3600, 4000] {
            points.push((1_000_000, rate));
        }
    } else {
        points.push((500_000, 1000));
        for &(baud, ceiling, above) in CEILINGS {
            points.push((baud, ceiling));
            points.push((baud, above));
        }
    }
    let results = measure_all(&points);
    let report = table(&results);
    eprintln!("{report}");
    let file = out_dir("rate_ceiling").join(if sweep { "sweep.md" } else { "check.md" });
    std::fs::write(&file, &report).unwrap();

    let at = |baud: u32, rate: u16| {
        results
            .iter()
            .find(|p| p.baud == baud && p.rate_hz == rate)
            .unwrap()
    };
    let default = at(500_000, 1000);
    assert!(default.clean(), "1000 Hz must run clean: {default:?}");
    assert_eq!((default.reads, default.adc_bits), (4, 11));
    assert!((default.mean_period_us - 1000.0).abs() < 1.0);
    for &(baud, ceiling, above) in CEILINGS {
        let (c, a) = (at(baud, ceiling), at(baud, above));
        assert!(
            c.clean(),
            "{ceiling} Hz at {baud} baud must run clean: {c:?}"
        );
        assert!(
            !a.clean(),
            "{above} Hz at {baud} baud should overrun: {a:?}"
        );
        assert!(
            a.overruns as u64 >= a.missing && a.missing > 0,
            "every missing sample is an overrun that Status reports: {a:?}"
        );
    }
}
