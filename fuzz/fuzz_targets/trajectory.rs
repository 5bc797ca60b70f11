//! Any bytes, any format: the trajectory parser returns a trajectory or an error, never panics.
#![no_main]
use libfuzzer_sys::fuzz_target;
use lidarcal_io::{parse_trajectory, TrajectoryFormat};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let times = [0.0, 0.1, 0.2];
    for (name, format) in [
        ("x.tum", None),
        ("x.txt", None),
        ("x.csv", None),
        ("x", Some(TrajectoryFormat::Tum)),
        ("x", Some(TrajectoryFormat::Kitti)),
        ("x", Some(TrajectoryFormat::Euroc)),
        ("x", Some(TrajectoryFormat::EthzCsv)),
    ] {
        if let Ok((traj, _)) = parse_trajectory(Path::new(name), &text, format, None) {
            assert!(traj.poses.windows(2).all(|w| w[0].t_s < w[1].t_s));
        }
    }
    let _ = parse_trajectory(Path::new("k.txt"), &text, Some(TrajectoryFormat::Kitti), Some((Path::new("t"), &times)));
});
