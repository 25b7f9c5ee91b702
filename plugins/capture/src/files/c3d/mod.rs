//! C3D (www.c3d.org) reading, for every processor format and both storages, and writing (Intel
//! float). Positions come out in model units through the file's `POINT:UNITS` and
//! `POINT:X_SCREEN`/`Y_SCREEN` (or [`ReadOptions`](super::ReadOptions)); a point is missing when
//! its residual word is negative (−1, or Codamotion's −32768), as the C3D manual says.

mod header;
mod number;
mod params;
mod read;
mod write;

pub use header::Header;
pub use number::Processor;
pub use params::{Param, Params};
pub use read::{force_plates, read};
pub use write::write;

/// Errors of the C3D reader and writer.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum C3dError {
    #[error("file too short for a C3D header ({len} bytes, need 512)")]
    TooShort { len: usize },
    #[error("parameter section at block {block} is outside the file ({len} bytes)")]
    NoParameters { block: u8, len: usize },
    #[error("not a C3D file (key byte {found:#04x}, expected 0x50)")]
    BadKey { found: u8 },
    #[error("unknown processor type {code} (expected 84 Intel, 85 DEC, 86 SGI/MIPS)")]
    UnknownProcessor { code: u8 },
    #[error("bad parameter section at byte {offset}: {reason}")]
    Parameter { offset: usize, reason: String },
    #[error("bad data section: {reason}")]
    Data { reason: String },
    #[error("no usable frame rate (POINT:RATE and the header give {rate})")]
    NoRate { rate: f64 },
    #[error("{what} is {value}, the C3D format allows at most {limit}")]
    TooLarge {
        what: String,
        value: usize,
        limit: usize,
    },
    #[error(transparent)]
    Axes(#[from] super::AxesError),
}
