//! Scan sources the odometry reads: a folder of PCD/PLY/KITTI files (later: bag topics).

use lidarcal_io::pointcloud::folder::{open_scan_folder, ScanFolder};
use lidarcal_io::pointcloud::{read_scan_channels, ScanChannels};
use lidarcal_io::IoError;
use lidarcal_odometry::{ReadScan, ScanReadError, ScanSource};
use std::path::Path;

/// A folder of scan files, stamped as [`open_scan_folder`] says.
#[derive(Clone, Debug)]
pub struct FolderSource {
    /// The files and their stamps.
    pub folder: ScanFolder,
}

impl FolderSource {
    /// Open `dir` (stamps from `timestamps.txt`, numeric names, or `rate_hz`).
    pub fn open(dir: &Path, rate_hz: Option<f64>) -> Result<Self, IoError> {
        Ok(Self {
            folder: open_scan_folder(dir, rate_hz)?,
        })
    }
}

impl ScanSource for FolderSource {
    fn len(&self) -> usize {
        self.folder.files.len()
    }

    fn stamp_s(&self, k: usize) -> f64 {
        self.folder.stamps_s[k]
    }

    fn name(&self, k: usize) -> String {
        self.folder.files[k].display().to_string()
    }

    fn read(&self, k: usize) -> Result<ReadScan, ScanReadError> {
        // The odometry uses x y z and time only.
        let (cloud, report) = read_scan_channels(&self.folder.files[k], ScanChannels::GEOMETRY)?;
        Ok(ReadScan {
            cloud,
            non_finite_dropped: report.non_finite_dropped,
        })
    }
}
