//! The playhead: which frame is shown, and how it moves. A pure state machine changed only by
//! [`PlayheadCommand`]s and by [`Playhead::advance`] (elapsed wall time), so every widget and key
//! binding goes through one place and the behaviour is unit-tested without a UI.
//!
//! Positions are fractional frame indices into the stored frames; `Span` says how many frames
//! exist now, at what nominal rate, and whether more are arriving (a live session).

/// How the playhead moves between updates.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum PlayState {
    /// Stays on one frame.
    Paused,
    /// Moves forward at `speed` × real time.
    Playing,
    /// Sticks to the newest frame ("live").
    Following,
}

/// What happens when playback reaches the end of the data or of the selection.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum LoopMode {
    Off,
    /// Loop inside the selected range.
    Selection,
    /// Loop over every frame.
    All,
}

/// The frames the playhead can reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Span {
    /// Number of frames stored.
    pub len: usize,
    /// Nominal frame rate (Hz), converts elapsed time into frames.
    pub rate_hz: f64,
    /// Frames are still arriving (live capture): playing into the head switches to following.
    pub growing: bool,
}

/// A request to change the playhead, from a widget, a key or a script.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlayheadCommand {
    Play,
    Pause,
    TogglePlayPause,
    /// Go live: follow the newest frame.
    Follow,
    StepForward,
    StepBack,
    Home,
    End,
    /// Show this frame (clamped to the data) and pause.
    Seek(usize),
    /// Playback speed multiplier, clamped to [`MIN_SPEED`, `MAX_SPEED`].
    SetSpeed(f64),
    /// Next speed up the ¼, ½, 1, 2, 4 ladder.
    Faster,
    /// Next speed down the ladder.
    Slower,
    /// Selected range of frames (inclusive), or none.
    SetSelection(Option<(usize, usize)>),
    SetLoopMode(LoopMode),
    /// Show the next mark (gait event) after the frame on screen, and pause.
    NextMark,
    /// Show the mark before the frame on screen, and pause.
    PreviousMark,
}

pub const MIN_SPEED: f64 = 0.25;
pub const MAX_SPEED: f64 = 4.0;
const SPEED_LADDER: [f64; 5] = [0.25, 0.5, 1.0, 2.0, 4.0];

/// The playhead state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Playhead {
    state: PlayState,
    loop_mode: LoopMode,
    selection: Option<(usize, usize)>,
    speed: f64,
    position: f64,
}

impl Default for Playhead {
    fn default() -> Self {
        Playhead::new(PlayState::Paused)
    }
}

impl Playhead {
    pub fn new(state: PlayState) -> Self {
        Playhead {
            state,
            loop_mode: LoopMode::Off,
            selection: None,
            speed: 1.0,
            position: 0.0,
        }
    }

    pub fn state(&self) -> PlayState {
        self.state
    }
    pub fn speed(&self) -> f64 {
        self.speed
    }
    pub fn loop_mode(&self) -> LoopMode {
        self.loop_mode
    }
    pub fn selection(&self) -> Option<(usize, usize)> {
        self.selection
    }

    /// The frame to show, `None` while no frame exists.
    pub fn frame(&self, span: Span) -> Option<usize> {
        let last = span.len.checked_sub(1)?;
        if self.state == PlayState::Following {
            return Some(last);
        }
        Some((self.position.max(0.0) as usize).min(last))
    }

    /// Applies one command.
    pub fn apply(&mut self, command: PlayheadCommand, span: Span) {
        let last = span.len.saturating_sub(1) as f64;
        let current = self.frame(span).unwrap_or(0) as f64;
        match command {
            PlayheadCommand::Play => self.play(span),
            PlayheadCommand::Pause => self.pause_at(current),
            PlayheadCommand::TogglePlayPause => match self.state {
                PlayState::Paused => self.play(span),
                PlayState::Playing | PlayState::Following => self.pause_at(current),
            },
            PlayheadCommand::Follow => self.state = PlayState::Following,
            PlayheadCommand::StepForward => self.pause_at((current + 1.0).min(last)),
            PlayheadCommand::StepBack => self.pause_at((current - 1.0).max(0.0)),
            PlayheadCommand::Home => self.pause_at(0.0),
            PlayheadCommand::End => self.pause_at(last),
            PlayheadCommand::Seek(i) => self.pause_at((i as f64).min(last)),
            PlayheadCommand::SetSpeed(s) => {
                if s.is_finite() {
                    self.speed = s.clamp(MIN_SPEED, MAX_SPEED);
                }
            }
            PlayheadCommand::Faster => {
                self.speed = SPEED_LADDER
                    .iter()
                    .copied()
                    .find(|&s| s > self.speed)
                    .unwrap_or(MAX_SPEED)
            }
            PlayheadCommand::Slower => {
                self.speed = SPEED_LADDER
                    .iter()
                    .rev()
                    .copied()
                    .find(|&s| s < self.speed)
                    .unwrap_or(MIN_SPEED)
            }
            PlayheadCommand::SetSelection(sel) => {
                self.selection = sel.map(|(a, b)| (a.min(b), a.max(b)));
                if self.selection.is_none() && self.loop_mode == LoopMode::Selection {
                    self.loop_mode = LoopMode::Off;
                }
            }
            PlayheadCommand::SetLoopMode(mode) => self.loop_mode = mode,
            // Marks belong to the [`crate::Timeline`], which turns these into seeks.
            PlayheadCommand::NextMark | PlayheadCommand::PreviousMark => {}
        }
    }

    /// Moves the playhead by `dt` seconds of wall time.
    pub fn advance(&mut self, dt: f64, span: Span) {
        if self.state != PlayState::Playing || span.len == 0 || !dt.is_finite() || dt <= 0.0 {
            return;
        }
        let last = (span.len - 1) as f64;
        let (lo, hi) = self.loop_range(span);
        self.position += dt * self.speed * span.rate_hz;
        if self.position > hi {
            if self.loop_mode != LoopMode::Off && hi > lo {
                let width = hi - lo + 1.0;
                self.position = lo + (self.position - lo) % width;
            } else if span.growing && hi >= last {
                self.state = PlayState::Following;
                self.position = last;
            } else {
                self.pause_at(hi);
            }
        }
    }

    /// Frames (as positions) that playback stays within.
    fn loop_range(&self, span: Span) -> (f64, f64) {
        let last = span.len.saturating_sub(1);
        match (self.loop_mode, self.selection) {
            (LoopMode::Selection, Some((a, b))) => (a.min(last) as f64, b.min(last) as f64),
            _ => (0.0, last as f64),
        }
    }

    fn play(&mut self, span: Span) {
        let current = self.frame(span).unwrap_or(0) as f64;
        let (lo, hi) = self.loop_range(span);
        // Playing from the end (or outside the loop) starts over, like any media player.
        self.position = if current >= hi || (self.loop_mode == LoopMode::Selection && current < lo)
        {
            lo
        } else {
            current
        };
        self.state = PlayState::Playing;
    }

    fn pause_at(&mut self, position: f64) {
        self.position = position;
        self.state = PlayState::Paused;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const REC: Span = Span {
        len: 1000,
        rate_hz: 100.0,
        growing: false,
    };

    fn send(p: &mut Playhead, span: Span, cmds: &[PlayheadCommand]) {
        for &c in cmds {
            p.apply(c, span);
        }
    }

    #[test]
    fn empty_data_has_no_frame() {
        let mut p = Playhead::new(PlayState::Following);
        let empty = Span {
            len: 0,
            rate_hz: 600.0,
            growing: true,
        };
        assert_eq!(p.frame(empty), None);
        send(
            &mut p,
            empty,
            &[PlayheadCommand::StepForward, PlayheadCommand::Play],
        );
        p.advance(1.0, empty);
        assert_eq!(p.frame(empty), None);
    }

    #[test]
    fn playing_advances_at_rate_times_speed() {
        let mut p = Playhead::default();
        send(&mut p, REC, &[PlayheadCommand::Play]);
        p.advance(0.5, REC);
        assert_eq!(p.frame(REC), Some(50));
        send(&mut p, REC, &[PlayheadCommand::Faster]);
        assert_eq!(p.speed(), 2.0);
        p.advance(0.5, REC);
        assert_eq!(p.frame(REC), Some(150));
    }

    #[test]
    fn speed_ladder_is_clamped_to_quarter_and_four() {
        let mut p = Playhead::default();
        for _ in 0..10 {
            p.apply(PlayheadCommand::Slower, REC);
        }
        assert_eq!(p.speed(), MIN_SPEED);
        for _ in 0..10 {
            p.apply(PlayheadCommand::Faster, REC);
        }
        assert_eq!(p.speed(), MAX_SPEED);
        p.apply(PlayheadCommand::SetSpeed(100.0), REC);
        assert_eq!(p.speed(), MAX_SPEED);
        p.apply(PlayheadCommand::SetSpeed(f64::NAN), REC);
        assert_eq!(p.speed(), MAX_SPEED);
    }

    #[test]
    fn steps_and_jumps_pause_and_clamp() {
        let mut p = Playhead::new(PlayState::Playing);
        send(
            &mut p,
            REC,
            &[
                PlayheadCommand::Seek(10),
                PlayheadCommand::StepBack,
                PlayheadCommand::StepBack,
            ],
        );
        assert_eq!(p.frame(REC), Some(8));
        assert_eq!(p.state(), PlayState::Paused);
        send(
            &mut p,
            REC,
            &[PlayheadCommand::Home, PlayheadCommand::StepBack],
        );
        assert_eq!(p.frame(REC), Some(0));
        send(
            &mut p,
            REC,
            &[PlayheadCommand::End, PlayheadCommand::StepForward],
        );
        assert_eq!(p.frame(REC), Some(999));
        send(&mut p, REC, &[PlayheadCommand::Seek(5_000_000)]);
        assert_eq!(p.frame(REC), Some(999));
    }

    #[test]
    fn recording_stops_at_the_end_and_play_restarts() {
        let mut p = Playhead::default();
        send(
            &mut p,
            REC,
            &[PlayheadCommand::Seek(990), PlayheadCommand::Play],
        );
        p.advance(1.0, REC);
        assert_eq!((p.frame(REC), p.state()), (Some(999), PlayState::Paused));
        p.apply(PlayheadCommand::Play, REC);
        assert_eq!(p.frame(REC), Some(0));
    }

    #[test]
    fn loop_all_wraps() {
        let mut p = Playhead::default();
        send(
            &mut p,
            REC,
            &[
                PlayheadCommand::SetLoopMode(LoopMode::All),
                PlayheadCommand::Seek(990),
                PlayheadCommand::Play,
            ],
        );
        p.advance(0.2, REC); // 20 frames: 990 + 20 = 1010 → wraps to 10
        assert_eq!((p.frame(REC), p.state()), (Some(10), PlayState::Playing));
    }

    #[test]
    fn loop_selection_stays_inside_and_play_jumps_in() {
        let mut p = Playhead::default();
        send(
            &mut p,
            REC,
            &[
                PlayheadCommand::SetSelection(Some((300, 100))),
                PlayheadCommand::SetLoopMode(LoopMode::Selection),
                PlayheadCommand::Seek(50),
                PlayheadCommand::Play,
            ],
        );
        assert_eq!(p.frame(REC), Some(100));
        for _ in 0..100 {
            p.advance(0.137, REC);
            let f = p.frame(REC).unwrap_or(0);
            assert!((100..=300).contains(&f), "frame {f} left the selection");
        }
        p.apply(PlayheadCommand::SetSelection(None), REC);
        assert_eq!(p.loop_mode(), LoopMode::Off);
    }

    #[test]
    fn live_pause_buffer_then_catch_up_to_following() {
        let mut span = Span {
            len: 600,
            rate_hz: 600.0,
            growing: true,
        };
        let mut p = Playhead::new(PlayState::Following);
        assert_eq!(p.frame(span), Some(599));
        p.apply(PlayheadCommand::TogglePlayPause, span);
        assert_eq!((p.frame(span), p.state()), (Some(599), PlayState::Paused));
        span.len = 1200; // capture goes on while paused
        assert_eq!(p.frame(span), Some(599));
        send(
            &mut p,
            span,
            &[
                PlayheadCommand::Seek(100),
                PlayheadCommand::SetSpeed(4.0),
                PlayheadCommand::Play,
            ],
        );
        p.advance(0.1, span);
        assert_eq!(p.frame(span), Some(340));
        p.advance(1.0, span); // 2400 frames later: past the head
        assert_eq!(p.state(), PlayState::Following);
        span.len = 1300;
        assert_eq!(p.frame(span), Some(1299));
    }

    #[test]
    fn follow_command_goes_live() {
        let span = Span {
            len: 50,
            rate_hz: 600.0,
            growing: true,
        };
        let mut p = Playhead::default();
        send(
            &mut p,
            span,
            &[PlayheadCommand::Seek(3), PlayheadCommand::Follow],
        );
        assert_eq!(p.frame(span), Some(49));
    }
}
