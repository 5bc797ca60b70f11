//! Point-cloud files (PCD, PLY, KITTI `.bin`) and scan folders.
//!
//! Every reader drops NaN/inf points and reports how many; an empty scan (no points, or none
//! finite) is a [`ScanReport`] with `points == 0`, which the caller decides about.

pub mod folder;
pub mod kitti_bin;
mod lzf;
pub mod pcd;
pub mod pcd_write;
pub mod ply;

use crate::lines::invalid;
use crate::IoError;
use lidarcal_core::PointCloud;
use std::path::Path;

/// What a scan reader dropped or noticed.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ScanReport {
    /// Points kept.
    pub points: usize,
    /// Points dropped for NaN or infinite coordinates.
    pub non_finite_dropped: usize,
    /// A PCD header's POINTS that did not match the data (ascii bodies).
    pub declared_points: Option<usize>,
}

/// The scan formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ScanFormat {
    /// PCD.
    Pcd,
    /// PLY.
    Ply,
    /// KITTI `.bin`.
    KittiBin,
}

impl ScanFormat {
    /// From a file extension (`pcd`, `ply`, `bin`).
    pub fn from_path(path: &Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "pcd" => Some(Self::Pcd),
            "ply" => Some(Self::Ply),
            "bin" => Some(Self::KittiBin),
            _ => None,
        }
    }
}

/// Parse scan bytes of a known format.
pub fn parse_scan(
    path: &Path,
    bytes: &[u8],
    format: ScanFormat,
) -> Result<(PointCloud, ScanReport), IoError> {
    let mut report = ScanReport::default();
    let mut cloud = match format {
        ScanFormat::Pcd => {
            let (c, notes) = pcd::parse_pcd(path, bytes)?;
            report.declared_points = notes.declared_points;
            c
        }
        ScanFormat::Ply => ply::parse_ply(path, bytes)?,
        ScanFormat::KittiBin => kitti_bin::parse_kitti_bin(path, bytes)?,
    };
    report.non_finite_dropped = cloud.drop_non_finite();
    report.points = cloud.len();
    Ok((cloud, report))
}

/// Read a scan file, format by extension.
pub fn read_scan(path: &Path) -> Result<(PointCloud, ScanReport), IoError> {
    let format = ScanFormat::from_path(path).ok_or_else(|| {
        invalid(
            path,
            "unknown scan extension: expected .pcd, .ply or .bin (KITTI)",
        )
    })?;
    let bytes = std::fs::read(path).map_err(|source| IoError::Open {
        path: path.to_path_buf(),
        source,
    })?;
    parse_scan(path, &bytes, format)
}
