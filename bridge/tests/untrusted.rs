//! What parses bytes from outside, fed arbitrary and mutated input: a bounded proptest
//! campaign (the README's test command runs the default 256 cases per property; the soak,
//! `PROPTEST_CASES=100000 cargo test --release -p laptrace-bridge --test untrusted`, runs
//! long). Each must answer with a value or an error that names its input, never panic, and
//! never report more than the input holds.
//!
//! - a BROAD-layout CSV (`laptrace process`), plain and gzip;
//! - a recording (`.ltraw`: `laptrace process`, exports, the assessor);
//! - an OpenIGTLink header and body (the OpenIGTLink listener);
//! - the JSON of `POST /api/sessions` and of an IMU calibration file.

use std::io::Write as _;

use laptrace_bridge::store::NewSession;
use laptrace_bridge::tracking::igtl::wire::{content, parse_header, HEADER_BYTES};
use laptrace_bridge::tracking::process::{read_broad, read_raw};
use laptrace_core::calibration::ImuCalibration;
use laptrace_core::protocol::{encode, Decoder, Event, Message};
use laptrace_core::sim::{SimConfig, Simulator};
use laptrace_core::summary::summarize;
use proptest::prelude::*;

/// An edit of a valid input: the mutations a coverage-guided fuzzer starts with.
#[derive(Debug, Clone)]
enum Edit {
    Flip { at: usize, bits: u8 },
    Cut { at: usize, len: usize },
    Insert { at: usize, bytes: Vec<u8> },
    Truncate { at: usize },
}

fn edit() -> impl Strategy<Value = Edit> {
    prop_oneof![
        (any::<usize>(), 1u8..=255).prop_map(|(at, bits)| Edit::Flip { at, bits }),
        (any::<usize>(), 1usize..64).prop_map(|(at, len)| Edit::Cut { at, len }),
        (
            any::<usize>(),
            proptest::collection::vec(any::<u8>(), 1..32)
        )
            .prop_map(|(at, bytes)| Edit::Insert { at, bytes }),
        any::<usize>().prop_map(|at| Edit::Truncate { at }),
    ]
}

fn apply(mut bytes: Vec<u8>, edits: &[Edit]) -> Vec<u8> {
    for e in edits {
        let n = bytes.len().max(1);
        match e {
            Edit::Flip { at, bits } => {
                if !bytes.is_empty() {
                    bytes[at % n] ^= bits;
                }
            }
            Edit::Cut { at, len } => {
                let start = at % n;
                let end = (start + len).min(bytes.len());
                if start < end {
                    bytes.drain(start..end);
                }
            }
            Edit::Insert { at, bytes: new } => {
                let at = at % (bytes.len() + 1);
                bytes.splice(at..at, new.iter().copied());
            }
            Edit::Truncate { at } => bytes.truncate(at % n),
        }
    }
    bytes
}

/// A valid BROAD-layout CSV of `rows` samples.
fn broad_csv(rows: usize) -> Vec<u8> {
    let mut csv = b"t_s,gyr_x,gyr_y,gyr_z,acc_x,acc_y,acc_z\n".to_vec();
    for i in 0..rows {
        let t = i as f64 * 0.0035;
        writeln!(
            csv,
            "{t:.4},{:.5},-0.01,0.02,0.1,{:.4},9.81",
            (t * 3.0).sin() * 0.5,
            (t * 2.0).cos() * 0.2
        )
        .unwrap();
    }
    csv
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// A short recording of the simulator (two devices' Info, 0.25 s of samples), made once.
fn recording() -> &'static [u8] {
    static BYTES: std::sync::OnceLock<Vec<u8>> = std::sync::OnceLock::new();
    BYTES.get_or_init(|| {
        let mut sim = Simulator::new(SimConfig::default());
        let mut bytes = Vec::new();
        for info in sim.infos() {
            encode(&Message::Info(info), &mut bytes);
        }
        for _ in 0..500 {
            encode(&Message::Sample(sim.next_sample()), &mut bytes);
        }
        bytes
    })
}

fn samples_in(bytes: &[u8]) -> usize {
    let mut n = 0;
    Decoder::new().push(bytes, |e| {
        n += usize::from(matches!(e, Event::Message(Message::Sample(_))));
    });
    n
}

proptest! {
    #[test]
    fn a_broad_csv_of_any_bytes_is_read_or_refused_by_name(
        bytes in proptest::collection::vec(any::<u8>(), 0..2048),
    ) {
        if let Err(e) = read_broad(&bytes[..], "trial.csv") {
            prop_assert!(format!("{e:#}").contains("trial.csv"), "{e:#}");
        }
    }

    #[test]
    fn a_mutated_broad_csv_is_read_or_refused_by_name(
        edits in proptest::collection::vec(edit(), 1..6),
        zipped in any::<bool>(),
    ) {
        let valid = broad_csv(40);
        let input = if zipped { apply(gzip(&valid), &edits) } else { apply(valid, &edits) };
        match read_broad(&input[..], "trial.csv") {
            Ok(read) => prop_assert!(read.samples.len() <= 40 + 32, "{} samples", read.samples.len()),
            Err(e) => prop_assert!(format!("{e:#}").contains("trial.csv"), "{e:#}"),
        }
    }

    #[test]
    fn a_mutated_recording_never_yields_more_samples_than_it_holds(
        edits in proptest::collection::vec(edit(), 1..8),
    ) {
        let input = apply(recording().to_vec(), &edits);
        let whole = samples_in(recording());
        let summary = summarize(&input);
        prop_assert!(summary.samples as usize <= whole + 1, "{} of {whole}", summary.samples);
        match read_raw(&input, "s.ltraw", None) {
            Ok(read) => prop_assert!(read.samples.len() <= whole + 1),
            Err(e) => prop_assert!(format!("{e:#}").contains("s.ltraw"), "{e:#}"),
        }
    }

    #[test]
    fn a_recording_of_any_bytes_is_read_or_refused_by_name(
        bytes in proptest::collection::vec(any::<u8>(), 0..4096),
    ) {
        let _ = summarize(&bytes);
        if let Err(e) = read_raw(&bytes, "s.ltraw", None) {
            prop_assert!(format!("{e:#}").contains("s.ltraw"), "{e:#}");
        }
    }

    #[test]
    fn an_openigtlink_header_and_body_of_any_bytes_parse_within_bounds(
        header in proptest::collection::vec(any::<u8>(), HEADER_BYTES),
        body in proptest::collection::vec(any::<u8>(), 0..256),
    ) {
        let header = parse_header(header.as_slice().try_into().unwrap());
        if let Some(c) = content(&header, &body) {
            prop_assert!(c.len() <= body.len());
        }
    }

    #[test]
    fn a_session_body_of_any_json_is_taken_or_refused_with_a_sentence(
        trainee in ".{0,300}",
        notes in "(?s).{0,64}",
        device_id in any::<i64>(),
        length in proptest::num::f64::ANY,
        axis in "[-xyzq]{0,3}",
        mode in "(free|instrument|trocar|)",
    ) {
        let body = serde_json::json!({
            "trainee": trainee, "notes": notes,
            "devices": [{"device_id": device_id, "mode": mode,
                         "geometry": {"shaft_axis": axis, "sensor_to_tip_m": length}}],
        });
        if let Ok(new) = serde_json::from_value::<NewSession>(body) {
            if let Err(why) = new.validate() {
                prop_assert!(!why.is_empty());
            }
        }
    }

    #[test]
    fn a_calibration_file_of_any_text_is_read_or_refused(text in "(?s).{0,512}") {
        let _ = serde_json::from_str::<ImuCalibration>(&text);
    }
}
