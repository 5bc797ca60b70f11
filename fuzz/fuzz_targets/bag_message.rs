//! Any bytes as a PointCloud2, a Livox CustomMsg or a pose message, in ROS1 serialisation and
//! in CDR: a value or an error, never a panic, and a decoded cloud holds only finite points.
#![no_main]
use lidarcal_bag::decode::{geometry, livox, pointcloud2, Encoding, MsgReader};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    for encoding in [Encoding::Ros1, Encoding::Cdr] {
        let reader = || MsgReader::new(data, encoding);
        if let Ok(mut r) = reader() {
            if let Ok(msg) = pointcloud2::parse(&mut r) {
                if let Ok((cloud, _)) = msg.to_cloud() {
                    assert!(cloud.points.iter().all(|p| p.iter().all(|v| v.is_finite())));
                }
            }
        }
        if let Ok(mut r) = reader() {
            if let Ok(msg) = livox::parse(&mut r) {
                assert!(msg.cloud.points.iter().all(|p| p.iter().all(|v| v.is_finite())));
            }
        }
        for ty in geometry::POSE_TYPES {
            if let Ok(mut r) = reader() {
                let _ = geometry::poses(&mut r, ty);
            }
        }
    }
});
