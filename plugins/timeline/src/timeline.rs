//! [`Timeline`]: the frames of a session plus the playhead that walks them, and its marks (the
//! recording's gait events), the one object the app's widgets, keys and renderer talk to.

use crate::playhead::{PlayState, Playhead, PlayheadCommand, Span};
use crate::store::FrameStore;
use std::sync::Arc;

/// A named instant of a session: a gait event such as "Foot Strike" in context "Left".
#[derive(Clone, Debug, PartialEq)]
pub struct Mark {
    /// Seconds, on the frames' clock.
    pub time: f64,
    pub label: String,
    /// "Left", "Right", "General", or empty.
    pub context: String,
}

impl Mark {
    /// "Left Foot Strike", or the label alone without a context.
    pub fn name(&self) -> String {
        if self.context.is_empty() {
            self.label.clone()
        } else {
            format!("{} {}", self.context, self.label)
        }
    }
}

/// A session's frames, their labels and rate, the playhead and the marks.
pub struct Timeline {
    pub store: FrameStore,
    pub playhead: Playhead,
    labels: Arc<[String]>,
    rate_hz: f64,
    /// Frames are still arriving (live capture).
    pub growing: bool,
    /// In time order.
    marks: Vec<Mark>,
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
            marks: Vec::new(),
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

    /// The session's marks, in time order.
    pub fn marks(&self) -> &[Mark] {
        &self.marks
    }

    /// Replaces the marks (sorted here; non-finite times dropped).
    pub fn set_marks(&mut self, mut marks: Vec<Mark>) {
        marks.retain(|m| m.time.is_finite());
        marks.sort_by(|a, b| a.time.total_cmp(&b.time));
        self.marks = marks;
    }

    /// The frame nearest to each mark, in mark order.
    pub fn mark_frames(&self) -> impl Iterator<Item = (usize, &Mark)> {
        self.marks
            .iter()
            .filter_map(|m| Some((self.store.index_at_time(m.time)?, m)))
    }

    pub fn apply(&mut self, command: PlayheadCommand) {
        let span = self.span();
        let current = self.current().unwrap_or(0);
        let command = match command {
            PlayheadCommand::NextMark => self
                .mark_frames()
                .map(|(i, _)| i)
                .find(|&i| i > current)
                .map(PlayheadCommand::Seek),
            PlayheadCommand::PreviousMark => self
                .mark_frames()
                .map(|(i, _)| i)
                .filter(|&i| i < current)
                .last()
                .map(PlayheadCommand::Seek),
            c => Some(c),
        };
        if let Some(c) = command {
            self.playhead.apply(c, span);
        }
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

    #[test]
    fn next_and_previous_mark_seek_to_the_events_around_the_playhead() {
        let labels: Arc<[String]> = vec!["A".to_string()].into();
        let mut t = Timeline::recording(labels, 1, 100.0);
        for i in 0..100 {
            t.store
                .push_frame(i as f64 * 0.01, i, 0, &[Some(Point3::origin())])
                .unwrap();
        }
        let mark = |time: f64, label: &str| Mark {
            time,
            label: label.into(),
            context: "Left".into(),
        };
        // Out of order and with a NaN: sorted, the NaN dropped.
        t.set_marks(vec![
            mark(0.62, "Foot Off"),
            mark(0.204, "Foot Strike"),
            mark(f64::NAN, "broken"),
        ]);
        assert_eq!(t.marks().len(), 2);
        assert_eq!(t.marks()[0].name(), "Left Foot Strike");
        t.apply(PlayheadCommand::Seek(10));
        t.apply(PlayheadCommand::NextMark);
        assert_eq!(t.current(), Some(20));
        t.apply(PlayheadCommand::NextMark);
        assert_eq!(t.current(), Some(62));
        t.apply(PlayheadCommand::NextMark); // none after: stays
        assert_eq!(t.current(), Some(62));
        t.apply(PlayheadCommand::PreviousMark);
        assert_eq!(t.current(), Some(20));
        t.apply(PlayheadCommand::PreviousMark); // none before
        assert_eq!(t.current(), Some(20));
    }
}
