//! Any bytes as a ROS1 bag, an MCAP or a db3 (the first byte picks which signature is put in
//! front): open, list topics, stream every message; errors, never a panic.
#![no_main]
use lidarcal_bag::Bag;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&pick, rest)) = data.split_first() else { return };
    let magic: &[u8] = match pick % 4 {
        0 => b"#ROSBAG V2.0\n",
        1 => b"\x89MCAP0\r\n",
        2 => b"SQLite format 3\0",
        _ => b"",
    };
    let dir = std::env::temp_dir().join(format!("lidarcal-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join("input");
    let mut bytes = magic.to_vec();
    bytes.extend_from_slice(rest);
    if std::fs::write(&path, &bytes).is_err() {
        return;
    }
    if let Ok(bag) = Bag::open(&path) {
        let _ = bag.topics();
        if let Ok(stream) = bag.messages(None) {
            for m in stream.take(10_000) {
                if m.is_err() {
                    break;
                }
            }
        }
    }
});
