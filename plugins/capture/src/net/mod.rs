//! What the network sources (Qualisys QTM RT over TCP, OptiTrack NatNet over UDP) share: byte
//! cursors ([`wire`]), the reader thread with its counters and reconnection ([`stream`]), the
//! reader handle and back-off of every streaming driver, the NDI driver's too ([`reader`]), the
//! faults their emulators inject ([`faults`]) and how the emulators serve ([`serve`]).

pub mod faults;
pub mod reader;
pub mod serve;
pub mod stream;
pub mod wire;

pub use faults::NetFaults;
pub use reader::ReaderHandle;
pub use serve::{EmulatorStats, NetEmulator, Schedule};
pub use stream::{NetSource, NetStats, StreamConfig};

use std::net::{SocketAddr, ToSocketAddrs};

/// Whether a read failed only because nothing came within the socket's timeout.
pub(crate) fn is_timeout(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

/// `HOST`, `HOST:PORT` or `IP:PORT` to socket addresses (the default port when none is given).
pub fn resolve(addr: &str, default_port: u16) -> Result<Vec<SocketAddr>, String> {
    let with_port = if addr.parse::<SocketAddr>().is_ok() || addr.rsplit_once(':').is_some() {
        addr.to_string()
    } else {
        format!("{addr}:{default_port}")
    };
    let found: Vec<SocketAddr> = with_port
        .to_socket_addrs()
        .map_err(|e| e.to_string())?
        .collect();
    if found.is_empty() {
        return Err("no address found".into());
    }
    Ok(found)
}
