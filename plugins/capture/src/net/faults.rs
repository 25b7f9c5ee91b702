//! Faults the QTM and NatNet emulators inject on request, deterministically, counted in frames
//! sent.
//!
//! Written as `name=N` pairs separated by commas, e.g. `malformed=50,garbage=400,stall=300:800,
//! disconnect=1000`: every N-th frame is sent malformed (counts that do not fit the packet: the
//! framing survives), or replaced by garbage (QTM: a header that breaks the framing; NatNet: a
//! datagram of random bytes); `stall=N:MS` sends nothing for MS milliseconds every N frames;
//! `disconnect=N` drops every client after N frames (QTM closes the socket, NatNet forgets the
//! client, which must connect again).

use crate::ndi::emulator::faults::due;
use std::str::FromStr;
use std::time::Duration;
use thiserror::Error;

/// Periods (0 = never) of each fault, in frames sent.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct NetFaults {
    pub malformed: u32,
    pub garbage: u32,
    pub stall: u32,
    pub stall_for: Duration,
    pub disconnect: u32,
}

/// What to do with the frame about to be sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fault {
    None,
    Malformed,
    Garbage,
    Stall(Duration),
    Disconnect,
}

impl NetFaults {
    /// The fault due at the `count`-th frame (1-based); the first listed wins.
    pub fn at(&self, count: u64) -> Fault {
        if due(self.disconnect, count) {
            Fault::Disconnect
        } else if due(self.stall, count) {
            Fault::Stall(self.stall_for)
        } else if due(self.garbage, count) {
            Fault::Garbage
        } else if due(self.malformed, count) {
            Fault::Malformed
        } else {
            Fault::None
        }
    }
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum NetFaultsError {
    #[error("fault {item:?} is not `name=N` (names: malformed, garbage, stall=N:MS, disconnect)")]
    Syntax { item: String },
}

impl FromStr for NetFaults {
    type Err = NetFaultsError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut f = NetFaults::default();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let bad = || NetFaultsError::Syntax {
                item: item.to_string(),
            };
            let (name, value) = item.split_once('=').ok_or_else(bad)?;
            let (n, ms) = match value.split_once(':') {
                Some((n, ms)) if name == "stall" => (n, ms.parse::<u64>().map_err(|_| bad())?),
                Some(_) => return Err(bad()),
                None => (value, 500),
            };
            let n: u32 = n.parse().map_err(|_| bad())?;
            match name {
                "malformed" => f.malformed = n,
                "garbage" => f.garbage = n,
                "stall" => {
                    f.stall = n;
                    f.stall_for = Duration::from_millis(ms);
                }
                "disconnect" => f.disconnect = n,
                _ => return Err(bad()),
            }
        }
        Ok(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_syntax_and_schedules() {
        let f: NetFaults = "malformed=5, stall=7:250,disconnect=100".parse().unwrap();
        assert_eq!((f.malformed, f.stall, f.disconnect), (5, 7, 100));
        assert_eq!(f.stall_for, Duration::from_millis(250));
        assert_eq!(f.at(5), Fault::Malformed);
        assert_eq!(f.at(7), Fault::Stall(Duration::from_millis(250)));
        assert_eq!(f.at(100), Fault::Disconnect);
        assert_eq!(f.at(3), Fault::None);
        assert!("malformed=3:4".parse::<NetFaults>().is_err());
        assert!("hangup=3".parse::<NetFaults>().is_err());
        assert_eq!("".parse::<NetFaults>(), Ok(NetFaults::default()));
    }
}
