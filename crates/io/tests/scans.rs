//! The scan readers and scan folders on good, bad and real files.

use lidarcal_core::{PointCloud, Vec3};
use lidarcal_io::pointcloud::folder::{open_scan_folder, StampSource};
use lidarcal_io::pointcloud::kitti_bin::write_kitti_bin;
use lidarcal_io::pointcloud::pcd_write::write_pcd;
use lidarcal_io::pointcloud::{parse_scan, read_scan, ScanFormat};
use std::path::{Path, PathBuf};

fn cloud(n: usize) -> PointCloud {
    let mut c = PointCloud::from_points(
        (0..n)
            .map(|i| Vec3::new(i as f64, -(i as f64), 0.5))
            .collect(),
    );
    c.intensity = Some((0..n).map(|i| i as f32).collect());
    c.time_s = Some((0..n).map(|i| i as f64 * 1e-3).collect());
    c.ring = Some((0..n).map(|i| (i % 16) as u16).collect());
    c
}

fn header(data: &str, n: usize, points: usize) -> String {
    format!("# .PCD v0.7\nVERSION 0.7\nFIELDS x y z intensity\nSIZE 4 4 4 4\nTYPE F F F F\nCOUNT 1 1 1 1\nWIDTH {n}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n")
}

#[test]
fn pcd_round_trip_keeps_every_channel() {
    let c = cloud(100);
    let (back, report) = parse_scan(Path::new("x.pcd"), &write_pcd(&c), ScanFormat::Pcd).unwrap();
    assert_eq!(report.points, 100);
    assert_eq!(back.points, c.points);
    assert_eq!(back.intensity, c.intensity);
    assert_eq!(back.ring, c.ring);
    let t = back.time_s.unwrap();
    assert!((t[50] - 0.05).abs() < 1e-6);
}

#[test]
fn pcd_ascii_and_compressed() {
    let ascii = header("ascii", 2, 2) + "1 2 3 4\n5 6 7 8\n";
    let (c, _) = parse_scan(Path::new("a.pcd"), ascii.as_bytes(), ScanFormat::Pcd).unwrap();
    assert_eq!(c.points[1], Vec3::new(5.0, 6.0, 7.0));
    // binary_compressed: column-major floats behind an all-literal LZF stream.
    let raw: Vec<u8> = [1.0f32, 5.0, 2.0, 6.0, 3.0, 7.0, 4.0, 8.0]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let mut lz = vec![(raw.len() - 1) as u8];
    lz.extend_from_slice(&raw);
    let mut bytes = header("binary_compressed", 2, 2).into_bytes();
    bytes.extend_from_slice(&(lz.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&(raw.len() as u32).to_le_bytes());
    bytes.extend_from_slice(&lz);
    let (c, _) = parse_scan(Path::new("c.pcd"), &bytes, ScanFormat::Pcd).unwrap();
    assert_eq!(
        c.points,
        vec![Vec3::new(1.0, 2.0, 3.0), Vec3::new(5.0, 6.0, 7.0)]
    );
    assert_eq!(c.intensity, Some(vec![4.0, 8.0]));
}

#[test]
fn truncated_and_lying_pcds_are_errors() {
    let bytes = write_pcd(&cloud(100));
    let cut = &bytes[..bytes.len() - 37];
    let e = parse_scan(Path::new("cut.pcd"), cut, ScanFormat::Pcd)
        .unwrap_err()
        .to_string();
    assert!(e.contains("cut.pcd") && e.contains("truncated"), "{e}");
    let mut lying = header("binary", 1000, 1000).into_bytes();
    lying.extend_from_slice(&[0u8; 16 * 10]);
    let e = parse_scan(Path::new("lie.pcd"), &lying, ScanFormat::Pcd)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("promises 1000 points") && e.contains("only 160 bytes"),
        "{e}"
    );
    let inconsistent = header("binary", 10, 12);
    let e = parse_scan(Path::new("i.pcd"), inconsistent.as_bytes(), ScanFormat::Pcd)
        .unwrap_err()
        .to_string();
    assert!(e.contains("POINTS 12 but WIDTH x HEIGHT = 10"), "{e}");
    // WIDTH 0 beside POINTS (mlcc's Livox captures): the organisation unset, POINTS read.
    let mut unset = header("binary", 0, 3).into_bytes();
    for k in 0..3 {
        for v in [k as f32, 1.0, 2.0, 0.5] {
            unset.extend_from_slice(&v.to_le_bytes());
        }
    }
    let (c, _) = parse_scan(Path::new("w0.pcd"), &unset, ScanFormat::Pcd).unwrap();
    assert_eq!(c.len(), 3);
    assert_eq!(c.points[2].x, 2.0);
    let no_xyz =
        header("ascii", 1, 1).replace("FIELDS x y z intensity", "FIELDS a b c d") + "1 2 3 4\n";
    assert!(
        parse_scan(Path::new("n.pcd"), no_xyz.as_bytes(), ScanFormat::Pcd)
            .unwrap_err()
            .to_string()
            .contains("no x, y, z")
    );
    assert!(
        parse_scan(Path::new("g.pcd"), b"garbage\n", ScanFormat::Pcd)
            .unwrap_err()
            .to_string()
            .contains("unknown PCD header line")
    );
    // An ascii body shorter than its header: a counted note, not an error.
    let short = header("ascii", 3, 3) + "1 2 3 4\n";
    let (c, r) = parse_scan(Path::new("s.pcd"), short.as_bytes(), ScanFormat::Pcd).unwrap();
    assert_eq!((c.len(), r.declared_points), (1, Some(3)));
}

#[test]
fn nan_points_are_dropped_and_counted_and_empty_scans_are_empty() {
    let mut c = cloud(10);
    c.points[3].x = f64::NAN;
    c.points[7].z = f64::INFINITY;
    let (back, r) = parse_scan(
        Path::new("n.bin"),
        &write_kitti_bin(&c),
        ScanFormat::KittiBin,
    )
    .unwrap();
    assert_eq!((back.len(), r.non_finite_dropped), (8, 2));
    let all_nan = PointCloud::from_points(vec![Vec3::new(f64::NAN, 0.0, 0.0); 5]);
    let (back, r) = parse_scan(
        Path::new("all.bin"),
        &write_kitti_bin(&all_nan),
        ScanFormat::KittiBin,
    )
    .unwrap();
    assert_eq!((back.len(), r.non_finite_dropped), (0, 5));
    let (back, r) = parse_scan(Path::new("empty.bin"), &[], ScanFormat::KittiBin).unwrap();
    assert_eq!((back.len(), r.points), (0, 0));
    let e = parse_scan(Path::new("odd.bin"), &[0u8; 17], ScanFormat::KittiBin)
        .unwrap_err()
        .to_string();
    assert!(e.contains("17 bytes is not a whole number"), "{e}");
}

#[test]
fn ply_ascii_and_binary() {
    let ascii = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nproperty float intensity\nend_header\n1 2 3 4\n5 6 7 8\n";
    let (c, _) = parse_scan(Path::new("a.ply"), ascii.as_bytes(), ScanFormat::Ply).unwrap();
    assert_eq!(
        (c.points[1], c.intensity.clone()),
        (Vec3::new(5.0, 6.0, 7.0), Some(vec![4.0, 8.0]))
    );
    let mut bin = b"ply\nformat binary_little_endian 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n".to_vec();
    for v in [1.0f32, 2.0, 3.0, 4.0, 5.0, 6.0] {
        bin.extend_from_slice(&v.to_le_bytes());
    }
    let (c, _) = parse_scan(Path::new("b.ply"), &bin, ScanFormat::Ply).unwrap();
    assert_eq!(c.points[1], Vec3::new(4.0, 5.0, 6.0));
    assert!(parse_scan(Path::new("t.ply"), &bin[..bin.len() - 5], ScanFormat::Ply).is_err());
    assert!(parse_scan(Path::new("x.ply"), b"not a ply", ScanFormat::Ply).is_err());
}

#[test]
fn scan_folders_and_their_stamps() {
    let dir = tempfile::tempdir().unwrap();
    let bin = write_kitti_bin(&cloud(4));
    for k in 0..3 {
        std::fs::write(dir.path().join(format!("{k:06}.bin")), &bin).unwrap();
    }
    let e = open_scan_folder(dir.path(), None).unwrap_err().to_string();
    assert!(
        e.contains("timestamps.txt")
            && e.contains("name the files by their time")
            && e.contains("give the scan rate"),
        "{e}"
    );
    let f = open_scan_folder(dir.path(), Some(10.0)).unwrap();
    assert_eq!((f.source, f.stamps_s[2]), (StampSource::Rate, 0.2));
    std::fs::write(
        dir.path().join("timestamps.txt"),
        "2011-09-26 14:30:15.0\n2011-09-26 14:30:15.1\n2011-09-26 14:30:15.2\n",
    )
    .unwrap();
    let f = open_scan_folder(dir.path(), None).unwrap();
    assert_eq!(f.source, StampSource::TimestampsFile);
    assert!((f.stamps_s[1] - f.stamps_s[0] - 0.1).abs() < 1e-6);
    std::fs::write(dir.path().join("timestamps.txt"), "1.0\n0.5\n2.0\n").unwrap();
    assert!(open_scan_folder(dir.path(), None)
        .unwrap_err()
        .to_string()
        .contains("not increasing"));
    // Nanosecond names.
    let dir2 = tempfile::tempdir().unwrap();
    for t in [1_600_000_000_000_000_000u64, 1_600_000_000_100_000_000] {
        std::fs::write(dir2.path().join(format!("{t}.bin")), &bin).unwrap();
    }
    let f = open_scan_folder(dir2.path(), None).unwrap();
    assert_eq!(f.source, StampSource::FileNames);
    assert!((f.stamps_s[1] - f.stamps_s[0] - 0.1).abs() < 1e-6);
    let empty = tempfile::tempdir().unwrap();
    assert!(open_scan_folder(empty.path(), None)
        .unwrap_err()
        .to_string()
        .contains("no .pcd, .ply or .bin scans"));
}

/// The real data folder (see `lidarcal_testdata`: skipped with a line when absent, a
/// failure when present but incomplete).
fn data() -> Option<PathBuf> {
    lidarcal_testdata::dataset(".")
}

#[test]
fn real_scans_of_every_format() {
    let Some(d) = data() else { return };
    let (c, _) = read_scan(&d.join("mulls_kitti_like/pcd_original/000000.pcd")).unwrap();
    assert_eq!(c.len(), 124_668);
    let (b, _) = read_scan(&d.join("mulls_kitti_like/bin_xyzi/000000.bin")).unwrap();
    assert_eq!(b.len(), c.len());
    assert!(
        (b.points[1000] - c.points[1000]).norm() < 1e-6,
        "the .bin is a conversion of the .pcd"
    );
    let (o, r) = read_scan(
        &d.join("ouster_sdk_tests/pcd/os1_128_lb_n3/OS-1-128_v2.3.0_1024x10_lb_n3_s0_f000.pcd"),
    )
    .unwrap();
    assert!(
        o.len() > 100_000 && o.time_s.is_some() && o.ring.is_some(),
        "{r:?}"
    );
    let t = o.time_s.unwrap();
    let span = t.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
        - t.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(span > 0.05 && span < 0.2, "one 10 Hz sweep: {span} s");
    let (p, _) = read_scan(&d.join("small_gicp/source.ply")).unwrap();
    assert_eq!(p.len(), 69_792);
    let f = open_scan_folder(&d.join("kitti_raw_stationary/data_bin"), None).unwrap();
    assert_eq!(f.files.len(), 4);
    assert!(
        (f.stamps_s[3] - f.stamps_s[0] - 1.04).abs() < 0.01,
        "frames 0 and 10 of a 10 Hz sequence: {:?}",
        f.stamps_s
    );
}

/// Every numeric type a binary body can hold decodes to the value an ascii body of the same
/// numbers gives, row-major and column-major alike; a field of COUNT 3 gives its first
/// element, and an unsigned `t` is nanoseconds.
#[test]
fn pcd_binary_decodes_every_type() {
    let fields = "FIELDS x y z pad intensity t ring\nSIZE 8 4 2 1 1 4 2\nTYPE F F I U U U U\nCOUNT 1 1 1 3 1 1 1";
    let head = |data: &str| {
        format!("# .PCD v0.7\nVERSION 0.7\n{fields}\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\nDATA {data}\n")
    };
    /// x f64, y f32, z i16, pad 3 x u8, intensity u8, t u32 ns, ring u16.
    type Row = (f64, f32, i16, [u8; 3], u8, u32, u16);
    let rows: [Row; 2] = [
        (-1.25, 2.5, -3, [9, 9, 9], 200, 50_000_000, 15),
        (4.0, -0.75, 7, [1, 2, 3], 7, 1_000, 0),
    ];
    let mut row_major = head("binary").into_bytes();
    for r in &rows {
        row_major.extend_from_slice(&r.0.to_le_bytes());
        row_major.extend_from_slice(&r.1.to_le_bytes());
        row_major.extend_from_slice(&r.2.to_le_bytes());
        row_major.extend_from_slice(&r.3);
        row_major.push(r.4);
        row_major.extend_from_slice(&r.5.to_le_bytes());
        row_major.extend_from_slice(&r.6.to_le_bytes());
    }
    let mut cols: Vec<u8> = Vec::new();
    rows.iter()
        .for_each(|r| cols.extend_from_slice(&r.0.to_le_bytes()));
    rows.iter()
        .for_each(|r| cols.extend_from_slice(&r.1.to_le_bytes()));
    rows.iter()
        .for_each(|r| cols.extend_from_slice(&r.2.to_le_bytes()));
    rows.iter().for_each(|r| cols.extend_from_slice(&r.3));
    rows.iter().for_each(|r| cols.push(r.4));
    rows.iter()
        .for_each(|r| cols.extend_from_slice(&r.5.to_le_bytes()));
    rows.iter()
        .for_each(|r| cols.extend_from_slice(&r.6.to_le_bytes()));
    let mut compressed = head("binary_compressed").into_bytes();
    let literal: Vec<u8> = cols
        .chunks(32)
        .flat_map(|c| std::iter::once((c.len() - 1) as u8).chain(c.iter().copied()))
        .collect();
    compressed.extend_from_slice(&(literal.len() as u32).to_le_bytes());
    compressed.extend_from_slice(&(cols.len() as u32).to_le_bytes());
    compressed.extend_from_slice(&literal);
    let ascii = head("ascii") + "-1.25 2.5 -3 9 9 9 200 50000000 15\n4 -0.75 7 1 2 3 7 1000 0\n";
    let read = |b: &[u8]| {
        parse_scan(Path::new("t.pcd"), b, ScanFormat::Pcd)
            .unwrap()
            .0
    };
    let want = read(ascii.as_bytes());
    assert_eq!(want.points[0], Vec3::new(-1.25, 2.5, -3.0));
    assert_eq!(want.intensity, Some(vec![200.0, 7.0]));
    let t = want.time_s.clone().unwrap();
    assert!(
        (t[0] - 0.05).abs() < 1e-15 && (t[1] - 1e-6).abs() < 1e-15,
        "{t:?}"
    );
    assert_eq!(want.ring, Some(vec![15, 0]));
    for (name, bytes) in [("binary", &row_major), ("binary_compressed", &compressed)] {
        assert_eq!(read(bytes), want, "{name}");
    }
}
