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

/// The per-point channels beside x y z a reader decodes (per-point time always, when the
/// file has it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ScanChannels {
    /// Intensity.
    pub intensity: bool,
    /// Ring (beam) number.
    pub ring: bool,
}

impl ScanChannels {
    /// Every channel the file has.
    pub const ALL: Self = Self {
        intensity: true,
        ring: true,
    };
    /// The geometry alone: x y z and per-point time, all the odometry uses (on a simulated
    /// VLP-16 scan the other two were a third of the decoding).
    pub const GEOMETRY: Self = Self {
        intensity: false,
        ring: false,
    };
}

/// Parse scan bytes of a known format.
pub fn parse_scan(
    path: &Path,
    bytes: &[u8],
    format: ScanFormat,
) -> Result<(PointCloud, ScanReport), IoError> {
    parse_scan_channels(path, bytes, format, ScanChannels::ALL)
}

/// [`parse_scan`] decoding only `channels` besides x y z and time.
pub fn parse_scan_channels(
    path: &Path,
    bytes: &[u8],
    format: ScanFormat,
    channels: ScanChannels,
) -> Result<(PointCloud, ScanReport), IoError> {
    let mut report = ScanReport::default();
    let mut cloud = match format {
        ScanFormat::Pcd => {
            let (c, notes) = pcd::parse_pcd_channels(path, bytes, channels)?;
            report.declared_points = notes.declared_points;
            c
        }
        ScanFormat::Ply => ply::parse_ply(path, bytes)?,
        ScanFormat::KittiBin => kitti_bin::parse_kitti_bin(path, bytes)?,
    };
    if !channels.intensity {
        cloud.intensity = None;
    }
    if !channels.ring {
        cloud.ring = None;
    }
    report.non_finite_dropped = cloud.drop_non_finite();
    report.points = cloud.len();
    Ok((cloud, report))
}

/// Read a scan file, format by extension.
pub fn read_scan(path: &Path) -> Result<(PointCloud, ScanReport), IoError> {
    read_scan_channels(path, ScanChannels::ALL)
}

/// [`read_scan`] decoding only `channels` besides x y z and time.
pub fn read_scan_channels(
    path: &Path,
    channels: ScanChannels,
) -> Result<(PointCloud, ScanReport), IoError> {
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
    parse_scan_channels(path, &bytes, format, channels)
}
