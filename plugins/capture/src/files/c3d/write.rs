//! Writing a [`Recording`] as an Intel float C3D: model axes (`X_SCREEN` +X, `Y_SCREEN` +Y),
//! units m or mm, missing points as residual −1, analog values kept raw with their scaling,
//! events in the `EVENT` group and (the first 18) in the header.

use super::C3dError;
use super::params::{ParamWriter, Value};
use crate::files::{Conversion, LabAxes, Recording, WriteOptions};

/// The whole file, in memory.
pub fn write(rec: &Recording, opts: &WriteOptions) -> Result<Vec<u8>, C3dError> {
    let too_large = |what: &str, value: usize, limit: usize| C3dError::TooLarge {
        what: what.to_string(),
        value,
        limit,
    };
    let n_points = rec.labels.len();
    let points = u16::try_from(n_points)
        .ok()
        .filter(|&n| n <= 32767)
        .ok_or_else(|| too_large("number of points", n_points, 32767))?;
    let n_frames = rec.frames.len();
    let (channels, per_frame) = rec
        .analog
        .as_ref()
        .map(|a| (a.channels(), a.samples_per_frame))
        .unwrap_or((0, 0));
    let analog_words = channels * per_frame;
    let analog_words16 = u16::try_from(analog_words)
        .map_err(|_| too_large("analog values per frame", analog_words, 65535))?;
    let per_frame16 = u16::try_from(per_frame)
        .map_err(|_| too_large("analog samples per frame", per_frame, 65535))?;
    if let Some(a) = &rec.analog
        && a.raw.len() != n_frames * analog_words
    {
        return Err(C3dError::Data {
            reason: format!(
                "{} analog values for {n_frames} frames × {analog_words}",
                a.raw.len()
            ),
        });
    }
    let conversion = Conversion::new(opts.units, LabAxes::MODEL);
    // Negative: float storage. Its magnitude only scales residuals, which we write as 0 or −1.
    let scale: f32 = -1.0;

    let mut w = ParamWriter::default();
    w.group("POINT", "3-D point parameters");
    w.param("POINT", "USED", Value::Int(&[points as i16]))?;
    w.param("POINT", "SCALE", Value::Float(&[scale]))?;
    w.param("POINT", "RATE", Value::Float(&[rec.rate_hz as f32]))?;
    // DATA_START is patched below, once the section size is known.
    w.param("POINT", "DATA_START", Value::Int(&[0]))?;
    // An unsigned word, saturated at 65535: longer recordings are counted by TRIAL:ACTUAL_*_FIELD.
    let frames_word = n_frames.min(65535) as u16 as i16;
    w.param("POINT", "FRAMES", Value::Int(&[frames_word]))?;
    for (k, chunk) in rec.labels.chunks(255).enumerate() {
        let name = if k == 0 {
            "LABELS".to_string()
        } else {
            format!("LABELS{}", k + 1)
        };
        w.param("POINT", &name, Value::Strings(chunk))?;
        let dname = if k == 0 {
            "DESCRIPTIONS".to_string()
        } else {
            format!("DESCRIPTIONS{}", k + 1)
        };
        w.param(
            "POINT",
            &dname,
            Value::Strings(&vec![String::new(); chunk.len()]),
        )?;
    }
    w.param(
        "POINT",
        "UNITS",
        Value::Strings(&[opts.units.as_str().to_string()]),
    )?;
    w.param("POINT", "X_SCREEN", Value::Strings(&["+X".to_string()]))?;
    w.param("POINT", "Y_SCREEN", Value::Strings(&["+Y".to_string()]))?;

    w.group("ANALOG", "Analog data parameters");
    w.param("ANALOG", "USED", Value::Int(&[channels as i16]))?;
    if let Some(a) = &rec.analog {
        if channels > 255 {
            return Err(too_large("analog channels", channels, 255));
        }
        w.param("ANALOG", "LABELS", Value::Strings(&a.labels))?;
        w.param("ANALOG", "DESCRIPTIONS", Value::Strings(&a.descriptions))?;
        w.param("ANALOG", "UNITS", Value::Strings(&a.units))?;
        w.param("ANALOG", "RATE", Value::Float(&[a.rate_hz as f32]))?;
        w.param("ANALOG", "GEN_SCALE", Value::Float(&[a.gen_scale as f32]))?;
        let scale: Vec<f32> = a.scale.iter().map(|&s| s as f32).collect();
        w.param("ANALOG", "SCALE", Value::Float(&scale))?;
        let int_offsets: Option<Vec<i16>> = a
            .offset
            .iter()
            .map(|&o| (o.fract() == 0.0 && o.abs() <= 32767.0).then_some(o as i16))
            .collect();
        match int_offsets {
            Some(o) => w.param("ANALOG", "OFFSET", Value::Int(&o))?,
            None => w.param(
                "ANALOG",
                "OFFSET",
                Value::Float(&a.offset.iter().map(|&o| o as f32).collect::<Vec<_>>()),
            )?,
        }
    } else {
        w.param("ANALOG", "RATE", Value::Float(&[0.0]))?;
        w.param("ANALOG", "GEN_SCALE", Value::Float(&[1.0]))?;
    }

    let n_frames32 = u32::try_from(n_frames)
        .map_err(|_| too_large("number of frames", n_frames, u32::MAX as usize))?;
    w.group("TRIAL", "Trial parameters");
    let field = |v: u32| [(v & 0xffff) as u16 as i16, (v >> 16) as u16 as i16];
    w.param("TRIAL", "ACTUAL_START_FIELD", Value::Int(&field(1)))?;
    w.param(
        "TRIAL",
        "ACTUAL_END_FIELD",
        Value::Int(&field(n_frames32.max(1))),
    )?;

    if !rec.events.is_empty() {
        let n = rec.events.len();
        if n > 255 {
            return Err(too_large("events", n, 255));
        }
        w.group("EVENT", "Event parameters");
        w.param("EVENT", "USED", Value::Int(&[n as i16]))?;
        let pick = |f: fn(&crate::files::Event) -> &str| {
            rec.events
                .iter()
                .map(|e| f(e).to_string())
                .collect::<Vec<_>>()
        };
        w.param("EVENT", "CONTEXTS", Value::Strings(&pick(|e| &e.context)))?;
        w.param("EVENT", "LABELS", Value::Strings(&pick(|e| &e.label)))?;
        w.param(
            "EVENT",
            "DESCRIPTIONS",
            Value::Strings(&pick(|e| &e.description)),
        )?;
        let times: Vec<f32> = rec
            .events
            .iter()
            .flat_map(|e| {
                let minutes = (e.time_s / 60.0).floor();
                [minutes as f32, (e.time_s - 60.0 * minutes) as f32]
            })
            .collect();
        w.param("EVENT", "TIMES", Value::FloatDims(&times, vec![2, n as u8]))?;
    }
    w.group("MANUFACTURER", "Who wrote this file");
    w.param(
        "MANUFACTURER",
        "COMPANY",
        Value::Strings(&["bipmirror".to_string()]),
    )?;
    w.param(
        "MANUFACTURER",
        "SOFTWARE",
        Value::Strings(&[format!("bip_capture {}", env!("CARGO_PKG_VERSION"))]),
    )?;

    let section = w.build()?;
    let data_start = 2 + section.len() / 512;
    let data_start16 = u16::try_from(data_start)
        .ok()
        .filter(|&d| d <= 32767)
        .ok_or_else(|| too_large("data start block", data_start, 32767))?;
    // Same size: only the value changes.
    w.set_int("POINT", "DATA_START", data_start16 as i16);
    let section = w.build()?;

    let mut out =
        Vec::with_capacity(512 + section.len() + n_frames * (16 * n_points + 4 * analog_words));
    out.extend(header(
        rec,
        points,
        analog_words16,
        per_frame16,
        scale,
        data_start16,
    ));
    out.extend(&section);
    for (i, f) in rec.frames.iter().enumerate() {
        for m in &f.markers {
            let (xyz, residual) = match m {
                Some(p) => (conversion.to_lab(p), 0.0f32),
                None => ([0.0; 3], -1.0f32),
            };
            for v in xyz {
                out.extend((v as f32).to_le_bytes());
            }
            out.extend(residual.to_le_bytes());
        }
        if let Some(a) = &rec.analog {
            for v in &a.raw[i * analog_words..(i + 1) * analog_words] {
                out.extend(v.to_le_bytes());
            }
        }
    }
    out.resize(out.len().div_ceil(512) * 512, 0);
    Ok(out)
}

fn header(
    rec: &Recording,
    points: u16,
    analog_words: u16,
    per_frame: u16,
    scale: f32,
    data_start: u16,
) -> [u8; 512] {
    let mut h = [0u8; 512];
    h[0] = 2;
    h[1] = 0x50;
    let put16 = |h: &mut [u8; 512], word: usize, v: u16| {
        h[2 * word..2 * word + 2].copy_from_slice(&v.to_le_bytes())
    };
    put16(&mut h, 1, points);
    put16(&mut h, 2, analog_words);
    put16(&mut h, 3, 1);
    put16(&mut h, 4, rec.frames.len().min(65535) as u16);
    put16(&mut h, 8, data_start);
    put16(&mut h, 9, per_frame);
    h[12..16].copy_from_slice(&scale.to_le_bytes());
    h[20..24].copy_from_slice(&(rec.rate_hz as f32).to_le_bytes());
    let n_events = rec.events.len().min(18);
    put16(&mut h, 149, 12345);
    put16(&mut h, 150, n_events as u16);
    for (i, e) in rec.events.iter().take(18).enumerate() {
        h[304 + 4 * i..308 + 4 * i].copy_from_slice(&(e.time_s as f32).to_le_bytes());
        let mut label = [b' '; 4];
        for (d, s) in label.iter_mut().zip(e.label.bytes().filter(u8::is_ascii)) {
            *d = s;
        }
        h[396 + 4 * i..400 + 4 * i].copy_from_slice(&label);
    }
    h
}
