//! [`Timeline`]: the frames of a session plus the playhead that walks them, the one object the
//! app's widgets, keys and renderer talk to.

use crate::playhead::{PlayState, Playhead, PlayheadCommand, Span};
use crate::store::FrameStore;
use std::sync::Arc;

/// A session's frames, their labels and rate, and the playhead.
pub struct Timeline {
    pub store: FrameStore,
    pub playhead: Playhead,
    labels: Arc<[String]>,
    rate_hz: f64,
    /// Frames are still arriving (live capture).
    pub growing: bool,
}

impl Timeline {
    /// An empty live timeline: follows the newest frame.
    pub fn live(labels: Arc<[String]>, n_q: usize, rate_hz: f64) -> Self {
        Timeline {
            store: FrameStore::new(labels.len(), n_q),
            playhead: Playhead::new(PlayState::Following),
            labels,
            rate_hz,
            growing: true,
        }
    }

    /// An empty timeline for a recording: paused on the first frame.
    pub fn recording(labels: Arc<[String]>, n_q: usize, rate_hz: f64) -> Self {
        Timeline {
            growing: false,
            playhead: Playhead::new(PlayState::Paused),
            ..Timeline::live(labels, n_q, rate_hz)
        }
    }

    pub fn labels(&self) -> &Arc<[String]> {
        &self.labels
    }
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    pub fn span(&self) -> Span {
        Span {
            len: self.store.len(),
            rate_hz: self.rate_hz,
            growing: self.growing,
        }
    }

    pub fn apply(&mut self, command: PlayheadCommand) {
        let span = self.span();
        self.playhead.apply(command, span);
    }

    pub fn advance(&mut self, dt: f64) {
        let span = self.span();
        self.playhead.advance(dt, span);
    }

    /// The frame on screen, if any.
    pub fn current(&self) -> Option<usize> {
        self.playhead.frame(self.span())
    }

    /// The frame on screen that has a posture: the playhead frame, or the newest solved one
    /// before it while solving is still behind.
    pub fn current_solved(&self) -> Option<usize> {
        let i = self.current()?;
        let solved = self.store.solved();
        (solved > 0).then(|| i.min(solved - 1))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn solved_frame_lags_behind_while_solving() {
        let labels: Arc<[String]> = vec!["A".to_string()].into();
        let mut t = Timeline::recording(labels, 2, 100.0);
        for i in 0..10 {
            t.store
                .push_frame(i as f64 * 0.01, i, 0, &[Some(Point3::origin())])
                .unwrap();
        }
        assert_eq!(t.current_solved(), None);
        t.store
            .push_posture(&[0.0, 0.0], Default::default())
            .unwrap();
        t.apply(PlayheadCommand::Seek(8));
        assert_eq!((t.current(), t.current_solved()), (Some(8), Some(0)));
    }
}
