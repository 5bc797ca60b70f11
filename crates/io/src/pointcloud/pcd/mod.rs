//! PCD (Point Cloud Library) files: `ascii`, `binary` and `binary_compressed`, any field layout.
//!
//! Written here rather than with `pcd-rs` because that crate decodes a `Vec` per field per
//! point (allocation-bound on 100k-point scans) and reports no byte offsets; the format is a
//! text header and one of three simple bodies. Keeps x y z and, when present, intensity
//! (`intensity`, `i`, `reflectivity`), per-point time (`t` as nanoseconds when unsigned,
//! `time`/`timestamp`/`offset_time` as seconds) and ring (`ring`, `channel`, `line`).

mod header;

use super::lzf;
use crate::lines::invalid;
use crate::IoError;
use header::{parse_header, Data, Field, Header, Kind};
use lidarcal_core::{PointCloud, Vec3};
use std::path::Path;

fn read_value(b: &[u8], kind: Kind) -> f64 {
    match (kind, b.len()) {
        (Kind::Float, 4) => f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (Kind::Float, 8) => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]),
        (Kind::Signed, 1) => b[0] as i8 as f64,
        (Kind::Signed, 2) => i16::from_le_bytes([b[0], b[1]]) as f64,
        (Kind::Signed, 4) => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (Kind::Signed, 8) => {
            i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f64
        }
        (Kind::Unsigned, 1) => b[0] as f64,
        (Kind::Unsigned, 2) => u16::from_le_bytes([b[0], b[1]]) as f64,
        (Kind::Unsigned, 4) => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
        (Kind::Unsigned, 8) => {
            u64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f64
        }
        _ => f64::NAN,
    }
}

/// Column-major values of the first element of each wanted field.
struct Columns {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    intensity: Option<Vec<f64>>,
    time: Option<(Vec<f64>, f64)>,
    ring: Option<Vec<f64>>,
}

fn find<'a>(fields: &'a [Field], names: &[&str]) -> Option<&'a Field> {
    names
        .iter()
        .find_map(|n| fields.iter().find(|f| f.name == *n))
}

/// Seconds per unit of a time field: unsigned `t` is nanoseconds (Ouster), else seconds.
fn time_scale(f: &Field) -> f64 {
    if f.kind == Kind::Unsigned || f.kind == Kind::Signed {
        1e-9
    } else {
        1.0
    }
}

fn wanted(h: &Header, path: &Path) -> Result<[Option<Field>; 6], IoError> {
    let get = |n: &[&str]| find(&h.fields, n).cloned();
    let (x, y, z) = (get(&["x"]), get(&["y"]), get(&["z"]));
    if x.is_none() || y.is_none() || z.is_none() {
        return Err(invalid(path, "PCD has no x, y, z fields"));
    }
    Ok([
        x,
        y,
        z,
        get(&["intensity", "i", "reflectivity"]),
        get(&["t", "time", "timestamp", "offset_time"]),
        get(&["ring", "channel", "line"]),
    ])
}

fn columns_binary(
    h: &Header,
    body: &[u8],
    w: &[Option<Field>; 6],
    points: usize,
    column_major: bool,
) -> Columns {
    let col = |f: &Option<Field>| -> Option<Vec<f64>> {
        let f = f.as_ref()?;
        Some(
            (0..points)
                .map(|i| {
                    let at = if column_major {
                        f.offset * points + i * f.size * f.count
                    } else {
                        i * h.record + f.offset
                    };
                    read_value(&body[at..at + f.size], f.kind)
                })
                .collect(),
        )
    };
    Columns {
        x: col(&w[0]).unwrap_or_default(),
        y: col(&w[1]).unwrap_or_default(),
        z: col(&w[2]).unwrap_or_default(),
        intensity: col(&w[3]),
        time: col(&w[4]).map(|v| {
            (
                v,
                time_scale(w[4].as_ref().unwrap_or_else(|| unreachable!())),
            )
        }),
        ring: col(&w[5]),
    }
}

fn columns_ascii(
    path: &Path,
    h: &Header,
    body: &[u8],
    w: &[Option<Field>; 6],
) -> Result<(Columns, usize), IoError> {
    let text = String::from_utf8_lossy(body);
    let per_point: usize = h.fields.iter().map(|f| f.count).sum();
    // Token index of each wanted field.
    let index = |f: &Option<Field>| {
        f.as_ref().map(|f| {
            h.fields
                .iter()
                .take_while(|g| g.name != f.name)
                .map(|g| g.count)
                .sum::<usize>()
        })
    };
    let idx: Vec<Option<usize>> = w.iter().map(index).collect();
    let mut cols: Vec<Vec<f64>> = (0..6)
        .map(|_| Vec::with_capacity(h.points.min(1 << 24)))
        .collect();
    let mut rows = 0;
    for (k, line) in text.lines().enumerate() {
        let tokens: Vec<&str> = line.split_whitespace().collect();
        if tokens.is_empty() {
            continue;
        }
        if tokens.len() != per_point {
            return Err(invalid(
                path,
                format!(
                    "ascii point {} has {} values, expected {per_point}",
                    k + 1,
                    tokens.len()
                ),
            ));
        }
        for (c, i) in idx.iter().enumerate() {
            if let Some(i) = i {
                let v = tokens[*i].parse::<f64>().unwrap_or(f64::NAN);
                cols[c].push(v);
            }
        }
        rows += 1;
    }
    let mut it = cols.into_iter();
    let mut next = || it.next().unwrap_or_default();
    let (x, y, z, i, t, r) = (next(), next(), next(), next(), next(), next());
    let opt = |v: Vec<f64>, f: &Option<Field>| f.as_ref().map(|_| v);
    Ok((
        Columns {
            x,
            y,
            z,
            intensity: opt(i, &w[3]),
            time: w[4].as_ref().map(|f| (t, time_scale(f))),
            ring: opt(r, &w[5]),
        },
        rows,
    ))
}

/// What the reader skipped or noticed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PcdNotes {
    /// The header's POINTS differs from the points found (ascii only; binary is an error).
    pub declared_points: Option<usize>,
}

/// Parse a PCD file's bytes; `path` names it in messages.
pub fn parse_pcd(path: &Path, bytes: &[u8]) -> Result<(PointCloud, PcdNotes), IoError> {
    let h = parse_header(path, bytes)?;
    let w = wanted(&h, path)?;
    let body = &bytes[h.body..];
    let mut notes = PcdNotes::default();
    let cols = match h.data {
        Data::Ascii => {
            let (c, rows) = columns_ascii(path, &h, body, &w)?;
            if rows != h.points {
                notes.declared_points = Some(h.points);
            }
            c
        }
        Data::Binary => {
            let need = h
                .points
                .checked_mul(h.record)
                .ok_or_else(|| invalid(path, "POINTS x record size overflows"))?;
            if body.len() < need {
                return Err(invalid(path, format!("truncated: the header promises {} points of {} bytes ({need} bytes) but only {} bytes follow; the file is cut short or the header's POINTS is wrong", h.points, h.record, body.len())));
            }
            columns_binary(&h, body, &w, h.points, false)
        }
        Data::Compressed => {
            let word = |k: usize| {
                body.get(k..k + 4)
                    .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize)
            };
            let (Some(comp), Some(raw)) = (word(0), word(4)) else {
                return Err(invalid(
                    path,
                    "truncated binary_compressed body: no size words",
                ));
            };
            let need = h
                .points
                .checked_mul(h.record)
                .ok_or_else(|| invalid(path, "POINTS x record size overflows"))?;
            if raw != need {
                return Err(invalid(path, format!("binary_compressed body decompresses to {raw} bytes but the header promises {} points of {} bytes ({need}); the header's POINTS is wrong", h.points, h.record)));
            }
            let data = body.get(8..8 + comp).ok_or_else(|| {
                invalid(
                    path,
                    format!(
                        "truncated: {comp} compressed bytes announced, {} present",
                        body.len().saturating_sub(8)
                    ),
                )
            })?;
            let plain = lzf::decompress(data, raw).ok_or_else(|| {
                invalid(
                    path,
                    "corrupt binary_compressed data (LZF stream does not decode)",
                )
            })?;
            columns_binary(&h, &plain, &w, h.points, true)
        }
    };
    Ok((to_cloud(cols), notes))
}

fn to_cloud(c: Columns) -> PointCloud {
    let points =
        c.x.iter()
            .zip(&c.y)
            .zip(&c.z)
            .map(|((x, y), z)| Vec3::new(*x, *y, *z))
            .collect();
    PointCloud {
        points,
        intensity: c
            .intensity
            .map(|v| v.into_iter().map(|x| x as f32).collect()),
        time_s: c.time.map(|(v, s)| v.into_iter().map(|x| x * s).collect()),
        ring: c.ring.map(|v| {
            v.into_iter()
                .map(|x| {
                    if x.is_finite() && x >= 0.0 {
                        x.min(65535.0) as u16
                    } else {
                        0
                    }
                })
                .collect()
        }),
    }
}
