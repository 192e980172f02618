//! Consistent Overhead Byte Stuffing (Cheshire & Baker, "Consistent Overhead Byte
//! Stuffing", IEEE/ACM Trans. Networking 7(2), 1999).
//!
//! COBS removes every 0x00 from a frame so that 0x00 can delimit frames on the wire: a
//! receiver that joins mid-stream, or loses bytes, resynchronises at the next 0x00.
//! Overhead is one byte per 254 bytes of payload (at most), so our frames (< 254 bytes)
//! grow by exactly one byte.

/// Appends the COBS encoding of `data` to `out` (without the 0x00 delimiter).
pub fn encode(data: &[u8], out: &mut Vec<u8>) {
    let mut code_index = out.len();
    out.push(0); // placeholder for the first code byte
    let mut code: u8 = 1;
    for &byte in data {
        if byte == 0 {
            out[code_index] = code;
            code_index = out.len();
            out.push(0);
            code = 1;
        } else {
            out.push(byte);
            code += 1;
            if code == 0xFF {
                out[code_index] = code;
                code_index = out.len();
                out.push(0);
                code = 1;
            }
        }
    }
    out[code_index] = code;
}

/// Why a COBS block could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CobsError {
    /// A code byte of 0 (only possible if the delimiter leaked into the block).
    ZeroCode,
    /// A code byte points past the end of the block: the frame was torn.
    Truncated,
}

/// Decodes one COBS block (the bytes between two 0x00 delimiters) into `out`, which is
/// cleared first.
pub fn decode(block: &[u8], out: &mut Vec<u8>) -> Result<(), CobsError> {
    out.clear();
    let mut i = 0;
    while i < block.len() {
        let code = block[i] as usize;
        if code == 0 {
            return Err(CobsError::ZeroCode);
        }
        let end = i + code;
        if end > block.len() {
            return Err(CobsError::Truncated);
        }
        out.extend_from_slice(&block[i + 1..end]);
        i = end;
        // A code of 0xFF means "254 data bytes, no zero follows"; any other code
        // implies a zero, except at the very end of the block.
        if code != 0xFF && i < block.len() {
            out.push(0);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn roundtrip(data: &[u8]) {
        let mut enc = Vec::new();
        encode(data, &mut enc);
        assert!(!enc.contains(&0), "encoded block must hold no zero");
        let mut dec = Vec::new();
        decode(&enc, &mut dec).unwrap();
        assert_eq!(dec, data);
    }

    #[test]
    fn known_vectors_from_the_paper() {
        // Examples from the COBS Wikipedia page / the paper's appendix.
        let mut enc = Vec::new();
        encode(&[0x00], &mut enc);
        assert_eq!(enc, [0x01, 0x01]);
        enc.clear();
        encode(&[0x00, 0x00], &mut enc);
        assert_eq!(enc, [0x01, 0x01, 0x01]);
        enc.clear();
        encode(&[0x11, 0x22, 0x00, 0x33], &mut enc);
        assert_eq!(enc, [0x03, 0x11, 0x22, 0x02, 0x33]);
        enc.clear();
        encode(&[0x11, 0x00, 0x00, 0x00], &mut enc);
        assert_eq!(enc, [0x02, 0x11, 0x01, 0x01, 0x01]);
    }

    #[test]
    fn roundtrips_edge_lengths() {
        roundtrip(&[]);
        roundtrip(&[1; 253]);
        roundtrip(&[1; 254]);
        roundtrip(&[1; 255]);
        roundtrip(&[0; 300]);
        let mixed: Vec<u8> = (0..600u32).map(|i| (i % 7) as u8).collect();
        roundtrip(&mixed);
    }

    #[test]
    fn torn_block_is_reported() {
        let mut dec = Vec::new();
        assert_eq!(decode(&[0x05, 1, 2], &mut dec), Err(CobsError::Truncated));
        assert_eq!(decode(&[0x02, 1, 0, 1], &mut dec), Err(CobsError::ZeroCode));
    }
}
