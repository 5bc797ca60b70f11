//! A scan folder: PCD/PLY/KITTI files in sorted name order, each with a stamp from (in order of
//! preference) a `timestamps.txt` beside them (one line per file, seconds or KITTI's
//! `YYYY-MM-DD HH:MM:SS.fffffffff`), numeric file names (seconds, or nanoseconds when above
//! 1e12), or a fixed rate.

use super::ScanFormat;
use crate::lines::{invalid, parse_error, read_text};
use crate::IoError;
use lidarcal_core::trajectory::is_plausible;
use std::path::{Path, PathBuf};

/// Where the stamps came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StampSource {
    /// `timestamps.txt`.
    TimestampsFile,
    /// Numeric file names.
    FileNames,
    /// `--rate`.
    Rate,
}

/// The files of a scan folder and their stamps [s], sorted.
#[derive(Clone, Debug, PartialEq)]
pub struct ScanFolder {
    /// Scan files in name order.
    pub files: Vec<PathBuf>,
    /// One stamp per file [s].
    pub stamps_s: Vec<f64>,
    /// Where the stamps came from.
    pub source: StampSource,
    /// Lines of `timestamps.txt` that name no scan here (files named by their line index
    /// select their lines; the others are left unused and reported).
    pub unused_stamp_lines: usize,
}

/// Days from 1970-01-01 to a civil date (Howard Hinnant's `days_from_civil`).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = if y >= 0 { y } else { y - 399 } / 400;
    let yoe = y - era * 400;
    let mp = (m + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Parse one stamp: seconds, or `YYYY-MM-DD HH:MM:SS.fff...` (UTC).
pub fn parse_stamp(s: &str) -> Option<f64> {
    let s = s.trim();
    if let Ok(v) = s.parse::<f64>() {
        return is_plausible(v).then_some(v);
    }
    let (date, time) = s.split_once(' ')?;
    let d: Vec<i64> = date
        .split('-')
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    let (hms, frac) = time.split_once('.').unwrap_or((time, "0"));
    let t: Vec<i64> = hms
        .split(':')
        .map(|x| x.parse().ok())
        .collect::<Option<_>>()?;
    if d.len() != 3
        || t.len() != 3
        || !(1..=12).contains(&d[1])
        || !(1..=31).contains(&d[2])
        || t[0] > 23
        || t[1] > 59
        || t[2] > 60
    {
        return None;
    }
    let frac: f64 = format!("0.{frac}").parse().ok()?;
    Some(
        (days_from_civil(d[0], d[1], d[2]) * 86_400 + t[0] * 3600 + t[1] * 60 + t[2]) as f64 + frac,
    )
}

/// List and stamp the scans of `dir`.
pub fn open_scan_folder(dir: &Path, rate_hz: Option<f64>) -> Result<ScanFolder, IoError> {
    let entries = std::fs::read_dir(dir).map_err(|source| IoError::Open {
        path: dir.to_path_buf(),
        source,
    })?;
    let (mut files, not_files): (Vec<PathBuf>, Vec<PathBuf>) = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| ScanFormat::from_path(p).is_some())
        .partition(|p| p.is_file());
    files.sort();
    if files.is_empty() {
        let why = match not_files.iter().min() {
            Some(first) => format!(
                "no readable .pcd, .ply or .bin scans in this folder: {} entries named like scans \
                 are broken links or not files (first: {})",
                not_files.len(),
                first.display()
            ),
            None => "no .pcd, .ply or .bin scans in this folder".to_string(),
        };
        return Err(invalid(dir, why));
    }
    // timestamps.txt beside the scans, or one level up (the KITTI raw layout).
    let ts = [
        dir.join("timestamps.txt"),
        dir.join("..").join("timestamps.txt"),
    ]
    .into_iter()
    .find(|p| p.is_file());
    if let Some(ts) = ts {
        let text = read_text(&ts)?;
        let lines: Vec<(usize, &str)> = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
            .collect();
        let stamp = |(k, l): &(usize, &str)| {
            parse_stamp(l).ok_or_else(|| {
                parse_error(
                    &ts,
                    k + 1,
                    format!(
                        "'{}' is not a time: expected seconds (finite, within 1e12) or YYYY-MM-DD HH:MM:SS.fff",
                        l.trim()
                    ),
                )
            })
        };
        if lines.len() == files.len() {
            let stamps = lines.iter().map(stamp).collect::<Result<Vec<f64>, _>>()?;
            return checked(
                dir,
                ScanFolder {
                    files,
                    stamps_s: stamps,
                    source: StampSource::TimestampsFile,
                    unused_stamp_lines: 0,
                },
            );
        }
        // KITTI raw: files named by frame index select their line.
        let indices: Option<Vec<usize>> = files
            .iter()
            .map(|f| f.file_stem()?.to_str()?.parse::<usize>().ok())
            .collect();
        if let Some(idx) = indices.filter(|idx| idx.iter().all(|&i| i < lines.len())) {
            let stamps = idx
                .iter()
                .map(|&i| stamp(&lines[i]))
                .collect::<Result<Vec<f64>, _>>()?;
            return checked(
                dir,
                ScanFolder {
                    files,
                    stamps_s: stamps,
                    source: StampSource::TimestampsFile,
                    unused_stamp_lines: lines.len() - idx.len(),
                },
            );
        }
        return Err(invalid(&ts, format!("{} stamps for {} scans: expected one line per scan file in sorted name order (or files named by their line index)", lines.len(), files.len())));
    }
    let numeric: Option<Vec<f64>> = files
        .iter()
        .map(|f| f.file_stem()?.to_str()?.parse::<f64>().ok())
        .collect();
    if let Some(mut stamps) = numeric {
        // KITTI-style frame numbers (0, 1, 2, ...) are not times; names above 1e12 are nanoseconds.
        let looks_like_index = stamps.iter().enumerate().all(|(k, s)| *s == k as f64);
        if !looks_like_index {
            if stamps.iter().any(|s| *s > 1e12) {
                stamps.iter_mut().for_each(|s| *s *= 1e-9);
            }
            if let Some(k) = stamps.iter().position(|s| !is_plausible(*s)) {
                return Err(invalid(dir, format!("{}: its name is not a time (seconds or nanoseconds within 1e12 s): rename the scans or put a timestamps.txt beside them", files[k].display())));
            }
            return checked(
                dir,
                ScanFolder {
                    files,
                    stamps_s: stamps,
                    source: StampSource::FileNames,
                    unused_stamp_lines: 0,
                },
            );
        }
    }
    match rate_hz {
        Some(r) if r > 0.0 && r.is_finite() => {
            let stamps = (0..files.len()).map(|k| k as f64 / r).collect();
            Ok(ScanFolder { files, stamps_s: stamps, source: StampSource::Rate, unused_stamp_lines: 0 })
        }
        Some(r) => Err(invalid(dir, format!("the scan rate {r} must be a positive number of scans per second"))),
        None => Err(invalid(
            dir,
            "no scan times: put a timestamps.txt beside the scans (one time per scan, seconds or YYYY-MM-DD HH:MM:SS.fff), name the files by their time (seconds or nanoseconds), or give the scan rate (Hz)",
        )),
    }
}

fn checked(dir: &Path, f: ScanFolder) -> Result<ScanFolder, IoError> {
    if let Some(k) = f.stamps_s.windows(2).position(|w| w[1] <= w[0]) {
        return Err(invalid(dir, format!("scan times are not increasing at {} -> {} ({} then {}): fix the stamps or give the scan rate instead", f.files[k].display(), f.files[k + 1].display(), f.stamps_s[k], f.stamps_s[k + 1])));
    }
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::{open_scan_folder, parse_stamp};

    #[cfg(unix)]
    #[test]
    fn a_folder_of_broken_links_says_so() {
        let dir = tempfile::tempdir().unwrap();
        std::os::unix::fs::symlink(dir.path().join("gone.pcd"), dir.path().join("000000.pcd"))
            .unwrap();
        let e = open_scan_folder(dir.path(), None).unwrap_err().to_string();
        assert!(
            e.contains("broken links") && e.contains("000000.pcd"),
            "{e}"
        );
        let empty = tempfile::tempdir().unwrap();
        let e = open_scan_folder(empty.path(), None)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no .pcd, .ply or .bin scans"), "{e}");
    }

    #[test]
    fn kitti_stamps() {
        let t = parse_stamp("2011-09-26 13:02:25.964389445").unwrap();
        assert!((t - 1_317_042_145.964_389).abs() < 1e-5, "{t}");
        assert_eq!(parse_stamp("12.5"), Some(12.5));
        assert!(parse_stamp("2011-13-26 13:02:25").is_none());
        assert!(parse_stamp("yesterday").is_none());
    }
}
