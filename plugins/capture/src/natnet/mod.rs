//! OptiTrack NatNet (Motive's streaming protocol, 3.x and 4.x, UDP unicast): the messages
//! ([`packet`]), the client ([`client::connect`] → a [`NetSource`]) and an emulator of the
//! server ([`emulator::spawn`]).
//!
//! See `docs/network-sources.md` for what is implemented and what is left out.

pub mod client;
pub mod emulator;
pub mod packet;

pub use crate::net::NetSource;
pub use client::{NatNetConfig, NatNetError, connect};
pub use emulator::NatNetEmulatorConfig;
pub use packet::Version;
