//! One open serial line to a CAPI device: send a command, wait for its answer with a timeout.
//!
//! Used by the connection handshake (one command at a time) and by the streaming loop
//! (several data requests in flight). Reads block with a timeout, so an idle line costs no CPU.

use super::command::{Syntax, format_command};
use super::decoder::{Decoded, Decoder};
use super::reply::AsciiReply;
use super::tracker::NdiError;
use serialport::SerialPort;
use std::io::{ErrorKind, Read, Write};
use std::time::{Duration, Instant};

/// An answer copied out of the decoder (handshake only; streaming borrows instead).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Answer {
    Okay,
    Reset,
    Warning,
    Error(u8),
    Text(String),
    Binary,
}

/// What a read attempt produced.
pub enum Filled {
    Bytes,
    TimedOut,
}

pub struct Link {
    pub port: Box<dyn SerialPort>,
    pub dec: Decoder,
    cmd: Vec<u8>,
}

impl Link {
    pub fn new(port: Box<dyn SerialPort>) -> Self {
        Link {
            port,
            dec: Decoder::new(0),
            cmd: Vec::with_capacity(64),
        }
    }

    /// Sends one command in the CRC syntax.
    pub fn send(&mut self, name: &str, args: &str) -> Result<(), NdiError> {
        format_command(&mut self.cmd, name, args, Syntax::Crc);
        self.port.write_all(&self.cmd).map_err(NdiError::from_io)?;
        Ok(())
    }

    /// Reads what is available into the decoder (blocking up to the port timeout).
    pub fn fill(&mut self) -> Result<Filled, NdiError> {
        match self.port.read(self.dec.space()) {
            Ok(0) => Err(NdiError::Disconnected {
                reason: "0-byte read".into(),
            }),
            Ok(n) => {
                self.dec.filled(n);
                Ok(Filled::Bytes)
            }
            Err(e) if e.kind() == ErrorKind::TimedOut || e.kind() == ErrorKind::WouldBlock => {
                Ok(Filled::TimedOut)
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => Ok(Filled::TimedOut),
            Err(e) => Err(NdiError::from_io(e)),
        }
    }

    /// Waits for the next complete answer.
    pub fn answer(&mut self, command: &str, timeout: Duration) -> Result<Answer, NdiError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(d) = self.dec.next_reply() {
                return Ok(match d {
                    Decoded::Binary(_) => Answer::Binary,
                    Decoded::Ascii(AsciiReply::Okay) => Answer::Okay,
                    Decoded::Ascii(AsciiReply::Reset) => Answer::Reset,
                    Decoded::Ascii(AsciiReply::Warning) => Answer::Warning,
                    Decoded::Ascii(AsciiReply::Error(c)) => Answer::Error(c),
                    Decoded::Ascii(AsciiReply::Text(t)) => {
                        Answer::Text(String::from_utf8_lossy(t).into_owned())
                    }
                });
            }
            if Instant::now() >= deadline {
                return Err(NdiError::Timeout {
                    command: command.to_string(),
                    after: timeout,
                });
            }
            self.fill()?;
        }
    }

    /// Sends a command and waits for its answer; `ERRORxx` becomes [`NdiError::Device`].
    pub fn exchange(
        &mut self,
        name: &str,
        args: &str,
        timeout: Duration,
    ) -> Result<Answer, NdiError> {
        self.send(name, args)?;
        let command = format!("{name}:{args}");
        match self.answer(&command, timeout)? {
            Answer::Error(code) => Err(NdiError::Device { command, code }),
            a => Ok(a),
        }
    }

    /// Like [`Link::exchange`] but requires `OKAY`.
    pub fn expect_okay(
        &mut self,
        name: &str,
        args: &str,
        timeout: Duration,
    ) -> Result<(), NdiError> {
        match self.exchange(name, args, timeout)? {
            Answer::Okay => Ok(()),
            other => Err(NdiError::Unexpected {
                command: format!("{name}:{args}"),
                reply: format!("{other:?}"),
            }),
        }
    }

    /// Drops buffered input on both sides (stale replies of an earlier session).
    pub fn flush_input(&mut self) {
        let _ = self.port.clear(serialport::ClearBuffer::Input);
        self.dec.clear();
    }
}
