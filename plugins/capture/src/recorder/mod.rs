//! The crash-safe recorder: live frames go into an append-only journal as they arrive (one
//! checksummed record per frame, handed to the kernel by one `write(2)` per frame, so a
//! `kill -9` loses nothing that [`Recorder::push`] accepted; `fdatasync` at most every
//! [`RecorderConfig::sync_interval`], default 100 ms, bounds what a power loss can take).
//! [`Recorder::finish`] turns the journal into C3D; [`recover`] does the same for the journal
//! of a recording that was interrupted, stopping cleanly at a torn or corrupt tail.
//!
//! A failed write (full disk, I/O error) stops the recording with [`RecorderError::Write`];
//! everything accepted before stays in the journal and can be recovered.

mod journal;

pub use journal::Tail;

use crate::MarkerFrame;
use crate::files::{self, Format, Recording, WriteOptions};
use std::fs::File;
use std::io::{BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Errors of recording and recovery.
#[derive(Debug, thiserror::Error)]
pub enum RecorderError {
    #[error("cannot create journal {path}: {source}")]
    Create {
        path: String,
        source: std::io::Error,
    },
    #[error(
        "writing journal {path} failed after {frames_kept} frames (recording stopped; they are kept): {source}"
    )]
    Write {
        path: String,
        frames_kept: u64,
        source: std::io::Error,
    },
    #[error("recording stopped earlier ({reason}); {frames_kept} frames are kept in the journal")]
    Stopped { reason: String, frames_kept: u64 },
    #[error("frame {frame_no} has {got} markers, the recording has {want} labels")]
    LabelMismatch {
        frame_no: u64,
        got: usize,
        want: usize,
    },
    #[error("frame {frame_no} is labelled differently from the recording")]
    LabelsDiffer { frame_no: u64 },
    #[error("rate {rate_hz} Hz is not positive")]
    BadRate { rate_hz: f64 },
    #[error("cannot read journal {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path} is not a bipmirror journal ({reason})")]
    NotJournal { path: String, reason: String },
    #[error("writing {path}: {source}")]
    Output {
        path: String,
        source: files::FileError,
    },
}

/// Tuning of the recorder.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecorderConfig {
    /// Longest time between `fdatasync` calls (frames reach the kernel at once regardless).
    pub sync_interval: Duration,
}

impl Default for RecorderConfig {
    fn default() -> Self {
        RecorderConfig {
            sync_interval: Duration::from_millis(100),
        }
    }
}

/// What a finished or recovered recording holds.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RecordingSummary {
    pub c3d: PathBuf,
    pub frames: u64,
    pub labels: usize,
    pub rate_hz: f64,
    pub duration_s: f64,
    /// Missing marker positions over all frames.
    pub missing: u64,
    /// Empty frames inserted where device frame numbers jumped (lost frames).
    pub gap_frames: u64,
    /// Lost frames not filled (a gap over a minute, or beyond the fill budget of one marker
    /// slot per journal byte): the frames after such a gap follow on directly.
    pub unfilled_gap_frames: u64,
    /// How the journal ended.
    pub tail: Tail,
    /// Journal bytes after the last good record (dropped).
    pub dropped_bytes: u64,
}

/// Records frames into a journal.
pub struct Recorder {
    file: Option<File>,
    path: PathBuf,
    labels: Arc<[String]>,
    config: RecorderConfig,
    payload: Vec<u8>,
    record: Vec<u8>,
    frames: u64,
    last_sync: Instant,
    stopped: Option<String>,
}

impl Recorder {
    /// Creates (truncates) the journal and writes its header, synced to disk.
    pub fn create(
        journal: &Path,
        labels: Arc<[String]>,
        rate_hz: f64,
    ) -> Result<Recorder, RecorderError> {
        Self::create_with(journal, labels, rate_hz, RecorderConfig::default())
    }

    pub fn create_with(
        journal: &Path,
        labels: Arc<[String]>,
        rate_hz: f64,
        config: RecorderConfig,
    ) -> Result<Recorder, RecorderError> {
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(RecorderError::BadRate { rate_hz });
        }
        let create = |source| RecorderError::Create {
            path: journal.display().to_string(),
            source,
        };
        let mut file = File::create(journal).map_err(create)?;
        let mut head = journal::MAGIC.to_vec();
        journal::frame_record(&journal::header_payload(&labels, rate_hz), &mut head);
        file.write_all(&head)
            .and_then(|_| file.sync_all())
            .map_err(create)?;
        let max = journal::max_frame_payload(labels.len()) + 8;
        Ok(Recorder {
            file: Some(file),
            path: journal.to_path_buf(),
            labels,
            config,
            payload: Vec::with_capacity(max),
            record: Vec::with_capacity(max),
            frames: 0,
            last_sync: Instant::now(),
            stopped: None,
        })
    }

    /// Frames accepted so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    pub fn journal(&self) -> &Path {
        &self.path
    }

    /// Appends one frame. After a failed write every later call returns
    /// [`RecorderError::Stopped`]; the frames accepted before stay in the journal.
    pub fn push(&mut self, frame: &MarkerFrame) -> Result<(), RecorderError> {
        if let Some(reason) = &self.stopped {
            return Err(RecorderError::Stopped {
                reason: reason.clone(),
                frames_kept: self.frames,
            });
        }
        if frame.markers.len() != self.labels.len() {
            return Err(RecorderError::LabelMismatch {
                frame_no: frame.frame_no,
                got: frame.markers.len(),
                want: self.labels.len(),
            });
        }
        // Frames of one stream share the labels' Arc: the content is compared only otherwise.
        if !Arc::ptr_eq(&frame.labels, &self.labels) && frame.labels != self.labels {
            return Err(RecorderError::LabelsDiffer {
                frame_no: frame.frame_no,
            });
        }
        journal::frame_payload(frame, &mut self.payload);
        self.record.clear();
        journal::frame_record(&self.payload, &mut self.record);
        let Some(file) = self.file.as_mut() else {
            return Err(RecorderError::Stopped {
                reason: "journal closed".into(),
                frames_kept: self.frames,
            });
        };
        let mut result = file.write_all(&self.record);
        if result.is_ok() && self.last_sync.elapsed() >= self.config.sync_interval {
            result = file.sync_data();
            self.last_sync = Instant::now();
        }
        match result {
            Ok(()) => {
                self.frames += 1;
                Ok(())
            }
            Err(source) => {
                self.stopped = Some(source.to_string());
                Err(RecorderError::Write {
                    path: self.path.display().to_string(),
                    frames_kept: self.frames,
                    source,
                })
            }
        }
    }

    /// Syncs and closes the journal, writes the C3D, then removes the journal. Works after a
    /// failed write too (the C3D then holds the frames kept).
    pub fn finish(mut self, c3d: &Path) -> Result<RecordingSummary, RecorderError> {
        if let Some(file) = self.file.take() {
            // A sync failure here is not fatal: what the kernel holds is read back below.
            let _ = file.sync_all();
        }
        let summary = recover(&self.path, c3d)?;
        let _ = std::fs::remove_file(&self.path);
        Ok(summary)
    }
}

/// Reads a journal (possibly cut short) into a recording in model units, filling gaps in the
/// device frame numbers with empty frames. Stops at the first torn or corrupt record.
pub fn read_journal(journal: &Path) -> Result<(Recording, RecordingSummary), RecorderError> {
    let path = journal.display().to_string();
    let read_err = |source| RecorderError::Read {
        path: path.clone(),
        source,
    };
    let file = File::open(journal).map_err(read_err)?;
    let total = file.metadata().map_err(read_err)?.len();
    parse_journal(BufReader::new(file), total, &path)
}

/// [`read_journal`] of a journal held in memory.
pub fn read_journal_bytes(bytes: &[u8]) -> Result<(Recording, RecordingSummary), RecorderError> {
    parse_journal(bytes, bytes.len() as u64, "input")
}

/// Reads a journal of `total` bytes from `r`; `path` names it in errors.
fn parse_journal(
    mut r: impl Read,
    total: u64,
    path: &str,
) -> Result<(Recording, RecordingSummary), RecorderError> {
    let path = path.to_string();
    let read_err = |source| RecorderError::Read {
        path: path.clone(),
        source,
    };
    let mut magic = [0u8; 8];
    r.read_exact(&mut magic)
        .map_err(|_| RecorderError::NotJournal {
            path: path.clone(),
            reason: "too short".into(),
        })?;
    if &magic != journal::MAGIC {
        return Err(RecorderError::NotJournal {
            path,
            reason: "bad magic".into(),
        });
    }
    // No record is longer than the file: a corrupt length never becomes a large allocation.
    let file_cap = usize::try_from(total).unwrap_or(usize::MAX);
    let header = match journal::next_record(&mut r, file_cap).map_err(read_err)? {
        journal::Next::Record(p) => journal::parse_header(&p),
        journal::Next::End(_) => None,
    };
    let Some((labels, rate_hz)) = header.filter(|(_, r)| r.is_finite() && *r > 0.0) else {
        return Err(RecorderError::NotJournal {
            path,
            reason: "bad header record".into(),
        });
    };
    let max = journal::max_frame_payload(labels.len()).min(file_cap);
    let mut good_bytes = 8 + 8 + journal::header_payload(&labels, rate_hz).len() as u64;
    let mut frames: Vec<MarkerFrame> = Vec::new();
    let (mut gap_frames, mut unfilled_gap_frames) = (0u64, 0u64);
    // Lost device frames are filled with empty ones: up to a minute's worth per gap, and in all
    // no more marker slots than the journal has bytes, so a crafted frame number or rate never
    // becomes a large allocation. Lost frames beyond that are counted, not filled.
    let max_gap = (60.0 * rate_hz).ceil() as u64;
    let mut fill_budget = total / labels.len().max(1) as u64;
    let tail = loop {
        match journal::next_record(&mut r, max).map_err(read_err)? {
            journal::Next::End(t) => break t,
            journal::Next::Record(p) => {
                let Some(f) = journal::parse_frame(&p, &labels) else {
                    break Tail::Corrupt;
                };
                if let Some((last_no, last_time)) = frames.last().map(|l| (l.frame_no, l.time)) {
                    let gap = f.frame_no.saturating_sub(last_no.saturating_add(1));
                    if gap > 0 && gap <= max_gap.min(fill_budget) {
                        for k in 1..=gap {
                            let t = last_time + k as f64 / rate_hz;
                            frames.push(MarkerFrame::empty(labels.clone(), t, last_no + k));
                        }
                        gap_frames += gap;
                        fill_budget -= gap;
                    } else {
                        unfilled_gap_frames = unfilled_gap_frames.saturating_add(gap);
                    }
                }
                good_bytes += 8 + p.len() as u64;
                frames.push(f);
            }
        }
    };
    let rec = Recording::new(labels.clone(), rate_hz, frames, Format::Journal);
    let missing = rec.missing_per_label().iter().sum::<usize>() as u64;
    let summary = RecordingSummary {
        c3d: PathBuf::new(),
        frames: rec.frames.len() as u64,
        labels: labels.len(),
        rate_hz,
        duration_s: rec.frames.len() as f64 / rate_hz,
        missing,
        gap_frames,
        unfilled_gap_frames,
        tail,
        dropped_bytes: total.saturating_sub(good_bytes),
    };
    Ok((rec, summary))
}

/// Turns a journal into a C3D file (metres) holding every frame up to the last good record.
pub fn recover(journal: &Path, c3d: &Path) -> Result<RecordingSummary, RecorderError> {
    let (rec, mut summary) = read_journal(journal)?;
    files::write_with(c3d, &rec, &WriteOptions::default()).map_err(|source| {
        RecorderError::Output {
            path: c3d.display().to_string(),
            source,
        }
    })?;
    summary.c3d = c3d.to_path_buf();
    Ok(summary)
}
