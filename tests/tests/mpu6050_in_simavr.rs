//! The MPU-6050 sketch (`firmware/laptrace_mpu6050`) in a simulated ATmega328P with the
//! harness's MPU-6050 register models on its I²C bus (`tests/simavr/harness.c`, written from
//! InvenSense "MPU-6000 and MPU-6050 Register Map and Descriptions", RM-MPU-6000A-00 rev 4.2):
//! known counts → registers → sketch → UART → pty → `laptrace serve` → WebSocket, compared
//! byte for byte with core's encoding of the samples those counts must give.
//!
//! At the sketch's rates: one IMU at 1 kHz, two at 500 Hz, at 500000 and at 1000000 baud
//! (firmware/README.md: two IMUs at 1 kHz do not fit a period). Then IMUs absent at boot, on
//! the pty alone.
//! Results are printed and written to `target/laptrace-system-tests/mpu6050_in_simavr/`.

use std::fmt::Write as _;
use std::time::{Duration, Instant};

use laptrace_core::profile::mpu6050::{ACC_LSB_PER_G, GYR_LSB_PER_DEG_S};
use laptrace_core::protocol::{encode, Event, Message, ProfileId, Sample};
use laptrace_system_tests::board::{Bridge, Done, Harness, HarnessOptions, MpuOptions, PtyLink};
use laptrace_system_tests::{build, mpu, out_dir, wire, ws};

const SKETCH: &str = "laptrace_mpu6050";
/// IMU addresses by device id: AD0 low, AD0 high (the sketch's kImuAddress).
const ADDRESSES: [u8; 2] = [0x68, 0x69];
/// Simulated seconds per streaming case: start-up takes about 0.3 s (100 ms power-up wait,
/// 100 ms after each DEVICE_RESET), the rest streams.
const SIM_SECONDS: f64 = 2.5;

/// What the sketch writes at set-up (its comments cite RM-MPU-6000A-00 rev 4.2):
/// PWR_MGMT_1 CLKSEL = 1 and SLEEP clear (4.28), SMPLRT_DIV 0 (4.2), DLPF_CFG 1 (4.3),
/// FS_SEL 1 (4.4), AFS_SEL 1 (4.5).
const CONFIGURED: [(&str, u64); 5] = [
    ("pwr_mgmt_1", 0x01),
    ("smplrt_div", 0x00),
    ("config", 0x01),
    ("gyro_config", 0x08),
    ("accel_config", 0x08),
];

/// Full-scale range and sensitivity by FS_SEL (register map 4.4; product specification
/// PS-MPU-6000A-00 rev 3.4, Table 6.1): ±°/s, LSB per °/s.
const GYRO_RANGES: [(f64, f64); 4] = [
    (250.0, 131.0),
    (500.0, 65.5),
    (1000.0, 32.8),
    (2000.0, 16.4),
];
/// The same by AFS_SEL (4.5; Table 6.2): ±g, LSB per g.
const ACCEL_RANGES: [(f64, f64); 4] =
    [(2.0, 16384.0), (4.0, 8192.0), (8.0, 4096.0), (16.0, 2048.0)];

/// One streaming configuration.
struct Case {
    baud: u32,
    imus: usize,
    rate_hz: u16,
}

/// The register values the model ended with must be the sketch's set-up, and its ranges
/// the ones core's profile 2 converts with; returns (±g, ±°/s).
fn check_configured(done: &Done, address: u8) -> (f64, f64) {
    for (key, want) in CONFIGURED {
        assert_eq!(
            done.mpu(address, key),
            want,
            "{key} of the IMU at {address:#04x}"
        );
    }
    assert_eq!(
        done.mpu(address, "resets"),
        1,
        "one DEVICE_RESET at {address:#04x}"
    );
    assert_eq!(
        done.mpu(address, "reads_asleep"),
        0,
        "data read while SLEEP was set"
    );
    let (g, acc_lsb) = ACCEL_RANGES[(done.mpu(address, "accel_config") >> 3 & 3) as usize];
    let (dps, gyr_lsb) = GYRO_RANGES[(done.mpu(address, "gyro_config") >> 3 & 3) as usize];
    assert_eq!(
        acc_lsb, ACC_LSB_PER_G,
        "the accelerometer range core converts with"
    );
    assert_eq!(
        gyr_lsb, GYR_LSB_PER_DEG_S,
        "the gyro range core converts with"
    );
    (g, dps)
}

/// The capture as it must be: every message decoded from it, with each sample's counts
/// replaced by the ones the model served for that device and sequence number, encoded by
/// core. The timestamps are the firmware's own (checked apart).
fn expected_bytes(events: &[Event]) -> Vec<u8> {
    let mut out = Vec::new();
    for e in events {
        if let Event::Message(m) = e {
            let m = match *m {
                Message::Sample(s) => Message::Sample(Sample {
                    raw: mpu::counts(s.device_id, usize::from(s.seq)),
                    ..s
                }),
                other => other,
            };
            encode(&m, &mut out);
        }
    }
    out
}

async fn stream_case(case: &Case, report: &mut String) {
    let started = Instant::now();
    let settings: &[(&str, &str)] = if case.baud == 1_000_000 {
        &[("LAPTRACE_BAUD", "1000000")]
    } else {
        &[]
    };
    let sketch = build::sketch(SKETCH, settings);
    let dir = out_dir("mpu6050_in_simavr");
    let rows = (f64::from(case.rate_hz) * SIM_SECONDS) as usize + 100;
    assert!(
        rows < 1 << 16,
        "the counts are indexed by the unwrapped sequence number"
    );
    let mpus: Vec<MpuOptions> = (0..case.imus)
        .map(|d| {
            let path = dir.join(format!("counts-{:02x}.txt", ADDRESSES[d]));
            mpu::write_counts_file(&path, d as u8, rows);
            MpuOptions {
                address: ADDRESSES[d],
                counts: Some(path),
                silent_from_s: None,
                who_am_i: None,
            }
        })
        .collect();
    let mut harness = Harness::start(
        &build::harness(),
        &sketch.elf,
        &HarnessOptions {
            seconds: SIM_SECONDS,
            mpus,
            ..HarnessOptions::default()
        },
    );
    let baud = case.baud.to_string();
    let bridge = Bridge::start_with(&build::bridge(), harness.pty(), &["--baud", &baud]);
    let capture = ws::capture(&mut harness, &bridge.addr).await;
    tokio::task::block_in_place(move || harness.finish());
    drop(bridge);
    let done = &capture.done;
    let name = format!(
        "{} IMU(s), {} baud, {} Hz",
        case.imus, case.baud, case.rate_hz
    );

    // ---- The stream: intact, in sequence, and byte for byte what core encodes ----
    let (events, stats) = wire::decode(&capture.bytes);
    let whole = wire::complete_frames(&capture.bytes);
    assert_eq!(
        (stats.crc_errors, stats.malformed, stats.bytes_discarded),
        (0, 0, 0),
        "{name}: {stats:?}"
    );
    assert_eq!(
        (stats.gaps, stats.samples_missing, stats.seq_resets),
        (0, 0, 0),
        "{name}: {stats:?}"
    );
    assert!(
        done.tx_bytes >= whole.len() as u64 && done.tx_bytes - (whole.len() as u64) < 25,
        "{name}: the firmware sent {} bytes, {} came through the WebSocket; the bridge says: {}",
        done.tx_bytes,
        whole.len(),
        capture.health
    );
    assert_eq!(
        expected_bytes(&events),
        whole,
        "{name}: the frames differ from core's encoding of the injected counts"
    );

    // ---- Info: one per IMU present, first, profile 2 at the rate in effect ----
    let infos = wire::infos(&events);
    assert!(
        matches!(events[0], Event::Message(Message::Info(_))),
        "{name}: Info first"
    );
    assert_eq!(
        infos.len(),
        case.imus,
        "{name}: one Info per IMU: {infos:?}"
    );
    for (d, info) in infos.iter().enumerate() {
        assert_eq!(info.device_id, d as u8);
        assert_eq!(info.profile, ProfileId::Mpu6050, "{name}");
        assert_eq!(info.sample_rate_hz, case.rate_hz, "{name}");
        assert_eq!(info.firmware_version, [0, 1, 0]);
        assert_eq!(
            (info.adc_ref_mv, info.adc_bits, info.oversampling),
            (0, 16, 1)
        );
    }
    let statuses = wire::statuses(&events);
    assert!(
        statuses.iter().all(|s| s.streaming && s.overruns == 0),
        "{name}: every Status streaming with 0 overruns: {statuses:?}"
    );
    let overruns = statuses.last().map_or(0, |s| s.overruns);

    // ---- Per IMU: samples numbered 0, 1, 2, ..., at the period, one burst each ----
    let period_us = 1_000_000 / u32::from(case.rate_hz);
    let samples = wire::samples(&events);
    writeln!(report, "{name}:").unwrap();
    for (d, &address) in ADDRESSES.iter().enumerate() {
        let mine: Vec<Sample> = samples
            .iter()
            .copied()
            .filter(|s| s.device_id == d as u8)
            .collect();
        if d >= case.imus {
            assert!(mine.is_empty(), "{name}: samples from an absent IMU");
            continue;
        }
        let min_samples = (f64::from(case.rate_hz) * (SIM_SECONDS - 0.5)) as usize;
        assert!(
            mine.len() >= min_samples,
            "{name}: device {d}: {} samples",
            mine.len()
        );
        for (i, s) in mine.iter().enumerate() {
            assert_eq!(
                usize::from(s.seq),
                i,
                "{name}: device {d}: sequence 0, 1, 2, ..."
            );
        }
        let dts: Vec<u32> = mine
            .windows(2)
            .map(|w| w[1].t_us.wrapping_sub(w[0].t_us))
            .collect();
        let (dt_min, dt_max) = (*dts.iter().min().unwrap(), *dts.iter().max().unwrap());
        assert!(
            dt_min + 10 >= period_us && dt_max <= period_us + 10,
            "{name}: device {d}: periods {dt_min}..{dt_max} µs, want {period_us} ± 10"
        );
        // The samples sent plus at most one read when the run ended.
        let bursts = done.mpu(address, "bursts");
        assert!(
            bursts >= mine.len() as u64 && bursts <= mine.len() as u64 + 1,
            "{name}: device {d}: {bursts} burst reads for {} samples",
            mine.len()
        );
        assert_eq!(done.mpu(address, "rows_past_end"), 0);
        // 14 bytes per burst and the WHO_AM_I byte; the last burst may be cut by the end.
        let bytes_read = done.mpu(address, "bytes_read");
        assert!(
            bytes_read > 14 * (bursts - 1) + 1 && bytes_read <= 14 * bursts + 1,
            "{name}: device {d}: {bytes_read} bytes read in {bursts} bursts"
        );
        let (g, dps) = check_configured(done, address);
        // The registers update at 1 kHz / (1 + SMPLRT_DIV) with the DLPF on (4.2).
        let register_period_us = 1000.0 * (1 + done.mpu(address, "smplrt_div")) as f64;
        let min_gap_us = done.mpu_f64(address, "min_burst_gap_us");
        assert!(
            min_gap_us > 0.9 * register_period_us,
            "{name}: device {d}: bursts {min_gap_us} µs apart; the registers change every \
             {register_period_us} µs"
        );
        writeln!(
            report,
            "  device {d} at {address:#04x}: {} samples, seq 0..{}, periods {dt_min}..{dt_max} µs, \
             {bursts} bursts (closest {min_gap_us:.1} µs apart, bus time mean {:.1} max {:.1} µs), \
             ±{g} g, ±{dps} °/s",
            mine.len(),
            mine.len() - 1,
            done.mpu_f64(address, "burst_us_mean"),
            done.mpu_f64(address, "burst_us_max"),
        )
        .unwrap();
    }
    writeln!(
        report,
        "  {} bytes relayed = core's encoding of the injected counts ({} frames), CRC errors {}, \
         gaps {}, overruns {overruns}; {} of {} B/s of the line; flash {} B, RAM {} B; \
         wall {:.1} s for {SIM_SECONDS} s simulated",
        whole.len(),
        stats.frames_ok,
        stats.crc_errors,
        stats.gaps,
        (done.tx_bytes as f64 / done.seconds) as u64,
        case.baud / 10,
        sketch.flash_bytes,
        sketch.ram_bytes,
        started.elapsed().as_secs_f64()
    )
    .unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mpu6050_sketch_streams_injected_counts_through_the_bridge() {
    let started = Instant::now();
    let cases = [
        Case {
            baud: 500_000,
            imus: 1,
            rate_hz: 1000,
        },
        Case {
            baud: 500_000,
            imus: 2,
            rate_hz: 500,
        },
        Case {
            baud: 1_000_000,
            imus: 1,
            rate_hz: 1000,
        },
        Case {
            baud: 1_000_000,
            imus: 2,
            rate_hz: 500,
        },
    ];
    let mut report = String::from(
        "MPU-6050 sketch in simavr with the harness's register model (RM-MPU-6000A-00 rev 4.2), \
         end to end through laptrace serve\n",
    );
    for case in &cases {
        stream_case(case, &mut report).await;
    }
    writeln!(
        report,
        "  wall time {:.1} s",
        started.elapsed().as_secs_f64()
    )
    .unwrap();
    eprintln!("{report}");
    std::fs::write(out_dir("mpu6050_in_simavr").join("summary.txt"), &report).unwrap();
}

/// Runs the sketch on the pty alone with the IMUs at `addresses` for `seconds`; returns
/// what it sent and the harness's report.
fn run_on_pty(addresses: &[u8], seconds: f64) -> (PtyLink, Done) {
    let mpus = addresses
        .iter()
        .map(|&address| MpuOptions {
            address,
            counts: None,
            silent_from_s: None,
            who_am_i: None,
        })
        .collect();
    run_mpus_on_pty(mpus, seconds)
}

/// As [`run_on_pty`], with each model's options.
fn run_mpus_on_pty(mpus: Vec<MpuOptions>, seconds: f64) -> (PtyLink, Done) {
    let sketch = build::sketch(SKETCH, &[]);
    let mut harness = Harness::start(
        &build::harness(),
        &sketch.elf,
        &HarnessOptions {
            seconds,
            mpus,
            ..HarnessOptions::default()
        },
    );
    let mut link = PtyLink::open(harness.pty());
    harness.go();
    let done = harness.wait_done(Duration::from_secs(60));
    link.drain(Duration::from_millis(200), Duration::from_secs(10));
    harness.finish();
    (link, done)
}

/// The board took the IMU at 0x69 alone (`case` says why the other is not there): a clean
/// link, an Info for device 1 only, at the one-IMU rate (1 kHz), more than 1000 samples from
/// it with the model's still counts, and the sketch's set-up in its registers. Returns how
/// many samples it sent.
fn streams_device_1_alone(link: &PtyLink, done: &Done, case: &str) -> usize {
    let stats = link.stats();
    assert_eq!(
        (stats.crc_errors, stats.malformed, stats.gaps),
        (0, 0, 0),
        "{case}: {stats:?}"
    );
    let infos = wire::infos(&link.events);
    assert_eq!(
        infos
            .iter()
            .map(|i| (i.device_id, i.sample_rate_hz))
            .collect::<Vec<_>>(),
        [(1, 1000)],
        "{case}: an Info for device 1 only, at 1 kHz: {infos:?}"
    );
    let samples = wire::samples(&link.events);
    assert!(samples.len() > 1000, "{case}: {} samples", samples.len());
    assert!(
        samples
            .iter()
            .all(|s| s.device_id == 1 && s.raw == [0, 0, 8192, 0, 0, 0]),
        "{case}: samples from device 1 only, with the model's counts"
    );
    check_configured(done, 0x69);
    samples.len()
}

#[test]
fn mpu6050_sketch_without_an_imu_at_boot() {
    // Only the second IMU (AD0 high): it is device 1, alone, at the one-IMU rate.
    let (link, done) = run_on_pty(&[0x69], 1.5);
    let samples = streams_device_1_alone(&link, &done, "the IMU at 0x68 is absent");
    eprintln!(
        "IMU at 0x68 absent: Info for device 1 only, {} samples from device 1",
        samples
    );

    // None at all: no Info, no samples, and a Status a second (device 0, not streaming)
    // while the sketch probes again each second; it keeps running.
    let (link, done) = run_on_pty(&[], 3.5);
    let stats = link.stats();
    assert_eq!((stats.crc_errors, stats.malformed), (0, 0), "{stats:?}");
    assert!(wire::infos(&link.events).is_empty());
    assert!(wire::samples(&link.events).is_empty());
    let statuses = wire::statuses(&link.events);
    assert!(
        statuses.len() >= 3 && statuses.iter().all(|s| s.device_id == 0 && !s.streaming),
        "a Status a second from a board with no IMU: {statuses:?}"
    );
    eprintln!(
        "no IMU: {} Status messages (device 0, not streaming) in {:.1} s simulated, no Info",
        statuses.len(),
        done.seconds
    );
}

/// Parts that answer another WHO_AM_I: a register-compatible MPU-6500 (0x70) is taken and
/// streams like an MPU-6050; an ICM-20689 (0x98), whose register map differs, is left out as
/// if absent, and the board streams the other IMU. What the sketch does not do yet: say in
/// a message why it left one out; the PC sees only the Info of the IMU it took.
#[test]
fn mpu6050_sketch_with_other_who_am_i_answers() {
    let mpus = vec![
        MpuOptions {
            address: 0x68,
            counts: None,
            silent_from_s: None,
            who_am_i: Some(0x98),
        },
        MpuOptions {
            address: 0x69,
            counts: None,
            silent_from_s: None,
            who_am_i: Some(0x70),
        },
    ];
    let (link, done) = run_mpus_on_pty(mpus, 1.5);
    let samples = streams_device_1_alone(
        &link,
        &done,
        "the MPU-6500 at 0x69 is taken, the ICM-20689 at 0x68 is not",
    );
    eprintln!(
        "WHO_AM_I 0x98 at 0x68 left out, 0x70 at 0x69 streams: {} samples from device 1",
        samples
    );
}

/// An IMU that stops answering mid-stream (unplugged: no ACK). The board does not hang and
/// the other IMU streams on without a gap or an overrun. What the sketch does not do yet
/// (issue 18, part 2): say so. The lost IMU's Status goes on reading "streaming, 0
/// overruns", no Info or Status names it, and it is never probed again; the PC sees only
/// its samples stop. This test pins that behaviour down, so a fix shows up here.
#[test]
fn mpu6050_sketch_when_an_imu_stops_answering() {
    let silent_from_s = 1.0;
    let mpus = ADDRESSES
        .iter()
        .map(|&address| MpuOptions {
            address,
            counts: None,
            silent_from_s: (address == 0x69).then_some(silent_from_s),
            who_am_i: None,
        })
        .collect();
    let (link, done) = run_mpus_on_pty(mpus, 2.5);
    let stats = link.stats();
    assert_eq!(
        (stats.crc_errors, stats.malformed, stats.gaps),
        (0, 0, 0),
        "{stats:?}"
    );
    let samples = wire::samples(&link.events);
    let of = |d: u8| samples.iter().filter(|s| s.device_id == d).count() as u64;
    let (kept, lost) = (of(0), of(1));
    // 500 Hz with two IMUs: device 0 all along, device 1 until 1.0 s (less start-up).
    assert!(kept >= 1000, "device 0 streams on: {kept} samples");
    assert!(
        lost < kept && lost > 200,
        "device 1 until it went silent: {lost} samples"
    );
    let bursts = done.mpu(0x68, "bursts");
    assert!(
        bursts == kept || bursts == kept + 1,
        "{bursts} bursts, {kept} samples"
    );
    let tried = done.mpu(0x69, "ignored_starts");
    assert!(
        tried > 500,
        "the sketch kept addressing the silent IMU: {tried} times"
    );
    let statuses = wire::statuses(&link.events);
    assert!(statuses.iter().all(|s| s.overruns == 0));
    let last_of_1 = statuses
        .iter()
        .rev()
        .find(|s| s.device_id == 1)
        .expect("device 1's Status");
    eprintln!(
        "IMU at 0x69 silent from {silent_from_s} s: device 0 {kept} samples without a gap, \
         device 1 {lost} samples then none; the sketch addressed it {tried} more times; its \
         last Status: streaming {}, overruns {}",
        last_of_1.streaming, last_of_1.overruns
    );
}
