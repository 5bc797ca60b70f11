//! KITTI Velodyne scans: little-endian float32 records `x y z intensity`.

use crate::lines::invalid;
use crate::IoError;
use lidarcal_core::{PointCloud, Vec3};
use std::path::Path;

/// Parse a KITTI `.bin` file's bytes; `path` names it in messages.
pub fn parse_kitti_bin(path: &Path, bytes: &[u8]) -> Result<PointCloud, IoError> {
    if !bytes.len().is_multiple_of(16) {
        return Err(invalid(path, format!("{} bytes is not a whole number of 16-byte x y z intensity records: the file is truncated or not a KITTI scan", bytes.len())));
    }
    let f = |c: &[u8]| f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
    let n = bytes.len() / 16;
    let mut points = Vec::with_capacity(n);
    let mut intensity = Vec::with_capacity(n);
    for r in bytes.chunks_exact(16) {
        points.push(Vec3::new(
            f(&r[0..4]) as f64,
            f(&r[4..8]) as f64,
            f(&r[8..12]) as f64,
        ));
        intensity.push(f(&r[12..16]));
    }
    Ok(PointCloud {
        points,
        intensity: Some(intensity),
        time_s: None,
        ring: None,
    })
}

/// Write a cloud as a KITTI `.bin` (intensity 0 when absent).
pub fn write_kitti_bin(cloud: &PointCloud) -> Vec<u8> {
    let mut out = Vec::with_capacity(cloud.len() * 16);
    for (i, p) in cloud.points.iter().enumerate() {
        for v in [
            p.x as f32,
            p.y as f32,
            p.z as f32,
            cloud.intensity.as_ref().map_or(0.0, |v| v[i]),
        ] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}
