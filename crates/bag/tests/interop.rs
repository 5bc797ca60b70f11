//! Against an independent implementation: bags written by the `rosbags` Python package in
//! every layout lidarcal reads (ROS1 plain, bz2 and lz4 chunks; ROS2 db3 and MCAP; PointCloud2
//! with float32 / float64 coordinates, big-endian data, padded points and rows, organised
//! clouds, NaN points, the Velodyne / Ouster / Hesai time fields; Livox CustomMsg) decode to
//! exactly the points rosbags put in, bit for bit; and the real bags list the counts rosbags
//! reports.
//!
//! The peer is installed by `bench/setup_bag_peer.sh` (a virtual environment from PyPI);
//! where it cannot be (no network, no python3) the test says so and passes without checking.

use lidarcal_bag::decode::{livox, pointcloud2, MsgReader};
use lidarcal_bag::{info, normalise_type, Bag};
use lidarcal_core::PointCloud;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn peer() -> Option<PathBuf> {
    let out = Command::new(root().join("bench/setup_bag_peer.sh"))
        .output()
        .ok()?;
    if !out.status.success() {
        eprintln!(
            "SKIP interop: bench/setup_bag_peer.sh failed (needs python3 and PyPI): {}",
            String::from_utf8_lossy(&out.stderr)
        );
        return None;
    }
    let py = String::from_utf8_lossy(&out.stdout)
        .lines()
        .last()?
        .trim()
        .to_string();
    Some(PathBuf::from(py))
}

fn decode(bag: &Bag, topic: &str) -> Vec<(i64, PointCloud)> {
    let mut out = Vec::new();
    for m in bag.messages(Some(&[topic.to_string()])).unwrap() {
        let m = m.unwrap();
        let mut r = MsgReader::new(&m.data, m.topic.encoding).unwrap();
        let ty = normalise_type(&m.topic.msg_type);
        let (stamp, cloud) = if ty == "sensor_msgs/PointCloud2" {
            let msg = pointcloud2::parse(&mut r).unwrap();
            (msg.header.stamp_ns, msg.to_cloud().unwrap().0)
        } else {
            let msg = livox::parse(&mut r).unwrap();
            (msg.header.stamp_ns, msg.cloud)
        };
        out.push((stamp, cloud));
    }
    out
}

fn same(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

#[test]
fn rosbags_written_layouts_read_back_bit_for_bit() {
    let Some(py) = peer() else { return };
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = Command::new(&py);
    cmd.arg(root().join("bench/bag_interop.py")).arg(dir.path());
    let data = root().join("../shared/data");
    if data.exists() {
        cmd.arg("--real").arg(&data);
    }
    let o = cmd.output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("manifest.json")).unwrap())
            .unwrap();
    let cases = manifest["cases"].as_array().unwrap();
    assert!(cases.len() >= 17);
    let mut compared = 0usize;
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let bag = Bag::open(Path::new(case["recording"].as_str().unwrap())).unwrap();
        let got = decode(&bag, case["topic"].as_str().unwrap());
        let stamps: Vec<i64> = case["stamps_ns"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_i64().unwrap())
            .collect();
        let counts: Vec<usize> = case["points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        assert_eq!(got.len(), stamps.len(), "{name}: messages");
        let bytes = std::fs::read(case["expected"].as_str().unwrap()).unwrap();
        let rows: Vec<f64> = bytes
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let mut at = 0;
        for (k, (stamp, cloud)) in got.iter().enumerate() {
            assert_eq!(*stamp, stamps[k], "{name} message {k}: stamp");
            assert_eq!(cloud.len(), counts[k], "{name} message {k}: points");
            for i in 0..cloud.len() {
                let row = &rows[(at + i) * 6..(at + i) * 6 + 6];
                let p = cloud.points[i];
                let mine = [
                    p.x,
                    p.y,
                    p.z,
                    cloud.intensity.as_ref().map_or(f64::NAN, |v| v[i] as f64),
                    cloud.time_s.as_ref().map_or(f64::NAN, |v| v[i]),
                    cloud.ring.as_ref().map_or(f64::NAN, |v| v[i] as f64),
                ];
                for (c, (a, b)) in mine.iter().zip(row).enumerate() {
                    assert!(
                        same(*a, *b),
                        "{name} message {k} point {i} column {c}: {a} against rosbags' {b}"
                    );
                }
            }
            at += cloud.len();
        }
        assert_eq!(at * 6, rows.len(), "{name}: rows left over");
        compared += at;
    }
    // 17 recordings of 6 messages of about 240 points, NaN points dropped.
    assert!(compared > 17 * 6 * 200, "{compared} points compared");
    if data.exists() {
        assert_eq!(
            manifest["real"].as_array().unwrap().len(),
            4,
            "the four evo bags"
        );
    }
    for real in manifest["real"].as_array().unwrap() {
        let path = Path::new(real["recording"].as_str().unwrap());
        let facts = info(&Bag::open(path).unwrap()).unwrap();
        let want = real["topics"].as_object().unwrap();
        assert_eq!(facts.topics.len(), want.len(), "{}", path.display());
        for (topic, count) in want {
            let t = facts.topics.iter().find(|t| &t.name == topic).unwrap();
            assert_eq!(
                t.count as u64,
                count.as_u64().unwrap(),
                "{} {topic}",
                path.display()
            );
        }
    }
}
