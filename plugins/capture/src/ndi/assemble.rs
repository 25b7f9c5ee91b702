//! Turns decoded device data into [`MarkerFrame`]s: labels, units, the frame-number clock.
//!
//! Tool markers keep their identity: handle 1's markers take the configured labels in index
//! order (default `T01`, `T02`, ...), other handles' markers are named `Hhh Mii`. Stray markers
//! (and, in prediction mode, every marker) are labelled by optimal assignment to positions
//! predicted by constant velocity from the previous frames. The device frame number (u32,
//! extended across wrap-around) is the clock: gaps are counted as dropped frames.

use super::bx::TrackingData;
use super::labelling::{LabelCounts, MAX_LABELS, Tracks};
use crate::net::reader::LinkClock;
use crate::{FrameFlags, MarkerFrame};
use nalgebra::Point3;
use std::sync::Arc;

/// How markers get their labels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LabelMode {
    /// Trust the device: (handle, index) is the identity; strays are ignored.
    Identity,
    /// Label every marker (tool or stray) by prediction from the previous frames.
    Prediction { gate_m: f64 },
}

/// Per-frame outcome, added to the driver statistics.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct AssemblyCounts {
    pub dropped: u64,
    pub duplicate: bool,
    pub labelling: LabelCounts,
    /// Markers whose device identity disagreed with the label given by prediction.
    pub identity_swaps: u64,
}

const UNMAPPED: u16 = u16::MAX;
pub struct Assembler {
    configured: Option<Vec<String>>,
    labels: Option<Arc<[String]>>,
    base: [u16; 256],
    count: [u8; 256],
    pub rate_hz: f64,
    pub to_metres: f64,
    mode: LabelMode,
    clock: LinkClock,
    tracks: Tracks,
    candidates: Vec<Point3<f64>>,
    origin: Vec<u16>,
}

impl Assembler {
    pub fn new(
        configured: Option<Vec<String>>,
        rate_hz: f64,
        to_metres: f64,
        mode: LabelMode,
    ) -> Self {
        Assembler {
            configured,
            labels: None,
            base: [UNMAPPED; 256],
            count: [0; 256],
            rate_hz,
            to_metres,
            mode,
            clock: LinkClock::default(),
            tracks: Tracks::new(0),
            candidates: Vec::with_capacity(2 * MAX_LABELS),
            origin: Vec::with_capacity(2 * MAX_LABELS),
        }
    }

    /// Labels of the stream, once the first frame fixed them.
    pub fn labels(&self) -> Option<Arc<[String]>> {
        self.labels.clone()
    }

    /// Forgets the device's frame count after a reconnect, the link having been down for
    /// `down` (the frames missed meanwhile count as dropped: [`LinkClock`]).
    pub fn restart_clock(&mut self, down: std::time::Duration) {
        self.clock.reconnected(down, self.rate_hz);
    }

    fn fix_layout(&mut self, data: &TrackingData) {
        let mut names: Vec<String> = Vec::new();
        let configured = self.configured.take().unwrap_or_default();
        for h in &data.handles {
            let n = h.markers.len().min(255);
            if n == 0 || self.base[usize::from(h.handle)] != UNMAPPED {
                continue;
            }
            self.base[usize::from(h.handle)] = names.len() as u16;
            self.count[usize::from(h.handle)] = n as u8;
            for i in 0..n {
                names.push(match (h.handle, configured.get(i)) {
                    (1, Some(l)) => l.clone(),
                    (1, None) => format!("T{:02}", i + 1),
                    (h, _) => format!("H{h:02}M{i:02}"),
                });
            }
        }
        if names.is_empty() {
            // Strays only: the configured labels, else one label per stray seen.
            names = if configured.is_empty() {
                (1..=data.strays.len())
                    .map(|i| format!("T{i:02}"))
                    .collect()
            } else {
                configured
            };
        }
        let n = names.len();
        self.labels = Some(names.into());
        self.tracks = Tracks::new(n);
    }

    /// The frame for this reply, or `None` for a duplicate of the previous frame number.
    pub fn assemble(
        &mut self,
        data: &TrackingData,
        host_frame: u64,
    ) -> (Option<MarkerFrame>, AssemblyCounts) {
        let mut counts = AssemblyCounts::default();
        if self.labels.is_none() {
            self.fix_layout(data);
        }
        let Some(labels) = self.labels.clone() else {
            return (None, counts);
        };
        // Frame number: the device's, extended to 64 bits; a host count if it sends none.
        let Some((frame_no, dropped)) = self.clock.tick(data.frame_number(), host_frame) else {
            counts.duplicate = true;
            return (None, counts);
        };
        counts.dropped = dropped;
        let mut frame =
            MarkerFrame::empty(labels.clone(), frame_no as f64 / self.rate_hz, frame_no);
        if counts.dropped > 0 {
            frame.flags.insert(FrameFlags::AFTER_GAP);
        }
        if data.system_status & 0x003F != 0 {
            frame.flags.insert(FrameFlags::DEVICE_WARNING);
        }
        let k = self.to_metres;
        let to_m = |p: [f32; 3]| {
            Point3::new(
                f64::from(p[0]) * k,
                f64::from(p[1]) * k,
                f64::from(p[2]) * k,
            )
        };
        match self.mode {
            LabelMode::Identity => {
                for h in &data.handles {
                    let base = self.base[usize::from(h.handle)];
                    if base == UNMAPPED {
                        continue;
                    }
                    let n = usize::from(self.count[usize::from(h.handle)]).min(h.markers.len());
                    for (i, m) in data.tool_markers[h.markers.clone()]
                        .iter()
                        .take(n)
                        .enumerate()
                    {
                        frame.markers[usize::from(base) + i] = m.pos.map(to_m);
                    }
                }
            }
            LabelMode::Prediction { gate_m } => {
                self.candidates.clear();
                self.origin.clear();
                for h in &data.handles {
                    let base = self.base[usize::from(h.handle)];
                    for (i, m) in data.tool_markers[h.markers.clone()].iter().enumerate() {
                        if let (Some(p), true) = (m.pos, self.candidates.len() < 2 * MAX_LABELS) {
                            self.candidates.push(to_m(p));
                            self.origin.push(if base == UNMAPPED {
                                UNMAPPED
                            } else {
                                base + i as u16
                            });
                        }
                    }
                }
                for p in data.strays.iter().filter_map(|m| m.pos) {
                    if self.candidates.len() < 2 * MAX_LABELS {
                        self.candidates.push(to_m(p));
                        self.origin.push(UNMAPPED);
                    }
                }
                if let Some(c) = self
                    .tracks
                    .label(&self.candidates, gate_m, &mut frame.markers)
                {
                    counts.labelling = c;
                    for (label, a) in self.tracks.assignment().iter().enumerate() {
                        if let Some(c) = *a
                            && self.origin[c] != UNMAPPED
                            && usize::from(self.origin[c]) != label
                        {
                            counts.identity_swaps += 1;
                        }
                    }
                    frame.flags.insert(FrameFlags::RELABELLED);
                }
            }
        }
        frame.sanitize();
        self.tracks.observe(&frame.markers);
        (Some(frame), counts)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ndi::bx::{HANDLE_VALID, HandleData, Marker};

    fn data(frame: u32, pts: &[Option<[f32; 3]>]) -> TrackingData {
        let mut d = TrackingData {
            tool_markers: pts
                .iter()
                .map(|&pos| Marker {
                    pos,
                    out_of_volume: false,
                })
                .collect(),
            ..Default::default()
        };
        d.handles.push(HandleData {
            handle: 1,
            status: HANDLE_VALID,
            transform: None,
            port_status: 0,
            frame: Some(frame),
            markers: 0..pts.len(),
        });
        d
    }

    #[test]
    fn identity_labels_units_and_gaps() {
        let mut a = Assembler::new(
            Some(vec!["T05".into(), "T07".into()]),
            100.0,
            0.001,
            LabelMode::Identity,
        );
        let (f, c) = a.assemble(&data(10, &[Some([1000.0, 0.0, 0.0]), None]), 0);
        let f = f.unwrap();
        assert_eq!(&*f.labels, &["T05".to_string(), "T07".to_string()]);
        assert_eq!(f.get("T05"), Some(Point3::new(1.0, 0.0, 0.0)));
        assert_eq!((f.frame_no, f.time, c.dropped), (10, 0.1, 0));
        let (f, c) = a.assemble(&data(13, &[None, Some([0.0, 500.0, 0.0])]), 0);
        assert_eq!((f.unwrap().frame_no, c.dropped), (13, 2));
        let (f, c) = a.assemble(&data(13, &[None, None]), 0);
        assert!(f.is_none() && c.duplicate);
    }

    #[test]
    fn a_reconnect_continues_the_clock_after_the_time_the_link_was_down() {
        let mut a = Assembler::new(None, 100.0, 0.001, LabelMode::Identity);
        a.assemble(&data(500, &[None]), 0);
        a.assemble(&data(501, &[None]), 0);
        // Half a second unplugged; the device counts from 0 again.
        a.restart_clock(std::time::Duration::from_millis(500));
        let (f, c) = a.assemble(&data(0, &[None]), 0);
        let f = f.unwrap();
        assert_eq!((f.frame_no, c.dropped), (552, 50));
        assert!(f.flags.contains(FrameFlags::AFTER_GAP));
        assert!((f.time - 5.52).abs() < 1e-12, "{}", f.time);
    }

    #[test]
    fn frame_numbers_extend_across_wrap() {
        let mut a = Assembler::new(None, 60.0, 0.001, LabelMode::Identity);
        a.assemble(&data(u32::MAX - 1, &[None]), 0);
        a.assemble(&data(u32::MAX, &[None]), 0);
        let (f, c) = a.assemble(&data(0, &[None]), 0);
        assert_eq!(
            (f.unwrap().frame_no, c.dropped),
            (u64::from(u32::MAX) + 1, 0)
        );
    }

    #[test]
    fn prediction_undoes_a_swap_and_counts_it() {
        let mut a = Assembler::new(None, 100.0, 0.001, LabelMode::Prediction { gate_m: 0.05 });
        let p = |x: f32| Some([x, 0.0, 0.0]);
        a.assemble(&data(0, &[p(0.0), p(200.0), p(400.0)]), 0);
        a.assemble(&data(1, &[p(1.0), p(201.0), p(401.0)]), 0);
        let (f, c) = a.assemble(&data(2, &[p(202.0), p(2.0), p(402.0)]), 0);
        let f = f.unwrap();
        assert_eq!(f.markers[0], Some(Point3::new(0.002, 0.0, 0.0)));
        assert_eq!(f.markers[1], Some(Point3::new(0.202, 0.0, 0.0)));
        assert_eq!(c.identity_swaps, 2);
        assert!(f.flags.contains(FrameFlags::RELABELLED));
    }
}
