//! C3D processor formats: how 16-bit integers and 32-bit floats are stored by Intel (little
//! endian IEEE), DEC (little-endian words, VAX F-floating) and SGI/MIPS (big-endian IEEE).

/// The processor type of a C3D file (parameter-section byte 4: 84, 85, 86).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Processor {
    Intel,
    Dec,
    Mips,
}

impl Processor {
    pub fn from_code(code: u8) -> Option<Processor> {
        match code {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Mips),
            _ => None,
        }
    }

    pub fn code(self) -> u8 {
        match self {
            Processor::Intel => 84,
            Processor::Dec => 85,
            Processor::Mips => 86,
        }
    }

    pub fn u16(self, b: [u8; 2]) -> u16 {
        match self {
            Processor::Mips => u16::from_be_bytes(b),
            Processor::Intel | Processor::Dec => u16::from_le_bytes(b),
        }
    }

    pub fn i16(self, b: [u8; 2]) -> i16 {
        self.u16(b) as i16
    }

    pub fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Mips => f32::from_be_bytes(b),
            Processor::Dec => dec_f32(b),
        }
    }
}

/// VAX F-floating: word 0 holds sign, 8-bit exponent (excess 128) and the top 7 mantissa bits,
/// word 1 the low 16; value = 0.1mmm₂ × 2^(exp−128). Exponent 0 is zero.
fn dec_f32(b: [u8; 4]) -> f32 {
    let w0 = u16::from_le_bytes([b[0], b[1]]) as u32;
    let w1 = u16::from_le_bytes([b[2], b[3]]) as u32;
    let exp = ((w0 >> 7) & 0xff) as i32;
    if exp == 0 {
        return 0.0;
    }
    let mantissa = (((w0 & 0x7f) << 16) | w1) as f64 / (1u32 << 24) as f64;
    let v = (0.5 + mantissa) * 2f64.powi(exp - 128);
    (if w0 & 0x8000 != 0 { -v } else { v }) as f32
}

/// Reads fixed-size values from a byte slice with bounds checks.
#[derive(Clone, Copy)]
pub struct Reader<'a> {
    pub bytes: &'a [u8],
    pub proc: Processor,
}

impl<'a> Reader<'a> {
    pub fn u8(&self, at: usize) -> Option<u8> {
        self.bytes.get(at).copied()
    }
    pub fn u16(&self, at: usize) -> Option<u16> {
        let b = self.bytes.get(at..at.checked_add(2)?)?;
        Some(self.proc.u16([b[0], b[1]]))
    }
    pub fn i16(&self, at: usize) -> Option<i16> {
        self.u16(at).map(|v| v as i16)
    }
    pub fn f32(&self, at: usize) -> Option<f32> {
        let b = self.bytes.get(at..at.checked_add(4)?)?;
        Some(self.proc.f32([b[0], b[1], b[2], b[3]]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dec_float_is_ieee_with_swapped_words_over_four() {
        for v in [1.0f32, -2.5, 1234.5678, 3.0e-5, -7.9e30] {
            let ieee = (v * 4.0).to_le_bytes();
            let dec = [ieee[2], ieee[3], ieee[0], ieee[1]];
            assert_eq!(Processor::Dec.f32(dec), v, "{v}");
        }
        assert_eq!(Processor::Dec.f32([0, 0, 0, 0]), 0.0);
        // Exponent 255 has no IEEE twin after the /4 shortcut: decoded directly.
        let big = Processor::Dec.f32([0x80, 0x7f, 0, 0]);
        assert!((big as f64 - 0.5 * 2f64.powi(127)).abs() / big as f64 <= 1e-7);
    }

    #[test]
    fn mips_is_big_endian() {
        assert_eq!(Processor::Mips.i16([0xff, 0xfe]), -2);
        assert_eq!(Processor::Mips.f32(1.5f32.to_be_bytes()), 1.5);
        assert_eq!(Processor::Intel.i16([0xfe, 0xff]), -2);
    }

    #[test]
    fn reader_is_bounds_checked() {
        let r = Reader {
            bytes: &[1, 2, 3],
            proc: Processor::Intel,
        };
        assert_eq!(r.u16(1), Some(0x0302));
        assert_eq!(r.u16(2), None);
        assert_eq!(r.f32(0), None);
        assert_eq!(r.u16(usize::MAX), None);
    }
}
