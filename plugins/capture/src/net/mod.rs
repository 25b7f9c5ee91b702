//! What the network sources (Qualisys QTM RT over TCP, OptiTrack NatNet over UDP) share: byte
//! cursors ([`wire`]), the reader thread with its counters and reconnection ([`stream`]), and
//! the faults their emulators inject ([`faults`]) and
//! how the emulators serve ([`serve`]).

pub mod faults;
pub mod serve;
pub mod stream;
pub mod wire;

pub use faults::NetFaults;
pub use serve::{EmulatorStats, NetEmulator, Schedule};
pub use stream::{NetSource, NetStats, StreamConfig};
