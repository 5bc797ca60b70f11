//! Any bytes after the ROS1 bag signature: our own record reader (the `mcap` crate's reader,
//! reached through `bag_file`, stops the fuzzer on its own bugs): errors, never a panic.
#![no_main]
use lidarcal_bag::Bag;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = std::env::temp_dir().join(format!("lidarcal-fuzz-ros1-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("input.bag");
    let mut bytes = b"#ROSBAG V2.0\n".to_vec();
    bytes.extend_from_slice(data);
    if std::fs::write(&path, &bytes).is_err() {
        return;
    }
    if let Ok(bag) = Bag::open(&path) {
        let _ = bag.topics();
        let topics = vec!["/points".to_string()];
        for filter in [None, Some(topics.as_slice())] {
            if let Ok(stream) = bag.messages(filter) {
                for m in stream.take(10_000) {
                    if m.is_err() {
                        break;
                    }
                }
            }
        }
    }
});
