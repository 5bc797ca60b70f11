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
        let mut cloud = PointCloud {
            points: Vec::with_capacity(h * w),
            intensity: intensity.map(|_| Vec::with_capacity(h * w)),
            time_s: time.map(|_| Vec::with_capacity(h * w)),
            ring: ring.map(|_| Vec::with_capacity(h * w)),
        };
        let mut report = CloudReport::default();
        let stamp_s = seconds(self.header.stamp_ns);
        let mut absolute = None;
        for r in 0..h {
            let row_bytes = &self.data[r * row..r * row + w * step];
            for p in row_bytes.chunks_exact(step) {
                let v = Vec3::new(
                    value(p, x.0, x.1, be),
                    value(p, y.0, y.1, be),
                    value(p, z.0, z.1, be),
                );
                if !(v.x.is_finite() && v.y.is_finite() && v.z.is_finite()) {
                    report.non_finite_dropped += 1;
                    continue;
                }
                cloud.points.push(v);
                if let (Some(out), Some((o, t))) = (&mut cloud.intensity, intensity) {
                    out.push(value(p, o, t, be) as f32);
                }
                if let (Some(out), Some(tf)) = (&mut cloud.time_s, time) {
                    let raw = value(p, tf.offset, tf.datatype, be) * tf.scale;
                    let is_abs = *absolute.get_or_insert(raw.abs() > ABSOLUTE_TIME_S);
                    out.push(if is_abs { raw - stamp_s } else { raw });
                }
                if let (Some(out), Some((o, t))) = (&mut cloud.ring, ring) {
                    out.push(value(p, o, t, be).clamp(0.0, u16::MAX as f64) as u16);
                }
            }
        }
        Ok((cloud, report))
    }
}

/// One element of type `datatype` at `offset` of a point, as f64 (exact for every type but
/// 64-bit integers, which PointField does not have).
fn value(p: &[u8], offset: usize, datatype: u8, big_endian: bool) -> f64 {
    use datatype::*;
    fn take<const N: usize>(p: &[u8], o: usize, be: bool) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&p[o..o + N]);
        if be {
            a.reverse();
        }
        a
    }
    match datatype {
        INT8 => p[offset] as i8 as f64,
        UINT8 => p[offset] as f64,
        INT16 => i16::from_le_bytes(take(p, offset, big_endian)) as f64,
        UINT16 => u16::from_le_bytes(take(p, offset, big_endian)) as f64,
        INT32 => i32::from_le_bytes(take(p, offset, big_endian)) as f64,
        UINT32 => u32::from_le_bytes(take(p, offset, big_endian)) as f64,
        FLOAT32 => f32::from_le_bytes(take(p, offset, big_endian)) as f64,
        _ => f64::from_le_bytes(take(p, offset, big_endian)),
    }
}
