//! Serialising messages in either wire format: the mirror of [`crate::decode::MsgReader`].

use crate::decode::pointcloud2::datatype;
use crate::decode::Encoding;
use lidarcal_core::{PointCloud, Pose};

/// Builds one message's bytes.
#[derive(Clone, Debug)]
pub struct MsgWriter {
    buf: Vec<u8>,
    encoding: Encoding,
}

impl MsgWriter {
    /// An empty message (CDR: with its little-endian encapsulation header).
    pub fn new(encoding: Encoding) -> Self {
        let buf = match encoding {
            Encoding::Ros1 => Vec::new(),
            Encoding::Cdr => vec![0, 1, 0, 0],
        };
        Self { buf, encoding }
    }

    /// The bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }

    fn align(&mut self, n: usize) {
        if self.encoding == Encoding::Cdr {
            while !(self.buf.len() - 4).is_multiple_of(n) {
                self.buf.push(0);
            }
        }
    }

    /// A `uint8`.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`.
    pub fn string(&mut self, s: &str) {
        match self.encoding {
            Encoding::Ros1 => {
                self.u32(s.len() as u32);
                self.buf.extend_from_slice(s.as_bytes());
            }
            Encoding::Cdr => {
                self.u32(s.len() as u32 + 1);
                self.buf.extend_from_slice(s.as_bytes());
                self.buf.push(0);
            }
        }
    }

    /// A `uint8[]`.
    pub fn bytes(&mut self, b: &[u8]) {
        self.u32(b.len() as u32);
        self.buf.extend_from_slice(b);
    }

    /// A `std_msgs/Header` (stamp in ns; ROS1 needs it non-negative).
    pub fn header(&mut self, stamp_ns: i64, frame_id: &str) {
        let (sec, nsec) = (
            stamp_ns.div_euclid(1_000_000_000),
            stamp_ns.rem_euclid(1_000_000_000) as u32,
        );
        match self.encoding {
            Encoding::Ros1 => {
                self.u32(0);
                self.u32(sec as u32);
            }
            Encoding::Cdr => self.i32(sec as i32),
        }
        self.u32(nsec);
        self.string(frame_id);
    }

    fn pose(&mut self, p: &Pose) {
        let t = p.translation.vector;
        let q = p.rotation.into_inner();
        for v in [t.x, t.y, t.z, q.i, q.j, q.k, q.w] {
            self.f64(v);
        }
    }
}

/// A `sensor_msgs/PointCloud2` of `cloud`: x y z (float32), and intensity (float32), t
/// (float32 s after the stamp) and ring (uint16) when the cloud has them — the layout of the
/// simulator's PCD files, so the bag and the folder hold the same numbers.
pub fn pointcloud2(
    encoding: Encoding,
    stamp_ns: i64,
    frame_id: &str,
    cloud: &PointCloud,
) -> Vec<u8> {
    let mut fields: Vec<(&str, u32, u8)> = vec![
        ("x", 0, datatype::FLOAT32),
        ("y", 4, datatype::FLOAT32),
        ("z", 8, datatype::FLOAT32),
    ];
    let mut step = 12;
    if cloud.intensity.is_some() {
        fields.push(("intensity", step, datatype::FLOAT32));
        step += 4;
    }
    if cloud.time_s.is_some() {
        fields.push(("t", step, datatype::FLOAT32));
        step += 4;
    }
    if cloud.ring.is_some() {
        fields.push(("ring", step, datatype::UINT16));
        step += 2;
    }
    let n = cloud.len();
    let mut data = Vec::with_capacity(n * step as usize);
    for i in 0..n {
        let p = cloud.points[i];
        for v in [p.x, p.y, p.z] {
            data.extend_from_slice(&(v as f32).to_le_bytes());
        }
        if let Some(v) = &cloud.intensity {
            data.extend_from_slice(&v[i].to_le_bytes());
        }
        if let Some(v) = &cloud.time_s {
            data.extend_from_slice(&(v[i] as f32).to_le_bytes());
        }
        if let Some(v) = &cloud.ring {
            data.extend_from_slice(&v[i].to_le_bytes());
        }
    }
    let mut w = MsgWriter::new(encoding);
    w.header(stamp_ns, frame_id);
    w.u32(1);
    w.u32(n as u32);
    w.u32(fields.len() as u32);
    for (name, offset, dt) in fields {
        w.string(name);
        w.u32(offset);
        w.u8(dt);
        w.u32(1);
    }
    w.u8(0);
    w.u32(step);
    w.u32(step * n as u32);
    w.bytes(&data);
    w.u8(1);
    w.finish()
}

/// A `tf2_msgs/TFMessage` of `(parent, child, parent_from_child)` transforms.
pub fn tf_message(
    encoding: Encoding,
    stamp_ns: i64,
    transforms: &[(String, String, Pose)],
) -> Vec<u8> {
    let mut w = MsgWriter::new(encoding);
    w.u32(transforms.len() as u32);
    for (parent, child, pose) in transforms {
        w.header(stamp_ns, parent);
        w.string(child);
        w.pose(pose);
    }
    w.finish()
}

/// A `nav_msgs/Odometry` with zero twist.
pub fn odometry(
    encoding: Encoding,
    stamp_ns: i64,
    frame_id: &str,
    child: &str,
    pose: &Pose,
    covariance: &[f64; 36],
) -> Vec<u8> {
    let mut w = MsgWriter::new(encoding);
    w.header(stamp_ns, frame_id);
    w.string(child);
    w.pose(pose);
    for v in covariance {
        w.f64(*v);
    }
    for _ in 0..6 {
        w.f64(0.0);
    }
    for _ in 0..36 {
        w.f64(0.0);
    }
    w.finish()
}
