//! `livox_ros_driver2/CustomMsg` (and `livox_ros_driver/CustomMsg`, the same layout): Livox's
//! own point message, with each point's time as nanoseconds after `timebase`.

use super::{seconds, Header, MsgReader};
use crate::error::DecodeError;
use lidarcal_core::{PointCloud, Vec3};

/// Bytes of one `CustomPoint` in ROS1 (packed): offset_time u32, x y z f32, reflectivity,
/// tag, line u8.
const POINT_BYTES: usize = 19;

/// A decoded Livox custom message.
#[derive(Clone, Debug)]
pub struct LivoxCloud {
    /// Its header.
    pub header: Header,
    /// The points, with reflectivity, time relative to the header stamp [s] and line.
    pub cloud: PointCloud,
    /// Points with a non-finite coordinate, dropped.
    pub non_finite_dropped: usize,
}

/// Decode a CustomMsg.
pub fn parse(r: &mut MsgReader<'_>) -> Result<LivoxCloud, DecodeError> {
    let header = r.header()?;
    let timebase = r.u64("timebase")?;
    let _point_num = r.u32("point_num")?;
    let _lidar_id = r.u8("lidar_id")?;
    r.bytes(3, "rsvd")?;
    let n = r.seq_len(POINT_BYTES - 2, "points")?;
    let mut cloud = PointCloud {
        points: Vec::with_capacity(n),
        intensity: Some(Vec::with_capacity(n)),
        time_s: Some(Vec::with_capacity(n)),
        ring: Some(Vec::with_capacity(n)),
    };
    // Time of each point relative to the header stamp: timebase and offsets are absolute ns.
    let base_ns = i64::try_from(timebase as i128 - header.stamp_ns as i128).map_err(|_| {
        DecodeError::new(
            0,
            format!(
                "timebase {timebase} ns is not within 292 years of the header stamp {} ns",
                header.stamp_ns
            ),
        )
    })?;
    let base_s = seconds(base_ns);
    let mut dropped = 0;
    for _ in 0..n {
        let offset = r.u32("points[].offset_time")?;
        let x = r.f32("points[].x")?;
        let y = r.f32("points[].y")?;
        let z = r.f32("points[].z")?;
        let reflectivity = r.u8("points[].reflectivity")?;
        let _tag = r.u8("points[].tag")?;
        let line = r.u8("points[].line")?;
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            dropped += 1;
            continue;
        }
        cloud.points.push(Vec3::new(x as f64, y as f64, z as f64));
        if let Some(v) = cloud.intensity.as_mut() {
            v.push(reflectivity as f32);
        }
        if let Some(v) = cloud.time_s.as_mut() {
            v.push(base_s + offset as f64 * 1e-9);
        }
        if let Some(v) = cloud.ring.as_mut() {
            v.push(line as u16);
        }
    }
    Ok(LivoxCloud {
        header,
        cloud,
        non_finite_dropped: dropped,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decode::Encoding;

    /// Found by fuzzing: a timebase far from the stamp is an error, not an overflow.
    #[test]
    fn a_timebase_centuries_from_the_stamp_is_an_error() {
        let mut b = Vec::new();
        b.extend_from_slice(&0u32.to_le_bytes()); // seq
        b.extend_from_slice(&0u32.to_le_bytes()); // sec
        b.extend_from_slice(&0u32.to_le_bytes()); // nsec
        b.extend_from_slice(&0u32.to_le_bytes()); // frame_id ""
        b.extend_from_slice(&u64::MAX.to_le_bytes()); // timebase
        b.extend_from_slice(&0u32.to_le_bytes()); // point_num
        b.extend_from_slice(&[0, 0, 0, 0]); // lidar_id, rsvd
        b.extend_from_slice(&0u32.to_le_bytes()); // no points
        let mut r = MsgReader::new(&b, Encoding::Ros1).unwrap();
        let e = parse(&mut r).unwrap_err();
        assert!(e.message.contains("timebase"), "{e}");
    }
}
