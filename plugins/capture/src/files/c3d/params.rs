//! The C3D parameter section: groups and typed parameters, parsed with every length checked
//! against the bytes present, and built back for writing (Intel).

use super::C3dError;
use super::number::{Processor, Reader};

/// One parameter, its data kept raw until asked for in a type.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    pub group: String,
    pub name: String,
    /// −1 char, 1 byte, 2 int16, 4 float.
    pub kind: i8,
    pub dims: Vec<u8>,
    pub data: Vec<u8>,
    pub description: String,
}

/// All parameters of a file, looked up by (group, name), case-insensitively.
#[derive(Clone, Debug, Default)]
pub struct Params {
    pub proc: Option<Processor>,
    pub params: Vec<Param>,
    pub groups: Vec<String>,
}

fn text(bytes: &[u8]) -> String {
    // Latin-1: every byte is one char, so no file is rejected over its text encoding.
    bytes
        .iter()
        .map(|&b| b as char)
        .collect::<String>()
        .trim_end_matches(['\0', ' '])
        .to_string()
}

impl Params {
    /// Parses the section starting at `start` (its 4-byte header included).
    ///
    /// An item's offset to the next item is trusted when it lands inside the section (its block
    /// count from the section header); otherwise the next item is taken to start right after
    /// this one (some SGI writers stored a few offsets in the wrong byte order).
    pub fn parse(bytes: &[u8], start: usize, proc: Processor) -> Result<Params, C3dError> {
        let r = Reader { bytes, proc };
        let limit = match r.u8(start + 2) {
            Some(n) if n > 0 => (start + 512 * n as usize).min(bytes.len()),
            _ => bytes.len(),
        };
        let bad = |offset: usize, reason: &str| C3dError::Parameter {
            offset,
            reason: reason.to_string(),
        };
        let mut groups: Vec<(i16, String)> = Vec::new();
        let mut raw: Vec<(i16, Param)> = Vec::new();
        let mut pos = start + 4;
        loop {
            let (Some(nlen), Some(id)) = (r.u8(pos), r.u8(pos + 1)) else {
                return Err(bad(pos, "parameter section runs past the end of the file"));
            };
            let (nlen, id) = (nlen as i8, id as i8);
            if nlen == 0 || id == 0 {
                break;
            }
            let len = nlen.unsigned_abs() as usize;
            let name = bytes
                .get(pos + 2..pos + 2 + len)
                .ok_or_else(|| bad(pos, "name past the end of the file"))?;
            if name.iter().any(|&b| b < 0x20 || b == 0x7f) {
                return Err(bad(
                    pos,
                    "group or parameter name holds control bytes (corrupt section)",
                ));
            }
            let name = text(name).to_ascii_uppercase();
            let off_pos = pos + 2 + len;
            let offset = r
                .u16(off_pos)
                .ok_or_else(|| bad(off_pos, "offset past the end of the file"))?
                as usize;
            let mut p = off_pos + 2;
            let item_end;
            if id < 0 {
                let dlen = r
                    .u8(p)
                    .ok_or_else(|| bad(p, "group description past the end"))?
                    as usize;
                item_end = p + 1 + dlen;
                // As i16: group id −128 has no positive i8.
                groups.push((-(id as i16), name));
            } else {
                let kind = r
                    .u8(p)
                    .ok_or_else(|| bad(p, "parameter type past the end"))?
                    as i8;
                if !matches!(kind, -1 | 1 | 2 | 4) {
                    return Err(bad(p, &format!("parameter {name} has unknown type {kind}")));
                }
                let ndims = r
                    .u8(p + 1)
                    .ok_or_else(|| bad(p, "dimensions past the end"))?
                    as usize;
                let dims = bytes
                    .get(p + 2..p + 2 + ndims)
                    .ok_or_else(|| bad(p, "dimensions past the end"))?
                    .to_vec();
                p += 2 + ndims;
                let count = dims
                    .iter()
                    .try_fold(1usize, |acc, &d| acc.checked_mul(d as usize));
                let size = count.and_then(|c| c.checked_mul(kind.unsigned_abs() as usize));
                let data = size
                    .and_then(|s| bytes.get(p..p.checked_add(s)?))
                    .ok_or_else(|| {
                        bad(p, &format!("data of {name} runs past the end of the file"))
                    })?
                    .to_vec();
                p += data.len();
                let dlen = r.u8(p).unwrap_or(0) as usize;
                let description = bytes.get(p + 1..p + 1 + dlen).map(text).unwrap_or_default();
                item_end = p + 1 + dlen;
                raw.push((
                    id as i16,
                    Param {
                        group: String::new(),
                        name,
                        kind,
                        dims,
                        data,
                        description,
                    },
                ));
            }
            if offset == 0 {
                break;
            }
            pos = if off_pos + offset <= limit {
                off_pos + offset
            } else {
                item_end
            };
        }
        let params = raw
            .into_iter()
            .map(|(id, mut p)| {
                p.group = groups
                    .iter()
                    .find(|(g, _)| *g == id)
                    .map(|(_, n)| n.clone())
                    .unwrap_or_else(|| format!("#{id}"));
                p
            })
            .collect();
        Ok(Params {
            proc: Some(proc),
            params,
            groups: groups.into_iter().map(|(_, n)| n).collect(),
        })
    }

    pub fn get(&self, group: &str, name: &str) -> Option<&Param> {
        self.params
            .iter()
            .find(|p| p.group.eq_ignore_ascii_case(group) && p.name.eq_ignore_ascii_case(name))
    }

    fn proc(&self) -> Processor {
        self.proc.unwrap_or(Processor::Intel)
    }

    /// Numbers of a numeric parameter (int16 read signed), as f64.
    pub fn numbers(&self, group: &str, name: &str) -> Option<Vec<f64>> {
        let p = self.get(group, name)?;
        let proc = self.proc();
        Some(match p.kind {
            1 => p.data.iter().map(|&b| b as f64).collect(),
            2 => p
                .data
                .chunks_exact(2)
                .map(|c| proc.i16([c[0], c[1]]) as f64)
                .collect(),
            4 => p
                .data
                .chunks_exact(4)
                .map(|c| proc.f32([c[0], c[1], c[2], c[3]]) as f64)
                .collect(),
            _ => return None,
        })
    }

    /// Numbers of a parameter whose int16 values are counts (read unsigned: 0..65535).
    pub fn counts(&self, group: &str, name: &str) -> Option<Vec<f64>> {
        let p = self.get(group, name)?;
        if p.kind != 2 {
            return self.numbers(group, name);
        }
        let proc = self.proc();
        Some(
            p.data
                .chunks_exact(2)
                .map(|c| proc.u16([c[0], c[1]]) as f64)
                .collect(),
        )
    }

    /// First number of a parameter, if it has one.
    pub fn first(&self, group: &str, name: &str) -> Option<f64> {
        self.numbers(group, name)?.first().copied()
    }

    /// Strings of a char parameter: the first dimension is the string length.
    pub fn strings(&self, group: &str, name: &str) -> Option<Vec<String>> {
        let p = self.get(group, name)?;
        if p.kind != -1 {
            return None;
        }
        let width = p.dims.first().map(|&d| d as usize).unwrap_or(p.data.len());
        if width == 0 {
            return Some(Vec::new());
        }
        Some(
            p.data
                .chunks(width)
                .map(|c| text(c).trim().to_string())
                .collect(),
        )
    }
}

/// Builds an Intel parameter section.
#[derive(Default)]
pub struct ParamWriter {
    groups: Vec<(String, String)>,
    items: Vec<(usize, String, i8, Vec<u8>, Vec<u8>)>,
}

/// Data of one parameter to write.
pub enum Value<'a> {
    Int(&'a [i16]),
    Float(&'a [f32]),
    /// Values with explicit dimensions (first index fastest).
    FloatDims(&'a [f32], Vec<u8>),
    /// Strings padded to a common width.
    Strings(&'a [String]),
}

impl ParamWriter {
    /// Adds a group (once) and returns its id.
    pub fn group(&mut self, name: &str, desc: &str) -> usize {
        if let Some(i) = self.groups.iter().position(|(n, _)| n == name) {
            return i + 1;
        }
        self.groups.push((name.to_string(), desc.to_string()));
        self.groups.len()
    }

    /// Adds a parameter; `Err` if a dimension does not fit the format (255 per dimension).
    pub fn param(&mut self, group: &str, name: &str, value: Value<'_>) -> Result<(), C3dError> {
        let gid = self.group(group, "");
        let too_many = |n: usize| C3dError::TooLarge {
            what: format!("{group}:{name}"),
            value: n,
            limit: 255,
        };
        let dim = |n: usize| u8::try_from(n).map_err(|_| too_many(n));
        let (kind, dims, data): (i8, Vec<u8>, Vec<u8>) = match value {
            Value::Int(v) if v.len() == 1 => (2, vec![], v[0].to_le_bytes().to_vec()),
            Value::Int(v) => (
                2,
                vec![dim(v.len())?],
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
            Value::Float(v) if v.len() == 1 => (4, vec![], v[0].to_le_bytes().to_vec()),
            Value::Float(v) => (
                4,
                vec![dim(v.len())?],
                v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            ),
            Value::FloatDims(v, dims) => {
                (4, dims, v.iter().flat_map(|x| x.to_le_bytes()).collect())
            }
            Value::Strings(s) => {
                let width = s.iter().map(|x| x.len()).max().unwrap_or(0).max(1);
                let mut data = Vec::with_capacity(width * s.len());
                for x in s {
                    data.extend(x.bytes().map(|b| if b.is_ascii() { b } else { b'?' }));
                    data.resize(data.len() + width - x.len(), b' ');
                }
                if s.len() == 1 {
                    (-1, vec![dim(width)?], data)
                } else {
                    (-1, vec![dim(width)?, dim(s.len())?], data)
                }
            }
        };
        self.items.push((gid, name.to_string(), kind, dims, data));
        Ok(())
    }

    /// Replaces the value of a scalar int16 parameter added before.
    pub fn set_int(&mut self, group: &str, name: &str, v: i16) {
        let Some(gid) = self.groups.iter().position(|(n, _)| n == group) else {
            return;
        };
        for item in self
            .items
            .iter_mut()
            .filter(|it| it.0 == gid + 1 && it.1 == name && it.2 == 2)
        {
            item.4 = v.to_le_bytes().to_vec();
        }
    }

    /// The section bytes (header included), padded to whole 512-byte blocks.
    pub fn build(&self) -> Result<Vec<u8>, C3dError> {
        let mut out = vec![1u8, 0x50, 0, Processor::Intel.code()];
        let push = |out: &mut Vec<u8>, name: &str, id: i8, body: &[u8]| -> Result<(), C3dError> {
            let too_long = C3dError::TooLarge {
                what: format!("parameter {name}"),
                value: body.len(),
                limit: 32767,
            };
            out.push(name.len() as u8);
            out.push(id as u8);
            out.extend(name.bytes());
            let offset = u16::try_from(body.len() + 2)
                .ok()
                .filter(|&o| o <= 32767)
                .ok_or(too_long)?;
            out.extend(offset.to_le_bytes());
            out.extend(body);
            Ok(())
        };
        for (i, (name, desc)) in self.groups.iter().enumerate() {
            let mut body = vec![desc.len() as u8];
            body.extend(desc.bytes());
            push(&mut out, name, -((i + 1) as i8), &body)?;
            for (gid, pname, kind, dims, data) in self.items.iter().filter(|it| it.0 == i + 1) {
                let mut body = vec![*kind as u8, dims.len() as u8];
                body.extend(dims);
                body.extend(data);
                body.push(0);
                push(&mut out, pname, *gid as i8, &body)?;
            }
        }
        // A zero name length ends the section for every reader.
        out.extend([0, 0]);
        let blocks = out.len().div_ceil(512);
        out[2] = u8::try_from(blocks).map_err(|_| C3dError::TooLarge {
            what: "parameter section (blocks)".into(),
            value: blocks,
            limit: 255,
        })?;
        out.resize(blocks * 512, 0);
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn written_parameters_parse_back() {
        let mut w = ParamWriter::default();
        w.param("POINT", "USED", Value::Int(&[3])).unwrap();
        w.param(
            "POINT",
            "LABELS",
            Value::Strings(&["A".into(), "LONGER".into()]),
        )
        .unwrap();
        w.param(
            "EVENT",
            "TIMES",
            Value::FloatDims(&[0.0, 1.5, 0.0, 2.25], vec![2, 2]),
        )
        .unwrap();
        let bytes = w.build().unwrap();
        assert_eq!(bytes.len() % 512, 0);
        let p = Params::parse(&bytes, 0, Processor::Intel).unwrap();
        assert_eq!(p.first("point", "used"), Some(3.0));
        assert_eq!(p.strings("POINT", "LABELS").unwrap(), ["A", "LONGER"]);
        assert_eq!(p.numbers("EVENT", "TIMES").unwrap(), [0.0, 1.5, 0.0, 2.25]);
        assert_eq!(p.groups, ["POINT", "EVENT"]);
    }

    #[test]
    fn truncated_sections_are_errors_not_panics() {
        let mut w = ParamWriter::default();
        w.param("POINT", "LABELS", Value::Strings(&["A".into(), "B".into()]))
            .unwrap();
        let bytes = w.build().unwrap();
        let used = bytes.iter().rposition(|&b| b != 0).unwrap();
        for cut in 4..used {
            assert!(
                Params::parse(&bytes[..cut], 0, Processor::Intel).is_err(),
                "cut at {cut}"
            );
        }
    }
}
