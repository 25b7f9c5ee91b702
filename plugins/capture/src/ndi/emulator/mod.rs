//! A virtual NDI tracker speaking the Combined API over a serial line or a pseudo-terminal.
//!
//! It answers `INIT`, `COMM`, `VER`, `GETINFO`, `PHSR`, `PHRQ`, `PINIT`, `PENA`, `TSTART`,
//! `TSTOP`, `BX` and `TX` in both command syntaxes, streams a [`FrameFeed`] paced to its frame
//! rate, paces its bytes to the negotiated baud rate (a pty has no line timing, so the pacing is
//! done in software: 10 bits per byte), and injects [`Faults`] on request.
//!
//! A serial BREAK reaches a UART as a NUL byte (default termios), so a received `0x00` resets
//! the device; on a pty, where a BREAK does not travel, [`EmulatorHandle::reset_op`] is the
//! out-of-band equivalent. Hang-up on a pty: the symbolic link given in [`EmulatorConfig::link`]
//! is removed and both ends are closed; after a short "unplugged" time a new pty is opened and
//! the link pointed at it, as udev does with `/dev/serial/by-id/...` when a USB adapter goes and
//! comes back.

pub mod device;
pub mod faults;
pub mod feed;

pub use device::{Delivery, DeviceConfig, DeviceStats, MarkerMode};
pub use faults::Faults;
pub use feed::{FrameFeed, IterFeed, PaddedFeed, PatternFeed, VecFeed};

use device::{After, Device};
use serialport::{SerialPort, TTYPort};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};
use thiserror::Error;

/// Emulator settings: the device, the feed and the line.
pub struct EmulatorConfig {
    pub device: DeviceConfig,
    pub feed: Box<dyn FrameFeed>,
    /// Pace bytes to the negotiated baud rate (off: as fast as the pty goes).
    pub pace_bytes: bool,
    /// A symbolic link kept pointing at the current pty (needed to come back after a hang-up).
    pub link: Option<PathBuf>,
    /// How long the device stays "unplugged" after a hang-up.
    pub unplugged_for: Duration,
}

impl EmulatorConfig {
    pub fn new(feed: Box<dyn FrameFeed>) -> Self {
        EmulatorConfig {
            device: DeviceConfig::default(),
            feed,
            pace_bytes: true,
            link: None,
            unplugged_for: Duration::from_millis(300),
        }
    }
}

#[derive(Debug, Error)]
pub enum EmulatorError {
    #[error("cannot open the serial line or pseudo-terminal: {0}")]
    Pty(#[source] serialport::Error),
    #[error("cannot point link {path:?} at the pty: {source}")]
    Link {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("serial line failed: {0}")]
    Io(#[from] std::io::Error),
    #[error("the emulator thread panicked")]
    Panicked,
}

/// Shared state between the emulator thread and its handle.
struct Shared {
    stop: AtomicBool,
    reset: AtomicBool,
    /// Read commands but answer nothing (a device gone quiet).
    silent: AtomicBool,
    path: Mutex<PathBuf>,
    stats: Mutex<DeviceStats>,
}

/// A running emulator (on its own thread).
pub struct EmulatorHandle {
    shared: Arc<Shared>,
    thread: Option<JoinHandle<Result<(), EmulatorError>>>,
}

/// Namespace of the two ways to run the emulator.
pub struct Emulator;

impl Emulator {
    /// Starts the emulator on a new pty; returns the path a host should open (the link if one
    /// was given, else the pty slave) and the handle.
    pub fn spawn_pty(cfg: EmulatorConfig) -> Result<(PathBuf, EmulatorHandle), EmulatorError> {
        let (master, slave, pty_path) = open_pty(cfg.link.as_ref())?;
        let path = cfg.link.clone().unwrap_or(pty_path);
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            reset: AtomicBool::new(false),
            silent: AtomicBool::new(false),
            path: Mutex::new(path.clone()),
            stats: Mutex::new(DeviceStats::default()),
        });
        let sh = shared.clone();
        let thread = std::thread::Builder::new()
            .name("ndi-emulator".into())
            .spawn(move || {
                run(
                    Endpoint::Pty {
                        master,
                        _slave: slave,
                    },
                    cfg,
                    &sh,
                )
            })?;
        Ok((
            path,
            EmulatorHandle {
                shared,
                thread: Some(thread),
            },
        ))
    }

    /// Opens a real serial port (9600 baud, the power-up rate) and serves it.
    pub fn serve_path(path: &str, cfg: EmulatorConfig) -> Result<(), EmulatorError> {
        let port = serialport::new(path, 9600)
            .timeout(Duration::from_millis(20))
            .open()
            .map_err(EmulatorError::Pty)?;
        Self::serve(port, cfg)
    }

    /// Serves a real serial port on the calling thread until the port fails.
    pub fn serve(port: Box<dyn SerialPort>, cfg: EmulatorConfig) -> Result<(), EmulatorError> {
        let shared = Shared {
            stop: AtomicBool::new(false),
            reset: AtomicBool::new(false),
            silent: AtomicBool::new(false),
            path: Mutex::new(PathBuf::from(port.name().unwrap_or_default())),
            stats: Mutex::new(DeviceStats::default()),
        };
        run(Endpoint::Port(port), cfg, &shared)
    }
}

impl EmulatorHandle {
    /// The out-of-band BREAK for a pty: the device resets as if it had received one.
    pub fn reset_op(&self) -> crate::ndi::tracker::ResetOp {
        let shared = self.shared.clone();
        crate::ndi::tracker::ResetOp::Custom(Arc::new(move |_port: &mut dyn SerialPort| {
            shared.reset.store(true, Ordering::SeqCst);
            Ok(())
        }))
    }

    /// Makes the device stop answering (or answer again).
    pub fn set_silent(&self, on: bool) {
        self.shared.silent.store(on, Ordering::SeqCst);
    }

    /// Path of the current pty (changes after a hang-up unless a link is used).
    pub fn path(&self) -> PathBuf {
        self.shared
            .path
            .lock()
            .map(|p| p.clone())
            .unwrap_or_default()
    }

    pub fn stats(&self) -> DeviceStats {
        self.shared.stats.lock().map(|s| *s).unwrap_or_default()
    }

    /// Stops the emulator and waits for its thread.
    pub fn stop(mut self) -> Result<DeviceStats, EmulatorError> {
        self.shared.stop.store(true, Ordering::SeqCst);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(r)) => r.map(|()| self.stats()),
            Some(Err(_)) => Err(EmulatorError::Panicked),
            None => Ok(self.stats()),
        }
    }
}

impl Drop for EmulatorHandle {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

enum Endpoint {
    /// Our side of a pty; the slave is kept open so the master never sees a hang-up when a
    /// host closes and reopens the device (as ndicapi's probe does).
    Pty {
        master: TTYPort,
        _slave: TTYPort,
    },
    Port(Box<dyn SerialPort>),
}

impl Endpoint {
    fn io(&mut self) -> &mut dyn SerialPort {
        match self {
            Endpoint::Pty { master, .. } => master,
            Endpoint::Port(p) => p.as_mut(),
        }
    }
}

fn open_pty(link: Option<&PathBuf>) -> Result<(TTYPort, TTYPort, PathBuf), EmulatorError> {
    let (mut master, slave) = TTYPort::pair().map_err(EmulatorError::Pty)?;
    master
        .set_timeout(Duration::from_millis(20))
        .map_err(EmulatorError::Pty)?;
    let path = PathBuf::from(slave.name().unwrap_or_default());
    if let Some(link) = link {
        let tmp = link.with_extension("new");
        let _ = std::fs::remove_file(&tmp);
        std::os::unix::fs::symlink(&path, &tmp)
            .and_then(|()| std::fs::rename(&tmp, link))
            .map_err(|source| EmulatorError::Link {
                path: link.clone(),
                source,
            })?;
    }
    Ok((master, slave, path))
}

/// Software pacing of the line: each byte is delivered when its last bit would have arrived.
///
/// A reply goes out in pieces of at most [`PIECE_TIME`] of line time, as a UART hands bytes
/// over while they arrive: a host waiting for the *first* byte of a long reply gets it after
/// one piece, not after the whole reply (ndicapi's probe reads `VER` at 9600 baud with a 0.1 s
/// timeout, and the 130-byte reply takes 135 ms on the wire).
struct Pacer {
    on: bool,
    baud: u32,
    free_at: Instant,
}

/// Longest line time written at once when pacing (4 bytes at 9600 baud, a whole BX reply at
/// 1 228 739 baud).
const PIECE_TIME: f64 = 0.005;

impl Pacer {
    fn send(&mut self, port: &mut dyn SerialPort, bytes: &[u8]) {
        if bytes.is_empty() {
            return;
        }
        if !self.on {
            // A device does not care whether anyone listens: a full pty buffer drops the reply.
            let _ = port.write_all(bytes);
            return;
        }
        let per_byte = 10.0 / f64::from(self.baud.max(1));
        let piece = ((PIECE_TIME / per_byte) as usize).max(1);
        for part in bytes.chunks(piece) {
            let now = Instant::now();
            self.free_at =
                self.free_at.max(now) + Duration::from_secs_f64(part.len() as f64 * per_byte);
            std::thread::sleep(self.free_at.saturating_duration_since(now));
            if port.write_all(part).is_err() {
                return;
            }
        }
    }
}

fn run(mut end: Endpoint, cfg: EmulatorConfig, shared: &Shared) -> Result<(), EmulatorError> {
    let EmulatorConfig {
        device,
        feed,
        pace_bytes,
        link,
        unplugged_for,
    } = cfg;
    let mut dev = Device::new(device, feed);
    let mut pacer = Pacer {
        on: pace_bytes,
        baud: 9600,
        free_at: Instant::now(),
    };
    let mut line: Vec<u8> = Vec::with_capacity(1024);
    let mut buf = [0u8; 512];
    while !shared.stop.load(Ordering::SeqCst) {
        if shared.reset.swap(false, Ordering::SeqCst) {
            line.clear();
            dev.reset();
            pacer.baud = dev.baud();
            pacer.send(end.io(), &dev.out);
        }
        let n = match end.io().read(&mut buf) {
            Ok(0) => continue,
            Ok(n) => n,
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut => continue,
            Err(e)
                if matches!(end, Endpoint::Pty { .. })
                    && e.kind() == std::io::ErrorKind::Interrupted =>
            {
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        if shared.silent.load(Ordering::SeqCst) {
            line.clear();
            continue;
        }
        for &b in &buf[..n] {
            match b {
                0 => {
                    // A BREAK as received by a UART.
                    line.clear();
                    dev.reset();
                    pacer.baud = dev.baud();
                    pacer.send(end.io(), &dev.out);
                }
                b'\r' => {
                    let after = dev.handle(&line);
                    line.clear();
                    pacer.send(end.io(), &dev.out);
                    match after {
                        After::Nothing => {}
                        After::Baud(b) => {
                            pacer.baud = b;
                            if let Endpoint::Port(p) = &mut end {
                                let _ = p.flush();
                                let _ = p.set_baud_rate(b);
                            }
                        }
                        After::Silence(d) => {
                            std::thread::sleep(d);
                            let _ = end.io().clear(serialport::ClearBuffer::Input);
                        }
                        After::HangUp => {
                            if let Endpoint::Pty { .. } = end {
                                // Unplugged: the link goes first, as udev removes a by-id link.
                                // Left in place it would name a freed pty number, which the
                                // next pty opened on this machine (another program's) takes.
                                if let Some(link) = &link {
                                    let _ = std::fs::remove_file(link);
                                }
                                drop(end);
                                std::thread::sleep(unplugged_for);
                                let (master, slave, path) = open_pty(link.as_ref())?;
                                if let Ok(mut p) = shared.path.lock() {
                                    *p = path;
                                }
                                end = Endpoint::Pty {
                                    master,
                                    _slave: slave,
                                };
                                dev.power_cycle();
                                pacer.baud = 9600;
                                break;
                            }
                        }
                    }
                }
                _ if line.len() < 1024 => line.push(b),
                _ => line.clear(),
            }
        }
        if let Ok(mut s) = shared.stats.lock() {
            *s = dev.stats;
        }
    }
    Ok(())
}
