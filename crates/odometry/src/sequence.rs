//! The odometry of a whole recording: the one entry point a caller needs.
//!
//! [`run_sequence`] reads the scans of a [`ScanSource`] in order on a reader thread (which also
//! prepares the scans that need no deskewing), registers each with an [`Odometry`], stamps each
//! pose at the instant it refers to, and, when the scans carry per-point times and
//! [`OdometryParams::deskew_passes`] is 2, runs the sequence a second time with each sweep
//! deskewed by the velocity fitted to the first pass's poses on both sides of it
//! ([`crate::velocity::body_velocities`]). It never prints; progress goes to a callback.

use crate::odometry::{Odometry, OdometryError, OdometryParams, PreparedScan};
use crate::velocity::body_velocities;
use lidarcal_core::{Mat6, PointCloud, Pose, Vec6};

/// Poses within this many of a sweep on each side fit its velocity in the second pass (five
/// poses: see [`crate::velocity`] for why a symmetric window).
pub const VELOCITY_HALF_WINDOW: usize = 2;

/// Per-point times whose sweep middle is within this of zero are relative to the scan's
/// stamp (every driver's "time since the sweep started" convention; no lidar sweep lasts a
/// second) [s].
pub const RELATIVE_TIME_LIMIT_S: f64 = 1.0;

/// Absolute per-point times (Hesai's, say) replace the scan's stamp when their sweep middle is
/// within this of it; farther apart, the two clocks disagree and the stamp is kept [s].
pub const ABSOLUTE_TIME_AGREEMENT_S: f64 = 1.0;

/// Scans read ahead of the one being registered.
const READ_AHEAD: usize = 2;

/// A scan as read, with what the reader dropped.
#[derive(Clone, Debug, Default)]
pub struct ReadScan {
    /// The points (sensor frame).
    pub cloud: PointCloud,
    /// NaN or infinite points the reader dropped.
    pub non_finite_dropped: usize,
}

/// The error a [`ScanSource`] gives for a scan it cannot read (it names the scan).
pub type ScanReadError = Box<dyn std::error::Error + Send + Sync>;

/// The scans of one lidar, in time order, readable by index and more than once (the second
/// deskewing pass reads them again).
pub trait ScanSource: Sync {
    /// Number of scans.
    fn len(&self) -> usize;
    /// True when there are no scans.
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Stamp of scan `k` [s].
    fn stamp_s(&self, k: usize) -> f64;
    /// A name for scan `k` in messages (its file, say).
    fn name(&self, k: usize) -> String;
    /// Read scan `k`.
    fn read(&self, k: usize) -> Result<ReadScan, ScanReadError>;
}

/// One registered scan.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceFrame {
    /// Index of the scan in the source.
    pub index: usize,
    /// The instant the pose refers to [s]: the scan's stamp, or its sweep's middle when it
    /// was deskewed.
    pub t_s: f64,
    /// `world_from_sensor` (the first registered scan is the world).
    pub world_from_sensor: Pose,
    /// Covariance of the motion from the previous frame (x y z rx ry rz, right perturbation);
    /// zero for the first.
    pub covariance: Mat6,
    /// The scan was added to the map (see [`OdometryParams::doubtful_match_deg`]).
    pub in_map: bool,
}

/// What a whole sequence gave, and what it skipped.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct OdometryRun {
    /// The registered scans of the last pass, in order.
    pub frames: Vec<SequenceFrame>,
    /// Passes run (1 or 2).
    pub passes: usize,
    /// Scans deskewed with their per-point times (last pass).
    pub deskewed: usize,
    /// NaN/inf points the reader dropped (last pass).
    pub non_finite_points: usize,
    /// Scans skipped for too few usable points (indices).
    pub too_few_points: Vec<usize>,
    /// Scans skipped because they did not overlap the map (indices).
    pub lost_track: Vec<usize>,
    /// Scans whose per-point times were neither relative to the scan nor near its stamp:
    /// stamped at the scan's stamp.
    pub unrelated_times: usize,
    /// Scans that could not be read (truncated, damaged): their indices and the first
    /// reader's message. They are skipped; see [`MAX_UNREADABLE_FRACTION`].
    pub unreadable: Vec<usize>,
    /// The reader's message for the first unreadable scan.
    pub first_unreadable: Option<String>,
}

/// A run fails when more than this fraction of its scans cannot be read: one damaged file in
/// a long recording is skipped (counted), but a folder that is mostly unreadable is the wrong
/// folder or format, and an odometry over its remnants would mean nothing.
pub const MAX_UNREADABLE_FRACTION: f64 = 0.5;

impl OdometryRun {
    /// Frames whose match was doubtful and so were kept out of the map.
    pub fn kept_out_of_map(&self) -> usize {
        self.frames.iter().filter(|f| !f.in_map).count()
    }
}

/// Why a sequence could not be run.
#[derive(Debug, thiserror::Error)]
pub enum SequenceError {
    /// Most scans could not be read.
    #[error("{unreadable} of {total} scans could not be read (first: {first}): the folder does not hold scans of a format lidarcal reads, or its files are damaged")]
    Unreadable {
        /// Scans that could not be read.
        unreadable: usize,
        /// All scans.
        total: usize,
        /// The reader's message for the first of them.
        first: String,
    },
    /// The reader thread stopped without an error (it panicked).
    #[error("the scan reader stopped at scan {0}")]
    ReaderStopped(usize),
}

/// Progress of [`run_sequence`]: scans done of scans to do (over all passes).
pub type Progress<'a> = &'a mut dyn FnMut(usize, usize);

/// Run the odometry over every scan of `source` (see the module doc).
pub fn run_sequence(
    source: &dyn ScanSource,
    params: &OdometryParams,
    progress: Progress,
) -> Result<OdometryRun, SequenceError> {
    let n = source.len();
    let mut total = n;
    let mut first = pass(source, params, None, &mut |done| progress(done, total))?;
    first.passes = 1;
    if params.deskew && params.deskew_passes >= 2 && first.deskewed > 0 {
        let (stamps, poses): (Vec<f64>, Vec<Pose>) = first
            .frames
            .iter()
            .map(|f| (f.t_s, f.world_from_sensor))
            .unzip();
        let mut velocities: Vec<Option<Vec6>> = vec![None; n];
        for (f, v) in
            first
                .frames
                .iter()
                .zip(body_velocities(&stamps, &poses, VELOCITY_HALF_WINDOW))
        {
            velocities[f.index] = v;
        }
        total = 2 * n;
        let mut second = pass(source, params, Some(&velocities), &mut |done| {
            progress(n + done, total)
        })?;
        second.passes = 2;
        return Ok(second);
    }
    Ok(first)
}

/// The instant a deskewed scan's pose refers to: its sweep's middle, on the stamp's clock.
/// `None` when the per-point times are unrelated to the stamp.
fn sweep_stamp(stamp_s: f64, sweep_middle_s: f64) -> Option<f64> {
    if sweep_middle_s.abs() < RELATIVE_TIME_LIMIT_S {
        Some(stamp_s + sweep_middle_s)
    } else if (sweep_middle_s - stamp_s).abs() < ABSOLUTE_TIME_AGREEMENT_S {
        Some(sweep_middle_s)
    } else {
        None
    }
}

/// A scan as the reader thread hands it over.
enum Item {
    /// Needs no deskewing: prepared on the reader thread.
    Ready(Box<PreparedScan>),
    /// Deskewed with the odometry's state, so prepared on this thread.
    Raw(Box<PointCloud>),
}

/// One pass over the source; `velocities` (per scan) deskew each sweep with a known velocity
/// instead of the online guess.
fn pass(
    source: &dyn ScanSource,
    params: &OdometryParams,
    velocities: Option<&[Option<Vec6>]>,
    progress: &mut dyn FnMut(usize),
) -> Result<OdometryRun, SequenceError> {
    let n = source.len();
    std::thread::scope(|scope| {
        let (tx, rx) = std::sync::mpsc::sync_channel::<Result<(Item, usize), String>>(READ_AHEAD);
        scope.spawn(move || {
            for k in 0..n {
                let item = source.read(k).map_err(|e| e.to_string()).map(|scan| {
                    let item = if Odometry::needs_deskew(params, &scan.cloud) {
                        Item::Raw(Box::new(scan.cloud))
                    } else {
                        Item::Ready(Box::new(Odometry::prepare(params, &scan.cloud)))
                    };
                    (item, scan.non_finite_dropped)
                });
                if tx.send(item).is_err() {
                    return;
                }
            }
        });
        let mut odo = Odometry::new(params.clone());
        let mut out = OdometryRun {
            frames: Vec::with_capacity(n),
            ..Default::default()
        };
        for k in 0..n {
            progress(k + 1);
            let (item, dropped) = match rx.recv().map_err(|_| SequenceError::ReaderStopped(k))? {
                Ok(read) => read,
                Err(message) => {
                    out.unreadable.push(k);
                    out.first_unreadable.get_or_insert(message);
                    continue;
                }
            };
            out.non_finite_points += dropped;
            let mut stamp = source.stamp_s(k);
            let result = match item {
                Item::Ready(scan) => odo.process_prepared(*scan),
                Item::Raw(cloud) => {
                    out.deskewed += 1;
                    if let Some(mid) = Odometry::sweep_middle_s(odo.params(), &cloud) {
                        match sweep_stamp(stamp, mid) {
                            Some(t) => stamp = t,
                            None => out.unrelated_times += 1,
                        }
                    }
                    let known = velocities
                        .and_then(|v| v.get(k).copied().flatten())
                        .zip(Odometry::sweep_span_s(&cloud));
                    match known {
                        Some((v, span)) => odo.process_with_sweep_motion(&cloud, &(v * span)),
                        None => odo.process(&cloud),
                    }
                }
            };
            match result {
                Ok(r) => out.frames.push(SequenceFrame {
                    index: k,
                    t_s: stamp,
                    world_from_sensor: r.world_from_sensor,
                    covariance: r.covariance,
                    in_map: r.in_map,
                }),
                Err(OdometryError::TooFewPoints(_)) => out.too_few_points.push(k),
                Err(OdometryError::LostTrack(_)) => out.lost_track.push(k),
            }
        }
        if out.unreadable.len() as f64 > MAX_UNREADABLE_FRACTION * n as f64 {
            return Err(SequenceError::Unreadable {
                unreadable: out.unreadable.len(),
                total: n,
                first: out.first_unreadable.clone().unwrap_or_default(),
            });
        }
        Ok(out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweep_stamps_follow_the_time_convention() {
        // Relative times (since the sweep started) shift the stamp to the sweep's middle.
        assert_eq!(sweep_stamp(100.0, 0.05), Some(100.05));
        // Absolute times that agree with the stamp replace it.
        assert_eq!(sweep_stamp(100.0, 100.3), Some(100.3));
        // Times on another clock are ignored.
        assert_eq!(sweep_stamp(100.0, 57.0), None);
    }
}
