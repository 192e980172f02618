//! CRC-16/IBM-3740 (also called CRC-16/CCITT-FALSE): polynomial 0x1021, initial value
//! 0xFFFF, no reflection, no final XOR; check value 0x29B1 for "123456789"
//! (Greg Cook, "Catalogue of parametrised CRC algorithms").
//!
//! Chosen because avr-libc's `_crc_xmodem_update` computes the same polynomial
//! unreflected, so the firmware needs no table: start it at 0xFFFF and the results agree.

/// Initial register value.
pub const INIT: u16 = 0xFFFF;

const POLY: u16 = 0x1021;

const TABLE: [u16; 256] = {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ POLY
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// Continues a CRC over `data` from the register value `crc`.
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    for &byte in data {
        crc = (crc << 8) ^ TABLE[usize::from((crc >> 8) as u8 ^ byte)];
    }
    crc
}

/// CRC-16/IBM-3740 of `data`.
pub fn checksum(data: &[u8]) -> u16 {
    update(INIT, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn catalogue_check_value() {
        assert_eq!(checksum(b"123456789"), 0x29B1);
    }

    #[test]
    fn bitwise_and_table_agree() {
        // The firmware computes the CRC bit by bit (avr-libc's algorithm); mirror it here.
        fn bitwise(data: &[u8]) -> u16 {
            let mut crc = INIT;
            for &b in data {
                crc ^= u16::from(b) << 8;
                for _ in 0..8 {
                    crc = if crc & 0x8000 != 0 {
                        (crc << 1) ^ POLY
                    } else {
                        crc << 1
                    };
                }
            }
            crc
        }
        let data: Vec<u8> = (0..=255u8).collect();
        assert_eq!(checksum(&data), bitwise(&data));
    }
}
