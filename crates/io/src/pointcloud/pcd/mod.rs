//! PCD (Point Cloud Library) files: `ascii`, `binary` and `binary_compressed`, any field layout.
//!
//! Written here rather than with `pcd-rs` because that crate decodes a `Vec` per field per
//! point (allocation-bound on 100k-point scans) and reports no byte offsets; the format is a
//! text header and one of three simple bodies. Keeps x y z and, when present, intensity
//! (`intensity`, `i`, `reflectivity`), per-point time (`t` as nanoseconds when unsigned,
//! `time`/`timestamp`/`offset_time` as seconds) and ring (`ring`, `channel`, `line`).

mod header;

use super::lzf;
use super::ScanChannels;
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

fn wanted(h: &Header, path: &Path, channels: ScanChannels) -> Result<[Option<Field>; 6], IoError> {
    let get = |n: &[&str]| find(&h.fields, n).cloned();
    let (x, y, z) = (get(&["x"]), get(&["y"]), get(&["z"]));
    if x.is_none() || y.is_none() || z.is_none() {
        return Err(invalid(path, "PCD has no x, y, z fields"));
    }
    Ok([
        x,
        y,
        z,
        get(&["intensity", "i", "reflectivity"]).filter(|_| channels.intensity),
        get(&["t", "time", "timestamp", "offset_time"]),
        get(&["ring", "channel", "line"]).filter(|_| channels.ring),
    ])
}

/// Where a field's values lie in a binary body: point i's bytes at
/// `start + i * stride + at`.
#[derive(Clone, Copy)]
struct Place {
    start: usize,
    stride: usize,
    at: usize,
}

/// Decode one field of every point into `out` through `set`. The conversion is chosen once
/// per field and compiled into the loop for each (kind, size): an indirect call per value was
/// two thirds of a VLP-16 scan's reading. Fields the header's TYPE/SIZE pair does not name a
/// number for read as NaN.
fn gather<T>(
    body: &[u8],
    place: Place,
    (kind, size): (Kind, usize),
    out: &mut [T],
    set: impl Fn(&mut T, f64),
) {
    fn each<T, const N: usize>(
        body: &[u8],
        p: Place,
        out: &mut [T],
        conv: impl Fn([u8; N]) -> f64,
        set: impl Fn(&mut T, f64),
    ) {
        // The callers checked that the body holds every point's record, so every value's
        // bytes are there; a value that were not would stay unset rather than panic.
        let end = p.start + out.len() * p.stride;
        let records = body.get(p.start..end).unwrap_or_default();
        for (o, r) in out.iter_mut().zip(records.chunks_exact(p.stride.max(1))) {
            if let Some(b) = r.get(p.at..).and_then(|r| r.first_chunk::<N>()) {
                set(o, conv(*b));
            }
        }
    }
    match (kind, size) {
        (Kind::Float, 4) => each(body, place, out, |b| f32::from_le_bytes(b) as f64, set),
        (Kind::Float, 8) => each(body, place, out, f64::from_le_bytes, set),
        (Kind::Signed, 1) => each(body, place, out, |b: [u8; 1]| b[0] as i8 as f64, set),
        (Kind::Signed, 2) => each(body, place, out, |b| i16::from_le_bytes(b) as f64, set),
        (Kind::Signed, 4) => each(body, place, out, |b| i32::from_le_bytes(b) as f64, set),
        (Kind::Signed, 8) => each(body, place, out, |b| i64::from_le_bytes(b) as f64, set),
        (Kind::Unsigned, 1) => each(body, place, out, |b: [u8; 1]| b[0] as f64, set),
        (Kind::Unsigned, 2) => each(body, place, out, |b| u16::from_le_bytes(b) as f64, set),
        (Kind::Unsigned, 4) => each(body, place, out, |b| u32::from_le_bytes(b) as f64, set),
        (Kind::Unsigned, 8) => each(body, place, out, |b| u64::from_le_bytes(b) as f64, set),
        _ => out.iter_mut().for_each(|o| set(o, f64::NAN)),
    }
}

/// x y z of row-major records whose three coordinates are `f32` (nearly every lidar's PCD),
/// in one pass over the records. `at` holds the three fields' offsets within a record.
fn xyz_f32_rows(body: &[u8], record: usize, at: [usize; 3], points: usize) -> Vec<Vec3> {
    // The header gave every field within the record; were one not, NaN.
    if at.iter().any(|&a| a + 4 > record) {
        return vec![Vec3::repeat(f64::NAN); points];
    }
    let mut out = Vec::with_capacity(points);
    for r in body.chunks_exact(record).take(points) {
        let value = |a: usize| f32::from_le_bytes([r[a], r[a + 1], r[a + 2], r[a + 3]]) as f64;
        out.push(Vec3::new(value(at[0]), value(at[1]), value(at[2])));
    }
    out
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
    let place = |f: &Field| {
        if column_major {
            Place {
                start: f.offset * points,
                stride: f.size * f.count,
                at: 0,
            }
        } else {
            Place {
                start: 0,
                stride: h.record,
                at: f.offset,
            }
        }
    };
    let xyz = match (&w[0], &w[1], &w[2]) {
        (Some(fx), Some(fy), Some(fz))
            if !column_major
                && [fx, fy, fz]
                    .iter()
                    .all(|f| (f.kind, f.size) == (Kind::Float, 4)) =>
        {
            xyz_f32_rows(body, h.record, [fx.offset, fy.offset, fz.offset], points)
        }
        (Some(fx), Some(fy), Some(fz)) => {
            let mut xyz = vec![Vec3::zeros(); points];
            gather(body, place(fx), (fx.kind, fx.size), &mut xyz, |p, v| {
                p.x = v
            });
            gather(body, place(fy), (fy.kind, fy.size), &mut xyz, |p, v| {
                p.y = v
            });
            gather(body, place(fz), (fz.kind, fz.size), &mut xyz, |p, v| {
                p.z = v
            });
            xyz
        }
        _ => Vec::new(),
    };
    let intensity = w[3].as_ref().map(|f| {
        let mut out = vec![0f32; points];
        gather(body, place(f), (f.kind, f.size), &mut out, |o, v| {
            *o = v as f32
        });
        out
    });
    let time_s = w[4].as_ref().map(|f| {
        let (mut out, scale) = (vec![0f64; points], time_scale(f));
        gather(body, place(f), (f.kind, f.size), &mut out, |o, v| {
            *o = v * scale
        });
        out
    });
    let ring = w[5].as_ref().map(|f| {
        let mut out = vec![0u16; points];
        gather(body, place(f), (f.kind, f.size), &mut out, |o, v| {
            *o = ring_of(v)
        });
        out
    });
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
    parse_pcd_channels(path, bytes, ScanChannels::ALL)
}

/// [`parse_pcd`] decoding only `channels` besides x y z and time.
pub fn parse_pcd_channels(
    path: &Path,
    bytes: &[u8],
    channels: ScanChannels,
) -> Result<(PointCloud, PcdNotes), IoError> {
    let h = parse_header(path, bytes)?;
    let w = wanted(&h, path, channels)?;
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
                // Which of the two is damaged: LZF expands at most about 100-fold (a
                // back-reference of 3 bytes copies at most 264), and a size that is no whole
                // number of points cannot be right; otherwise the two only disagree.
                let word_is_wrong = raw % h.record.max(1) != 0 || raw / 100 > comp.max(1);
                let what = if word_is_wrong {
                    format!("the body's uncompressed-size word (its bytes 4-7) says {raw} bytes, which {} compressed bytes cannot hold as whole {}-byte points: the size word is damaged", comp, h.record)
                } else {
                    format!("the body's uncompressed-size word (its bytes 4-7) says {raw} bytes ({} points) but the header's POINTS says {} points of {} bytes ({need}): one of them is damaged", raw / h.record.max(1), h.points, h.record)
                };
                return Err(invalid(path, format!("binary_compressed: {what}")));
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
