//! Reading a C3D file into a [`Recording`]: frame count (header, `POINT:FRAMES`,
//! `TRIAL:ACTUAL_*_FIELD`), capped by what the file holds; the analog words of a frame from the
//! header or `ANALOG:USED`, whichever fills the data section; positions through `POINT:SCALE` and
//! the unit/axis conversion; validity from the residual word's sign; analog kept raw; events
//! from the `EVENT` group, else from the header.

use super::C3dError;
use super::header::Header;
use super::number::Reader;
use super::params::Params;
use crate::MarkerFrame;
use crate::files::{
    Analog, Axis, Event, Format, LabAxes, LengthUnit, ReadOptions, Recording, SourceInfo, labels,
    plates::ForcePlates,
};
use std::sync::Arc;

/// Reads a whole C3D file from memory.
pub fn read(bytes: &[u8], opts: &ReadOptions) -> Result<Recording, C3dError> {
    let h = Header::parse(bytes)?;
    let params = Params::parse(bytes, h.param_offset(), h.proc)?;
    let mut warnings = Vec::new();
    let float = match h.scale {
        s if s < 0.0 => true,
        s if s > 0.0 => false,
        _ => params.first("POINT", "SCALE").is_some_and(|s| s < 0.0),
    };
    let scale = params
        .first("POINT", "SCALE")
        .filter(|s| s.is_finite() && *s != 0.0)
        .unwrap_or(h.scale as f64)
        .abs();
    let n_points = h.points as usize;
    let data_start = match h.data_start {
        0 => params
            .counts("POINT", "DATA_START")
            .and_then(|v| v.first().copied())
            .unwrap_or(0.0) as usize,
        d => d as usize,
    };
    if data_start == 0 {
        return Err(C3dError::Data {
            reason: "data start block is 0 in the header and POINT:DATA_START".into(),
        });
    }
    let word = if float { 4 } else { 2 };
    let offset = (data_start - 1) * 512;
    let data_len = bytes.len().saturating_sub(offset);
    let (declared, analog_words) = layout(&h, &params, data_len, word, &mut warnings);
    let frame_bytes = (4 * n_points + analog_words) * word;
    let available = data_len.checked_div(frame_bytes).unwrap_or(0);
    let n_frames = declared.min(available);
    if n_frames < declared {
        warnings.push(format!(
            "header declares {declared} frames, the data section holds {n_frames}"
        ));
    }

    let rate = params
        .first("POINT", "RATE")
        .filter(|r| r.is_finite() && *r > 0.0)
        .unwrap_or(h.rate as f64);
    if !(rate.is_finite() && rate > 0.0) {
        return Err(C3dError::NoRate { rate });
    }

    let mut raw_labels = Vec::new();
    for name in [
        "LABELS", "LABELS2", "LABELS3", "LABELS4", "LABELS5", "LABELS6", "LABELS7", "LABELS8",
    ] {
        match params.strings("POINT", name) {
            Some(l) => raw_labels.extend(l),
            None => break,
        }
    }
    raw_labels.truncate(n_points);
    // Without a single frame in the file, points the data could not hold get no generated
    // label: a header count never outgrows the file.
    let data_points = bytes.len().saturating_sub(offset) / (4 * word);
    let labelled = if n_frames == 0 {
        n_points.min(raw_labels.len().max(data_points))
    } else {
        n_points
    };
    if labelled < n_points {
        warnings.push(format!(
            "header declares {n_points} points; no frame holds them, {labelled} kept"
        ));
    }
    if raw_labels.len() < labelled {
        warnings.push(format!(
            "{} of {labelled} points have no label",
            labelled - raw_labels.len()
        ));
        raw_labels.resize(labelled, String::new());
    }
    let (unique, label_warnings) = labels::unique(&raw_labels);
    warnings.extend(label_warnings);
    let labels: Arc<[String]> = unique.into();

    let file_unit = params
        .strings("POINT", "UNITS")
        .and_then(|u| u.first().cloned())
        .and_then(|u| {
            let parsed = u.parse::<LengthUnit>().ok();
            if parsed.is_none() && !u.is_empty() {
                warnings.push(format!(
                    "POINT:UNITS {u:?} is not a length unit; assuming mm"
                ));
            }
            parsed
        });
    let (conversion, units_from, axes_from) = opts.resolve(
        file_unit,
        screen_axes(&params),
        LengthUnit::Mm,
        LabAxes::Z_UP,
    )?;

    let r = Reader {
        bytes,
        proc: h.proc,
    };
    let mut frames = Vec::with_capacity(n_frames);
    let mut analog_raw = Vec::with_capacity(n_frames * analog_words);
    let unsigned = params
        .strings("ANALOG", "FORMAT")
        .and_then(|f| f.first().cloned())
        .is_some_and(|f| f.eq_ignore_ascii_case("UNSIGNED"));
    for i in 0..n_frames {
        let base = offset + i * frame_bytes;
        let mut frame = MarkerFrame::empty(
            labels.clone(),
            i as f64 / rate,
            h.first_frame as u64 + i as u64,
        );
        for (p, slot) in frame.markers.iter_mut().enumerate() {
            let at = base + 4 * p * word;
            let (xyz, valid) = if float {
                let v = |k: usize| r.f32(at + 4 * k).unwrap_or(f32::NAN) as f64;
                let w = r.f32(at + 12).unwrap_or(-1.0);
                ([v(0), v(1), v(2)], !w.is_sign_negative())
            } else {
                let v = |k: usize| r.i16(at + 2 * k).unwrap_or(0) as f64 * scale;
                ([v(0), v(1), v(2)], r.i16(at + 6).unwrap_or(-1) >= 0)
            };
            *slot = if valid {
                conversion.to_model(xyz)
            } else {
                None
            };
        }
        frame.sanitize();
        frames.push(frame);
        let abase = base + 4 * n_points * word;
        for k in 0..analog_words {
            let at = abase + k * word;
            analog_raw.push(match (float, unsigned) {
                (true, _) => r.f32(at).unwrap_or(f32::NAN),
                (false, false) => r.i16(at).unwrap_or(0) as f32,
                (false, true) => r.u16(at).unwrap_or(0) as f32,
            });
        }
    }

    let analog = analog(&h, analog_words, &params, rate, analog_raw, &mut warnings);
    // C3D event times count from the trial's first frame (frame 1 at 0 s; a file numbering
    // from 0 starts at 0 s too); frames here start at 0 s.
    let event_shift = h.first_frame.saturating_sub(1) as f64 / rate;
    let events = events(&h, &params, event_shift);
    let details = vec![
        ("processor".to_string(), format!("{:?}", h.proc)),
        (
            "storage".to_string(),
            if float { "float" } else { "int16" }.to_string(),
        ),
        ("point scale".to_string(), format!("{}", scale as f32)),
        ("data start block".to_string(), data_start.to_string()),
        ("parameter groups".to_string(), params.groups.join(" ")),
    ];
    Ok(Recording {
        labels,
        original_labels: raw_labels,
        rate_hz: rate,
        frames,
        source: SourceInfo {
            format: Format::C3d,
            conversion,
            units_from,
            axes_from,
            first_frame: h.first_frame as u64,
            details,
            warnings,
        },
        events,
        analog,
    })
}

/// The force plates of a C3D file, over the analog data and conversion of the recording
/// [`read`] made of the same bytes.
pub fn force_plates(bytes: &[u8], rec: &Recording) -> Result<ForcePlates, C3dError> {
    let h = Header::parse(bytes)?;
    let params = Params::parse(bytes, h.param_offset(), h.proc)?;
    Ok(ForcePlates::from_params(
        &params,
        rec.analog.as_ref(),
        &rec.source.conversion,
    ))
}

/// The frame count the file claims and the analog words of each frame.
///
/// Analog words: the header's, unless `ANALOG:USED` × the header's samples per frame differs
/// and only that layout fills the data section exactly (to within its last 512-byte block), as
/// in The MotionMonitor's files. Where the header's layout is the one that fills it (BTS
/// `sample28`, whose `ANALOG:USED` is 0), the header is kept. A warning names the choice.
fn layout(
    h: &Header,
    params: &Params,
    data_len: usize,
    word: usize,
    warnings: &mut Vec<String>,
) -> (usize, usize) {
    let n_points = h.points as usize;
    let header_words = h.analog_words as usize;
    let spf = h.analog_per_frame as usize;
    let used = params
        .counts("ANALOG", "USED")
        .and_then(|v| v.first().copied())
        .filter(|u| u.is_finite() && *u >= 0.0)
        .map(|u| u as usize);
    let fills = |frames: usize, words: usize| {
        let bytes = frames.checked_mul((4 * n_points + words) * word);
        bytes.is_some_and(|b| b > 0 && b <= data_len && data_len - b < 512)
    };
    let held = |words: usize| data_len.checked_div((4 * n_points + words) * word);
    let choose = |words: usize| {
        let frames = declared_frames(h, params, held(words).unwrap_or(0));
        (frames, fills(frames, words))
    };
    let (frames, header_fills) = choose(header_words);
    if let Some(used) = used
        && spf > 0
        && used * spf != header_words
        && !header_fills
    {
        let words = used * spf;
        let (alt_frames, alt_fills) = choose(words);
        if alt_fills {
            warnings.push(format!(
                "header says {header_words} analog words per frame; ANALOG:USED {used} × \
                 {spf} samples = {words} fills the data section exactly and is used"
            ));
            return (alt_frames, words);
        }
    }
    (frames, header_words)
}

/// Frame count the file claims: the header's range (`last − first + 1`, a first frame of 0
/// counted as such), raised by `POINT:FRAMES` (int16 read unsigned, or float) and
/// `TRIAL:ACTUAL_START/END_FIELD` (two words each) past 65535. With a first frame of 0,
/// `POINT:FRAMES` is taken when the data section (`held` frames) holds that many.
fn declared_frames(h: &Header, params: &Params, held: usize) -> usize {
    let header = (h.last_frame as usize + 1).saturating_sub(h.first_frame as usize);
    let mut n = header;
    let point_frames = params
        .counts("POINT", "FRAMES")
        .and_then(|v| v.first().copied())
        .filter(|f| f.is_finite() && *f >= 1.0)
        .map(|f| f as usize);
    if let Some(f) = point_frames
        && (f > n && (h.last_frame == u16::MAX || f > 65535) || h.first_frame == 0 && f <= held)
    {
        n = f;
    }
    let field = |name: &str| {
        let v = params.counts("TRIAL", name)?;
        Some(*v.first()? as usize + 65536 * v.get(1).copied().unwrap_or(0.0) as usize)
    };
    if let (Some(start), Some(end)) = (field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")) {
        let trial = (end + 1).saturating_sub(start.max(1));
        if trial > n && n >= 65535 {
            n = trial;
        }
    }
    n
}

/// Lab axes from `POINT:Y_SCREEN` (up) and `POINT:X_SCREEN` (forward, when perpendicular).
fn screen_axes(params: &Params) -> Option<LabAxes> {
    let axis = |name: &str| params.strings("POINT", name)?.first()?.parse::<Axis>().ok();
    let up = axis("Y_SCREEN")?;
    Some(
        axis("X_SCREEN")
            .and_then(|f| LabAxes::new(up, f).ok())
            .unwrap_or_else(|| LabAxes::with_up(up)),
    )
}

/// The analog channels of `words` values per frame (see [`layout`]).
fn analog(
    h: &Header,
    words: usize,
    params: &Params,
    rate: f64,
    raw: Vec<f32>,
    warnings: &mut Vec<String>,
) -> Option<Analog> {
    let per_frame = h.analog_per_frame as usize;
    // No frame, no samples: channel metadata alone (up to 65535 channels) is not kept.
    if words == 0 || per_frame == 0 || raw.is_empty() {
        return None;
    }
    let channels = words / per_frame;
    if let Some(used) = params
        .first("ANALOG", "USED")
        .filter(|&u| u as usize != channels)
    {
        warnings.push(format!(
            "ANALOG:USED is {used}, the header's layout holds {channels} channels (kept)"
        ));
    }
    if channels * per_frame != words {
        warnings.push(format!(
            "{words} analog words per frame is not a multiple of {per_frame} samples"
        ));
    }
    // Keep only whole channel sets when the header's words are not a multiple.
    let raw = if channels * per_frame == words {
        raw
    } else {
        raw.chunks(words)
            .flat_map(|c| c.iter().take(channels * per_frame).copied())
            .collect()
    };
    let strings = |name: &str| {
        let mut v = params.strings("ANALOG", name).unwrap_or_default();
        v.resize(channels, String::new());
        v
    };
    let mut labels = params.strings("ANALOG", "LABELS").unwrap_or_default();
    labels.extend(params.strings("ANALOG", "LABELS2").unwrap_or_default());
    labels.resize(channels, String::new());
    let labels = labels
        .iter()
        .enumerate()
        .map(|(i, l)| {
            if l.is_empty() {
                format!("A{}", i + 1)
            } else {
                l.clone()
            }
        })
        .collect();
    let per_channel = |name: &str, default: f64| {
        let mut v = params.numbers("ANALOG", name).unwrap_or_default();
        v.resize(channels, default);
        v
    };
    Some(Analog {
        labels,
        descriptions: strings("DESCRIPTIONS"),
        units: strings("UNITS"),
        rate_hz: params
            .first("ANALOG", "RATE")
            .filter(|r| *r > 0.0)
            .unwrap_or(rate * per_frame as f64),
        samples_per_frame: per_frame,
        raw,
        scale: per_channel("SCALE", 1.0),
        offset: per_channel("OFFSET", 0.0),
        gen_scale: params.first("ANALOG", "GEN_SCALE").unwrap_or(1.0),
    })
}

/// Events of the `EVENT` group (times are (minutes, seconds) pairs), else the header's, with
/// `shift` (s) subtracted so that 0 s is the first stored frame.
fn events(h: &Header, params: &Params, shift: f64) -> Vec<Event> {
    let labels = params.strings("EVENT", "LABELS").unwrap_or_default();
    let times = params.numbers("EVENT", "TIMES").unwrap_or_default();
    let n = params
        .first("EVENT", "USED")
        .map(|u| u.max(0.0) as usize)
        .unwrap_or(labels.len())
        .min(times.len() / 2);
    if n == 0 {
        return h
            .events
            .iter()
            .map(|(label, t)| Event {
                label: label.clone(),
                context: String::new(),
                description: String::new(),
                time_s: *t as f64 - shift,
            })
            .collect();
    }
    let contexts = params.strings("EVENT", "CONTEXTS").unwrap_or_default();
    let descriptions = params.strings("EVENT", "DESCRIPTIONS").unwrap_or_default();
    (0..n)
        .map(|i| Event {
            label: labels.get(i).cloned().unwrap_or_default(),
            context: contexts.get(i).cloned().unwrap_or_default(),
            description: descriptions.get(i).cloned().unwrap_or_default(),
            time_s: times[2 * i] * 60.0 + times[2 * i + 1] - shift,
        })
        .collect()
}
