//! The firmware's frame library (`firmware/libraries/LapTraceFrame`), compiled natively with
//! g++, against core's encoder and decoder: every test vector byte for byte, and the
//! firmware's command parser on what core encodes (and on what it must reject).

use std::io::Write;
use std::process::{Command, Stdio};

use laptrace_core::protocol::{
    self, encode, Info, Message, ProfileId, Sample, Status, SAMPLE_WIRE_LEN,
};
use laptrace_system_tests::{build, wire};

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn nums<T: std::str::FromStr>(fields: &[&str]) -> Vec<T>
where
    T::Err: std::fmt::Debug,
{
    fields.iter().map(|f| f.parse().unwrap()).collect()
}

/// Builds the message a vector line describes (all fields but the last, the hex).
fn message_of(line: &str) -> (Message, String) {
    let fields: Vec<&str> = line.split_whitespace().collect();
    let (kind, rest) = (fields[0], &fields[1..fields.len() - 1]);
    let wire_hex = fields[fields.len() - 1].to_owned();
    let msg = match kind {
        "sample" => {
            let head: Vec<u64> = nums(&rest[..3]);
            let raw: Vec<i16> = nums(&rest[3..]);
            Message::Sample(Sample {
                device_id: head[0] as u8,
                seq: head[1] as u16,
                t_us: head[2] as u32,
                raw: raw.try_into().unwrap(),
            })
        }
        "info" => {
            let v: Vec<u16> = nums(rest);
            Message::Info(Info {
                device_id: v[0] as u8,
                firmware_version: [v[1] as u8, v[2] as u8, v[3] as u8],
                profile: ProfileId::from_code(v[4] as u8),
                sample_rate_hz: v[5],
                adc_ref_mv: v[6],
                adc_bits: v[7] as u8,
                oversampling: v[8] as u8,
            })
        }
        "status" => {
            let v: Vec<u64> = nums(rest);
            Message::Status(Status {
                device_id: v[0] as u8,
                overruns: v[1] as u32,
                streaming: v[2] != 0,
            })
        }
        "command" => {
            let v: Vec<u16> = nums(rest);
            Message::Command(match v[0] {
                1 => protocol::Command::Start,
                2 => protocol::Command::Stop,
                3 => protocol::Command::SetRate { hz: v[1] },
                4 => protocol::Command::RequestInfo,
                c => panic!("vector with unknown command code {c}"),
            })
        }
        other => panic!("unknown vector kind {other:?}"),
    };
    (msg, wire_hex)
}

#[test]
fn firmware_frames_equal_core_frames_byte_for_byte() {
    let exe = build::frame_vectors();
    let out = build::run(&mut Command::new(&exe), "running frame_vectors");
    let text = String::from_utf8(out.stdout).unwrap();
    let mut checked = 0;
    for line in text.lines() {
        let (msg, firmware_hex) = message_of(line);
        let mut core_wire = Vec::new();
        encode(&msg, &mut core_wire);
        assert_eq!(
            firmware_hex,
            hex(&core_wire),
            "firmware and core differ on {msg:?}"
        );
        checked += 1;
    }
    assert!(checked > 500, "only {checked} vectors");
    // PROTOCOL.md's worked example, as the firmware writes it.
    let (_, example) = message_of(text.lines().next().unwrap());
    assert_eq!(
        example,
        "030101050201e80301010e02ff016c027d017e01ffff36b600"
    );
    assert_eq!(example.len() / 2, SAMPLE_WIRE_LEN);
}

#[test]
fn firmware_parses_core_commands_and_rejects_the_rest() {
    let exe = build::frame_vectors();
    let mut input = Vec::new();
    let commands = [
        protocol::Command::Start,
        protocol::Command::SetRate { hz: 2000 },
        protocol::Command::RequestInfo,
        protocol::Command::Stop,
        protocol::Command::SetRate { hz: 0xFFFF },
    ];
    for c in commands {
        input.extend(wire::command_bytes(c));
    }
    // Rejected, each costing only its own bytes: a bad CRC, a Sample (wrong type), a torn
    // frame, garbage longer than any command, and an empty block (not counted).
    let mut bad_crc = wire::command_bytes(protocol::Command::Start);
    bad_crc[6] ^= 0x40;
    input.extend(&bad_crc);
    let mut sample = Vec::new();
    encode(
        &Message::Sample(Sample {
            device_id: 0,
            seq: 1,
            t_us: 2,
            raw: [1, 2, 3, 4, 5, 6],
        }),
        &mut sample,
    );
    input.extend(&sample);
    input.extend(&wire::command_bytes(protocol::Command::Stop)[..5]);
    input.push(0);
    input.extend([0x55u8; 40]);
    input.push(0);
    input.push(0);
    input.extend(wire::command_bytes(protocol::Command::Start));

    let mut child = Command::new(&exe)
        .arg("parse")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    child.stdin.take().unwrap().write_all(&input).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(
        text,
        "command 1 0\ncommand 3 2000\ncommand 4 0\ncommand 2 0\ncommand 3 65535\n\
         command 1 0\nrejected 4\n"
    );
}
