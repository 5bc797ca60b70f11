//! A per-point time channel that spans no time (a driver writing zeros) is no per-point time:
//! the same scans with and without it give the same trajectory, to the bit, and a notice
//! says why.

use lidarcal_odometry::{ReadScan, ScanReadError, ScanSource};
use lidarcal_pipeline::diagnostics::Kind;
use lidarcal_pipeline::odometry::odometry_of;
use lidarcal_pipeline::simulate::{self, SimConfig};
use lidarcal_pipeline::source::FolderSource;
use lidarcal_pipeline::Silent;

/// The scans of a folder with their time channel replaced.
struct Retimed {
    folder: FolderSource,
    time: fn(usize) -> Option<Vec<f64>>,
}

impl ScanSource for Retimed {
    fn len(&self) -> usize {
        self.folder.len()
    }
    fn stamp_s(&self, k: usize) -> f64 {
        self.folder.stamp_s(k)
    }
    fn name(&self, k: usize) -> String {
        self.folder.name(k)
    }
    fn read(&self, k: usize) -> Result<ReadScan, ScanReadError> {
        let mut scan = self.folder.read(k)?;
        scan.cloud.time_s = (self.time)(scan.cloud.len());
        Ok(scan)
    }
}

#[test]
fn a_time_channel_of_zeros_is_no_time_channel() {
    let dir = tempfile::tempdir().unwrap();
    let sim = SimConfig {
        duration_s: 3.0,
        seed: 9,
        ..SimConfig::default()
    };
    let lidars = simulate::run(&sim, dir.path()).expect("the simulation");
    let folder = || FolderSource::open(&lidars[0].scans, None).unwrap();
    let params = lidarcal_pipeline::demo::underground_odometry();
    let run = |time: fn(usize) -> Option<Vec<f64>>| {
        let source = Retimed {
            folder: folder(),
            time,
        };
        odometry_of(&source, "scans", &params, &mut Silent).expect("odometry")
    };
    let without = run(|_| None);
    let zeros = run(|n| Some(vec![0.0; n]));
    let nan = run(|n| Some(vec![f64::NAN; n]));
    assert_eq!(without.trajectory, zeros.trajectory);
    assert_eq!(without.trajectory, nan.trajectory);
    assert!(without.trajectory.len() >= 25);
    for out in [&zeros, &nan] {
        assert!(
            out.diagnostics
                .iter()
                .any(|w| w.kind == Kind::TimelessScans && w.count == without.trajectory.len()),
            "{:?}",
            out.diagnostics
        );
    }
    assert!(!without
        .diagnostics
        .iter()
        .any(|w| w.kind == Kind::TimelessScans));
}
