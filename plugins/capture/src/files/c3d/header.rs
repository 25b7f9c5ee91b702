//! The 512-byte C3D header block: counts, scale, data start, rate and the 18 header events.

use super::C3dError;
use super::number::{Processor, Reader};

/// The fields of the header block bipmirror uses.
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub proc: Processor,
    /// 1-based block of the parameter section.
    pub param_block: u8,
    pub points: u16,
    /// Analog values per point frame (channels × samples per frame).
    pub analog_words: u16,
    pub first_frame: u16,
    pub last_frame: u16,
    /// Negative: float storage.
    pub scale: f32,
    /// 1-based block of the data section.
    pub data_start: u16,
    pub analog_per_frame: u16,
    pub rate: f32,
    /// (label, time in s) of the header events actually used.
    pub events: Vec<(String, f32)>,
}

impl Header {
    /// Decodes the header; the processor comes from the parameter section's 4th byte.
    pub fn parse(bytes: &[u8]) -> Result<Header, C3dError> {
        if bytes.len() < 512 {
            return Err(C3dError::TooShort { len: bytes.len() });
        }
        let param_block = bytes[0];
        if bytes[1] != 0x50 {
            return Err(C3dError::BadKey { found: bytes[1] });
        }
        let pstart = (param_block.max(1) as usize - 1) * 512;
        let code = *bytes.get(pstart + 3).ok_or(C3dError::NoParameters {
            block: param_block,
            len: bytes.len(),
        })?;
        let proc = Processor::from_code(code).ok_or(C3dError::UnknownProcessor { code })?;
        let r = Reader { bytes, proc };
        // Every read below is inside the first 512 bytes, checked above.
        let w = |word: usize| r.u16(2 * word).unwrap_or(0);
        let f = |word: usize| r.f32(2 * word).unwrap_or(0.0);
        let n_events = (r.i16(300).unwrap_or(0).clamp(0, 18)) as usize;
        let events = (0..n_events)
            .map(|i| {
                let label: String = bytes[396 + 4 * i..400 + 4 * i]
                    .iter()
                    .map(|&b| b as char)
                    .collect();
                (
                    label
                        .trim_matches(|c: char| c.is_whitespace() || c == '\0')
                        .to_string(),
                    f(152 + 2 * i),
                )
            })
            .collect();
        Ok(Header {
            proc,
            param_block,
            points: w(1),
            analog_words: w(2),
            first_frame: w(3),
            last_frame: w(4),
            scale: f(6),
            data_start: w(8),
            analog_per_frame: w(9),
            rate: f(10),
            events,
        })
    }

    /// Byte offset of the parameter section.
    pub fn param_offset(&self) -> usize {
        (self.param_block.max(1) as usize - 1) * 512
    }
}
