//! The emulated tracker's command handling: CAPI state machine, frame clock and fault
//! injection. It turns one command line into the bytes to send back; the line itself (pacing,
//! pty, hang-up) is handled by the caller.

use super::faults::{Faults, due};
use super::feed::FrameFeed;
use crate::MarkerFrame;
use crate::ndi::bx::{
    self, HANDLE_MISSING, HANDLE_VALID, HandleData, Marker, TrackingData, Transform,
};
use crate::ndi::command::{CommandError, parse_command};
use crate::ndi::decoder::{BINARY_START, push_binary_reply};
use crate::ndi::reply::{push_ascii_reply, push_error_reply};
use crate::ndi::tx;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::time::{Duration, Instant};

/// How tracked markers appear in replies.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MarkerMode {
    /// Markers of an active tool on handle 1 (BX option 0x0008): identity kept by index,
    /// missing ones sent as `BAD_FLOAT`.
    Tool,
    /// Passive strays (option 0x1000): only visible markers, in no guaranteed order.
    Stray,
}

/// Which frame a data request returns.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Delivery {
    /// The newest frame; if it was already sent, wait for the next one (a real tracker).
    Latest,
    /// The oldest frame not yet sent, from a queue of this many (older ones are lost).
    Buffered(usize),
    /// Every request gets the next frame at once: the frame clock is the host's polling.
    FreeRun,
}

/// Device behaviour.
#[derive(Clone, Debug)]
pub struct DeviceConfig {
    pub markers: MarkerMode,
    pub delivery: Delivery,
    /// Highest baud rate that works; a `COMM` above it garbles the line until a reset.
    pub max_baud: u32,
    /// Whether `BX` is understood (if not, it answers `ERROR01` and hosts must use `TX`).
    pub bx_supported: bool,
    pub faults: Faults,
    /// Frame number of the first frame.
    pub first_frame: u32,
    pub seed: u64,
}

impl Default for DeviceConfig {
    fn default() -> Self {
        DeviceConfig {
            markers: MarkerMode::Tool,
            delivery: Delivery::Latest,
            max_baud: 1_228_739,
            bx_supported: true,
            faults: Faults::default(),
            first_frame: 0,
            seed: 1,
        }
    }
}

/// What the line must do after sending [`Device::out`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum After {
    Nothing,
    /// Switch the line to this baud rate.
    Baud(u32),
    /// Stay silent for this long (fault).
    Silence(Duration),
    /// Close the line (fault).
    HangUp,
}

/// Counters of what the device did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct DeviceStats {
    pub commands: u64,
    pub data_replies: u64,
    /// Frames produced by the frame clock.
    pub frames: u64,
    /// Frames never sent because the host asked too late (or a gap fault).
    pub frames_skipped: u64,
    pub resets: u64,
    pub faults: u64,
    /// Whether the device is tracking (between `TSTART` and `TSTOP`).
    pub tracking: bool,
}

/// Baud rates of the `COMM` digit table.
pub fn comm_baud(digit: u8) -> Option<u32> {
    Some(match digit {
        b'0' => 9600,
        b'1' => 14_400,
        b'2' => 19_200,
        b'3' => 38_400,
        b'4' => 57_600,
        b'5' => 115_200,
        b'6' => 921_600,
        b'7' => 1_228_739,
        b'A' => 230_400,
        _ => return None,
    })
}

/// Which per-reply faults are due for the reply being built.
#[derive(Clone, Copy)]
struct Due {
    swap: bool,
    ghost: bool,
    shuffle: bool,
}

/// The emulated tracker.
pub struct Device {
    cfg: DeviceConfig,
    feed: Box<dyn FrameFeed>,
    labels_line: String,
    initialised: bool,
    enabled: bool,
    tracking: bool,
    garbled: bool,
    baud: u32,
    t0: Instant,
    /// Frames produced so far by the clock (device frame number = first_frame + produced).
    produced: u64,
    last_sent: Option<u64>,
    latest: Option<(u64, MarkerFrame)>,
    queue: VecDeque<(u64, MarkerFrame)>,
    data: TrackingData,
    body: Vec<u8>,
    /// Feed frame until which each marker is hidden by a `drop` fault.
    hidden_until: Vec<u64>,
    next_drop: usize,
    rng: ChaCha8Rng,
    pub out: Vec<u8>,
    pub stats: DeviceStats,
}

impl Device {
    pub fn new(cfg: DeviceConfig, feed: Box<dyn FrameFeed>) -> Self {
        let labels_line = feed.labels().join(",");
        let n = feed.labels().len();
        let rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        Device {
            cfg,
            feed,
            labels_line,
            initialised: false,
            enabled: false,
            tracking: false,
            garbled: false,
            baud: 9600,
            t0: Instant::now(),
            produced: 0,
            last_sent: None,
            latest: None,
            queue: VecDeque::new(),
            data: TrackingData::with_capacity(2, n + 2),
            body: Vec::with_capacity(64 + 12 * (n + 2)),
            hidden_until: vec![0; n],
            next_drop: 0,
            rng,
            out: Vec::with_capacity(256 + 21 * (n + 2)),
            stats: DeviceStats::default(),
        }
    }

    /// Current baud rate of the device's side of the line.
    pub fn baud(&self) -> u32 {
        self.baud
    }

    /// Whether the line is garbled (a `COMM` above the highest working rate).
    pub fn garbled(&self) -> bool {
        self.garbled
    }

    /// A serial BREAK: back to power-up settings; `RESET` is sent at 9600 baud.
    pub fn reset(&mut self) {
        self.initialised = false;
        self.enabled = false;
        self.tracking = false;
        self.stats.tracking = false;
        self.garbled = false;
        self.baud = 9600;
        self.stats.resets += 1;
        self.out.clear();
        push_ascii_reply(&mut self.out, b"RESET");
    }

    /// Power lost and back (after a hang-up): power-up settings, nothing sent.
    pub fn power_cycle(&mut self) {
        self.reset();
        self.out.clear();
    }

    /// Handles one command line (without `<CR>`); the reply is left in [`Device::out`].
    pub fn handle(&mut self, line: &[u8]) -> After {
        self.out.clear();
        self.stats.commands += 1;
        if self.garbled {
            // Host and device disagree on the baud rate: the host sees noise.
            for _ in 0..line.len().max(4) {
                let b = self.rng.random::<u8>() | 0x80;
                self.out.push(b);
            }
            return After::Nothing;
        }
        let cmd = match parse_command(line) {
            Ok(c) => c,
            Err(
                e @ (CommandError::BadCrc { .. } | CommandError::NotText | CommandError::Empty),
            ) => {
                push_error_reply(&mut self.out, e.code());
                return After::Nothing;
            }
        };
        let name = cmd.name.to_ascii_uppercase();
        let args = cmd.args;
        match name.as_str() {
            "INIT" => {
                self.initialised = true;
                self.okay()
            }
            "COMM" => self.comm(args),
            "VER" => {
                let text = format!(
                    "bipmirror CAPI emulator\nModel: virtual Polaris\nSerial Number: BIPEMU01\nFreeze Tag: 009.000\nFrame Frequency: {:.3}\nLabels: {}",
                    self.feed.rate_hz(),
                    self.labels_line
                );
                push_ascii_reply(&mut self.out, text.as_bytes());
                After::Nothing
            }
            "PHSR" => {
                let want = crate::ndi::crc::parse_hex(args.as_bytes()).unwrap_or(0);
                let listed = match want {
                    0 => true,
                    2 => !self.initialised,
                    3 => !self.enabled,
                    4 => self.enabled,
                    _ => false,
                };
                let text = if listed {
                    format!("0101{:03X}", self.port_status() & 0xFFF)
                } else {
                    "00".into()
                };
                push_ascii_reply(&mut self.out, text.as_bytes());
                After::Nothing
            }
            "PINIT" | "PENA" | "PHF" | "PVWR" | "BEEP" | "PDIS" => {
                if !args.starts_with("01") && matches!(name.as_str(), "PINIT" | "PENA") {
                    push_error_reply(&mut self.out, 0x2B);
                    return After::Nothing;
                }
                if name == "PENA" {
                    self.enabled = true;
                }
                self.okay()
            }
            "PHRQ" => {
                push_ascii_reply(&mut self.out, b"01");
                After::Nothing
            }
            "GETINFO" => {
                push_error_reply(&mut self.out, 0x01);
                After::Nothing
            }
            "TSTART" if !self.initialised => {
                push_error_reply(&mut self.out, 0x10);
                After::Nothing
            }
            "TSTART" => {
                if !self.tracking {
                    self.tracking = true;
                    self.stats.tracking = true;
                    self.restart_clock();
                }
                self.okay()
            }
            "TSTOP" => {
                self.tracking = false;
                self.stats.tracking = false;
                self.okay()
            }
            "BX" | "TX" => self.data_reply(&name, args),
            _ => {
                push_error_reply(&mut self.out, 0x01);
                After::Nothing
            }
        }
    }

    fn okay(&mut self) -> After {
        push_ascii_reply(&mut self.out, b"OKAY");
        After::Nothing
    }

    fn port_status(&self) -> u32 {
        0x01 | if self.initialised { 0x10 } else { 0 } | if self.enabled { 0x20 } else { 0 }
    }

    fn comm(&mut self, args: &str) -> After {
        let a = args.as_bytes();
        let Some(baud) = a.first().and_then(|&d| comm_baud(d.to_ascii_uppercase())) else {
            push_error_reply(&mut self.out, 0x23);
            return After::Nothing;
        };
        if a.len() != 5 || a[1..] != *b"0000" {
            // Only 8N1 without handshake is emulated.
            push_error_reply(&mut self.out, 0x06);
            return After::Nothing;
        }
        push_ascii_reply(&mut self.out, b"OKAY");
        self.baud = baud;
        self.garbled = baud > self.cfg.max_baud;
        After::Baud(baud)
    }

    fn restart_clock(&mut self) {
        self.t0 = Instant::now() - Duration::from_secs_f64(self.produced as f64 / self.rate());
        self.latest = None;
        self.queue.clear();
    }

    fn rate(&self) -> f64 {
        let r = self.feed.rate_hz();
        if r.is_finite() && r > 0.0 { r } else { 60.0 }
    }

    /// Runs the frame clock up to `now`.
    fn produce_until(&mut self, now: Instant) {
        let due = ((now - self.t0).as_secs_f64() * self.rate()) as u64 + 1;
        while self.produced < due {
            self.produce_one();
        }
    }

    fn produce_one(&mut self) {
        let labels = self.feed.labels();
        let frame = self
            .feed
            .next_frame()
            .unwrap_or_else(|| MarkerFrame::empty(labels, 0.0, 0));
        let k = self.produced;
        self.produced += 1;
        self.stats.frames += 1;
        if due(self.cfg.faults.gap, self.produced) {
            self.stats.frames_skipped += 1;
            self.stats.faults += 1;
            return;
        }
        match self.cfg.delivery {
            Delivery::Buffered(cap) => {
                if self.queue.len() >= cap.max(1) {
                    self.queue.pop_front();
                    self.stats.frames_skipped += 1;
                }
                self.queue.push_back((k, frame));
            }
            _ => {
                if let Some((old, _)) = &self.latest
                    && self.last_sent != Some(*old)
                {
                    self.stats.frames_skipped += 1;
                }
                self.latest = Some((k, frame));
            }
        }
    }

    /// The frame a data request returns, waiting for the frame clock when needed.
    fn frame_for_reply(&mut self) -> (u64, MarkerFrame) {
        let period = Duration::from_secs_f64(1.0 / self.rate());
        loop {
            match self.cfg.delivery {
                Delivery::FreeRun => {
                    self.produce_one();
                    if let Some(f) = self.latest.take() {
                        return f;
                    }
                    continue;
                }
                Delivery::Buffered(_) => {
                    self.produce_until(Instant::now());
                    if let Some(f) = self.queue.pop_front() {
                        return f;
                    }
                }
                Delivery::Latest => {
                    self.produce_until(Instant::now());
                    if let Some((k, f)) = &self.latest
                        && self.last_sent != Some(*k)
                    {
                        return (*k, f.clone());
                    }
                }
            }
            let next_due = self.t0 + period.mul_f64(self.produced as f64);
            std::thread::sleep(next_due.saturating_duration_since(Instant::now()));
        }
    }

    fn data_reply(&mut self, name: &str, args: &str) -> After {
        if !self.tracking {
            push_error_reply(&mut self.out, 0x0C);
            return After::Nothing;
        }
        let binary = name == "BX";
        let options = crate::ndi::crc::parse_hex(args.as_bytes()).map(|o| o as u16);
        let supported = if binary { bx::SUPPORTED } else { tx::SUPPORTED };
        let Some(options) = options.filter(|o| o & !supported == 0) else {
            push_error_reply(&mut self.out, 0x23);
            return After::Nothing;
        };
        if binary && !self.cfg.bx_supported {
            push_error_reply(&mut self.out, 0x01);
            return After::Nothing;
        }
        self.stats.data_replies += 1;
        let n = self.stats.data_replies;
        let f = self.cfg.faults.clone();
        if due(f.error, n) {
            self.stats.faults += 1;
            push_error_reply(&mut self.out, 0x0D);
            return After::Nothing;
        }
        let (k, frame) = self.frame_for_reply();
        self.last_sent = Some(k);
        let frame_no = self.cfg.first_frame.wrapping_add(k as u32);
        if due(f.drop, n) {
            self.drop_marker(&frame, k, f.drop_for);
        }
        let due_now = Due {
            swap: due(f.swap, n),
            ghost: due(f.ghost, n),
            shuffle: due(f.shuffle, n),
        };
        self.fill_data(&frame, k, frame_no, due_now);
        if due(f.garbage, n) {
            self.stats.faults += 1;
            let len = self.rng.random_range(3..40);
            for i in 0..len {
                let b = if i == len / 2 {
                    BINARY_START[0]
                } else if i == len / 2 + 1 {
                    BINARY_START[1]
                } else {
                    self.rng.random()
                };
                self.out.push(b);
            }
        }
        let start = self.out.len();
        self.body.clear();
        if binary {
            self.data.encode_bx(options, &mut self.body);
            push_binary_reply(&mut self.out, &self.body);
        } else {
            self.data.encode_tx(options, &mut self.body);
            push_ascii_reply(&mut self.out, &self.body);
        }
        if due(f.bad_crc, n) {
            self.stats.faults += 1;
            let body_len = self.out.len() - start - 8;
            let at = start + 6 + self.rng.random_range(0..body_len.max(1));
            self.out[at] ^= 1 << self.rng.random_range(0..7);
        }
        if due(f.cut, n) {
            self.stats.faults += 1;
            let len = self.out.len() - start;
            let keep = self.rng.random_range(1..len);
            self.out.truncate(start + keep);
        }
        if due(f.hangup, n) && n / u64::from(f.hangup.max(1)) == 1 {
            self.stats.faults += 1;
            return After::HangUp;
        }
        if due(f.silence, n) {
            self.stats.faults += 1;
            return After::Silence(f.silence_for);
        }
        After::Nothing
    }

    /// Hides the next marker in turn (by label index) visible in feed frame `k`, for frames
    /// `k..k + frames`: deterministic, so a test knows which marker is hidden when.
    fn drop_marker(&mut self, frame: &MarkerFrame, k: u64, frames: u32) {
        let n = frame.markers.len().min(self.hidden_until.len());
        for step in 0..n {
            let i = (self.next_drop + step) % n;
            if frame.markers[i].is_some() && self.hidden_until[i] <= k {
                self.hidden_until[i] = k + u64::from(frames);
                self.next_drop = i + 1;
                self.stats.faults += 1;
                return;
            }
        }
    }

    /// Converts feed frame `k` (m, model axes) into device data (mm) on handle 1.
    fn fill_data(&mut self, frame: &MarkerFrame, k: u64, frame_no: u32, due: Due) {
        let Due {
            swap,
            ghost,
            shuffle,
        } = due;
        let port_status = self.port_status();
        let d = &mut self.data;
        d.clear();
        let to_mm = |p: &nalgebra::Point3<f64>| {
            [
                (p.x * 1000.0) as f32,
                (p.y * 1000.0) as f32,
                (p.z * 1000.0) as f32,
            ]
        };
        let hidden = &self.hidden_until;
        let markers = frame.markers.iter().enumerate().map(|(i, m)| Marker {
            pos: m
                .as_ref()
                .filter(|_| hidden.get(i).is_none_or(|&until| until <= k))
                .map(to_mm),
            out_of_volume: false,
        });
        match self.cfg.markers {
            MarkerMode::Tool => d.tool_markers.extend(markers),
            MarkerMode::Stray => d.strays.extend(markers.filter(|m| m.pos.is_some())),
        }
        let list = match self.cfg.markers {
            MarkerMode::Tool => &mut d.tool_markers,
            MarkerMode::Stray => &mut d.strays,
        };
        if swap && list.len() >= 2 {
            let i = self.rng.random_range(0..list.len() - 1);
            list.swap(i, i + 1);
            self.stats.faults += 1;
        }
        if shuffle && list.len() >= 2 {
            // Fisher-Yates, in place.
            for i in (1..list.len()).rev() {
                list.swap(i, self.rng.random_range(0..=i));
            }
            self.stats.faults += 1;
        }
        let (mut c, mut count) = ([0f64; 3], 0usize);
        for p in d.tool_markers.iter().chain(&d.strays).filter_map(|m| m.pos) {
            (0..3).for_each(|i| c[i] += f64::from(p[i]));
            count += 1;
        }
        let centroid = (count > 0).then(|| c.map(|v| (v / count as f64) as f32));
        if ghost {
            let g = [
                self.rng.random_range(-1000.0..1000.0),
                self.rng.random_range(0.0..2000.0),
                self.rng.random_range(-1000.0..1000.0),
            ];
            d.strays.push(Marker {
                pos: Some(g),
                out_of_volume: false,
            });
            self.stats.faults += 1;
        }
        let tool = self.cfg.markers == MarkerMode::Tool;
        let transform = centroid.filter(|_| tool).map(|t| Transform {
            q: [1.0, 0.0, 0.0, 0.0],
            t,
            error: 0.0,
        });
        d.handles.push(HandleData {
            handle: 1,
            status: if transform.is_some() {
                HANDLE_VALID
            } else {
                HANDLE_MISSING
            },
            transform,
            port_status,
            frame: Some(frame_no),
            markers: 0..d.tool_markers.len(),
        });
        d.system_status = 0;
    }
}
