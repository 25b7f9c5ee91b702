//! CRC-16/ARC as used by the NDI Combined API, and the 4-hex-digit form it takes in ASCII.
//!
//! Polynomial x^16 + x^15 + x^2 + 1, reflected (0xA001), initial value 0, no final XOR. ASCII
//! commands and replies carry it as four uppercase hex digits; binary replies as two
//! little-endian bytes.

use crc::{CRC_16_ARC, Crc};

const CRC16: Crc<u16> = Crc::<u16>::new(&CRC_16_ARC);

/// CRC-16/ARC of `bytes`.
pub fn crc16(bytes: &[u8]) -> u16 {
    CRC16.checksum(bytes)
}

/// Appends `v` as four uppercase hex digits.
pub fn push_hex4(out: &mut Vec<u8>, v: u16) {
    push_hex(out, u32::from(v), 4);
}

/// Appends the `digits` low hex digits of `v`, most significant first, uppercase.
pub fn push_hex(out: &mut Vec<u8>, v: u32, digits: u32) {
    const HEX: &[u8; 16] = b"0123456789ABCDEF";
    for i in (0..digits).rev() {
        out.push(HEX[((v >> (4 * i)) & 0xF) as usize]);
    }
}

/// Parses hex digits (either case) into a number; `None` on any other byte or overflow.
pub fn parse_hex(b: &[u8]) -> Option<u32> {
    if b.is_empty() || b.len() > 8 {
        return None;
    }
    let mut v = 0u32;
    for &c in b {
        let d = (c as char).to_digit(16)?;
        v = (v << 4) | d;
    }
    Some(v)
}

/// True when `line` ends with the 4-hex-digit CRC of everything before it.
pub fn ascii_crc_ok(line: &[u8]) -> bool {
    if line.len() < 4 {
        return false;
    }
    let (payload, tail) = line.split_at(line.len() - 4);
    parse_hex(tail) == Some(u32::from(crc16(payload)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The golden vectors of the reference note (section 1.3): payload followed by its CRC.
    const GOLDEN: &[&str] = &[
        "INIT:E3A5",
        "OKAYA896",
        "RESETBE6F",
        "WARNING7423",
        "VER:065EE",
        "GETINFO:Features.Firmware.Version0492",
        "TSTART:5423",
        "TSTOP:2C14",
        "COMM:500000048",
        "PHSR:01E03E",
        "BX:1801FCED",
        "TX:18013D9A",
        "BX:080100EC",
        "TX:0801C19B",
        "ERROR046802",
    ];

    #[test]
    fn golden_vectors_match() {
        for g in GOLDEN {
            let (payload, crc) = g.split_at(g.len() - 4);
            let mut out = Vec::new();
            push_hex4(&mut out, crc16(payload.as_bytes()));
            assert_eq!(std::str::from_utf8(&out).unwrap(), crc, "{g}");
            assert!(ascii_crc_ok(g.as_bytes()), "{g}");
        }
    }

    #[test]
    fn check_value_and_self_residue() {
        assert_eq!(crc16(b"123456789"), 0xBB3D);
        let mut block = b"C4A5 header".to_vec();
        let c = crc16(&block);
        block.extend_from_slice(&c.to_le_bytes());
        assert_eq!(crc16(&block), 0, "a block followed by its LE CRC has CRC 0");
    }

    #[test]
    fn a_flipped_bit_fails_the_check() {
        assert!(!ascii_crc_ok(b"OKAYA897"));
        assert!(!ascii_crc_ok(b"OKBYA896"));
        assert!(!ascii_crc_ok(b"A89"));
    }

    #[test]
    fn hex_parsing_rejects_non_hex() {
        assert_eq!(parse_hex(b"1aF0"), Some(0x1AF0));
        assert_eq!(parse_hex(b"12G4"), None);
        assert_eq!(parse_hex(b""), None);
        assert_eq!(parse_hex(b"123456789"), None);
    }
}
