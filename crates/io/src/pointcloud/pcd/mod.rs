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

/// The decoder of one field's value, chosen once per field rather than per value.
fn decoder(kind: Kind, size: usize) -> fn(&[u8]) -> f64 {
    fn bytes<const N: usize>(b: &[u8]) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&b[..N]);
        a
    }
    match (kind, size) {
        (Kind::Float, 4) => |b| f32::from_le_bytes(bytes(b)) as f64,
        (Kind::Float, 8) => |b| f64::from_le_bytes(bytes(b)),
        (Kind::Signed, 1) => |b| b[0] as i8 as f64,
        (Kind::Signed, 2) => |b| i16::from_le_bytes(bytes(b)) as f64,
        (Kind::Signed, 4) => |b| i32::from_le_bytes(bytes(b)) as f64,
        (Kind::Signed, 8) => |b| i64::from_le_bytes(bytes(b)) as f64,
        (Kind::Unsigned, 1) => |b| b[0] as f64,
        (Kind::Unsigned, 2) => |b| u16::from_le_bytes(bytes(b)) as f64,
        (Kind::Unsigned, 4) => |b| u32::from_le_bytes(bytes(b)) as f64,
        (Kind::Unsigned, 8) => |b| u64::from_le_bytes(bytes(b)) as f64,
        _ => |_| f64::NAN,
    }
}

/// Where a field's values lie in a binary body: point i's at `base + i * stride`, decoded by
/// `decode`.
struct Located {
    base: usize,
    stride: usize,
    decode: fn(&[u8]) -> f64,
}

/// The cloud of a binary body (row-major records, or the column-major layout that a
/// `binary_compressed` body decompresses to), decoded straight into its fields: no column of
/// `f64` per field in between (half of a VLP-16 scan's reading time went to those).
fn cloud_binary(
    h: &Header,
    body: &[u8],
    w: &[Option<Field>; 6],
    points: usize,
    column_major: bool,
) -> PointCloud {
    let locate = |f: &Field| {
        let (base, stride) = if column_major {
            (f.offset * points, f.size * f.count)
        } else {
            (f.offset, h.record)
        };
        Located {
            base,
            stride,
            decode: decoder(f.kind, f.size),
        }
    };
    let value = |loc: &Located, i: usize| (loc.decode)(&body[loc.base + i * loc.stride..]);
    let column = |f: &Option<Field>| -> Option<Vec<f64>> {
        let loc = locate(f.as_ref()?);
        Some((0..points).map(|i| value(&loc, i)).collect())
    };
    let xyz: Vec<Vec3> = match (&w[0], &w[1], &w[2]) {
        (Some(fx), Some(fy), Some(fz)) => {
            let (lx, ly, lz) = (locate(fx), locate(fy), locate(fz));
            (0..points)
                .map(|i| Vec3::new(value(&lx, i), value(&ly, i), value(&lz, i)))
                .collect()
        }
        _ => Vec::new(),
    };
    let intensity = w[3].as_ref().map(|f| {
        let loc = locate(f);
        (0..points).map(|i| value(&loc, i) as f32).collect()
    });
    let time_s = w[4].as_ref().map(|f| {
        let (loc, scale) = (locate(f), time_scale(f));
        (0..points).map(|i| value(&loc, i) * scale).collect()
    });
    let ring = column(&w[5]).map(|v| v.into_iter().map(ring_of).collect());
    PointCloud {
        points: xyz,
        intensity,
        time_s,
        ring,
    }
}

/// A ring number from a decoded value (0 when negative or not a number).
fn ring_of(x: f64) -> u16 {
    if x.is_finite() && x >= 0.0 {
        x.min(65535.0) as u16
    } else {
        0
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
    let cloud = match h.data {
        Data::Ascii => {
            let (c, rows) = columns_ascii(path, &h, body, &w)?;
            if rows != h.points {
                notes.declared_points = Some(h.points);
            }
            to_cloud(c)
        }
        Data::Binary => {
            let need = h
                .points
                .checked_mul(h.record)
                .ok_or_else(|| invalid(path, "POINTS x record size overflows"))?;
            if body.len() < need {
                return Err(invalid(path, format!("truncated: the header promises {} points of {} bytes ({need} bytes) but only {} bytes follow; the file is cut short or the header's POINTS is wrong", h.points, h.record, body.len())));
            }
            cloud_binary(&h, body, &w, h.points, false)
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
            cloud_binary(&h, &plain, &w, h.points, true)
        }
    };
    Ok((cloud, notes))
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
        ring: c.ring.map(|v| v.into_iter().map(ring_of).collect()),
    }
}
