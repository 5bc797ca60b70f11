//! The PCD header: `FIELDS`, `SIZE`, `TYPE`, `COUNT`, `WIDTH`, `HEIGHT`, `POINTS` and
//! `DATA`, checked against each other, with the byte offset of the body.

use crate::lines::{invalid, parse_error};
use crate::IoError;
use std::path::Path;

/// A field's numeric kind (`TYPE` F, I or U).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Kind {
    Float,
    Signed,
    Unsigned,
}

/// One field of a point record.
#[derive(Clone, Debug)]
pub(super) struct Field {
    pub(super) name: String,
    pub(super) size: usize,
    pub(super) kind: Kind,
    pub(super) count: usize,
    /// Byte offset within a binary point record.
    pub(super) offset: usize,
}

/// The body's encoding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Data {
    Ascii,
    Binary,
    Compressed,
}

/// A parsed header.
pub(super) struct Header {
    pub(super) fields: Vec<Field>,
    pub(super) points: usize,
    pub(super) data: Data,
    /// Byte offset of the body.
    pub(super) body: usize,
    pub(super) record: usize,
}

/// Parse the header at the start of `bytes`.
pub(super) fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, IoError> {
    let (mut names, mut sizes, mut types, mut counts) = (None, None, None, None);
    let (mut width, mut height, mut points) = (None, 1usize, None);
    let mut pos = 0;
    let mut line_no = 0;
    while pos < bytes.len() {
        let end = bytes[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |e| pos + e);
        line_no += 1;
        let line = String::from_utf8_lossy(&bytes[pos..end]).trim().to_string();
        pos = (end + 1).min(bytes.len());
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let mut it = line.split_whitespace();
        let key = it.next().unwrap_or("").to_ascii_uppercase();
        let rest: Vec<String> = it.map(str::to_string).collect();
        let nums = |what: &str| -> Result<Vec<usize>, IoError> {
            rest.iter()
                .map(|s| {
                    s.parse::<usize>().map_err(|_| {
                        parse_error(path, line_no, format!("{what}: '{s}' is not a count"))
                    })
                })
                .collect()
        };
        match key.as_str() {
            "VERSION" | "VIEWPOINT" => {}
            "FIELDS" | "COLUMNS" => names = Some(rest.clone()),
            "SIZE" => sizes = Some(nums("SIZE")?),
            "TYPE" => types = Some(rest.clone()),
            "COUNT" => counts = Some(nums("COUNT")?),
            "WIDTH" => width = nums("WIDTH")?.first().copied(),
            "HEIGHT" => height = nums("HEIGHT")?.first().copied().unwrap_or(1),
            "POINTS" => points = nums("POINTS")?.first().copied(),
            "DATA" => {
                let data = match rest.first().map(|s| s.to_ascii_lowercase()).as_deref() {
                    Some("ascii") => Data::Ascii,
                    Some("binary") => Data::Binary,
                    Some("binary_compressed") => Data::Compressed,
                    other => {
                        return Err(parse_error(
                            path,
                            line_no,
                            format!("DATA {other:?}: expected ascii, binary or binary_compressed"),
                        ))
                    }
                };
                let names = names.ok_or_else(|| invalid(path, "PCD header has no FIELDS line"))?;
                let n = names.len();
                let sizes = sizes.ok_or_else(|| invalid(path, "PCD header has no SIZE line"))?;
                let types = types.ok_or_else(|| invalid(path, "PCD header has no TYPE line"))?;
                let counts = counts.unwrap_or_else(|| vec![1; n]);
                if sizes.len() != n || types.len() != n || counts.len() != n {
                    return Err(invalid(
                        path,
                        format!(
                            "PCD header lists {n} FIELDS but {} SIZE, {} TYPE and {} COUNT entries",
                            sizes.len(),
                            types.len(),
                            counts.len()
                        ),
                    ));
                }
                let mut fields = Vec::with_capacity(n);
                let mut offset = 0usize;
                for k in 0..n {
                    let kind = match types[k].as_str() {
                        "F" if sizes[k] == 4 || sizes[k] == 8 => Kind::Float,
                        "I" if matches!(sizes[k], 1 | 2 | 4 | 8) => Kind::Signed,
                        "U" if matches!(sizes[k], 1 | 2 | 4 | 8) => Kind::Unsigned,
                        t => {
                            return Err(invalid(
                                path,
                                format!(
                                "field '{}' has TYPE {t} SIZE {}: expected F 4/8, I or U 1/2/4/8",
                                names[k], sizes[k]
                            ),
                            ))
                        }
                    };
                    if counts[k] == 0 || counts[k] > 4096 {
                        return Err(invalid(
                            path,
                            format!("field '{}' has COUNT {}", names[k], counts[k]),
                        ));
                    }
                    fields.push(Field {
                        name: names[k].to_ascii_lowercase(),
                        size: sizes[k],
                        kind,
                        count: counts[k],
                        offset,
                    });
                    offset += sizes[k] * counts[k];
                }
                let declared = width.map(|w| w.saturating_mul(height));
                let points = match (points, declared) {
                    // WIDTH 0 (HEIGHT 0) beside a POINTS count: the writer left the
                    // organisation unset (mlcc's Livox captures); POINTS is unambiguous, as
                    // PCL reads such files.
                    (Some(p), Some(0)) => p,
                    (Some(p), Some(d)) if p != d => return Err(invalid(path, format!("header says POINTS {p} but WIDTH x HEIGHT = {d}: the header is inconsistent"))),
                    (Some(p), _) => p,
                    (None, Some(d)) => d,
                    (None, None) => return Err(invalid(path, "PCD header has neither POINTS nor WIDTH")),
                };
                return Ok(Header {
                    fields,
                    points,
                    data,
                    body: pos,
                    record: offset,
                });
            }
            _ => {
                return Err(parse_error(
                    path,
                    line_no,
                    format!("unknown PCD header line '{key}': is this a PCD file?"),
                ))
            }
        }
    }
    Err(invalid(
        path,
        "no DATA line: the PCD header is incomplete or the file is not a PCD",
    ))
}
