//! A recording against a calibrated subject's marker layout, and the markers of the segments
//! that differ placed again on the recording.
//!
//! Two markers on one BIP segment keep their distance whatever the pose. [`check_layout`]
//! compares, for each segment with two markers or more, each pair's median distance over the
//! recording (the frames where both are measured) with its distance in the subject's layout
//! (the calibrated local positions at the subject's dimensions: some are affine in q25), and
//! says how rigid the pair is within the recording ([`PairLayout::spread_m`]). A segment whose
//! pairs differ by more than the solver's `rigidity_tolerance_m` does not wear its markers as it
//! did for the subject's calibration: OpenSim's subject01 stands for its static trial with its
//! shoulders 78 mm narrower than it walks, and BIP has no shoulder girdle, so the acromion
//! markers ride on the rigid trunk. [`replace_markers`] fits those segments' markers' offsets
//! on the recording with the subject's dimensions held: the window and the calibration are the
//! subject's own ([`crate::subject::calibrate_window`]), the other markers' offsets stay as
//! calibrated. The offsets' prior holds them toward the subject's, which also settles what the
//! markers cannot: a terminal segment's markers turned together about its joint (the trunk's
//! about the lumbar joint) fit as well as unturned, and stay unturned. Runs once per recording,
//! so it may allocate.

use std::sync::Arc;

use bip_model::{MarkerFrame, MarkerSet, Model, standing, with_dims};
use serde::Serialize;

use crate::calibration::Calibration;
use crate::config::{SolverConfig, SolverError};
use crate::subject::{calibrate_window, label_index, measured};

/// A pair enters the check only when both its markers are measured on this many frames.
pub const MIN_PAIR_FRAMES: usize = 10;
/// The spread of a pair within a recording is this quantile of |distance − median|.
pub const SPREAD_QUANTILE: f64 = 0.95;

/// Two markers of one segment: their distance in the recording and in the layout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairLayout {
    /// Their indices in the set.
    pub markers: (usize, usize),
    /// Median distance over the frames where both are measured [m].
    pub recorded_m: f64,
    /// Distance in the layout [m].
    pub layout_m: f64,
    /// How far the distance strays from its median within the recording ([`SPREAD_QUANTILE`]
    /// of |distance − median|) [m].
    pub spread_m: f64,
}

impl PairLayout {
    /// How far the recording's median distance is from the layout's [m].
    pub fn deviation_m(&self) -> f64 {
        (self.recorded_m - self.layout_m).abs()
    }
}

/// The checked pairs of one segment (one at least).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentLayout {
    /// The BIP frame.
    pub frame: usize,
    pub pairs: Vec<PairLayout>,
}

impl SegmentLayout {
    /// Its markers (those of its pairs), in set order.
    pub fn markers(&self) -> Vec<usize> {
        let mut m: Vec<usize> = self
            .pairs
            .iter()
            .flat_map(|p| [p.markers.0, p.markers.1])
            .collect();
        m.sort_unstable();
        m.dedup();
        m
    }

    /// The pair whose distance departs most from the layout.
    pub fn worst(&self) -> &PairLayout {
        self.largest(PairLayout::deviation_m)
    }

    /// The pair whose distance strays most within the recording.
    pub fn loosest(&self) -> &PairLayout {
        self.largest(|p| p.spread_m)
    }

    fn largest(&self, key: impl Fn(&PairLayout) -> f64) -> &PairLayout {
        self.pairs
            .iter()
            .max_by(|a, b| key(a).total_cmp(&key(b)))
            .expect("a checked segment has a pair")
    }
}

/// Each segment of `set` (its points the subject's layout, at dimensions `dims`) with a pair of
/// markers measured together on [`MIN_PAIR_FRAMES`] frames of `frames` or more, in frame order.
pub fn check_layout(set: &MarkerSet, dims: [f64; 4], frames: &[MarkerFrame]) -> Vec<SegmentLayout> {
    let points = set.points();
    let q = with_dims(&standing(), dims);
    let index = label_index(set, frames);
    let mut segments: Vec<SegmentLayout> = Vec::new();
    let mut distances = Vec::with_capacity(frames.len());
    for i in 0..points.len() {
        for j in i + 1..points.len() {
            if points[i].frame != points[j].frame {
                continue;
            }
            distances.clear();
            distances.extend(
                frames
                    .iter()
                    .filter_map(|f| Some((measured(f, index[i])? - measured(f, index[j])?).norm())),
            );
            if distances.len() < MIN_PAIR_FRAMES {
                continue;
            }
            let recorded_m = median(&mut distances);
            for d in &mut distances {
                *d = (*d - recorded_m).abs();
            }
            distances.sort_by(f64::total_cmp);
            let at = (SPREAD_QUANTILE * distances.len() as f64).ceil() as usize;
            let pair = PairLayout {
                markers: (i, j),
                recorded_m,
                layout_m: (points[i].local_at(&q) - points[j].local_at(&q)).norm(),
                spread_m: distances[at.clamp(1, distances.len()) - 1],
            };
            match segments.iter_mut().find(|s| s.frame == points[i].frame) {
                Some(s) => s.pairs.push(pair),
                None => segments.push(SegmentLayout {
                    frame: points[i].frame,
                    pairs: vec![pair],
                }),
            }
        }
    }
    segments.sort_by_key(|s| s.frame);
    segments
}

/// The median of `v` (not empty; sorted in place).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// A segment whose markers were placed again on a recording, as `solve --json` reports it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReplacedSegment {
    /// The BIP frame's name.
    pub segment: String,
    /// Its markers, whose offsets were fitted on the recording.
    pub markers: Vec<String>,
    /// The pair that differed most: its median distance in the recording and in the subject's
    /// layout [mm].
    pub pair: [String; 2],
    pub recorded_mm: f64,
    pub layout_mm: f64,
    /// The pair whose distance strays most within the recording, and by how much [mm]
    /// ([`PairLayout::spread_m`]).
    pub loosest_pair: [String; 2],
    pub spread_mm: f64,
    /// That spread is within the tolerance: the markers are rigid within the recording (if
    /// not, the fitted layout is their mean one).
    pub rigid: bool,
    /// Each marker's RMS residual over the window after the fit [mm] (as `markers`).
    pub refit_rms_mm: Vec<f64>,
}

impl ReplacedSegment {
    /// One line for the user.
    pub fn note(&self) -> String {
        let refit: Vec<String> = self
            .markers
            .iter()
            .zip(&self.refit_rms_mm)
            .map(|(m, r)| format!("{m} {r:.1}"))
            .collect();
        format!(
            "{} markers placed again on the recording: {}–{} {:.1} mm in it against {:.1} mm in the subject's layout; {} rigid within the recording ({}–{} strays by {:.1} mm); refit residual (RMS mm) {}",
            self.segment,
            self.pair[0],
            self.pair[1],
            self.recorded_mm,
            self.layout_mm,
            if self.rigid { "markers" } else { "NOT" },
            self.loosest_pair[0],
            self.loosest_pair[1],
            self.spread_mm,
            refit.join(", ")
        )
    }
}

/// The markers of the segments of `frames` that differ from the subject's layout (`set`, with
/// the subject's offsets, at its dimensions `dims`), placed again.
#[derive(Clone, Debug)]
pub struct Replacement {
    pub segments: Vec<ReplacedSegment>,
    /// Their offsets (added to `set`'s points) and the fit; the dimensions are `dims`.
    pub calibration: Calibration,
}

/// Checks the layout of `frames` against `set` at `dims` ([`check_layout`]) and fits the offsets
/// of the markers of every segment that departs from it by more than `cfg.rigidity_tolerance_m`
/// on a window of at most `window_frames` frames, the dimensions held; `None` when no segment
/// departs.
pub fn replace_markers(
    model: &Arc<Model>,
    set: &MarkerSet,
    cfg: &SolverConfig,
    frames: &[MarkerFrame],
    window_frames: usize,
    dims: [f64; 4],
) -> Result<Option<Replacement>, SolverError> {
    let tolerance = cfg.rigidity_tolerance_m;
    let differing: Vec<SegmentLayout> = check_layout(set, dims, frames)
        .into_iter()
        .filter(|s| s.worst().deviation_m() > tolerance)
        .collect();
    if differing.is_empty() {
        return Ok(None);
    }
    let markers: Vec<usize> = differing.iter().flat_map(|s| s.markers()).collect();
    let calibration =
        calibrate_window(model, set, cfg, frames, window_frames, Some(dims), &markers)?;
    let labels = set.labels();
    let segments = differing
        .iter()
        .map(|s| {
            let (w, l, mine) = (s.worst(), s.loosest(), s.markers());
            let names = |p: &PairLayout| [labels[p.markers.0].clone(), labels[p.markers.1].clone()];
            ReplacedSegment {
                segment: model.frame_name(s.frame).to_string(),
                markers: mine.iter().map(|&i| labels[i].clone()).collect(),
                pair: names(w),
                recorded_mm: w.recorded_m * 1e3,
                layout_mm: w.layout_m * 1e3,
                loosest_pair: names(l),
                spread_mm: l.spread_m * 1e3,
                rigid: l.spread_m <= tolerance,
                refit_rms_mm: mine
                    .iter()
                    .map(|&i| calibration.marker_rms_m[i].map_or(f64::NAN, |r| r * 1e3))
                    .collect(),
            }
        })
        .collect();
    Ok(Some(Replacement {
        segments,
        calibration,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_capture::synthetic::{Subject, SubjectConfig};
    use nalgebra::Vector3;

    /// A noise-free walk wearing the right thigh's cluster otherwise than the subject's layout:
    /// the check finds that segment and no other, and the refit puts the markers back where
    /// they were worn, the dimensions exactly the subject's.
    #[test]
    fn a_moved_cluster_is_found_and_placed_again() {
        let model = Model::bip2000();
        let set = MarkerSet::builtin("opensim-gait2354", &model).expect("the set");
        let moved = [
            ("R.Thigh.Front", Vector3::new(0.0, 0.03, -0.02)),
            ("R.Thigh.Rear", Vector3::new(0.02, 0.0, 0.015)),
        ];
        let mut worn = set.clone();
        for (label, o) in moved {
            let i = set.index_of(label).expect("a marker of the set");
            worn = worn.with_point(i, set.points()[i].offset_by(o));
        }
        let walker = Subject::new(
            model.clone(),
            SubjectConfig {
                rate_hz: 60.0,
                ..SubjectConfig::default()
            },
        )
        .expect("the synthetic walker");
        let mut data = model.new_data();
        let frames: Vec<MarkerFrame> = (0..120)
            .map(|k| {
                let q = walker.truth(k);
                model.forward_kinematics(&mut data, &q);
                let mut f = MarkerFrame::empty(set.labels().clone(), k as f64 / 60.0, k);
                for (m, p) in f.markers.iter_mut().zip(worn.points()) {
                    *m = Some(model.point_position(&data, &q, p));
                }
                f
            })
            .collect();
        let dims = SubjectConfig::default().dims;
        let cfg = SolverConfig::default();

        let layout = check_layout(&set, dims, &frames);
        let thigh = model.frame_index("r_thigh").expect("a frame");
        for s in &layout {
            let d = s.worst().deviation_m();
            if s.frame == thigh {
                assert!(d > 0.02, "the moved cluster departs by {d} m");
            } else {
                assert!(d < 1e-9, "{}: {d} m", model.frame_name(s.frame));
            }
            assert!(s.loosest().spread_m < 1e-9, "noise-free markers are rigid");
        }
        assert!(layout.iter().any(|s| s.frame == thigh));

        let r = replace_markers(&model, &set, &cfg, &frames, 60, dims)
            .expect("fits")
            .expect("a segment departs");
        assert_eq!(r.segments.len(), 1);
        assert_eq!(r.segments[0].segment, "r_thigh");
        assert!(r.segments[0].rigid);
        assert!(
            r.segments[0].refit_rms_mm.iter().all(|&r| r < 0.1),
            "{:?}",
            r.segments[0]
        );
        assert_eq!(r.calibration.dims, dims);
        assert_eq!(r.calibration.dims_sd_m, [0.0; 4]);
        let q = with_dims(&standing(), dims);
        let fitted: Vec<usize> = r.calibration.offsets.iter().map(|o| o.0).collect();
        assert_eq!(
            fitted,
            r.segments[0]
                .markers
                .iter()
                .map(|l| set.index_of(l).unwrap())
                .collect::<Vec<_>>()
        );
        for &(i, o) in &r.calibration.offsets {
            let error =
                (set.points()[i].offset_by(o).local_at(&q) - worn.points()[i].local_at(&q)).norm();
            assert!(
                error < 1e-3,
                "{}: {error} m from where it is worn",
                set.labels()[i]
            );
        }
    }
}
