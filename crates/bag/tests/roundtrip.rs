//! Bags written by lidarcal read back exactly, in every container; damage is reported with
//! the messages before it kept.

use lidarcal_bag::decode::{pointcloud2, MsgReader};
use lidarcal_bag::write::{encode, schema, McapWriter, Ros1Writer};
use lidarcal_bag::{Bag, BagError, Encoding};
use lidarcal_core::{PointCloud, Vec3};
use std::path::Path;

fn cloud(k: usize) -> PointCloud {
    let n = 2000 + k;
    PointCloud {
        points: (0..n)
            .map(|i| {
                Vec3::new(
                    (i as f32 * 0.37 + k as f32) as f64,
                    -(i as f32 * 1.1) as f64,
                    (i as f32 / 7.0) as f64,
                )
            })
            .collect(),
        intensity: Some((0..n).map(|i| i as f32).collect()),
        time_s: Some((0..n).map(|i| (i as f32 * 1e-4) as f64).collect()),
        ring: Some((0..n).map(|i| (i % 16) as u16).collect()),
    }
}

const N: usize = 40;

fn write_ros1(path: &Path) {
    let mut w = Ros1Writer::create(path).unwrap();
    let c = w.add_topic("/points", schema::POINTCLOUD2);
    let tf = w.add_topic("/tf_static", schema::TF_MESSAGE);
    w.write(
        tf,
        1_000_000_000,
        &encode::tf_message(
            Encoding::Ros1,
            1_000_000_000,
            &[("a".into(), "b".into(), Default::default())],
        ),
    )
    .unwrap();
    for k in 0..N {
        let t = 1_000_000_000 + k as i64 * 100_000_000;
        w.write(
            c,
            t,
            &encode::pointcloud2(Encoding::Ros1, t, "lidar", &cloud(k)),
        )
        .unwrap();
    }
    w.finish().unwrap();
}

fn write_mcap(path: &Path) {
    let mut w = McapWriter::create(path).unwrap();
    let c = w.add_topic("/points", schema::POINTCLOUD2).unwrap();
    for k in 0..N {
        let t = 1_000_000_000 + k as i64 * 100_000_000;
        w.write(
            c,
            t,
            &encode::pointcloud2(Encoding::Cdr, t, "lidar", &cloud(k)),
        )
        .unwrap();
    }
    w.finish().unwrap();
}

fn read_points(bag: &Bag) -> (Vec<PointCloud>, Option<BagError>) {
    let mut out = Vec::new();
    let topics = vec!["/points".to_string()];
    let stream = match bag.messages(Some(&topics)) {
        Ok(s) => s,
        Err(e) => return (out, Some(e)),
    };
    for m in stream {
        let m = match m {
            Ok(m) => m,
            Err(e) => return (out, Some(e)),
        };
        let mut r = MsgReader::new(&m.data, m.topic.encoding).unwrap();
        let msg = pointcloud2::parse(&mut r).unwrap();
        assert_eq!(msg.header.stamp_ns, m.log_time_ns);
        out.push(msg.to_cloud().unwrap().0);
    }
    (out, None)
}

#[test]
fn ros1_and_mcap_read_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for (name, write) in [("a.bag", write_ros1 as fn(&Path)), ("a.mcap", write_mcap)] {
        let path = dir.path().join(name);
        write(&path);
        let bag = Bag::open(&path).unwrap();
        let topics = bag.topics().unwrap();
        assert!(
            topics.iter().any(|t| t.name == "/points"),
            "{name}: {topics:?}"
        );
        let (clouds, err) = read_points(&bag);
        assert!(err.is_none(), "{name}: {err:?}");
        assert_eq!(clouds.len(), N, "{name}");
        for (k, c) in clouds.iter().enumerate() {
            assert_eq!(*c, cloud(k), "{name} message {k}");
        }
        let info = lidarcal_bag::info(&bag).unwrap();
        let p = info.topics.iter().find(|t| t.name == "/points").unwrap();
        assert_eq!(p.count, N);
        assert!((p.rate_hz().unwrap() - 10.0).abs() < 1e-9);
        assert!(p.usable_as.is_some());
    }
}

#[test]
fn a_truncated_bag_keeps_the_messages_before_the_cut() {
    let dir = tempfile::tempdir().unwrap();
    for (name, write) in [("a.bag", write_ros1 as fn(&Path)), ("a.mcap", write_mcap)] {
        let path = dir.path().join(name);
        write(&path);
        let bytes = std::fs::read(&path).unwrap();
        for cut in [bytes.len() * 3 / 4, bytes.len() / 2, 5000, 100, 20] {
            let cut_path = dir.path().join(format!("cut_{cut}_{name}"));
            std::fs::write(&cut_path, &bytes[..cut]).unwrap();
            let bag = match Bag::open(&cut_path) {
                Ok(b) => b,
                Err(e) => {
                    assert!(e.to_string().contains("cut_"), "{e}");
                    continue;
                }
            };
            let (clouds, err) = read_points(&bag);
            let err = err.unwrap_or_else(|| panic!("{name} cut at {cut}: no error"));
            let text = err.to_string();
            assert!(text.contains(&format!("cut_{cut}")), "{text}");
            assert!(
                text.contains("messages read before") || text.contains("truncated"),
                "{text}"
            );
            for (k, c) in clouds.iter().enumerate() {
                assert_eq!(*c, cloud(k));
            }
            if cut == bytes.len() * 3 / 4 {
                assert!(clouds.len() > N / 3, "{name}: {} of {N} kept", clouds.len());
            }
        }
    }
}

#[test]
fn an_unindexed_ros1_bag_reads_in_full() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.bag");
    write_ros1(&path);
    let mut bytes = std::fs::read(&path).unwrap();
    // A recording that was interrupted: header index_pos 0, no index section.
    let f = b"index_pos=";
    let at = bytes.windows(f.len()).position(|w| w == f).unwrap() + f.len();
    let index_pos = u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap()) as usize;
    bytes[at..at + 8].copy_from_slice(&0u64.to_le_bytes());
    bytes.truncate(index_pos);
    std::fs::write(&path, &bytes).unwrap();
    let bag = Bag::open(&path).unwrap();
    assert_eq!(bag.topics().unwrap().len(), 2);
    let (clouds, err) = read_points(&bag);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(clouds.len(), N);
}

#[test]
fn a_missing_topic_names_the_ones_there_are() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.bag");
    write_ros1(&path);
    let e = Bag::open(&path)
        .unwrap()
        .require_topic("/nope")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nope") && e.contains("/points (sensor_msgs/PointCloud2)"),
        "{e}"
    );
}

#[test]
fn not_a_bag_is_said_so() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("a.bag");
    std::fs::write(&path, "1 2 3\n").unwrap();
    let e = Bag::open(&path).unwrap_err().to_string();
    assert!(e.contains("not a ROS1 bag"), "{e}");
}

#[test]
fn a_point_step_that_disagrees_with_the_fields_is_an_error() {
    let mut data = encode::pointcloud2(Encoding::Ros1, 5, "f", &cloud(0));
    // point_step (22 bytes: x y z intensity t ring) is the first u32 of that value.
    let step = 22u32.to_le_bytes();
    let first = data.windows(4).position(|w| w == step).unwrap();
    data[first..first + 4].copy_from_slice(&8u32.to_le_bytes());
    let mut r = MsgReader::new(&data, Encoding::Ros1).unwrap();
    let msg = pointcloud2::parse(&mut r).unwrap();
    let e = msg.to_cloud().unwrap_err().to_string();
    assert!(e.contains("point_step"), "{e}");
}

/// An MCAP written by the `mcap` crate directly: uncompressed chunks, with or without the
/// summary section.
fn write_plain_mcap(path: &Path, summary: bool) {
    let file = std::io::BufWriter::new(std::fs::File::create(path).unwrap());
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .chunk_size(Some(64 * 1024))
        .emit_summary_records(summary)
        .emit_summary_offsets(summary)
        .emit_statistics(summary)
        .emit_chunk_indexes(summary)
        .emit_message_indexes(summary)
        .create(file)
        .unwrap();
    let s = schema::POINTCLOUD2;
    let sid = w
        .add_schema(s.ros2_name, "ros2msg", s.ros2_definition.as_bytes())
        .unwrap();
    let c = w
        .add_channel(sid, "/points", "cdr", &Default::default())
        .unwrap();
    for k in 0..N {
        let t = 1_000_000_000 + k as i64 * 100_000_000;
        let header = mcap::records::MessageHeader {
            channel_id: c,
            sequence: k as u32,
            log_time: t as u64,
            publish_time: t as u64,
        };
        w.write_to_known_channel(
            &header,
            &encode::pointcloud2(Encoding::Cdr, t, "lidar", &cloud(k)),
        )
        .unwrap();
    }
    w.finish().unwrap();
}

#[test]
fn an_mcap_without_summary_reads_and_one_with_a_bad_crc_is_reported() {
    let dir = tempfile::tempdir().unwrap();
    let bare = dir.path().join("bare.mcap");
    write_plain_mcap(&bare, false);
    let bag = Bag::open(&bare).unwrap();
    assert_eq!(bag.topics().unwrap().len(), 1, "topics from the messages");
    let (clouds, err) = read_points(&bag);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(clouds.len(), N);

    let full = dir.path().join("full.mcap");
    write_plain_mcap(&full, true);
    let mut bytes = std::fs::read(&full).unwrap();
    // Flip one byte of a point in the middle of the file (inside an uncompressed chunk: only
    // its CRC can tell).
    let at = bytes.len() / 2;
    bytes[at] ^= 0x5a;
    let bad = dir.path().join("bad_crc.mcap");
    std::fs::write(&bad, &bytes).unwrap();
    let (clouds, err) = read_points(&Bag::open(&bad).unwrap());
    let e = err.expect("a damaged chunk is reported").to_string();
    assert!(
        e.contains("bad_crc.mcap") && e.contains("messages read before"),
        "{e}"
    );
    assert!(clouds.len() < N, "{} messages", clouds.len());
    for (k, c) in clouds.iter().enumerate() {
        assert!(*c == cloud(k), "message {k} before the damage differs");
    }
}

/// Cuts at pseudo-random bytes of each container: never a panic, always the file named, the
/// messages before the cut intact.
#[test]
fn cuts_at_random_bytes_are_errors_with_the_good_messages_kept() {
    let dir = tempfile::tempdir().unwrap();
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    for (name, write) in [("r.bag", write_ros1 as fn(&Path)), ("r.mcap", write_mcap)] {
        let path = dir.path().join(name);
        write(&path);
        let bytes = std::fs::read(&path).unwrap();
        for _ in 0..12 {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let cut = (state >> 33) as usize % bytes.len();
            let p = dir.path().join(format!("cut_{name}"));
            std::fs::write(&p, &bytes[..cut]).unwrap();
            let Ok(bag) = Bag::open(&p) else { continue };
            let (clouds, err) = read_points(&bag);
            if let Some(e) = err {
                assert!(e.to_string().contains("cut_"), "{e}");
            }
            for (k, c) in clouds.iter().enumerate() {
                assert!(*c == cloud(k), "{name} cut at {cut}: message {k} differs");
            }
        }
    }
}

/// Inputs the fuzzer found that trip the `mcap` crate (an overflow in its chunk bookkeeping;
/// a Schema string claiming 3.8 GB): errors naming the file, never a crash.
#[test]
fn fuzz_found_mcap_inputs_are_errors() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
    for name in [
        "fuzz_mcap_chunk_overflow.mcap",
        "fuzz_mcap_schema_length.mcap",
    ] {
        let path = dir.join(name);
        let bag = Bag::open(&path).unwrap();
        let _ = bag.topics();
        let mut last = None;
        for m in bag.messages(None).unwrap() {
            if let Err(e) = m {
                last = Some(e.to_string());
            }
        }
        let e = last.unwrap_or_else(|| panic!("{name}: no error"));
        assert!(e.contains(name), "{e}");
    }
}
