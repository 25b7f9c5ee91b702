//! Qualisys Track Manager's real-time protocol (QTM RT 1.x, TCP): the packets ([`packet`]),
//! the 3D parameters ([`xml`]), the client ([`client::connect`] → a [`NetSource`]) and an
//! emulator of the server ([`emulator::spawn`]).
//!
//! See `docs/network-sources.md` for what is implemented and what is left out.

pub mod client;
pub mod emulator;
pub mod packet;
pub mod xml;

pub use crate::net::NetSource;
pub use client::{QtmConfig, QtmError, Stream3d, connect};
pub use emulator::QtmEmulatorConfig;
