//! The wire protocol between the firmware and everything downstream (`PROTOCOL.md` has it
//! byte by byte).
//!
//! A frame is `version, type, payload…, crc16 (LE)`, COBS-encoded and terminated by 0x00.
//! All integers are little-endian. This module holds the one encoder and the one decoder:
//! the bridge, the browser (wasm) and the firmware's tests all use them.

mod cobs;
pub mod crc16;
mod decoder;

pub use decoder::{Decoder, DecoderStats, Event};

/// Version byte of every frame. A decoder rejects frames of another version as malformed.
pub const PROTOCOL_VERSION: u8 = 1;

/// Frame delimiter on the wire.
pub const DELIMITER: u8 = 0x00;

/// Message type bytes (second byte of a frame).
pub mod msg_type {
    /// Device → PC: one sample of six raw channels.
    pub const SAMPLE: u8 = 0x01;
    /// Device → PC: what the device is (firmware, sensor, rate, ADC).
    pub const INFO: u8 = 0x02;
    /// Device → PC: streaming state and overrun count.
    pub const STATUS: u8 = 0x03;
    /// PC → device: a command.
    pub const COMMAND: u8 = 0x10;
    /// Bridge → recording: an event the bridge saw (never sent by a device).
    pub const MARK: u8 = 0x20;
}

/// Bytes of header (version, type) and trailer (CRC) around every payload.
const HEADER_LEN: usize = 2;
const CRC_LEN: usize = 2;

const SAMPLE_PAYLOAD_LEN: usize = 1 + 2 + 4 + 12;
const INFO_PAYLOAD_LEN: usize = 1 + 3 + 1 + 2 + 2 + 1 + 1;
const STATUS_PAYLOAD_LEN: usize = 1 + 4 + 1;
const COMMAND_PAYLOAD_LEN: usize = 1 + 2;
const MARK_PAYLOAD_LEN: usize = 1 + 1 + 8;

/// Length on the wire of a sample frame: header, payload, CRC, one COBS code byte, delimiter.
pub const SAMPLE_WIRE_LEN: usize = HEADER_LEN + SAMPLE_PAYLOAD_LEN + CRC_LEN + 2;

/// Longest frame [`encode`] produces, delimiter included.
pub const MAX_WIRE_FRAME_LEN: usize = SAMPLE_WIRE_LEN;

/// Which sensor hardware produced the raw counts; decides how counts become SI units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[repr(u8)]
pub enum ProfileId {
    /// The device did not say (or said a code this build does not know).
    Unknown = 0,
    /// The seed report's board: ADXL335 + LPR530AL + LY530ALH on A0-A5, 10-bit ADC.
    SeedAnalog = 1,
    /// An MPU-6050-class digital IMU over I²C.
    Mpu6050 = 2,
}

impl ProfileId {
    /// Maps a wire code to a profile; unknown codes become [`ProfileId::Unknown`].
    pub fn from_code(code: u8) -> Self {
        match code {
            1 => Self::SeedAnalog,
            2 => Self::Mpu6050,
            _ => Self::Unknown,
        }
    }
}

/// One sample: six raw channels as the device read them, in its channel order
/// (for the analog profile, ADC inputs A0..A5).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sample {
    /// Which IMU on the board (two instruments: 0 and 1).
    pub device_id: u8,
    /// Increments by one per sample and wraps at 2^16; a jump is a lost sample.
    pub seq: u16,
    /// Device clock at the start of the sampling period, microseconds, wraps at 2^32
    /// (about 71.6 minutes).
    pub t_us: u32,
    /// Raw channel values (ADC counts or the IMU's register values).
    pub raw: [i16; 6],
}

/// What the device is; sent at start-up and on request.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Info {
    /// Which IMU on the board this describes.
    pub device_id: u8,
    /// Firmware version, major.minor.patch.
    pub firmware_version: [u8; 3],
    /// Sensor hardware and channel layout.
    pub profile: ProfileId,
    /// Nominal sample rate.
    pub sample_rate_hz: u16,
    /// ADC reference voltage (0 for digital sensors).
    pub adc_ref_mv: u16,
    /// Effective resolution of a raw value in bits (10 for single reads of the
    /// ATmega328P's ADC, more when oversampled and summed).
    pub adc_bits: u8,
    /// ADC reads summed into each raw value (1 = no oversampling).
    pub oversampling: u8,
}

/// The device's streaming state, sent on every change and periodically.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Status {
    /// Which IMU on the board this describes.
    pub device_id: u8,
    /// Sampling periods missed since start-up because the previous one had not finished.
    pub overruns: u32,
    /// Whether samples are being sent.
    pub streaming: bool,
}

/// A command from the PC to the device.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    /// Start streaming samples.
    Start,
    /// Stop streaming samples.
    Stop,
    /// Change the sample rate.
    SetRate {
        /// The new rate.
        hz: u16,
    },
    /// Ask for an [`Info`] message.
    RequestInfo,
}

impl Command {
    fn code_and_arg(self) -> (u8, u16) {
        match self {
            Command::Start => (1, 0),
            Command::Stop => (2, 0),
            Command::SetRate { hz } => (3, hz),
            Command::RequestInfo => (4, 0),
        }
    }

    fn from_code_and_arg(code: u8, arg: u16) -> Option<Self> {
        match code {
            1 => Some(Command::Start),
            2 => Some(Command::Stop),
            3 => Some(Command::SetRate { hz: arg }),
            4 => Some(Command::RequestInfo),
            _ => None,
        }
    }
}

/// What a [`Mark`] records.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MarkKind {
    /// The bridge began recording this device.
    RecordingStarted,
    /// The device went away (unplugged, port error): samples stop here.
    DeviceGone,
    /// The device is back after [`MarkKind::DeviceGone`].
    DeviceBack,
    /// The bridge stopped recording this device.
    RecordingStopped,
    /// A code this build does not know.
    Unknown(u8),
}

impl MarkKind {
    fn code(self) -> u8 {
        match self {
            Self::RecordingStarted => 1,
            Self::DeviceGone => 2,
            Self::DeviceBack => 3,
            Self::RecordingStopped => 4,
            Self::Unknown(code) => code,
        }
    }

    fn from_code(code: u8) -> Self {
        match code {
            1 => Self::RecordingStarted,
            2 => Self::DeviceGone,
            3 => Self::DeviceBack,
            4 => Self::RecordingStopped,
            other => Self::Unknown(other),
        }
    }
}

/// An event the bridge writes into a recorded stream, so that a recording says where it was
/// interrupted and when, in the same format as the samples around it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Mark {
    /// The device (or source) the event is about.
    pub device_id: u8,
    /// What happened.
    pub kind: MarkKind,
    /// The bridge's clock, microseconds since the Unix epoch.
    pub host_time_us: u64,
}

/// Any message of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// See [`Sample`].
    Sample(Sample),
    /// See [`Info`].
    Info(Info),
    /// See [`Status`].
    Status(Status),
    /// See [`Command`].
    Command(Command),
    /// See [`Mark`].
    Mark(Mark),
}

/// The message one wire block carries (a frame's bytes before its delimiter) if it is a
/// whole, valid frame: for a relay that sorts frames one by one, apart from its [`Decoder`].
pub fn decode_block(block: &[u8]) -> Option<Message> {
    let mut frame = Vec::with_capacity(block.len());
    cobs::decode(block, &mut frame).ok()?;
    parse(&frame).ok()
}

/// Appends one complete wire frame for `msg` (COBS-encoded, CRC-16, trailing 0x00) to `out`.
pub fn encode(msg: &Message, out: &mut Vec<u8>) {
    let mut frame = [0u8; HEADER_LEN + SAMPLE_PAYLOAD_LEN + CRC_LEN];
    let len = serialize(msg, &mut frame);
    cobs::encode(&frame[..len], out);
    out.push(DELIMITER);
}

/// Writes header, payload and CRC of `msg` into `buf`; returns the length used.
fn serialize(msg: &Message, buf: &mut [u8]) -> usize {
    buf[0] = PROTOCOL_VERSION;
    let mut w = Writer { buf, pos: 2 };
    match *msg {
        Message::Sample(s) => {
            w.buf[1] = msg_type::SAMPLE;
            w.u8(s.device_id);
            w.u16(s.seq);
            w.u32(s.t_us);
            for v in s.raw {
                w.u16(v as u16);
            }
        }
        Message::Info(i) => {
            w.buf[1] = msg_type::INFO;
            w.u8(i.device_id);
            for v in i.firmware_version {
                w.u8(v);
            }
            w.u8(i.profile as u8);
            w.u16(i.sample_rate_hz);
            w.u16(i.adc_ref_mv);
            w.u8(i.adc_bits);
            w.u8(i.oversampling);
        }
        Message::Status(s) => {
            w.buf[1] = msg_type::STATUS;
            w.u8(s.device_id);
            w.u32(s.overruns);
            w.u8(u8::from(s.streaming));
        }
        Message::Command(c) => {
            w.buf[1] = msg_type::COMMAND;
            let (code, arg) = c.code_and_arg();
            w.u8(code);
            w.u16(arg);
        }
        Message::Mark(m) => {
            w.buf[1] = msg_type::MARK;
            w.u8(m.device_id);
            w.u8(m.kind.code());
            w.u64(m.host_time_us);
        }
    }
    let body_len = w.pos;
    let crc = crc16::checksum(&w.buf[..body_len]);
    w.u16(crc);
    w.pos
}

struct Writer<'a> {
    buf: &'a mut [u8],
    pos: usize,
}

impl Writer<'_> {
    fn u8(&mut self, v: u8) {
        self.buf[self.pos] = v;
        self.pos += 1;
    }
    fn u16(&mut self, v: u16) {
        self.buf[self.pos..self.pos + 2].copy_from_slice(&v.to_le_bytes());
        self.pos += 2;
    }
    fn u32(&mut self, v: u32) {
        self.buf[self.pos..self.pos + 4].copy_from_slice(&v.to_le_bytes());
        self.pos += 4;
    }
    fn u64(&mut self, v: u64) {
        self.buf[self.pos..self.pos + 8].copy_from_slice(&v.to_le_bytes());
        self.pos += 8;
    }
}

/// Why a COBS-decoded frame was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FrameError {
    BadCrc,
    Malformed,
}

/// Parses a COBS-decoded frame (header, payload, CRC) into a message.
fn parse(frame: &[u8]) -> Result<Message, FrameError> {
    if frame.len() < HEADER_LEN + CRC_LEN {
        return Err(FrameError::Malformed);
    }
    let (body, crc_bytes) = frame.split_at(frame.len() - CRC_LEN);
    let crc = u16::from_le_bytes([crc_bytes[0], crc_bytes[1]]);
    if crc16::checksum(body) != crc {
        return Err(FrameError::BadCrc);
    }
    if body[0] != PROTOCOL_VERSION {
        return Err(FrameError::Malformed);
    }
    let payload = &body[HEADER_LEN..];
    let mut r = Reader {
        buf: payload,
        pos: 0,
    };
    let msg = match (body[1], payload.len()) {
        (msg_type::SAMPLE, SAMPLE_PAYLOAD_LEN) => {
            let device_id = r.u8();
            let seq = r.u16();
            let t_us = r.u32();
            let mut raw = [0i16; 6];
            for v in &mut raw {
                *v = r.u16() as i16;
            }
            Message::Sample(Sample {
                device_id,
                seq,
                t_us,
                raw,
            })
        }
        (msg_type::INFO, INFO_PAYLOAD_LEN) => Message::Info(Info {
            device_id: r.u8(),
            firmware_version: [r.u8(), r.u8(), r.u8()],
            profile: ProfileId::from_code(r.u8()),
            sample_rate_hz: r.u16(),
            adc_ref_mv: r.u16(),
            adc_bits: r.u8(),
            oversampling: r.u8(),
        }),
        (msg_type::STATUS, STATUS_PAYLOAD_LEN) => Message::Status(Status {
            device_id: r.u8(),
            overruns: r.u32(),
            streaming: r.u8() & 1 != 0,
        }),
        (msg_type::COMMAND, COMMAND_PAYLOAD_LEN) => {
            let code = r.u8();
            let arg = r.u16();
            Message::Command(Command::from_code_and_arg(code, arg).ok_or(FrameError::Malformed)?)
        }
        (msg_type::MARK, MARK_PAYLOAD_LEN) => Message::Mark(Mark {
            device_id: r.u8(),
            kind: MarkKind::from_code(r.u8()),
            host_time_us: r.u64(),
        }),
        _ => return Err(FrameError::Malformed),
    };
    Ok(msg)
}

/// Reads little-endian integers; callers have checked the length first.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn u8(&mut self) -> u8 {
        let v = self.buf[self.pos];
        self.pos += 1;
        v
    }
    fn u16(&mut self) -> u16 {
        let v = u16::from_le_bytes([self.buf[self.pos], self.buf[self.pos + 1]]);
        self.pos += 2;
        v
    }
    fn u32(&mut self) -> u32 {
        let b = &self.buf[self.pos..self.pos + 4];
        self.pos += 4;
        u32::from_le_bytes([b[0], b[1], b[2], b[3]])
    }
    fn u64(&mut self) -> u64 {
        let lo = u64::from(self.u32());
        let hi = u64::from(self.u32());
        lo | hi << 32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sample_frame_has_the_documented_bytes() {
        // The example of PROTOCOL.md, byte for byte.
        let msg = Message::Sample(Sample {
            device_id: 0,
            seq: 0x0102,
            t_us: 1000,
            raw: [512, 511, 620, 381, 382, -1],
        });
        let mut wire = Vec::new();
        encode(&msg, &mut wire);
        assert_eq!(wire.len(), SAMPLE_WIRE_LEN);
        let expected_frame: [u8; 23] = [
            0x01, 0x01, // version, type
            0x00, // device
            0x02, 0x01, // seq 0x0102
            0xE8, 0x03, 0x00, 0x00, // t_us 1000
            0x00, 0x02, 0xFF, 0x01, 0x6C, 0x02, 0x7D, 0x01, 0x7E, 0x01, 0xFF, 0xFF, // raw
            0x00, 0x00, // crc placeholder, checked below
        ];
        let mut frame = Vec::new();
        cobs::decode(&wire[..wire.len() - 1], &mut frame).unwrap();
        assert_eq!(&frame[..21], &expected_frame[..21]);
        let crc = crc16::checksum(&frame[..21]);
        assert_eq!(&frame[21..], &crc.to_le_bytes());
        assert_eq!(crc, 0xB636);
        let expected_wire: [u8; 25] = [
            0x03, 0x01, 0x01, 0x05, 0x02, 0x01, 0xE8, 0x03, 0x01, 0x01, 0x0E, 0x02, 0xFF, 0x01,
            0x6C, 0x02, 0x7D, 0x01, 0x7E, 0x01, 0xFF, 0xFF, 0x36, 0xB6, 0x00,
        ];
        assert_eq!(wire, expected_wire);
    }

    #[test]
    fn every_message_kind_parses_back() {
        let msgs = [
            Message::Info(Info {
                device_id: 1,
                firmware_version: [0, 1, 0],
                profile: ProfileId::SeedAnalog,
                sample_rate_hz: 1000,
                adc_ref_mv: 3300,
                adc_bits: 12,
                oversampling: 16,
            }),
            Message::Status(Status {
                device_id: 1,
                overruns: 7,
                streaming: true,
            }),
            Message::Command(Command::SetRate { hz: 2000 }),
            Message::Command(Command::RequestInfo),
            Message::Mark(Mark {
                device_id: 0,
                kind: MarkKind::DeviceGone,
                host_time_us: 1_765_000_000_123_456,
            }),
        ];
        for msg in msgs {
            let mut wire = Vec::new();
            encode(&msg, &mut wire);
            assert!(wire.len() <= MAX_WIRE_FRAME_LEN);
            let mut frame = Vec::new();
            cobs::decode(&wire[..wire.len() - 1], &mut frame).unwrap();
            assert_eq!(parse(&frame), Ok(msg));
        }
    }
}
