//! `sensor_msgs/PointCloud2` in any field layout, to a [`PointCloud`].
//!
//! x y z as float32 or float64; intensity (or reflectivity) of any numeric type; the per-point
//! time of the common drivers — Velodyne `time` (float32 s from the stamp), Ouster `t` (uint32
//! ns), Hesai `timestamp` (float64 absolute s), Livox `offset_time` (uint32 ns) — as seconds
//! relative to the header stamp; `ring` (any integer type). `is_bigendian`, `point_step`,
//! `row_step`, dense and non-dense clouds. Points with a non-finite coordinate are dropped and
//! counted.

use super::{seconds, Header, MsgReader};
use crate::error::DecodeError;
use lidarcal_core::{PointCloud, Vec3};

/// `sensor_msgs/PointField` data types.
pub mod datatype {
    /// int8
    pub const INT8: u8 = 1;
    /// uint8
    pub const UINT8: u8 = 2;
    /// int16
    pub const INT16: u8 = 3;
    /// uint16
    pub const UINT16: u8 = 4;
    /// int32
    pub const INT32: u8 = 5;
    /// uint32
    pub const UINT32: u8 = 6;
    /// float32
    pub const FLOAT32: u8 = 7;
    /// float64
    pub const FLOAT64: u8 = 8;
}

/// One `sensor_msgs/PointField`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointField {
    /// Its name (`x`, `intensity`, `t`, ...).
    pub name: String,
    /// Byte offset in a point.
    pub offset: u32,
    /// One of [`datatype`].
    pub datatype: u8,
    /// Elements.
    pub count: u32,
}

impl PointField {
    /// Bytes of one element, `None` for an unknown type.
    pub fn size(&self) -> Option<usize> {
        use datatype::*;
        match self.datatype {
            INT8 | UINT8 => Some(1),
            INT16 | UINT16 => Some(2),
            INT32 | UINT32 | FLOAT32 => Some(4),
            FLOAT64 => Some(8),
            _ => None,
        }
    }
}

/// A decoded `sensor_msgs/PointCloud2` whose data still point into the message.
#[derive(Clone, Debug)]
pub struct PointCloud2<'a> {
    /// Its header.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// Its fields.
    pub fields: Vec<PointField>,
    /// Byte order of the data.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points' bytes.
    pub data: &'a [u8],
    /// No invalid points.
    pub is_dense: bool,
}

/// Decode a PointCloud2 message.
pub fn parse<'a>(r: &mut MsgReader<'a>) -> Result<PointCloud2<'a>, DecodeError> {
    let header = r.header()?;
    let height = r.u32("height")?;
    let width = r.u32("width")?;
    // A field is at least a 4-byte name length and 9 bytes of numbers.
    let n = r.seq_len(13, "fields")?;
    let mut fields = Vec::with_capacity(n);
    for _ in 0..n {
        let name = r.string("fields[].name")?;
        let offset = r.u32("fields[].offset")?;
        let datatype = r.u8("fields[].datatype")?;
        let count = r.u32("fields[].count")?;
        fields.push(PointField {
            name,
            offset,
            datatype,
            count,
        });
    }
    let is_bigendian = r.bool("is_bigendian")?;
    let point_step = r.u32("point_step")?;
    let row_step = r.u32("row_step")?;
    let data = r.byte_seq("data")?;
    let is_dense = r.bool("is_dense")?;
    Ok(PointCloud2 {
        header,
        height,
        width,
        fields,
        is_bigendian,
        point_step,
        row_step,
        data,
        is_dense,
    })
}

/// What decoding a cloud dropped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CloudReport {
    /// Points with a NaN or infinite coordinate.
    pub non_finite_dropped: usize,
}

/// How a per-point time field is read.
#[derive(Clone, Copy, Debug)]
struct TimeField {
    offset: usize,
    datatype: u8,
    /// Seconds per unit (1 for floats, 1e-9 for integer nanoseconds).
    scale: f64,
}

/// Time fields by name, most specific first.
const TIME_FIELDS: [&str; 6] = ["time", "t", "timestamp", "offset_time", "time_stamp", "ts"];

/// A per-point time larger than this [s] is an absolute stamp (Hesai's `timestamp`), not an
/// offset from the header stamp: no sweep lasts a day.
const ABSOLUTE_TIME_S: f64 = 86_400.0;

impl PointCloud2<'_> {
    fn field(&self, names: &[&str]) -> Option<&PointField> {
        names
            .iter()
            .find_map(|n| self.fields.iter().find(|f| f.name == *n))
    }

    fn checked(&self, f: &PointField) -> Result<usize, DecodeError> {
        let size = f.size().ok_or_else(|| {
            DecodeError::new(
                0,
                format!(
                    "field '{}' has unknown datatype {} (1-8 are defined)",
                    f.name, f.datatype
                ),
            )
        })?;
        if f.offset as usize + size > self.point_step as usize {
            return Err(DecodeError::new(
                0,
                format!(
                    "field '{}' (offset {}, {} bytes) does not fit in point_step {}: the message's point_step disagrees with its fields",
                    f.name, f.offset, size, self.point_step
                ),
            ));
        }
        Ok(f.offset as usize)
    }

    /// The points as a cloud in the sensor frame, with intensity, time (relative to the header
    /// stamp [s]) and ring when the message has them.
    pub fn to_cloud(&self) -> Result<(PointCloud, CloudReport), DecodeError> {
        use datatype::*;
        let coord = |name: &str| -> Result<(usize, u8), DecodeError> {
            let f = self.field(&[name]).ok_or_else(|| {
                DecodeError::new(
                    0,
                    format!(
                        "no '{name}' field (fields: {})",
                        self.fields
                            .iter()
                            .map(|f| f.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                )
            })?;
            if f.datatype != FLOAT32 && f.datatype != FLOAT64 {
                return Err(DecodeError::new(
                    0,
                    format!(
                        "field '{name}' has datatype {}: coordinates must be float32 (7) or float64 (8)",
                        f.datatype
                    ),
                ));
            }
            Ok((self.checked(f)?, f.datatype))
        };
        let (x, y, z) = (coord("x")?, coord("y")?, coord("z")?);
        let intensity = match self.field(&["intensity", "reflectivity", "i"]) {
            Some(f) => Some((self.checked(f)?, f.datatype)),
            None => None,
        };
        let time = match self.field(&TIME_FIELDS) {
            Some(f) => Some(TimeField {
                offset: self.checked(f)?,
                datatype: f.datatype,
                scale: if matches!(f.datatype, FLOAT32 | FLOAT64) {
                    1.0
                } else {
                    1e-9
                },
            }),
            None => None,
        };
        let ring = match self.field(&["ring", "channel", "line"]) {
            Some(f) if !matches!(f.datatype, FLOAT32 | FLOAT64) => {
                Some((self.checked(f)?, f.datatype))
            }
            _ => None,
        };
        let (h, w, step, row) = (
            self.height as usize,
            self.width as usize,
            self.point_step as usize,
            self.row_step as usize,
        );
        if step == 0 && h * w > 0 {
            return Err(DecodeError::new(0, "point_step is 0".into()));
        }
        if w.checked_mul(step).is_none_or(|b| b > row) && h > 0 {
            return Err(DecodeError::new(
                0,
                format!("row_step {row} is less than width {w} x point_step {step}"),
            ));
        }
        let needed = h.checked_mul(row);
        if needed.is_none_or(|b| b > self.data.len()) {
            return Err(DecodeError::new(
                0,
                format!(
                    "data holds {} bytes, height {h} x row_step {row} needed",
                    self.data.len()
                ),
            ));
        }
        let be = self.is_bigendian;
        let (points, finite) = self.xyz(x, y, z, be);
        let dropped = finite
            .as_ref()
            .map_or(0, |f| f.iter().filter(|k| !**k).count());
        let keep = |v: Vec<f64>| -> Vec<f64> {
            match &finite {
                None => v,
                Some(f) => v
                    .into_iter()
                    .zip(f)
                    .filter(|(_, k)| **k)
                    .map(|(x, _)| x)
                    .collect(),
            }
        };
        let intensity = intensity.map(|(o, t)| {
            keep(self.column(o, t, be))
                .into_iter()
                .map(|v| v as f32)
                .collect()
        });
        let time_s = time.map(|tf| {
            let mut v = keep(self.column(tf.offset, tf.datatype, be));
            if tf.scale != 1.0 {
                v.iter_mut().for_each(|x| *x *= tf.scale);
            }
            if v.first().is_some_and(|t| t.abs() > ABSOLUTE_TIME_S) {
                let stamp_s = seconds(self.header.stamp_ns);
                v.iter_mut().for_each(|x| *x -= stamp_s);
            }
            v
        });
        let ring = ring.map(|(o, t)| {
            keep(self.column(o, t, be))
                .into_iter()
                .map(|v| v.clamp(0.0, u16::MAX as f64) as u16)
                .collect()
        });
        Ok((
            PointCloud {
                points,
                intensity,
                time_s,
                ring,
            },
            CloudReport {
                non_finite_dropped: dropped,
            },
        ))
    }

    /// The points with finite coordinates and, when some were not, which were kept. The
    /// common layout (little-endian float32 x y z) in one pass over the data.
    fn xyz(
        &self,
        x: (usize, u8),
        y: (usize, u8),
        z: (usize, u8),
        be: bool,
    ) -> (Vec<Vec3>, Option<Vec<bool>>) {
        use datatype::*;
        let all: Vec<Vec3> = if !be && x.1 == FLOAT32 && y.1 == FLOAT32 && z.1 == FLOAT32 {
            let (h, w, step, row) = (
                self.height as usize,
                self.width as usize,
                self.point_step as usize,
                self.row_step as usize,
            );
            let f = |p: &[u8], o: usize| {
                let mut a = [0u8; 4];
                a.copy_from_slice(&p[o..o + 4]);
                f32::from_le_bytes(a) as f64
            };
            let mut out = Vec::with_capacity(h * w);
            for r in 0..h {
                let bytes = &self.data[r * row..r * row + w * step];
                out.extend(
                    bytes
                        .chunks_exact(step)
                        .map(|p| Vec3::new(f(p, x.0), f(p, y.0), f(p, z.0))),
                );
            }
            out
        } else {
            let (xs, ys, zs) = (
                self.column(x.0, x.1, be),
                self.column(y.0, y.1, be),
                self.column(z.0, z.1, be),
            );
            (0..xs.len())
                .map(|i| Vec3::new(xs[i], ys[i], zs[i]))
                .collect()
        };
        let finite = |p: &Vec3| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
        if all.iter().all(finite) {
            return (all, None);
        }
        let mask: Vec<bool> = all.iter().map(finite).collect();
        (all.into_iter().filter(finite).collect(), Some(mask))
    }

    /// One field of every point, in row order, as f64 (exact for every PointField type).
    /// One loop per type and byte order, so the inner loop is a plain load.
    fn column(&self, offset: usize, datatype: u8, big_endian: bool) -> Vec<f64> {
        use datatype::*;
        let (h, w, step, row) = (
            self.height as usize,
            self.width as usize,
            self.point_step as usize,
            self.row_step as usize,
        );
        let mut out = Vec::with_capacity(h * w);
        macro_rules! col {
            ($t:ty, $n:expr) => {{
                for r in 0..h {
                    let bytes = &self.data[r * row..r * row + w * step];
                    if big_endian {
                        out.extend(bytes.chunks_exact(step).map(|p| {
                            let mut a = [0u8; $n];
                            a.copy_from_slice(&p[offset..offset + $n]);
                            <$t>::from_be_bytes(a) as f64
                        }));
                    } else {
                        out.extend(bytes.chunks_exact(step).map(|p| {
                            let mut a = [0u8; $n];
                            a.copy_from_slice(&p[offset..offset + $n]);
                            <$t>::from_le_bytes(a) as f64
                        }));
                    }
                }
            }};
        }
        match datatype {
            INT8 => col!(i8, 1),
            UINT8 => col!(u8, 1),
            INT16 => col!(i16, 2),
            UINT16 => col!(u16, 2),
            INT32 => col!(i32, 4),
            UINT32 => col!(u32, 4),
            FLOAT32 => col!(f32, 4),
            _ => col!(f64, 8),
        }
        out
    }
}
