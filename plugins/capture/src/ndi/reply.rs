//! ASCII replies of a CAPI device: `OKAY`, `RESET`, `WARNING`, `ERRORxx` and text payloads.
//!
//! Every ASCII reply is `payload + 4 hex CRC + <CR>`. An `ERRORxx` reply is a well-formed
//! answer (the device refused the command), never a CRC failure.

use super::crc::{ascii_crc_ok, crc16, parse_hex, push_hex, push_hex4};
use thiserror::Error;

/// A classified ASCII reply; `Text` borrows the payload (without CRC).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AsciiReply<'a> {
    Okay,
    Reset,
    Warning,
    /// `ERRORxx`: the CAPI error code.
    Error(u8),
    Text(&'a [u8]),
}

/// Why an ASCII line is not a valid reply.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum ReplyError {
    #[error("reply of {len} bytes is too short to hold a CRC")]
    TooShort { len: usize },
    #[error("reply CRC does not match its payload")]
    BadCrc,
    #[error("reply holds a byte that is not printable ASCII (0x{byte:02X})")]
    NotText { byte: u8 },
}

/// True for bytes that may appear in an ASCII reply payload.
pub fn is_reply_byte(b: u8) -> bool {
    (0x20..0x7F).contains(&b) || b == b'\n'
}

/// Classifies one reply line (without its `<CR>`, with its CRC).
pub fn parse_ascii(line: &[u8]) -> Result<AsciiReply<'_>, ReplyError> {
    if line.len() < 4 {
        return Err(ReplyError::TooShort { len: line.len() });
    }
    if let Some(&byte) = line.iter().find(|&&b| !is_reply_byte(b)) {
        return Err(ReplyError::NotText { byte });
    }
    if !ascii_crc_ok(line) {
        return Err(ReplyError::BadCrc);
    }
    let payload = &line[..line.len() - 4];
    Ok(match payload {
        b"OKAY" => AsciiReply::Okay,
        b"RESET" => AsciiReply::Reset,
        b"WARNING" => AsciiReply::Warning,
        [b'E', b'R', b'R', b'O', b'R', code @ ..] if code.len() == 2 => match parse_hex(code) {
            Some(c) => AsciiReply::Error(c as u8),
            None => AsciiReply::Text(payload),
        },
        _ => AsciiReply::Text(payload),
    })
}

/// Writes `payload + CRC + <CR>` into `out` (appending).
pub fn push_ascii_reply(out: &mut Vec<u8>, payload: &[u8]) {
    out.extend_from_slice(payload);
    push_hex4(out, crc16(payload));
    out.push(b'\r');
}

/// Writes an `ERRORxx` reply into `out` (appending).
pub fn push_error_reply(out: &mut Vec<u8>, code: u8) {
    let start = out.len();
    out.extend_from_slice(b"ERROR");
    push_hex(out, u32::from(code), 2);
    let c = crc16(&out[start..]);
    push_hex4(out, c);
    out.push(b'\r');
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn classifies_replies() {
        assert_eq!(parse_ascii(b"OKAYA896"), Ok(AsciiReply::Okay));
        assert_eq!(parse_ascii(b"RESETBE6F"), Ok(AsciiReply::Reset));
        assert_eq!(parse_ascii(b"WARNING7423"), Ok(AsciiReply::Warning));
        assert_eq!(parse_ascii(b"ERROR046802"), Ok(AsciiReply::Error(4)));
        assert_eq!(parse_ascii(b"OKAYA897"), Err(ReplyError::BadCrc));
        assert_eq!(parse_ascii(b"OK"), Err(ReplyError::TooShort { len: 2 }));
        assert_eq!(
            parse_ascii(b"OK\x01YA896"),
            Err(ReplyError::NotText { byte: 1 })
        );
    }

    #[test]
    fn error_replies_round_trip() {
        let mut out = Vec::new();
        push_error_reply(&mut out, 0x0C);
        assert_eq!(out.pop(), Some(b'\r'));
        assert_eq!(parse_ascii(&out), Ok(AsciiReply::Error(0x0C)));
        out.clear();
        push_ascii_reply(&mut out, b"01\n02");
        out.pop();
        assert_eq!(parse_ascii(&out), Ok(AsciiReply::Text(b"01\n02")));
    }
}
