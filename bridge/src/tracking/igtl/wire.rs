//! OpenIGTLink's wire format, as much of it as the server speaks: the 58-byte header
//! (header version 2, with the extended header and an empty metadata section), its CRC-64,
//! and the TRANSFORM, TDATA, RTS_TDATA and STATUS bodies. Everything big-endian.
//!
//! ```text
//! header (58):  version u16 | type char[12] | device name char[20] | timestamp u64
//!               (seconds u32 . fraction u32) | body size u64 | CRC-64 of the body u64
//! body:         extended header (12): its size u16 = 12 | metadata header size u16 |
//!               metadata size u32 | message id u32
//!               content
//!               metadata header: entry count u16 = 0 (no metadata)
//! ```
//!
//! The CRC is CRC-64/ECMA-182 as OpenIGTLink computes it: polynomial 0x42F0E1EBA9EA3693,
//! initial value 0, no reflection, no final XOR (check value of `123456789`:
//! 0x6C40DF5F0B497347).

use glam::{DMat3, DQuat, DVec3};

/// Bytes of the header.
pub const HEADER_BYTES: usize = 58;
/// Header version written: 2 (OpenIGTLink 3's, with the extended header).
pub const HEADER_VERSION: u16 = 2;
/// Bytes of the extended header.
pub const EXTENDED_HEADER_BYTES: usize = 12;
/// Bytes of the empty metadata header (its entry count).
const METADATA_HEADER_BYTES: usize = 2;
/// Bytes of a TRANSFORM content.
pub const TRANSFORM_CONTENT_BYTES: usize = 48;
/// Bytes of one TDATA element.
pub const TDATA_ELEMENT_BYTES: usize = 70;
/// Longest device name the header holds.
pub const MAX_DEVICE_NAME_BYTES: usize = 20;

/// TDATA element type: 6 degrees of freedom.
pub const TDATA_TYPE_6D: u8 = 2;

/// STATUS codes used here (the specification's numbering).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u16)]
pub enum StatusCode {
    /// 1: OK.
    Ok = 1,
    /// 10: configuration error (a pivot calibration that failed).
    ConfigurationError = 10,
    /// 13: device not ready (waiting for the initial rest or the calibration).
    NotReady = 13,
}

const CRC64_POLY: u64 = 0x42F0_E1EB_A9EA_3693;

const fn crc64_table() -> [u64; 256] {
    let mut table = [0u64; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u64) << 56;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & (1 << 63) != 0 {
                (crc << 1) ^ CRC64_POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

static CRC64_TABLE: [u64; 256] = crc64_table();

/// CRC-64/ECMA-182 of `bytes`, as OpenIGTLink's header carries it.
pub fn crc64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0u64, |crc, &b| {
        CRC64_TABLE[(((crc >> 56) as u8) ^ b) as usize] ^ (crc << 8)
    })
}

/// OpenIGTLink's timestamp: whole seconds in the high 32 bits, the fraction of a second
/// in units of 2⁻³² s in the low 32 bits.
pub fn timestamp(unix_s: f64) -> u64 {
    if !(unix_s.is_finite() && unix_s >= 0.0) {
        return 0;
    }
    let seconds = unix_s.floor();
    let fraction = ((unix_s - seconds) * 4_294_967_296.0)
        .round()
        .min(4_294_967_295.0);
    ((seconds as u64 & 0xFFFF_FFFF) << 32) | fraction as u64
}

/// Copies `text` into a fixed, NUL-padded field (cut to the field's length).
fn fixed(out: &mut Vec<u8>, text: &str, len: usize) {
    let bytes = text.as_bytes();
    let n = bytes.len().min(len);
    out.extend_from_slice(&bytes[..n]);
    out.resize(out.len() + len - n, 0);
}

/// Appends one message: header, extended header, `content`, empty metadata.
pub fn message(
    out: &mut Vec<u8>,
    type_name: &str,
    device_name: &str,
    unix_s: f64,
    message_id: u32,
    content: &[u8],
) {
    let mut body = Vec::with_capacity(EXTENDED_HEADER_BYTES + content.len() + 2);
    body.extend_from_slice(&(EXTENDED_HEADER_BYTES as u16).to_be_bytes());
    body.extend_from_slice(&(METADATA_HEADER_BYTES as u16).to_be_bytes());
    body.extend_from_slice(&0u32.to_be_bytes());
    body.extend_from_slice(&message_id.to_be_bytes());
    body.extend_from_slice(content);
    body.extend_from_slice(&0u16.to_be_bytes());
    out.extend_from_slice(&HEADER_VERSION.to_be_bytes());
    fixed(out, type_name, 12);
    fixed(out, device_name, MAX_DEVICE_NAME_BYTES);
    out.extend_from_slice(&timestamp(unix_s).to_be_bytes());
    out.extend_from_slice(&(body.len() as u64).to_be_bytes());
    out.extend_from_slice(&crc64(&body).to_be_bytes());
    out.extend_from_slice(&body);
}

/// The 12 floats of a TRANSFORM (and of a TDATA element): the rotation's columns
/// (R11 R21 R31, R12 R22 R32, R13 R23 R33), then the translation in millimetres.
pub fn matrix_floats(rotation: DQuat, translation_m: DVec3) -> [f32; 12] {
    let r = DMat3::from_quat(rotation.normalize()).to_cols_array();
    let t = translation_m * 1000.0;
    let mut m = [0f32; 12];
    for (slot, v) in m.iter_mut().zip(r.iter().chain(t.to_array().iter())) {
        *slot = *v as f32;
    }
    m
}

/// A TRANSFORM's content.
pub fn transform_content(rotation: DQuat, translation_m: DVec3) -> [u8; TRANSFORM_CONTENT_BYTES] {
    let mut out = [0u8; TRANSFORM_CONTENT_BYTES];
    for (chunk, v) in out
        .chunks_exact_mut(4)
        .zip(matrix_floats(rotation, translation_m))
    {
        chunk.copy_from_slice(&v.to_be_bytes());
    }
    out
}

/// Appends one TDATA element (6D): name, type, reserved, the 12 floats.
pub fn tdata_element(out: &mut Vec<u8>, name: &str, rotation: DQuat, translation_m: DVec3) {
    fixed(out, name, MAX_DEVICE_NAME_BYTES);
    out.push(TDATA_TYPE_6D);
    out.push(0);
    out.extend_from_slice(&transform_content(rotation, translation_m));
}

/// A STATUS content: code, subcode, error name (20), message (NUL-terminated).
pub fn status_content(code: StatusCode, error_name: &str, text: &str) -> Vec<u8> {
    let mut out = Vec::with_capacity(31 + text.len());
    out.extend_from_slice(&(code as u16).to_be_bytes());
    out.extend_from_slice(&0i64.to_be_bytes());
    fixed(&mut out, error_name, 20);
    out.extend_from_slice(text.as_bytes());
    out.push(0);
    out
}

/// A parsed header.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Header {
    /// 1 (no extended header) or 2.
    pub version: u16,
    /// E.g. `STT_TDATA`.
    pub type_name: String,
    /// The device name.
    pub device_name: String,
    /// OpenIGTLink timestamp.
    pub timestamp: u64,
    /// Bytes of body that follow.
    pub body_bytes: u64,
    /// CRC-64 of the body.
    pub crc: u64,
}

fn text(field: &[u8]) -> String {
    let end = field.iter().position(|&b| b == 0).unwrap_or(field.len());
    String::from_utf8_lossy(&field[..end]).into_owned()
}

fn be_u64(b: &[u8]) -> u64 {
    let mut a = [0u8; 8];
    a.copy_from_slice(&b[..8]);
    u64::from_be_bytes(a)
}

/// Parses a header.
pub fn parse_header(b: &[u8; HEADER_BYTES]) -> Header {
    Header {
        version: u16::from_be_bytes([b[0], b[1]]),
        type_name: text(&b[2..14]),
        device_name: text(&b[14..34]),
        timestamp: be_u64(&b[34..42]),
        body_bytes: be_u64(&b[42..50]),
        crc: be_u64(&b[50..58]),
    }
}

/// The content of a body: after the extended header and before the metadata in version
/// 2; the whole body in version 1. `None` if the sizes do not fit.
pub fn content<'a>(header: &Header, body: &'a [u8]) -> Option<&'a [u8]> {
    if header.version < 2 {
        return Some(body);
    }
    let ext = usize::from(u16::from_be_bytes([*body.first()?, *body.get(1)?]));
    let meta_header = usize::from(u16::from_be_bytes([*body.get(2)?, *body.get(3)?]));
    let meta = u32::from_be_bytes(body.get(4..8)?.try_into().ok()?) as usize;
    let end = body.len().checked_sub(meta_header + meta)?;
    body.get(ext..end)
}

/// The resolution an STT_TDATA asks for, milliseconds (0: as fast as the server sends).
pub fn stt_tdata_resolution_ms(content: &[u8]) -> u32 {
    content
        .get(..4)
        .map_or(0, |b| u32::from_be_bytes([b[0], b[1], b[2], b[3]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc64_is_ecma_182_as_openigtlink_uses_it() {
        assert_eq!(crc64(b"123456789"), 0x6C40_DF5F_0B49_7347);
        assert_eq!(crc64(b""), 0);
    }

    #[test]
    fn timestamp_is_seconds_dot_fraction() {
        assert_eq!(timestamp(1.5), (1 << 32) | 0x8000_0000);
        assert_eq!(timestamp(1_700_000_000.25) >> 32, 1_700_000_000);
        assert_eq!(timestamp(1_700_000_000.25) & 0xFFFF_FFFF, 0x4000_0000);
        assert_eq!(timestamp(f64::NAN), 0);
    }

    #[test]
    fn a_transform_message_has_the_specifications_byte_layout() {
        // A rotation of 90° about z, translation (1, 2, 3) cm.
        let q = DQuat::from_rotation_z(std::f64::consts::FRAC_PI_2);
        let t = DVec3::new(0.01, 0.02, 0.03);
        let mut out = Vec::new();
        message(
            &mut out,
            "TRANSFORM",
            "LeftTipToPivot",
            2.5,
            7,
            &transform_content(q, t),
        );
        let body_bytes = EXTENDED_HEADER_BYTES + TRANSFORM_CONTENT_BYTES + 2;
        assert_eq!(out.len(), HEADER_BYTES + body_bytes);
        assert_eq!(&out[0..2], &[0, 2]);
        assert_eq!(&out[2..14], b"TRANSFORM\0\0\0");
        assert_eq!(&out[14..34], b"LeftTipToPivot\0\0\0\0\0\0");
        assert_eq!(&out[34..42], &[0, 0, 0, 2, 0x80, 0, 0, 0]);
        assert_eq!(be_u64(&out[42..50]), body_bytes as u64);
        assert_eq!(be_u64(&out[50..58]), crc64(&out[58..]));
        // Extended header: 12, metadata header 2 bytes, no metadata, message id 7.
        assert_eq!(&out[58..70], &[0, 12, 0, 2, 0, 0, 0, 0, 0, 0, 0, 7]);
        let floats: Vec<f32> = out[70..118]
            .chunks_exact(4)
            .map(|c| f32::from_be_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        // R11 R21 R31 (the first column: x maps to y), R12 R22 R32, R13 R23 R33, T in mm.
        let expected = [0., 1., 0., -1., 0., 0., 0., 0., 1., 10., 20., 30.];
        for (got, want) in floats.iter().zip(expected) {
            assert!((got - want).abs() < 1e-5, "{floats:?}");
        }
        assert_eq!(&out[118..], &[0, 0], "empty metadata: no entries");

        let mut header = [0u8; HEADER_BYTES];
        header.copy_from_slice(&out[..HEADER_BYTES]);
        let h = parse_header(&header);
        assert_eq!(h.type_name, "TRANSFORM");
        assert_eq!(h.device_name, "LeftTipToPivot");
        assert_eq!(content(&h, &out[HEADER_BYTES..]).unwrap(), &out[70..118]);
    }

    #[test]
    fn tdata_and_status_bodies() {
        let mut tdata = Vec::new();
        tdata_element(&mut tdata, "RightTipToPivot", DQuat::IDENTITY, DVec3::X);
        assert_eq!(tdata.len(), TDATA_ELEMENT_BYTES);
        assert_eq!(&tdata[..20], b"RightTipToPivot\0\0\0\0\0");
        assert_eq!(&tdata[20..22], &[TDATA_TYPE_6D, 0]);
        assert_eq!(&tdata[22..26], &1f32.to_be_bytes());
        assert_eq!(&tdata[58..62], &1000f32.to_be_bytes());

        let s = status_content(StatusCode::NotReady, "", "waiting");
        assert_eq!(&s[..2], &[0, 13]);
        assert_eq!(&s[2..10], &[0; 8]);
        assert_eq!(&s[10..30], &[0; 20]);
        assert_eq!(&s[30..], b"waiting\0");
    }

    #[test]
    fn long_names_are_cut_to_the_field() {
        let mut out = Vec::new();
        message(&mut out, "STATUS", "AVeryLongDeviceNameIndeed", 0.0, 0, &[]);
        assert_eq!(&out[14..34], b"AVeryLongDeviceNameI");
    }
}
