//! The odometry of a whole recording: the one entry point a caller needs.
//!
//! [`run_sequence`] reads the scans of a [`ScanSource`] in order on a reader thread (which also
//! range-filters and downsamples them: a sweep with per-point times before deskewing, see
//! [`crate::odometry::TimedScan`]), registers each with an [`Odometry`] on a second thread,
//! stamps each pose at the instant it refers to, and, when the scans carry per-point times and
//! [`OdometryParams::deskew_passes`] is 2, registers them again on the calling thread, a few
//! scans behind the first pass, with each sweep deskewed by the velocity fitted to the first
//! pass's poses on both sides of it ([`crate::velocity::body_velocity`]). Every scan is read
//! once. It never prints; progress goes to a callback.

use crate::odometry::{
    FrameResult, Odometry, OdometryError, OdometryParams, PreparedScan, TimedScan,
};
use crate::velocity::body_velocity;
use lidarcal_core::{Mat6, PointCloud, Pose};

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

/// The scans of one lidar, in time order, readable by index ([`run_sequence`] reads each once,
/// in order).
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
    /// Whether any scan can be read at about the cost of the next (a folder of files: yes; a
    /// recording read as a stream: no, a scan behind the stream's place restarts it).
    fn reads_any_scan_cheaply(&self) -> bool {
        true
    }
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
    /// Directions of the match weaker than the motion prediction, held to it (see
    /// [`OdometryParams::prediction_sigma_m`]).
    pub held_directions: usize,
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
    /// Scans whose per-point time channel spanned no time (all one value): taken without it.
    pub timeless_scans: usize,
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

    /// Frames with a direction the scan could not fix, held to the motion prediction.
    pub fn held_to_prediction(&self) -> usize {
        self.frames.iter().filter(|f| f.held_directions > 0).count()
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
///
/// The two passes run side by side: the second follows the first [`VELOCITY_HALF_WINDOW`]
/// registered scans behind (the velocity at a sweep needs the first pass's poses on both sides
/// of it), on the first pass's downsampled sweeps, so every scan is read and downsampled once
/// and memory does not grow with the recording. Each pass is sequential and the second reads
/// only the first's output, so the result does not depend on the threads' timing. Two passes
/// run when the first readable scan has per-point times (and deskewing is on, with
/// [`OdometryParams::deskew_passes`] 2).
pub fn run_sequence(
    source: &dyn ScanSource,
    params: &OdometryParams,
    progress: Progress,
) -> Result<OdometryRun, SequenceError> {
    let n = source.len();
    let wants_two = params.deskew && params.deskew_passes >= 2;
    std::thread::scope(|scope| {
        let (read_tx, read_rx) = std::sync::mpsc::sync_channel::<Result<Read, String>>(READ_AHEAD);
        scope.spawn(move || read_all(source, params, read_tx));
        let (tx, rx) = std::sync::mpsc::sync_channel::<FirstPassed>(READ_AHEAD);
        scope.spawn(move || first_pass(source, params, wants_two, read_rx, tx));
        let mut first = OdometryRun::default();
        let mut second = SecondPass::new(params);
        let mut two: Option<bool> = None;
        for k in 0..n {
            let msg = rx.recv().map_err(|_| SequenceError::ReaderStopped(k))?;
            first.non_finite_points += msg.non_finite;
            if let Some(message) = msg.unreadable {
                first.unreadable.push(k);
                first.first_unreadable.get_or_insert(message);
            } else {
                two.get_or_insert(wants_two && msg.timed);
            }
            first.deskewed += usize::from(msg.timed);
            first.unrelated_times += usize::from(msg.unrelated);
            first.timeless_scans += usize::from(msg.timeless);
            let position = match msg.outcome {
                Some(Ok(r)) => {
                    first.frames.push(frame(k, msg.stamp_s, &r));
                    second.stamps.push(msg.stamp_s);
                    second.poses.push(r.world_from_sensor);
                    Some(first.frames.len() - 1)
                }
                Some(Err(OdometryError::TooFewPoints(_))) => {
                    first.too_few_points.push(k);
                    None
                }
                Some(Err(OdometryError::LostTrack(_))) => {
                    first.lost_track.push(k);
                    None
                }
                None => None,
            };
            if two == Some(true) {
                if let Some(item) = msg.item {
                    second.pending.push_back(Pending {
                        k,
                        item,
                        stamp_s: msg.stamp_s,
                        position,
                    });
                }
                second.drain(false);
            }
            let total = if two == Some(true) { 2 * n } else { n };
            progress(k + 1 + second.done, total);
        }
        if first.unreadable.len() as f64 > MAX_UNREADABLE_FRACTION * n as f64 {
            return Err(SequenceError::Unreadable {
                unreadable: first.unreadable.len(),
                total: n,
                first: first.first_unreadable.clone().unwrap_or_default(),
            });
        }
        if two != Some(true) {
            first.passes = 1;
            return Ok(first);
        }
        second.drain(true);
        progress(2 * n, 2 * n);
        let out = second.run;
        Ok(OdometryRun {
            frames: out.frames,
            passes: 2,
            too_few_points: out.too_few_points,
            lost_track: out.lost_track,
            ..first
        })
    })
}

/// The instant a deskewed scan's pose refers to: its sweep's middle, on the stamp's clock.
/// `None` when the per-point times are unrelated to the stamp.
pub fn sweep_stamp(stamp_s: f64, sweep_middle_s: f64) -> Option<f64> {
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
    /// Without per-point times (or deskewing off): prepared on the reader thread.
    Ready(Box<PreparedScan>),
    /// A sweep with per-point times, downsampled on the reader thread and deskewed by the
    /// odometry with its motion.
    Timed(Box<TimedScan>),
}

/// A scan read, and the NaN/inf points its reader dropped.
struct Read {
    item: Item,
    non_finite: usize,
    /// It carried a per-point time channel that spans no time (dropped).
    timeless: bool,
}

/// A per-point time channel that spans no time (every finite value the same, or none finite:
/// a driver that fills the field with zeros) says nothing of when each point was taken: the
/// scan is taken as one without per-point times, as the same points without the channel are.
fn spans_no_time(cloud: &PointCloud) -> bool {
    let Some(times) = &cloud.time_s else {
        return false;
    };
    let mut finite = times.iter().copied().filter(|t| t.is_finite());
    let Some(first) = finite.next() else {
        return true;
    };
    finite.all(|t| t == first)
}

/// Read every scan in order and prepare what needs no odometry state.
fn read_all(
    source: &dyn ScanSource,
    params: &OdometryParams,
    tx: std::sync::mpsc::SyncSender<Result<Read, String>>,
) {
    for k in 0..source.len() {
        let read = source.read(k).map_err(|e| e.to_string()).map(|mut scan| {
            let timeless = spans_no_time(&scan.cloud);
            if timeless {
                scan.cloud.time_s = None;
            }
            let startup = Odometry::startup_scan(params, k);
            let item = match Odometry::timed(params, &scan.cloud) {
                Some(mut timed) => {
                    if startup {
                        timed.add_startup_points(params, &scan.cloud);
                    }
                    Item::Timed(Box::new(timed))
                }
                None => {
                    let mut ready = Odometry::prepare(params, &scan.cloud);
                    if startup {
                        ready.add_startup_points(params, &scan.cloud);
                    }
                    Item::Ready(Box::new(ready))
                }
            };
            Read {
                item,
                non_finite: scan.non_finite_dropped,
                timeless,
            }
        });
        if tx.send(read).is_err() {
            return;
        }
    }
}

/// One scan as the first pass leaves it, in order.
struct FirstPassed {
    /// The scan for the second pass (a timed sweep with the covariances of its first
    /// deskewing); `None` when unreadable or when no second pass runs.
    item: Option<Item>,
    /// The reader's message when the scan could not be read.
    unreadable: Option<String>,
    non_finite: usize,
    /// Its per-point time channel spanned no time and was dropped.
    timeless: bool,
    /// Deskewed with per-point times.
    timed: bool,
    /// Per-point times unrelated to the stamp (see [`sweep_stamp`]).
    unrelated: bool,
    /// The instant the pose refers to.
    stamp_s: f64,
    /// The first pass's registration (`None`: unreadable).
    outcome: Option<Result<FrameResult, OdometryError>>,
}

/// The first pass: register every scan online, and hand each on.
fn first_pass(
    source: &dyn ScanSource,
    params: &OdometryParams,
    wants_two: bool,
    rx: std::sync::mpsc::Receiver<Result<Read, String>>,
    tx: std::sync::mpsc::SyncSender<FirstPassed>,
) {
    // Decided at the first readable scan, as `run_sequence` decides it.
    let mut two: Option<bool> = None;
    let mut odo = Odometry::new(params.clone());
    for k in 0..source.len() {
        let Ok(read) = rx.recv() else { return };
        let passed = match read {
            Err(message) => FirstPassed {
                item: None,
                unreadable: Some(message),
                non_finite: 0,
                timeless: false,
                timed: false,
                unrelated: false,
                stamp_s: source.stamp_s(k),
                outcome: None,
            },
            Ok(Read {
                item,
                non_finite,
                timeless,
            }) => {
                let timed = matches!(item, Item::Timed(_));
                let two = *two.get_or_insert_with(|| {
                    if wants_two && timed {
                        odo = Odometry::motion_only(params.clone());
                    }
                    wants_two && timed
                });
                let mut stamp_s = source.stamp_s(k);
                let mut unrelated = false;
                let (outcome, item) = match item {
                    Item::Ready(scan) => {
                        let keep = two.then(|| scan.clone());
                        (odo.process_prepared(*scan), keep.map(Item::Ready))
                    }
                    Item::Timed(mut scan) => {
                        if let Some(mid) = scan.sweep_middle_s() {
                            match sweep_stamp(stamp_s, mid) {
                                Some(t) => stamp_s = t,
                                None => unrelated = true,
                            }
                        }
                        let r = odo.process_timed(&mut scan);
                        (r, two.then_some(Item::Timed(scan)))
                    }
                };
                FirstPassed {
                    item,
                    unreadable: None,
                    non_finite,
                    timeless,
                    timed,
                    unrelated,
                    stamp_s,
                    outcome: Some(outcome),
                }
            }
        };
        if tx.send(passed).is_err() {
            return;
        }
    }
}

/// A scan waiting for the first pass's poses after it.
struct Pending {
    k: usize,
    item: Item,
    stamp_s: f64,
    /// Its frame in the first pass (`None`: the first pass could not register it).
    position: Option<usize>,
}

/// The second pass: each sweep deskewed with the velocity fitted to the first pass's poses on
/// both sides of it ([`body_velocity`]).
struct SecondPass {
    odo: Odometry,
    /// The first pass's frames' instants and poses.
    stamps: Vec<f64>,
    poses: Vec<Pose>,
    pending: std::collections::VecDeque<Pending>,
    run: OdometryRun,
    done: usize,
    /// The first pass's frame of the scan this pass registered last.
    last_position: Option<usize>,
}

impl SecondPass {
    fn new(params: &OdometryParams) -> Self {
        Self {
            odo: Odometry::new(params.clone()),
            stamps: Vec::new(),
            poses: Vec::new(),
            pending: Default::default(),
            run: OdometryRun::default(),
            done: 0,
            last_position: None,
        }
    }

    /// Register the waiting scans whose velocity window is complete (every one at the `end`).
    fn drain(&mut self, end: bool) {
        while let Some(front) = self.pending.front() {
            let ready = match front.position {
                Some(i) => end || self.poses.len() > i + VELOCITY_HALF_WINDOW,
                None => true,
            };
            if !ready {
                return;
            }
            let Some(Pending {
                k,
                item,
                stamp_s,
                position,
            }) = self.pending.pop_front()
            else {
                return;
            };
            let velocity = position
                .and_then(|i| body_velocity(&self.stamps, &self.poses, i, VELOCITY_HALF_WINDOW));
            // The first pass's motion from the scan registered last to this one: a start
            // nearer the answer than the constant-velocity guess (fewer iterations).
            let start_motion = self
                .last_position
                .zip(position)
                .filter(|(j, i)| j < i)
                .map(|(j, i)| self.poses[j].inverse() * self.poses[i]);
            let result = match item {
                Item::Ready(scan) => self.odo.process_prepared(*scan),
                Item::Timed(mut scan) => match velocity.zip(scan.sweep_span_s()) {
                    Some((v, span)) => self.odo.process_with_sweep_motion(
                        &mut scan,
                        &(v * span),
                        start_motion.as_ref(),
                    ),
                    None => self.odo.process_timed(&mut scan),
                },
            };
            self.done += 1;
            match result {
                Ok(r) => {
                    self.last_position = position;
                    self.run.frames.push(frame(k, stamp_s, &r))
                }
                Err(OdometryError::TooFewPoints(_)) => self.run.too_few_points.push(k),
                Err(OdometryError::LostTrack(_)) => self.run.lost_track.push(k),
            }
        }
    }
}

fn frame(index: usize, t_s: f64, r: &FrameResult) -> SequenceFrame {
    SequenceFrame {
        index,
        t_s,
        world_from_sensor: r.world_from_sensor,
        covariance: r.covariance,
        in_map: r.in_map,
        held_directions: r.held_directions,
    }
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
