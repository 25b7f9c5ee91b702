//! The NDI Combined API (CAPI) over a serial line: protocol, driver, labelling and emulator.
//!
//! - [`crc`], [`command`], [`reply`], [`decoder`], [`bx`], [`tx`]: the wire protocol, pure and
//!   allocation-free on the per-frame path.
//! - [`tracker`]: the host driver ([`Tracker`]) over `serialport`, with its reader thread.
//! - [`labelling`]: labels unlabelled (stray) markers from predicted positions.
//! - [`emulator`]: a virtual CAPI tracker streaming a [`emulator::FrameFeed`].
//!
//! See `docs/protocol.md` for the exchange and the figures measured.

pub mod assemble;
pub mod bx;
pub mod command;
pub mod crc;
pub mod decoder;
pub mod emulator;
pub mod labelling;
pub mod link;
pub mod tracker;

pub use assemble::LabelMode;
pub use emulator::{Emulator, EmulatorConfig, EmulatorHandle, FrameFeed};
pub use labelling::label_by_prediction;
pub use tracker::{DriverConfig, NdiError, ResetOp, Tracker, TrackerStats};
pub mod reply;
pub mod tx;
