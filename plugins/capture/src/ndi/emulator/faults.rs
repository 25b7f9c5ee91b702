//! Faults the emulator injects on request, deterministically (every N-th reply or frame).
//!
//! Written as `name=N` pairs separated by commas, e.g.
//! `garbage=50,bad-crc=70,cut=90,error=110,ghost=20,swap=200,shuffle=1,drop=40:300,gap=300,
//! silence=500:800,hangup=1000`. `silence=N:MS` stays silent for MS milliseconds every N
//! replies; `drop=N:F` hides one visible marker (the next by label index, in turn) for F frames
//! every N replies (the device loses it, then re-acquires it; F = 60 without `:F`); `hangup=N`
//! closes the line once, after N data replies (a pty emulator then offers a new one at the same link path).

use std::str::FromStr;
use std::time::Duration;
use thiserror::Error;

/// Periods (0 = never) of each fault, counted in data replies (`BX`/`TX`).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Faults {
    /// Random bytes (some mimicking a start sequence) before the reply.
    pub garbage: u32,
    /// One bit of the body flipped after its CRC was computed.
    pub bad_crc: u32,
    /// The reply cut short (the rest never sent).
    pub cut: u32,
    /// `ERROR0D` instead of the data.
    pub error: u32,
    /// One extra marker at a random place (strays only).
    pub ghost: u32,
    /// Two markers exchanged.
    pub swap: u32,
    /// The whole marker list in a random order (strays carry no order on a real tracker).
    pub shuffle: u32,
    /// One visible marker hidden for `drop_for` frames (lost, then re-acquired).
    pub drop: u32,
    pub drop_for: u32,
    /// One device frame skipped (a frame-number gap).
    pub gap: u32,
    /// Silence of the given length every N replies.
    pub silence: u32,
    pub silence_for: Duration,
    /// Close the line once after N replies.
    pub hangup: u32,
}

#[derive(Debug, Error, PartialEq, Eq)]
pub enum FaultsError {
    #[error(
        "fault {item:?} is not `name=N` (names: garbage, bad-crc, cut, error, ghost, swap, shuffle, drop=N:FRAMES, gap, silence=N:MS, hangup)"
    )]
    Syntax { item: String },
}

impl FromStr for Faults {
    type Err = FaultsError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let mut f = Faults::default();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let bad = || FaultsError::Syntax {
                item: item.to_string(),
            };
            let (name, value) = item.split_once('=').ok_or_else(bad)?;
            let (n, ms) = match value.split_once(':') {
                Some((n, ms)) => (n, Some(ms.parse::<u64>().map_err(|_| bad())?)),
                None => (value, None),
            };
            let n: u32 = n.parse().map_err(|_| bad())?;
            let slot = match name {
                "garbage" => &mut f.garbage,
                "bad-crc" => &mut f.bad_crc,
                "cut" => &mut f.cut,
                "error" => &mut f.error,
                "ghost" => &mut f.ghost,
                "swap" => &mut f.swap,
                "shuffle" => &mut f.shuffle,
                "drop" => {
                    let frames = ms.unwrap_or(60);
                    f.drop_for = u32::try_from(frames).map_err(|_| bad())?;
                    &mut f.drop
                }
                "gap" => &mut f.gap,
                "silence" => {
                    f.silence_for = Duration::from_millis(ms.unwrap_or(500));
                    &mut f.silence
                }
                "hangup" => &mut f.hangup,
                _ => return Err(bad()),
            };
            if ms.is_some() && !matches!(name, "silence" | "drop") {
                return Err(bad());
            }
            *slot = n;
        }
        Ok(f)
    }
}

/// True on every `period`-th count (1-based); never when `period` is 0.
pub fn due(period: u32, count: u64) -> bool {
    period != 0 && count.is_multiple_of(u64::from(period))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_documented_syntax() {
        let f: Faults = "garbage=5, bad-crc=7,silence=100:250,hangup=1000"
            .parse()
            .unwrap();
        assert_eq!(
            (f.garbage, f.bad_crc, f.silence, f.hangup),
            (5, 7, 100, 1000)
        );
        assert_eq!(f.silence_for, Duration::from_millis(250));
        let f: Faults = "shuffle=1,drop=40:300".parse().unwrap();
        assert_eq!((f.shuffle, f.drop, f.drop_for), (1, 40, 300));
        assert_eq!("drop=7".parse::<Faults>().map(|f| f.drop_for), Ok(60));
        assert!("garbage".parse::<Faults>().is_err());
        assert!("nonsense=3".parse::<Faults>().is_err());
        assert!("cut=3:4".parse::<Faults>().is_err());
        assert_eq!("".parse::<Faults>(), Ok(Faults::default()));
        assert!(due(5, 10) && !due(5, 11) && !due(0, 0));
    }
}
