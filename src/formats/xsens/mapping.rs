//! Which sensor is on which segment: an OpenSense `myIMUMappings.xml`, or
//! gaitq's own `mapping.txt` (lines `<sensor id> <segment>`, `#` comments).

use super::err;
use crate::formats::imu_names::{any_segment, opensense_segment};
use crate::formats::{ReadError, open};
use crate::kinematics::Segment;
use std::io::BufRead;
use std::path::Path;

/// Sensor id → segment, and the trial prefix when the mapping names one.
pub type Mapping = (Vec<(String, Segment)>, Option<String>);

/// Sensor id → segment, and the trial prefix if the mapping names one.
pub fn read_mapping(dir: &Path) -> Result<Mapping, ReadError> {
    let xml = dir.join("myIMUMappings.xml");
    if xml.exists() {
        return read_opensense_mapping(&xml);
    }
    let txt = dir.join("mapping.txt");
    if txt.exists() {
        let mut out = Vec::new();
        for (i, line) in open(&txt)?.lines().enumerate() {
            let line = line.map_err(|source| ReadError::Io {
                source_name: txt.display().to_string(),
                source,
            })?;
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let mut parts = line.split_whitespace();
            let (Some(id), Some(seg), None) = (parts.next(), parts.next(), parts.next()) else {
                return Err(err(&txt, i + 1, None, "expected `<sensor id> <segment>`"));
            };
            let segment = any_segment(seg).ok_or_else(|| {
                err(
                    &txt,
                    i + 1,
                    Some("segment"),
                    format!("unknown segment `{seg}`"),
                )
            })?;
            out.push((id.trim_start_matches('_').to_owned(), segment));
        }
        return Ok((out, None));
    }
    Err(err(
        dir,
        0,
        None,
        "no myIMUMappings.xml or mapping.txt: which sensor is on which segment?",
    ))
}

fn read_opensense_mapping(path: &Path) -> Result<Mapping, ReadError> {
    use quick_xml::events::Event;
    let text = std::fs::read_to_string(path).map_err(|source| ReadError::Io {
        source_name: path.display().to_string(),
        source,
    })?;
    let mut reader = quick_xml::Reader::from_str(&text);
    let line_at = |pos: u64| text[..(pos as usize).min(text.len())].matches('\n').count() + 1;
    let (mut current, mut tag) = (None::<String>, String::new());
    let (mut out, mut prefix) = (Vec::new(), None);
    loop {
        let pos = reader.buffer_position();
        match reader.read_event() {
            Err(e) => {
                return Err(err(
                    path,
                    line_at(pos),
                    None,
                    format!("not well-formed XML: {e}"),
                ));
            }
            Ok(Event::Eof) => break,
            Ok(Event::Start(e)) => {
                tag = e.name().as_ref().to_owned();
                if tag == "ExperimentalSensor" {
                    current = e
                        .attributes()
                        .flatten()
                        .find(|a| a.key.as_ref() == "name")
                        .map(|a| a.value.trim_start_matches('_').to_owned());
                }
            }
            Ok(Event::Text(t)) => {
                let value = t.trim().to_owned();
                if tag == "trial_prefix" && !value.is_empty() {
                    prefix = Some(value);
                } else if tag == "name_in_model" && !value.is_empty() {
                    let id = current.clone().ok_or_else(|| {
                        err(
                            path,
                            line_at(pos),
                            Some("name_in_model"),
                            "outside an ExperimentalSensor",
                        )
                    })?;
                    if let Some(seg) = opensense_segment(&value) {
                        out.push((id, seg));
                    }
                }
            }
            Ok(Event::End(_)) => tag.clear(),
            Ok(_) => {}
        }
    }
    Ok((out, prefix))
}
