//! The parts of QTM's parameter XML (`GetParameters General 3D`) a marker stream needs: the
//! capture frequency (`<General><Frequency>`), the lab's up axis (`<The_3D><AxisUpwards>`) and
//! the labels in trajectory order (`<The_3D><Label><Name>`), read by plain tag search (no
//! attributes or namespaces are involved) with the five XML entities decoded; and the same
//! document written for the emulator.

use crate::files::Axis;
use thiserror::Error;

/// What the parameters say.
#[derive(Clone, Debug, PartialEq)]
pub struct Parameters {
    pub frequency_hz: Option<f64>,
    pub up: Axis,
    pub labels: Vec<String>,
}

#[derive(Debug, Error, PartialEq)]
pub enum XmlError {
    #[error("the parameters have no <The_3D> section")]
    No3d,
    #[error("<{tag}> holds {text:?}, not {expected}")]
    BadValue {
        tag: &'static str,
        text: String,
        expected: &'static str,
    },
}

/// The text between `<tag>` and `</tag>` (the first such element), if any.
fn element<'a>(xml: &'a str, tag: &str) -> Option<&'a str> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    let start = xml.find(&open)? + open.len();
    let len = xml[start..].find(&close)?;
    Some(&xml[start..start + len])
}

/// Every `<tag>…</tag>` element's text, in order.
fn elements<'a>(xml: &'a str, tag: &str) -> Vec<&'a str> {
    let open = format!("<{tag}>");
    let close = format!("</{tag}>");
    let mut out = Vec::new();
    let mut rest = xml;
    while let Some(i) = rest.find(&open) {
        let body = &rest[i + open.len()..];
        let Some(j) = body.find(&close) else { break };
        out.push(&body[..j]);
        rest = &body[j + close.len()..];
    }
    out
}

fn unescape(s: &str) -> String {
    s.trim()
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&quot;", "\"")
        .replace("&apos;", "'")
        .replace("&amp;", "&")
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// Reads the parameters QTM sends for `GetParameters General 3D`.
pub fn parse_parameters(xml: &str) -> Result<Parameters, XmlError> {
    let the_3d = element(xml, "The_3D").ok_or(XmlError::No3d)?;
    let frequency_hz = match element(xml, "General").and_then(|g| element(g, "Frequency")) {
        None => None,
        Some(t) => Some(
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|f| f.is_finite() && *f > 0.0)
                .ok_or_else(|| XmlError::BadValue {
                    tag: "Frequency",
                    text: t.to_string(),
                    expected: "a positive number",
                })?,
        ),
    };
    let up = match element(the_3d, "AxisUpwards") {
        None => Axis::Z,
        Some(t) => t.parse::<Axis>().map_err(|_| XmlError::BadValue {
            tag: "AxisUpwards",
            text: t.to_string(),
            expected: "one of +X, -X, +Y, -Y, +Z, -Z",
        })?,
    };
    let labels = elements(the_3d, "Label")
        .into_iter()
        .map(|l| element(l, "Name").map(unescape).unwrap_or_default())
        .collect();
    Ok(Parameters {
        frequency_hz,
        up,
        labels,
    })
}

/// The parameter document for protocol `version` (e.g. `1.25`).
pub fn write_parameters(version: &str, p: &Parameters) -> String {
    let mut x = format!("<QTM_Parameters_Ver_{version}>\n");
    if let Some(f) = p.frequency_hz {
        x += &format!("<General>\n<Frequency>{f}</Frequency>\n</General>\n");
    }
    x += &format!(
        "<The_3D>\n<AxisUpwards>{}</AxisUpwards>\n<Labels>{}</Labels>\n",
        p.up,
        p.labels.len()
    );
    for l in &p.labels {
        x += &format!(
            "<Label>\n<Name>{}</Name>\n<RGBColor>65280</RGBColor>\n<Trajectory_Type>Measured</Trajectory_Type>\n</Label>\n",
            escape(l)
        );
    }
    x += &format!("</The_3D>\n</QTM_Parameters_Ver_{version}>\n");
    x
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_a_qtm_document_and_its_own() {
        let xml = "<QTM_Parameters_Ver_1.25>\n<General>\n<Frequency>100</Frequency>\n\
            <External_Timestamp><Frequency>30</Frequency></External_Timestamp></General>\n\
            <The_3D>\n<AxisUpwards>+Z</AxisUpwards>\n<Labels>2</Labels>\n\
            <Label>\n<Name>VF_Spine</Name>\n<RGBColor>2124031</RGBColor>\n</Label>\n\
            <Label>\n<Name>Table &amp; 1</Name>\n</Label>\n<Bones></Bones>\n</The_3D>\n\
            </QTM_Parameters_Ver_1.25>";
        let p = parse_parameters(xml).unwrap();
        assert_eq!(p.frequency_hz, Some(100.0));
        assert_eq!(p.up, Axis::Z);
        assert_eq!(p.labels, ["VF_Spine", "Table & 1"]);
        assert_eq!(parse_parameters(&write_parameters("1.25", &p)), Ok(p));
        assert_eq!(parse_parameters("<General/>"), Err(XmlError::No3d));
        assert!(matches!(
            parse_parameters("<The_3D><AxisUpwards>up</AxisUpwards></The_3D>"),
            Err(XmlError::BadValue { .. })
        ));
    }
}
