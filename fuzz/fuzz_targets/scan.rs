//! Any bytes as PCD, PLY or KITTI `.bin`: a cloud of finite points or an error, never a panic.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarcal_io::pointcloud::{parse_scan, ScanFormat};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    for format in [ScanFormat::Pcd, ScanFormat::Ply, ScanFormat::KittiBin] {
        if let Ok((cloud, report)) = parse_scan(Path::new("x"), data, format) {
            assert_eq!(cloud.len(), report.points);
            assert!(cloud.points.iter().all(|p| p.iter().all(|v| v.is_finite())));
        }
    }
});
