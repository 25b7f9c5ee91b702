//! CAPI commands: formatting on the host side, parsing on the device (emulator) side.
//!
//! Two syntaxes exist on the wire: `NAME:args` followed by the CRC of everything before it,
//! and `NAME args` (a space, no CRC). Both end with `<CR>`. Replies always carry a CRC.

use super::crc::{crc16, parse_hex, push_hex4};
use thiserror::Error;

/// Which of the two command syntaxes to use or was used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Syntax {
    /// `NAME:args` + 4 hex CRC + `<CR>`.
    Crc,
    /// `NAME args` + `<CR>`, no CRC.
    Space,
}

/// Writes one command (terminated by `<CR>`) into `out`, which is cleared first.
pub fn format_command(out: &mut Vec<u8>, name: &str, args: &str, syntax: Syntax) {
    out.clear();
    out.extend_from_slice(name.as_bytes());
    match syntax {
        Syntax::Crc => {
            out.push(b':');
            out.extend_from_slice(args.as_bytes());
            let c = crc16(out);
            push_hex4(out, c);
        }
        Syntax::Space => {
            out.push(b' ');
            out.extend_from_slice(args.as_bytes());
        }
    }
    out.push(b'\r');
}

/// A command as received by a device.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParsedCommand<'a> {
    pub name: &'a str,
    pub args: &'a str,
    pub syntax: Syntax,
}

/// Why a device rejects a command line (maps to a CAPI `ERRORxx` code).
#[derive(Debug, Error, PartialEq, Eq)]
pub enum CommandError {
    #[error("command is not ASCII text")]
    NotText,
    #[error("empty command")]
    Empty,
    #[error("command CRC {got:?} does not match {expected:04X}")]
    BadCrc { got: String, expected: u16 },
}

impl CommandError {
    /// The CAPI error code a device answers with.
    pub fn code(&self) -> u8 {
        match self {
            CommandError::NotText | CommandError::Empty => 0x01,
            CommandError::BadCrc { .. } => 0x04,
        }
    }
}

/// Parses one command line (without its `<CR>`), in either syntax.
pub fn parse_command(line: &[u8]) -> Result<ParsedCommand<'_>, CommandError> {
    let text = std::str::from_utf8(line).map_err(|_| CommandError::NotText)?;
    let text = text.trim_start_matches(['\n', ' ']);
    if text.is_empty() {
        return Err(CommandError::Empty);
    }
    match text.find(':') {
        Some(c) if text.find(' ').is_none_or(|s| c < s) => {
            let (body, crc) = text.split_at(text.len().saturating_sub(4).max(c + 1));
            let expected = crc16(body.as_bytes());
            if crc.len() != 4 || parse_hex(crc.as_bytes()) != Some(u32::from(expected)) {
                return Err(CommandError::BadCrc {
                    got: crc.to_string(),
                    expected,
                });
            }
            Ok(ParsedCommand {
                name: &body[..c],
                args: &body[c + 1..],
                syntax: Syntax::Crc,
            })
        }
        _ => {
            let (name, args) = text.split_once(' ').unwrap_or((text, ""));
            Ok(ParsedCommand {
                name,
                args,
                syntax: Syntax::Space,
            })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_golden_commands() {
        let mut out = Vec::new();
        format_command(&mut out, "INIT", "", Syntax::Crc);
        assert_eq!(out, b"INIT:E3A5\r");
        format_command(&mut out, "BX", "1801", Syntax::Crc);
        assert_eq!(out, b"BX:1801FCED\r");
        format_command(&mut out, "COMM", "50000", Syntax::Crc);
        assert_eq!(out, b"COMM:500000048\r");
        format_command(&mut out, "TX", "0801", Syntax::Space);
        assert_eq!(out, b"TX 0801\r");
    }

    #[test]
    fn parses_both_syntaxes() {
        let c = parse_command(b"BX:1801FCED").unwrap();
        assert_eq!((c.name, c.args, c.syntax), ("BX", "1801", Syntax::Crc));
        let c = parse_command(b"INIT:E3A5").unwrap();
        assert_eq!((c.name, c.args), ("INIT", ""));
        let c = parse_command(b"TX 0801").unwrap();
        assert_eq!((c.name, c.args, c.syntax), ("TX", "0801", Syntax::Space));
        let c = parse_command(b"INIT ").unwrap();
        assert_eq!((c.name, c.args), ("INIT", ""));
        let c = parse_command(b"TSTART").unwrap();
        assert_eq!((c.name, c.args), ("TSTART", ""));
        let c = parse_command(b"GETINFO:Features.Firmware.Version0492").unwrap();
        assert_eq!(c.args, "Features.Firmware.Version");
    }

    #[test]
    fn rejects_bad_crc_with_code_04() {
        let e = parse_command(b"BX:1801FCEE").unwrap_err();
        assert_eq!(e.code(), 0x04);
        assert_eq!(parse_command(b"INIT:").unwrap_err().code(), 0x04);
        assert_eq!(parse_command(b"").unwrap_err().code(), 0x01);
        assert_eq!(parse_command(&[0xff, 0x41]).unwrap_err().code(), 0x01);
    }
}
