//! Occlusion patterns of the synthetic subject and their expansion into hidden frame intervals.
//!
//! A pattern names markers by label; [`OcclusionPlan`] turns it once into, for each marker, a
//! short list of half-open frame intervals during which it is hidden. Random gaps are drawn
//! from their own seeded stream, so a plan is a pure function of (pattern, seed, rate, length).

use super::SyntheticError;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Which markers are hidden, and when.
#[derive(Clone, Debug, Default, PartialEq)]
pub enum Occlusion {
    /// Every marker visible in every frame.
    #[default]
    None,
    /// These markers are never seen.
    Hidden(Vec<String>),
    /// Each marker is hidden during its time window.
    Windows(Vec<OcclusionWindow>),
    /// Every marker drops out at random: gap starts form a Poisson process of `gaps_per_s`
    /// per marker, each gap lasting a uniform time in [`min_s`, `max_s`].
    RandomGaps {
        gaps_per_s: f64,
        min_s: f64,
        max_s: f64,
    },
    /// The union of several patterns.
    All(Vec<Occlusion>),
}

/// A marker hidden from `start_s` (inclusive) to `end_s` (exclusive), in stream time.
#[derive(Clone, Debug, PartialEq)]
pub struct OcclusionWindow {
    pub label: String,
    pub start_s: f64,
    pub end_s: f64,
}

impl OcclusionWindow {
    pub fn new(label: impl Into<String>, start_s: f64, end_s: f64) -> Self {
        OcclusionWindow {
            label: label.into(),
            start_s,
            end_s,
        }
    }
}

/// Stream of the random generator reserved for drawing gaps (frame noise uses stream = frame).
const GAP_STREAM: u64 = u64::MAX;

/// Hidden intervals `[start, end)` in frame numbers, per marker.
#[derive(Clone, Debug, Default)]
pub struct OcclusionPlan {
    hidden: Vec<Vec<(u64, u64)>>,
}

impl OcclusionPlan {
    /// Expands `pattern` for markers `labels`, sampled at `rate_hz`, over `n_frames` frames.
    pub fn new(
        pattern: &Occlusion,
        labels: &[String],
        rate_hz: f64,
        n_frames: u64,
        seed: u64,
    ) -> Result<OcclusionPlan, SyntheticError> {
        let mut plan = OcclusionPlan {
            hidden: vec![Vec::new(); labels.len()],
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        rng.set_stream(GAP_STREAM);
        plan.add(pattern, labels, rate_hz, n_frames, &mut rng)?;
        Ok(plan)
    }

    fn add(
        &mut self,
        pattern: &Occlusion,
        labels: &[String],
        rate_hz: f64,
        n_frames: u64,
        rng: &mut ChaCha8Rng,
    ) -> Result<(), SyntheticError> {
        let index = |label: &str| {
            labels
                .iter()
                .position(|l| l == label)
                .ok_or_else(|| SyntheticError::UnknownMarker {
                    label: label.to_string(),
                })
        };
        let frame_at = |t: f64| (t * rate_hz).ceil().max(0.0) as u64;
        match pattern {
            Occlusion::None => {}
            Occlusion::Hidden(names) => {
                for name in names {
                    self.hidden[index(name)?].push((0, u64::MAX));
                }
            }
            Occlusion::Windows(windows) => {
                for w in windows {
                    if !(w.start_s.is_finite() && w.end_s.is_finite() && w.start_s < w.end_s) {
                        return Err(SyntheticError::BadWindow {
                            label: w.label.clone(),
                            start_s: w.start_s,
                            end_s: w.end_s,
                        });
                    }
                    self.hidden[index(&w.label)?].push((frame_at(w.start_s), frame_at(w.end_s)));
                }
            }
            &Occlusion::RandomGaps {
                gaps_per_s,
                min_s,
                max_s,
            } => {
                check_positive("occlusion.gaps_per_s", gaps_per_s)?;
                check_positive("occlusion.min_s", min_s)?;
                if !(max_s.is_finite() && max_s >= min_s) {
                    return Err(SyntheticError::InvalidParameter {
                        field: "occlusion.max_s",
                        value: max_s,
                        expected: "a finite duration ≥ min_s",
                    });
                }
                let duration = n_frames as f64 / rate_hz;
                for intervals in &mut self.hidden {
                    let mut t = 0.0;
                    loop {
                        // Exponential waiting time to the next gap start.
                        let u: f64 = rng.random::<f64>();
                        t += -(1.0 - u).ln() / gaps_per_s;
                        if t >= duration {
                            break;
                        }
                        let length = min_s + (max_s - min_s) * rng.random::<f64>();
                        intervals.push((frame_at(t), frame_at(t + length)));
                        t += length;
                    }
                }
            }
            Occlusion::All(patterns) => {
                for p in patterns {
                    self.add(p, labels, rate_hz, n_frames, rng)?;
                }
            }
        }
        Ok(())
    }

    /// True when marker `marker` is hidden in frame `frame`.
    pub fn is_hidden(&self, marker: usize, frame: u64) -> bool {
        self.hidden
            .get(marker)
            .is_some_and(|iv| iv.iter().any(|&(start, end)| frame >= start && frame < end))
    }

    /// The hidden intervals of marker `marker`, in frames `[start, end)`.
    pub fn intervals(&self, marker: usize) -> &[(u64, u64)] {
        self.hidden.get(marker).map_or(&[], Vec::as_slice)
    }
}

pub(crate) fn check_positive(field: &'static str, value: f64) -> Result<(), SyntheticError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(SyntheticError::InvalidParameter {
            field,
            value,
            expected: "a finite value > 0",
        })
    }
}

pub(crate) fn check_non_negative(field: &'static str, value: f64) -> Result<(), SyntheticError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(SyntheticError::InvalidParameter {
            field,
            value,
            expected: "a finite value ≥ 0",
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels() -> Vec<String> {
        ["T01", "T02", "T05"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    #[test]
    fn windows_cover_exactly_their_frames() {
        let pattern = Occlusion::Windows(vec![OcclusionWindow::new("T02", 0.5, 1.0)]);
        let plan = OcclusionPlan::new(&pattern, &labels(), 100.0, 300, 1).unwrap();
        assert!(!plan.is_hidden(1, 49));
        assert!(plan.is_hidden(1, 50));
        assert!(plan.is_hidden(1, 99));
        assert!(!plan.is_hidden(1, 100));
        assert!(!plan.is_hidden(0, 60));
    }

    #[test]
    fn unknown_label_and_empty_window_are_errors() {
        let unknown = Occlusion::Hidden(vec!["T99".into()]);
        assert!(matches!(
            OcclusionPlan::new(&unknown, &labels(), 100.0, 10, 0),
            Err(SyntheticError::UnknownMarker { .. })
        ));
        let reversed = Occlusion::Windows(vec![OcclusionWindow::new("T01", 2.0, 1.0)]);
        assert!(matches!(
            OcclusionPlan::new(&reversed, &labels(), 100.0, 10, 0),
            Err(SyntheticError::BadWindow { .. })
        ));
    }
}
